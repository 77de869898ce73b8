"""Emulated Sobol indices and derivative-based sensitivity measures (DGSM).

The simulated study (:mod:`jaxpd.studies.sobol`) needs ``R × 6 N`` simulations. Here a small training
design (``sobol.sample(train_N)`` × ``R`` seeds, itself a prefix of any larger Saltelli design of
the same sample seed) is simulated once, Gaussian-process emulators (:mod:`jaxpd.inference.gp`) are
fitted to it, one per seed ``x ↦ g_r(x)`` (Method 2) and one to the seed mean
``x ↦ ḡ(x) = mean_r g_r(x)`` (Method 1), and the indices are computed by :mod:`jaxpd.studies.sobol`'s own
analyses on a large Saltelli design (``N_eval`` base samples) evaluated on the emulators.

Intervals carry two errors: the Saltelli sampling error of the analysis (SALib's bootstrap for
Method 1, the t-interval over seeds for Method 2) and the emulator's error, the spread of the
indices over ``n_draws`` posterior functions of the GPs (:func:`jaxpd.inference.gp.gp_sample_paths`);
the half-widths add in quadrature.

Method 1 at ``R`` seeds is the analysis of the ``R``-seed mean ``ḡ_R(x) = m(x) + e_R(x)``: the
smooth part ``m`` and a remainder ``e_R`` of the seeds' jumps between equilibria, which changes on
scales finer than any design resolves and shrinks as ``1/R``. The seed-mean GP separates the two:
its mean is ``m``, its noise variance ``σ_n²`` the remainder's. Taken as white over ``(δ, α, β)``
(uncorrelated between distinct design points, independent of the dummy; :func:`with_seed_remainder`)
it gives the emulated indices of ``ḡ_R``, the quantity ``jaxpd sobol`` estimates at the same
``R`` (``method1``); the indices of ``m`` alone are the ``R → ∞`` limit (``method1_smooth``).

DGSM (Sobol' & Kucherenko 2009): ``ν_i = E[(∂g/∂x_i)²]`` over the uniform input box, from
``jax.grad`` of the emulator mean, and for uniform ``x_i ∈ [a_i, b_i]`` the bound
``S_Ti ≤ (b_i − a_i)² ν_i / (π² V)``, ``V = Var(g)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, is_integer, is_power_of_two
from ..model.params import Settings
from ..studies import sobol
from ..studies.seeds import seed_mean
from .gp import GP, fit_gp, gp_loo, gp_mean, gp_sample_paths

__all__ = ["Emulators", "fit_emulators", "emulated_indices", "with_seed_remainder", "dgsm", "validate",
           "run"]

_KEYS = ("S1", "ST")


class Emulators(NamedTuple):
    """One GP per seed (``per_seed``, Method 2) and one of the seed mean (``mean``, Method 1)."""

    per_seed: tuple[GP, ...]
    mean: GP


def _check_training(train_g, train_samples, seeds):
    X = np.asarray(train_samples, dtype=float)
    if X.ndim != 2 or X.shape[1] != sobol.D or len(X) < 2:
        raise ParameterError(f"train_samples must have shape (C, {sobol.D}) with C >= 2, got {X.shape}")
    g = np.asarray(train_g, dtype=float)
    if g.ndim != 2 or g.shape[1] != len(X):
        raise ParameterError(f"train_g must have shape (R, {len(X)}) to match train_samples, got {g.shape}")
    seeds = np.arange(len(g)) if seeds is None else np.asarray(seeds)
    if seeds.shape != (len(g),):
        raise ParameterError(f"seeds must have one entry per row of train_g ({len(g)}), got shape {seeds.shape}")
    few = [int(s) for s, row in zip(seeds, g) if np.isfinite(row).sum() < 8]
    if few:
        raise ParameterError(f"train_g: seeds {few} have fewer than 8 converged simulations to fit an emulator")
    return g, X, seeds


def _power_of_two(name: str, value) -> int:
    if not is_power_of_two(value, 2):
        raise ParameterError(f"{name} must be a power of two >= 2 (Sobol balance), got {value!r}")
    return int(value)


def _bounds() -> np.ndarray:
    return np.asarray(sobol.problem()["bounds"], dtype=float)


def fit_emulators(train_g, train_samples, seeds=None, kernel: str = "matern52") -> Emulators:
    """Fit the per-seed GPs (rows of ``train_g (R, C)``, failed simulations left out) and the GP of
    the seed mean on the inputs ``train_samples (C, 4)`` over :func:`jaxpd.studies.sobol.problem`'s box."""
    g, X, _ = _check_training(train_g, train_samples, seeds)
    per = tuple(fit_gp(X[np.isfinite(row)], row[np.isfinite(row)], _bounds(), kernel=kernel) for row in g)
    mean = seed_mean(g)
    ok = np.isfinite(mean)
    return Emulators(per, fit_gp(X[ok], mean[ok], _bounds(), kernel=kernel))


