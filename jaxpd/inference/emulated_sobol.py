"""Emulated Sobol indices, with derivative-based sensitivity measures (:mod:`jaxpd.inference.dgsm`).

The simulated study (:mod:`jaxpd.studies.sobol`) needs ``R × 6 N`` simulations. Here a small training
design (``sobol.sample(train_N)`` × ``R`` seeds, or any study design's own samples, itself a prefix of any
larger Saltelli design of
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

**Intervals that cover** (``<index>_interval: [lo, hi]``, :func:`bounded_interval`). A smooth
emulator cannot see the jumps between equilibria: by leave-one-out it leaves a share ``u`` of the
training variance unexplained (:func:`unexplained_share`; about 0.2 per seed on the default
scene). Written ``g = m + e`` with ``e`` that share, an index of ``g`` is ``(1 − u) I_m + u I_e``
with ``I_m`` the emulator's and ``I_e ∈ [0, 1]`` the jumps' own index, which the emulator cannot
identify. The interval takes both ends: ``[(1 − u)(I_m − h), (1 − u)(I_m + h) + u]`` with ``h``
the half-width above, per seed for Method 2 (then the t-interval of the seed means of each end)
and with the seed-mean emulator's ``u`` for Method 1. The dummy moves no jump: its upper end
gets no ``u``. Method 1's interval holds at every number of seeds from the training ``R`` on
(the remainder only shrinks with more seeds), so it bounds ``method1`` and ``method1_smooth``
alike.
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
from ..studies.design import TABLE1, Design
from ..studies.runner import RunOptions
from ..studies.seeds import seed_mean, t_half_width
from ..studies.sobol_study import simulate
from .dgsm import dgsm
from .gp import GP, fit_gp, gp_loo, gp_mean, gp_sample_paths

__all__ = [
    "Emulators",
    "fit_emulators",
    "emulated_indices",
    "with_seed_remainder",
    "unexplained_share",
    "bounded_interval",
    "validate",
    "run_emulated_sobol",
]

_KEYS = ("S1", "ST")


class Emulators(NamedTuple):
    """One GP per seed (``per_seed``, Method 2) and one of the seed mean (``mean``, Method 1)."""

    per_seed: tuple[GP, ...]
    mean: GP


def _check_training(train_g, train_samples, seeds, design: Design = TABLE1):
    X = np.asarray(train_samples, dtype=float)
    if X.ndim != 2 or X.shape[1] != design.D or len(X) < 2:
        raise ParameterError(f"train_samples must have shape (C, {design.D}) with C >= 2, got {X.shape}")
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


def fit_emulators(train_g, train_samples, seeds=None, kernel: str = "matern52", design: Design = TABLE1) -> Emulators:
    """Fit the per-seed GPs (rows of ``train_g (R, C)``, failed simulations left out) and the GP of
    the seed mean on the inputs ``train_samples (C, D)`` over the design's box
    (:meth:`jaxpd.studies.design.Design.box`; Table 1's by default)."""
    g, X, _ = _check_training(train_g, train_samples, seeds, design)
    box = design.box()
    per = tuple(fit_gp(X[np.isfinite(row)], row[np.isfinite(row)], box, kernel=kernel) for row in g)
    mean = seed_mean(g)
    ok = np.isfinite(mean)
    return Emulators(per, fit_gp(X[ok], mean[ok], box, kernel=kernel))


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
        return {
            "rmse": float(np.sqrt(np.mean((mean - y) ** 2))),
            "coverage95": _coverage(y, mean, var),
            "sd_g": float(np.std(y)),
        }

    held = g is not None
    rows = [one(gp, np.asarray(g[r], float) if held else None) for r, gp in enumerate(emulators.per_seed)]
    return {
        "kind": "held-out" if held else "leave-one-out",
        "per_seed": rows,
        "per_seed_rmse": float(np.mean([r["rmse"] for r in rows])),
        "per_seed_coverage95": float(np.mean([r["coverage95"] for r in rows])),
        "seed_mean": one(emulators.mean, seed_mean(g) if held else None),
    }


def with_seed_remainder(indices: dict, var_smooth: float, remainder_var: float, design: Design = TABLE1) -> dict:
    """The Sobol indices of ``m(x) + e(x)`` from those of the smooth ``m`` (``indices``: ``S1``,
    ``ST`` and their ``_conf`` half-widths, as :func:`jaxpd.studies.sobol.analyze_method1` returns them),
    for a remainder ``e`` white over the physical inputs: variance ``remainder_var``, uncorrelated
    between points that differ in any of ``δ, α, β``, and unchanged by the dummy. Saltelli's
    estimators then give, with ``k = V_m / (V_m + σ²)`` and ``V_m = var_smooth``:
    ``S_i → k S_i`` for every input, ``T_i → k T_i + (1 − k)`` for ``δ, α, β`` (the remainder is
    their full interaction) and ``T_γ → k T_γ`` for the dummy; every half-width scales by ``k``.
    (For another design, read its inputs for ``δ, α, β``.)"""
    if not var_smooth > 0 or not remainder_var >= 0:
        raise ParameterError(f"var_smooth must be > 0 and remainder_var >= 0, got {var_smooth!r}, {remainder_var!r}")
    k = var_smooth / (var_smooth + remainder_var)
    names = design.columns
    physical = np.array([n != "dummy" for n in names])
    out = dict(indices)
    for key in _KEYS:
        vals = k * np.array([indices[key][n] for n in names])
        if key == "ST":
            vals = vals + (1 - k) * physical
        out[key] = design.named(vals)
        if key + "_conf" in indices:
            out[key + "_conf"] = design.named(k * np.array([indices[key + "_conf"][n] for n in names]))
    return out


def unexplained_share(gp: GP, groups=None) -> float:
    """The share of the training outputs' variance that ``gp`` does not explain: the mean squared
    leave-out residual (:func:`jaxpd.inference.gp.gp_loo`, observation noise included; ``groups``:
    leave a whole Saltelli block out at a time, as a point of a new design has no neighbour that
    differs in one input only) over the variance of the outputs, in ``[0, 1]``."""
    mean, _ = gp_loo(gp, groups)
    y = np.asarray(gp.y_mean + gp.y_scale * gp.y_std)
    var = float(np.var(y))
    return float(np.clip(np.mean((y - np.asarray(mean)) ** 2) / var, 0.0, 1.0)) if var > 0 else 0.0


def bounded_interval(point, half_width, share, physical) -> np.ndarray:
    """``[lo, hi]`` per input (shape (D, 2)) of an index of ``g = m + e`` given the emulator's
    index ``point`` of ``m`` with ``half_width``, the unexplained share ``share`` of the variance
    (``e``'s, :func:`unexplained_share`) and which inputs are ``physical`` (the dummy moves no
    jump): ``lo = (1 − u)(I − h)``, ``hi = (1 − u)(I + h) + u`` (``+ u`` only where physical).
    ``e``'s own index lies anywhere in ``[0, 1]``: the emulator cannot identify it."""
    point, h = np.asarray(point, float), np.asarray(half_width, float)
    keep = 1.0 - float(share)
    return np.stack([keep * (point - h), keep * (point + h) + share * np.asarray(physical, float)], axis=-1)


def _intervals(summary: dict, shares, design: Design, seeds: dict | None = None, conf_level: float = 0.95) -> dict:
    """``S1_interval``/``ST_interval`` (name → [lo, hi]) of a :func:`_summary`. Method 1: one share,
    the summary's combined half-width. Method 2 (``seeds``: the per-seed indices ``S1_seeds``/
    ``ST_seeds`` of the point): each seed's ends with its own share, then the mean of each end
    over the seeds widened by its t-interval and by the emulator's half-width in quadrature."""
    names = design.columns
    physical = np.array([n != "dummy" for n in names])
    out = {}
    for key in _KEYS:
        emu = np.array([summary[key + "_conf_emulator"][n] for n in names])
        if seeds is None:
            conf = np.array([summary[key + "_conf"][n] for n in names])
            iv = bounded_interval([summary[key][n] for n in names], conf, shares, physical)
        else:
            per = np.array([[seeds[key + "_seeds"][n][r] for n in names] for r in range(len(shares))])
            ends = np.stack([bounded_interval(row, 0.0, u, physical) for row, u in zip(per, shares)])  # (R, D, 2)
            samp = t_half_width(ends, conf_level, single=0.0)
            half = np.hypot(samp, (1.0 - np.mean(shares)) * emu[:, None])
            iv = ends.mean(axis=0) + np.stack([-half[:, 0], half[:, 1]], axis=-1)
        out[key + "_interval"] = {n: [float(a), float(b)] for n, (a, b) in zip(names, iv)}
    return out


def _summary(point: dict, draws: list[dict], z: float, design: Design = TABLE1) -> dict:
    """Point indices with the sampling half-width, the emulator's (z · spread over posterior draws)
    and both in quadrature."""
    out, names = {}, design.columns
    for key in _KEYS:
        vals = np.array([[d[key][n] for n in names] for d in draws])  # (n_draws, D)
        emu = z * vals.std(axis=0, ddof=1) if len(draws) > 1 else np.zeros(design.D)
        samp = np.array([point[key + "_conf"][n] for n in names])
        samp = np.where(np.isfinite(samp), samp, 0.0)
        out[key] = dict(point[key])
        out[key + "_conf_sampling"] = design.named(samp)
        out[key + "_conf_emulator"] = design.named(emu)
        out[key + "_conf"] = design.named(np.hypot(samp, emu))
    return out


def emulated_indices(
    train_g,
    train_samples,
    seeds=None,
    N_eval: int = 4096,
    *,
    n_draws: int = 16,
    n_features: int = 1024,
    kernel: str = "matern52",
    sample_seed: int = 1,
    key: int = 0,
    conf_level: float = 0.95,
    emulators: Emulators | None = None,
    design: Design = TABLE1,
) -> dict:
    """Method 1 and Method 2 Sobol indices of the emulators of ``train_g (R, C)`` at
    ``train_samples (C, D)``, on ``design.sample(N_eval, sample_seed)`` (``N_eval (D + 2)`` points;
    Table 1's design by default), with intervals from both errors (see the module docstring), DGSM
    per emulator and the leave-one-out validation. ``emulators`` reuses a fit. Returns a JSON-ready
    dict."""
    from scipy import stats

    g, X, seeds = _check_training(train_g, train_samples, seeds, design)
    for name, v in (("n_draws", n_draws), ("n_features", n_features)):
        if not is_integer(v) or v < 1:
            raise ParameterError(f"{name} must be an integer >= 1, got {v!r}")
    if not 0 < conf_level < 1:
        raise ParameterError(f"conf_level must lie in (0, 1), got {conf_level!r}")
    points = design.sample(_power_of_two("N_eval", N_eval), seed=sample_seed)
    em = fit_emulators(g, X, seeds, kernel, design) if emulators is None else emulators
    z = float(stats.norm.ppf(0.5 + conf_level / 2))
    keys = jax.random.split(jax.random.key(key), len(em.per_seed) + 1)  # per seed, then the seed mean
    draws = (n_draws, n_features)
    m1, smooth, remainder = _method1(em.mean, points, keys[-1], draws, z, conf_level, design)
    m2, m2_point = _method2(em.per_seed, points, keys[:-1], draws, z, conf_level, design)
    names = design.columns
    block = np.arange(len(X)) // (design.D + 2)  # the training design's Saltelli blocks
    share1 = unexplained_share(em.mean, block[np.isfinite(seed_mean(g))])
    shares2 = [unexplained_share(gp, block[np.isfinite(row)]) for gp, row in zip(em.per_seed, g)]
    m1_interval = _intervals(smooth, share1, design)
    per_seed_dgsm = [dgsm(gp, design=design) for gp in em.per_seed]
    bound2 = np.mean([[d["bound_ST"][n] for n in names] for d in per_seed_dgsm], axis=0)
    return {
        "method1": m1 | m1_interval,
        "method1_smooth": smooth | m1_interval,
        "seed_remainder": remainder | {"R": int(len(g))},
        "unexplained_share": {"method1": share1, "method2": float(np.mean(shares2)), "per_seed": shares2},
        "method2": m2
        | _intervals(m2, shares2, design, m2_point, conf_level)
        | {"ST_seeds": {n: m2_point["ST_seeds"][n].tolist() for n in names}},
        "dgsm": {
            "method1": dgsm(em.mean, design=design),
            "method2": {"bound_ST": design.named(bound2)},
            "per_seed": per_seed_dgsm,
        },
        "validation": validate(em),
        "hyperparameters": {
            "seed_mean": _hyper(em.mean, design),
            "per_seed": [_hyper(gp, design) for gp in em.per_seed],
        },
        "settings": {
            "train_C": int(len(X)),
            "R": int(len(g)),
            "seeds": [int(s) for s in seeds],
            "N_eval": int(N_eval),
            "C_eval": int(len(points)),
            "n_draws": int(n_draws),
            "n_features": int(n_features),
            "kernel": kernel,
            "eval_sample_seed": int(sample_seed),
            "key": int(key),
            "conf_level": conf_level,
        },
    }


def _method1(gp: GP, points, key, draws: tuple, z: float, conf_level: float, design: Design):
    """Method 1 of the seed-mean emulator on ``points``: the indices of ``ḡ_R`` (the seed
    remainder added, :func:`with_seed_remainder`), those of the smooth part alone, and the
    remainder's terms."""
    problem, (n_draws, n_features) = design.problem(), draws
    mean = np.asarray(gp_mean(gp, points))
    point = sobol.analyze_method1(mean, conf_level, problem=problem)
    paths = np.asarray(gp_sample_paths(gp, points, key, n_draws, n_features))
    on_paths = [sobol.analyze_method1(p, conf_level, num_resamples=2, problem=problem) for p in paths]
    remainder, var_smooth = gp.noise_variance, float(np.var(mean))
    with_rem = [with_seed_remainder(point, var_smooth, remainder, design)] + [
        with_seed_remainder(d, float(np.var(p)), remainder, design) for d, p in zip(on_paths, paths)
    ]
    terms = {"noise_variance": remainder, "var_smooth": var_smooth, "share": remainder / (remainder + var_smooth)}
    return _summary(with_rem[0], with_rem[1:], z, design), _summary(point, on_paths, z, design), terms


def _method2(gps, points, keys, draws: tuple, z: float, conf_level: float, design: Design):
    """Method 2 of the per-seed emulators on ``points``: the summary (sampling and emulator
    half-widths) and the point analysis, whose per-seed indices the intervals use."""
    problem, (n_draws, n_features) = design.problem(), draws
    point = sobol.analyze_method2(
        np.stack([np.asarray(gp_mean(gp, points)) for gp in gps]), conf_level, problem=problem
    )
    paths = [np.asarray(gp_sample_paths(gp, points, k, n_draws, n_features)) for gp, k in zip(gps, keys)]
    on_paths = [
        sobol.analyze_method2(np.stack([p[s] for p in paths]), conf_level, problem=problem) for s in range(n_draws)
    ]
    return _summary(point, on_paths, z, design), point


def _hyper(gp: GP, design: Design = TABLE1) -> dict:
    return {
        "length_scales": design.named(gp.length_scales),
        "noise_variance": gp.noise_variance,
        "signal_variance": float(jnp.exp(gp.log_sf2) * gp.y_scale**2),
    }


def run_emulated_sobol(
    train_N: int,
    R: int,
    d: float,
    settings: Settings = Settings(),
    out="out/sobol_emulated",
    *,
    sample_seed: int = 0,
    N_eval: int = 4096,
    n_draws: int = 16,
    kernel: str = "matern52",
    options: RunOptions = RunOptions(),
    design: Design = TABLE1,
    scene=None,
) -> dict:
    """Simulate the training design ``design.sample(train_N, sample_seed)`` (Table 1's by
    default) × seeds ``0 … R − 1`` (:func:`jaxpd.studies.sobol_study.simulate`: checkpoints in
    ``out/study``, resumable, run as ``options`` says; ``out/g.npz``), compute
    :func:`emulated_indices` of every output of the design (one set of emulators per output; an
    output that does not vary is reported as constant) and write ``out/emulated.json``: the
    first output's record at the top, every output's under ``outputs``, and the ``warnings`` of
    :mod:`jaxpd.studies.index_warnings` (the indices, the outputs); ``scene``: on a file's cells. Returns the record."""
    from ..io import write_json
    from ..model.status import failure_record
    from ..studies.index_warnings import study_warnings
    from ..studies.outputs import constant_record, is_constant

    _power_of_two("train_N", train_N)
    _power_of_two("N_eval", N_eval)  # refused before any simulation
    sim = simulate(design, train_N, R, d, settings, out, sample_seed, options, scene)
    per_output = {}
    for o, y in sim.values.items():
        if is_constant(y):
            per_output[o] = constant_record(y, "no emulator, no indices")
        else:
            per_output[o] = emulated_indices(
                y, sim.samples, sim.seeds, N_eval, n_draws=n_draws, kernel=kernel, design=design
            )
    more = "more training samples (--train-N) or seeds (--R)"
    warnings = study_warnings(per_output, sim.values, sim.samples, sim.seeds, design, sim.d, settings, more, scene)
    record = dict(per_output[design.outputs[0]])
    record |= {
        "warnings": warnings,
        "train_N": int(train_N),
        "d": "varied" if "d" in design.names else sim.d,
        **failure_record(np.asarray(sim.study.data["status"])),
        "simulation_seconds": sim.study.seconds,
        "sample_seed": int(sample_seed),
        "design": design.record(),
    }
    if len(per_output) > 1:
        record["outputs"] = per_output
    write_json(Path(out) / "emulated.json", record)
    return record