def _coverage(y, mean, var, z=1.959963984540054) -> float:
    return float(np.mean(np.abs(y - mean) <= z * np.sqrt(var)))


def validate(emulators: Emulators, samples=None, g=None) -> dict:
    """Emulator error: RMSE and the coverage of the 95% predictive interval (observation noise
    included) per seed and for the seed mean, by leave-one-out on the training data
    (:func:`jaxpd.inference.gp.gp_loo`) or, given held-out ``samples (C', 4)`` and ``g (R, C')``, on those."""
    from .gp import gp_predict

    def one(gp, y=None):
        if y is None:
            mean, var = (np.asarray(a) for a in gp_loo(gp))
            y = np.asarray(gp.y_mean + gp.y_scale * gp.y_std)
        else:
            ok = np.isfinite(y)
            mean, var = (np.asarray(a)[ok] for a in gp_predict(gp, samples, observed=True))
            y = y[ok]
        return {"rmse": float(np.sqrt(np.mean((mean - y) ** 2))), "coverage95": _coverage(y, mean, var),
                "sd_g": float(np.std(y))}

    held = g is not None
    rows = [one(gp, np.asarray(g[r], float) if held else None) for r, gp in enumerate(emulators.per_seed)]
    return {"kind": "held-out" if held else "leave-one-out",
            "per_seed": rows,
            "per_seed_rmse": float(np.mean([r["rmse"] for r in rows])),
            "per_seed_coverage95": float(np.mean([r["coverage95"] for r in rows])),
            "seed_mean": one(emulators.mean, seed_mean(g) if held else None)}


def dgsm(gp: GP, n: int = 4096, seed: int = 0) -> dict:
    """DGSM of one emulator over :func:`jaxpd.studies.sobol.problem`'s box: ``ν_i = E[(∂m/∂x_i)²]`` by
    ``jax.grad`` of the GP mean at ``n`` uniform points, ``V = Var(m)`` there, and the upper bound
    of the total index for uniform inputs, ``(b_i − a_i)² ν_i / (π² V)`` (Sobol' & Kucherenko 2009)."""
    b = _bounds()
    X = b[:, 0] + (b[:, 1] - b[:, 0]) * np.random.default_rng(seed).uniform(size=(n, sobol.D))
    grads = np.asarray(jax.vmap(jax.grad(lambda x: gp_mean(gp, x[None])[0]))(jnp.asarray(X)))
    var = float(np.var(np.asarray(gp_mean(gp, X))))
    nu = np.mean(grads ** 2, axis=0)
    bound = (b[:, 1] - b[:, 0]) ** 2 * nu / (np.pi ** 2 * var)
    return {"nu": sobol._named(nu), "bound_ST": sobol._named(bound), "var": var}


def with_seed_remainder(indices: dict, var_smooth: float, remainder_var: float) -> dict:
    """The Sobol indices of ``m(x) + e(x)`` from those of the smooth ``m`` (``indices``: ``S1``,
    ``ST`` and their ``_conf`` half-widths, as :func:`jaxpd.studies.sobol.analyze_method1` returns them),
    for a remainder ``e`` white over the physical inputs: variance ``remainder_var``, uncorrelated
    between points that differ in any of ``δ, α, β``, and unchanged by the dummy. Saltelli's
    estimators then give, with ``k = V_m / (V_m + σ²)`` and ``V_m = var_smooth``:
    ``S_i → k S_i`` for every input, ``T_i → k T_i + (1 − k)`` for ``δ, α, β`` (the remainder is
    their full interaction) and ``T_γ → k T_γ`` for the dummy; every half-width scales by ``k``."""
    if not var_smooth > 0 or not remainder_var >= 0:
        raise ParameterError(f"var_smooth must be > 0 and remainder_var >= 0, got {var_smooth!r}, {remainder_var!r}")
    k = var_smooth / (var_smooth + remainder_var)
    physical = np.array([n != "dummy" for n in sobol.NAMES])
    out = dict(indices)
    for key in _KEYS:
        vals = k * np.array([indices[key][n] for n in sobol.NAMES])
        if key == "ST":
            vals = vals + (1 - k) * physical
        out[key] = sobol._named(vals)
        if key + "_conf" in indices:
            out[key + "_conf"] = sobol._named(k * np.array([indices[key + "_conf"][n] for n in sobol.NAMES]))
    return out


def _summary(point: dict, draws: list[dict], z: float) -> dict:
    """Point indices with the sampling half-width, the emulator's (z · spread over posterior draws)
    and both in quadrature."""
    out = {}
    for key in _KEYS:
        vals = np.array([[d[key][n] for n in sobol.NAMES] for d in draws])  # (n_draws, D)
        emu = z * vals.std(axis=0, ddof=1) if len(draws) > 1 else np.zeros(sobol.D)
        samp = np.array([point[key + "_conf"][n] for n in sobol.NAMES])
        samp = np.where(np.isfinite(samp), samp, 0.0)
        out[key] = dict(point[key])
        out[key + "_conf_sampling"] = sobol._named(samp)
        out[key + "_conf_emulator"] = sobol._named(emu)
        out[key + "_conf"] = sobol._named(np.hypot(samp, emu))
    return out


def emulated_indices(train_g, train_samples, seeds=None, N_eval: int = 4096, *, n_draws: int = 16,
                     n_features: int = 1024, kernel: str = "matern52", sample_seed: int = 1, key: int = 0,
                     conf_level: float = 0.95, emulators: Emulators | None = None) -> dict:
    """Method 1 and Method 2 Sobol indices of the emulators of ``train_g (R, C)`` at
    ``train_samples (C, 4)``, on ``sobol.sample(N_eval, sample_seed)`` (``6 N_eval`` points), with
    intervals from both errors (see the module docstring), DGSM per emulator and the
    leave-one-out validation. ``emulators`` reuses a fit. Returns a JSON-ready dict."""
    from scipy import stats

    g, X, seeds = _check_training(train_g, train_samples, seeds)
    for name, v in (("n_draws", n_draws), ("n_features", n_features)):
        if not is_integer(v) or v < 1:
            raise ParameterError(f"{name} must be an integer >= 1, got {v!r}")
    if not 0 < conf_level < 1:
        raise ParameterError(f"conf_level must lie in (0, 1), got {conf_level!r}")
    design = sobol.sample(_power_of_two("N_eval", N_eval), seed=sample_seed)
    em = fit_emulators(g, X, seeds, kernel) if emulators is None else emulators
    z = float(stats.norm.ppf(0.5 + conf_level / 2))
    m2_point = sobol.analyze_method2(np.stack([np.asarray(gp_mean(gp, design)) for gp in em.per_seed]), conf_level)
    m1_mean = np.asarray(gp_mean(em.mean, design))
    m1_point = sobol.analyze_method1(m1_mean, conf_level)
    keys = jax.random.split(jax.random.key(key), len(em.per_seed) + 1)
    paths = [np.asarray(gp_sample_paths(gp, design, k, n_draws, n_features)) for gp, k in zip(em.per_seed, keys)]
    mean_paths = np.asarray(gp_sample_paths(em.mean, design, keys[-1], n_draws, n_features))
    m2_draws = [sobol.analyze_method2(np.stack([p[s] for p in paths]), conf_level) for s in range(n_draws)]
    m1_draws = [sobol.analyze_method1(mean_paths[s], conf_level, num_resamples=2) for s in range(n_draws)]
    remainder, var_smooth = em.mean.noise_variance, float(np.var(m1_mean))
    m1_rem = [with_seed_remainder(m1_point, var_smooth, remainder)] + [
        with_seed_remainder(d, float(np.var(p)), remainder) for d, p in zip(m1_draws, mean_paths)]
    per_seed_dgsm = [dgsm(gp) for gp in em.per_seed]
    return {
        "method1": _summary(m1_rem[0], m1_rem[1:], z),
        "method1_smooth": _summary(m1_point, m1_draws, z),
        "seed_remainder": {"noise_variance": remainder, "var_smooth": var_smooth,
                           "share": remainder / (remainder + var_smooth), "R": int(len(g))},
        "method2": _summary(m2_point, m2_draws, z) | {"ST_seeds": {n: m2_point["ST_seeds"][n].tolist()
                                                                    for n in sobol.NAMES}},
        "dgsm": {"method1": dgsm(em.mean),
                 "method2": {"bound_ST": sobol._named(np.mean([[d["bound_ST"][n] for n in sobol.NAMES]
                                                               for d in per_seed_dgsm], axis=0))},
                 "per_seed": per_seed_dgsm},
        "validation": validate(em),
        "hyperparameters": {"seed_mean": _hyper(em.mean), "per_seed": [_hyper(gp) for gp in em.per_seed]},
        "settings": {"train_C": int(len(X)), "R": int(len(g)), "seeds": [int(s) for s in seeds],
                     "N_eval": int(N_eval), "C_eval": int(len(design)), "n_draws": int(n_draws),
                     "n_features": int(n_features), "kernel": kernel, "eval_sample_seed": int(sample_seed),
                     "key": int(key), "conf_level": conf_level},
    }


def _hyper(gp: GP) -> dict:
    return {"length_scales": sobol._named(gp.length_scales), "noise_variance": gp.noise_variance,
            "signal_variance": float(jnp.exp(gp.log_sf2) * gp.y_scale ** 2)}


def run(train_N: int, R: int, d: float, settings: Settings = Settings(), out="out/sobol_emulated", *,
        sample_seed: int = 0, N_eval: int = 4096, n_draws: int = 16, kernel: str = "matern52",
        chunk_size: int | None = None, layout: str | None = None, workers: int | None = None,
        lanes: int | None = None, repair: bool = False, progress: bool = True, executor=None) -> dict:
    """Simulate the training design ``sobol.sample(train_N, sample_seed)`` × seeds ``0 … R − 1``
    through :func:`jaxpd.studies.runner.run_study` (checkpoints in ``out/study``, resumable; on
    ``executor``, a Dask client, when given), compute
    :func:`emulated_indices` and write ``out/g.npz`` and ``out/emulated.json``. Returns the record."""
    from ..io import write_json, write_npz
    from ..model.status import failure_record
    from ..studies.runner import chunk_size_for, run_study

    out = Path(out)
    samples = sobol.sample(_power_of_two("train_N", train_N), seed=sample_seed)
    _power_of_two("N_eval", N_eval)  # refused before any simulation
    seeds = np.arange(R)
    chunk_size = chunk_size_for(out / "study", chunk_size)
    study = run_study(samples, seeds, d, settings, out / "study", chunk_size=chunk_size, lanes=lanes,
                      layout=layout, workers=workers, repair=repair, progress=progress, executor=executor)
    g, status = np.asarray(study.data["g"]), np.asarray(study.data["status"])
    write_npz(out / "g.npz", g=g, status=status, samples=samples, seeds=seeds, names=np.asarray(sobol.NAMES))
    record = emulated_indices(g, samples, seeds, N_eval, n_draws=n_draws, kernel=kernel)
    record |= {"train_N": int(train_N), "d": d, **failure_record(status),
               "simulation_seconds": study.seconds, "sample_seed": int(sample_seed)}
    write_json(out / "emulated.json", record)
    return record
