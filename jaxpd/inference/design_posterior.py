"""The posterior over a study design's own names (any of :data:`jaxpd.studies.design.MODEL_INPUTS`,
any number of them) given observations of any outputs, sampled by NUTS on Gaussian-process
emulators.

The design's training design ``design.sample(train_N)`` × ``seeds`` is simulated through
:func:`jaxpd.studies.runner.run_study` (resumable under ``out/study``); for every observed output
one GP of the seed mean ``μ`` and one of the seed spread ``s`` (standard deviation over seeds)
are fitted over the names' box (:func:`jaxpd.inference.gp.fit_gp`; the dummy γ enters nothing and
is left out). The likelihood is that of :mod:`jaxpd.inference.posterior`, with the observed
outputs in the place of the death fractions of a curve:

    y ~ N(μ(θ), Σ(θ)),   Σ_ij = ρ_ij s_i(θ) s_j(θ) / n + δ_ij (e_i²(θ) + se_i²)

``y`` the observations (one per output, all at the design's fixed values), ``n`` the tissues
each averages (``observed_n``), ``ρ`` the correlation of the outputs over seeds (one tissue gives
all of them; pooled over the design points), ``e²`` the mean GP's predictive variance and ``se``
each observation's own standard error. The prior is the design's distributions (``unif``:
flat), truncated to the design's box (:meth:`jaxpd.studies.design.Design.box`, where the
emulators are fitted), and the draws come from :func:`jaxpd.inference.nuts.sample_nuts` with its
diagnostics (split R̂, bulk ESS, divergences).

* :func:`design_posterior`: every argument checked, then simulate, fit and sample.
* :func:`fit_design_emulator` and :func:`posterior_from_emulator`: the two halves.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, check_integer, is_integer
from ..model.params import Settings
from ..studies.design import Design
from ..studies.outputs import OUTPUTS
from ..studies.seeds import masked_moments
from .design_emulator import DesignEmulator, _check_fit_args, _predict, fit_design_emulator
from .nuts import MIN_SAMPLES, MIN_WARMUP, NutsResult, _check_key, sample_nuts
from .observations import REACH_MARGIN, _check_observed_n
from .posterior import log_likelihood

__all__ = [
    "DesignPosterior",
    "check_observations",
    "check_design_posterior",
    "posterior_from_emulator",
    "design_posterior",
]

# --------------------------------------------------------------------------- checks


def check_observations(observations):
    """``observations``: a non-empty list of ``(output, value)`` or ``(output, value, se)``, each
    output of :data:`jaxpd.studies.outputs.OUTPUTS` once, ``value`` finite, ``se`` (the
    measurement's standard error) ``None`` or positive finite. Returns ``(outputs, values,
    variances)``."""
    if isinstance(observations, (str, bytes, dict)) or not isinstance(observations, (list, tuple)) or not observations:
        raise ParameterError(
            f"observations must be a non-empty list of (output, value) or (output, value, se), got {observations!r}"
        )
    names, values, variances = [], [], []
    for obs in observations:
        if isinstance(obs, (str, bytes)) or not isinstance(obs, (list, tuple)) or len(obs) not in (2, 3):
            raise ParameterError(
                f"observations: each entry must be (output, value) or (output, value, se), got {obs!r}"
            )
        name, value, se = (*obs, None)[:3]
        if name not in OUTPUTS:
            raise ParameterError(f"observations: unknown output {name!r}; the outputs are {', '.join(OUTPUTS)}")
        if name in names:
            raise ParameterError(
                f"observations: {name} is observed twice; give each output once (the mean of "
                "repeated measurements, with its standard error, or observed_n tissues)"
            )
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not np.isfinite(value):
            raise ParameterError(f"observations: the value of {name} must be a finite number, got {value!r}")
        if se is not None and (
            isinstance(se, bool) or not isinstance(se, (int, float, np.number)) or not np.isfinite(se) or se <= 0
        ):
            raise ParameterError(
                f"observations: the standard error of {name} must be a positive finite number "
                f"(or left out: no measurement error), got {se!r}"
            )
        names.append(str(name))
        values.append(float(value))
        variances.append(0.0 if se is None else float(se) ** 2)
    return tuple(names), np.asarray(values), np.asarray(variances)


def _check_sampler_args(n_chains, n_warmup, n_samples, key, observed_n, target_acceptance):
    check_integer("n_chains", n_chains, 2)
    check_integer("n_warmup", n_warmup, MIN_WARMUP)
    check_integer("n_samples", n_samples, MIN_SAMPLES)
    if (
        isinstance(target_acceptance, bool)
        or not isinstance(target_acceptance, (int, float))
        or not 0.0 < target_acceptance < 1.0
    ):
        raise ParameterError(f"target_acceptance must be a number in (0, 1), got {target_acceptance!r}")
    n = _check_observed_n(observed_n)
    if is_integer(key):
        if key < 0:
            raise ParameterError(f"key must be an integer >= 0 or a JAX random key, got {key!r}")
        return jax.random.key(int(key)), n
    return _check_key(key), n


# --------------------------------------------------------------------------- the prior


def _prior_arrays(design: Design):
    """Per name: weights of the Gaussian, lognormal and triangular terms, their ``(μ, σ)`` and
    the triangle's ``(a, c, b)``, as arrays (one traced log density serves every design)."""
    rows = []
    for dist, b in zip(design.dists, design.bounds):
        gauss = (b[2], b[3]) if dist == "truncnorm" else (b[0], b[1]) if dist in ("norm", "lognorm") else (0.0, 1.0)
        tri = (b[0], b[0] + b[2] * (b[1] - b[0]), b[1]) if dist == "triang" else (0.0, 0.5, 1.0)
        rows.append(
            [
                float(dist in ("norm", "truncnorm", "lognorm")),
                float(dist == "lognorm"),
                float(dist == "triang"),
                *gauss,
                *tri,
            ]
        )
    return jnp.asarray(np.asarray(rows, float))


def _log_prior(x, prior):
    w_gauss, w_log, w_tri, mu, sd, a, c, b = prior.T
    safe = jnp.where(w_log > 0, x, 1.0)
    t = jnp.where(w_log > 0, jnp.log(safe), x)
    tiny = jnp.finfo(x.dtype).tiny
    tri = jnp.where(
        x < c,
        jnp.log(jnp.maximum(x - a, tiny)) - jnp.log(jnp.maximum(c - a, tiny)),
        jnp.log(jnp.maximum(b - x, tiny)) - jnp.log(jnp.maximum(b - c, tiny)),
    )
    return jnp.sum(w_gauss * (-0.5 * ((t - mu) / sd) ** 2) - w_log * jnp.log(safe) + w_tri * tri)


def _log_posterior(x, data):
    """Log likelihood (the module docstring) plus log prior at ``x`` (k,)."""
    means, spreads, corr, y, ov, n, prior = data
    m, v, s = _predict(means, spreads, x[None])
    return log_likelihood(m[0], s[0], corr, v[0], y, ov, n) + _log_prior(x, prior)


def _prior_moments(prior, box, points: int = 2001):
    """Mean and sd of each name's prior (truncated to the box), by the trapezoid rule."""
    out = []
    for i, (lo, hi) in enumerate(box):
        grid = np.linspace(lo, hi, points)[1:-1]
        logp = np.asarray(jax.vmap(lambda v: _log_prior(v[None], prior[i : i + 1]))(jnp.asarray(grid)))
        p = np.exp(logp - logp.max())
        p /= np.trapezoid(p, grid)
        m = np.trapezoid(p * grid, grid)
        out.append((float(m), float(np.sqrt(np.trapezoid(p * (grid - m) ** 2, grid)))))
    return out


# --------------------------------------------------------------------------- the posterior


class DesignPosterior(NamedTuple):
    """Per name of ``names``: posterior ``mean``, ``sd``, equal-tailed 95% interval ``ci95``
    ``[lo, hi]``, ``r_hat``, ``ess`` (bulk), and the prior's ``prior_mean``/``prior_sd``;
    ``samples`` (chains, draws, k); ``divergences``, ``acceptance``; ``problems`` one sentence
    per reason not to trust the result (the sampler's, and observations that carry no
    information); ``observations`` one record per observation with its reach; ``likelihood``
    the noise terms and the emulators' errors; ``nuts`` the sampler's result."""

    names: tuple
    mean: dict
    sd: dict
    ci95: dict
    r_hat: dict
    ess: dict
    prior_mean: dict
    prior_sd: dict
    samples: np.ndarray
    divergences: int
    acceptance: float
    problems: list
    observations: list
    likelihood: dict
    nuts: NutsResult

    def record(self) -> dict:
        """JSON-ready: ``<name>_mean``, ``_sd``, ``_ci95``, ``_r_hat``, ``_ess``, ``_sd_over_prior_sd``
        (near 1: the observations do not identify the name), and the rest."""
        rec = {
            "names": list(self.names),
            "observations": self.observations,
            "likelihood": self.likelihood,
            "diagnostics": {
                "sampler": "NUTS (blackjax, window adaptation)",
                "chains": int(self.samples.shape[0]),
                "draws_per_chain": int(self.samples.shape[1]),
                "divergences": self.divergences,
                "acceptance": self.acceptance,
            },
            "problems": list(self.problems),
        }
        for n in self.names:
            rec.update(
                {
                    f"{n}_mean": self.mean[n],
                    f"{n}_sd": self.sd[n],
                    f"{n}_ci95": self.ci95[n],
                    f"{n}_r_hat": self.r_hat[n],
                    f"{n}_ess": self.ess[n],
                    f"{n}_sd_over_prior_sd": self.sd[n] / self.prior_sd[n],
                }
            )
        return rec


def _reach(emulator: DesignEmulator, outputs, values, variances, n):
    """Per observation: the range of the simulated seed means, the likelihood sd at its widest
    (seed spread / n, emulator variance and se², largest over the design points) and whether the
    observation lies within :data:`jaxpd.inference.observations.REACH_MARGIN` of them of that range."""
    mean, _, _ = masked_moments(emulator.per_seed, np.isfinite(emulator.per_seed))
    _, v, s = (np.asarray(t) for t in emulator.predict(emulator.samples))
    records = []
    for o, y, ov in zip(outputs, values, variances):
        j = emulator.outputs.index(o)
        sd_total = float(np.sqrt(s[:, j].max() ** 2 / n + v[:, j].max() + ov))
        finite = mean[np.isfinite(emulator.per_seed[..., j]).any(axis=0), j]
        lo, hi = float(finite.min()), float(finite.max())
        margin = REACH_MARGIN * sd_total
        records.append(
            {
                "output": o,
                "observed": float(y),
                "se": float(np.sqrt(ov)),
                "simulated_range": [lo, hi],
                "likelihood_sd": sd_total,
                "margin": margin,
                "reachable": bool(lo - margin <= y <= hi + margin),
            }
        )
    return records


def posterior_from_emulator(
    emulator: DesignEmulator,
    observations,
    *,
    observed_n: int = 1,
    n_chains: int = 4,
    n_warmup: int = 500,
    n_samples: int = 1000,
    key=0,
    target_acceptance: float = 0.8,
    dense_mass: bool = False,
) -> DesignPosterior:
    """The posterior over the emulator's names given ``observations`` (:func:`check_observations`;
    every observed output must be emulated), each the mean of ``observed_n`` tissues, by
    ``n_chains`` NUTS chains of ``n_warmup`` adaptation and ``n_samples`` draws (``key``: an
    integer or a JAX key). An observation further than the reach margin outside what the
    simulations reach is refused (:class:`jaxpd.checks.ParameterError`)."""
    outputs, values, variances = check_observations(observations)
    missing = [o for o in outputs if o not in emulator.outputs]
    if missing:
        raise ParameterError(
            f"observations: {', '.join(missing)} not emulated (the emulator has {', '.join(emulator.outputs)})"
        )
    key, n = _check_sampler_args(n_chains, n_warmup, n_samples, key, observed_n, target_acceptance)
    reach = _reach(emulator, outputs, values, variances, n)
    for r in reach:
        if not r["reachable"]:
            raise ParameterError(
                f"observed {r['output']} = {r['observed']:.4g} is outside what the model reaches: the simulated seed "
                f"means span [{r['simulated_range'][0]:.4g}, {r['simulated_range'][1]:.4g}] (margin "
                f"{r['margin']:.4g} = {REACH_MARGIN:g} likelihood sd)"
            )
    cols = [emulator.outputs.index(o) for o in outputs]
    corr = emulator.corr[np.ix_(cols, cols)]
    prior = _prior_arrays(emulator.design)
    data = (
        tuple(emulator.mean[j] for j in cols),
        tuple(emulator.spread[j] for j in cols),
        jnp.asarray(corr),
        jnp.asarray(values),
        jnp.asarray(variances),
        float(n),
        prior,
    )
    box = emulator.box
    k_start, k_run = jax.random.split(key)
    u = np.asarray(jax.random.uniform(k_start, (int(n_chains), len(box)), minval=0.25, maxval=0.75))
    starts = box[:, 0] + u * (box[:, 1] - box[:, 0])
    result = sample_nuts(
        _log_posterior,
        starts,
        int(n_warmup),
        int(n_samples),
        k_run,
        box,
        data=data,
        target_acceptance=float(target_acceptance),
        dense_mass=bool(dense_mass),
    )
    names = emulator.names
    flat = result.samples.reshape(-1, len(names))
    prior_moments = _prior_moments(prior, box)
    problems = list(result.problems(names))
    for o in outputs:
        if emulator.fit_error[o]["constant"]:
            problems.append(
                f"{o} does not vary over the design (beyond rounding): its observation says nothing about the names"
            )
    named = lambda values: {nm: float(v) for nm, v in zip(names, values)}  # noqa: E731
    lo, hi = np.quantile(flat, [0.025, 0.975], axis=0)
    likelihood = {
        "observed_n": n,
        "corr_across_outputs": corr.tolist(),
        "outputs": list(outputs),
        "emulator": {o: emulator.fit_error[o] for o in outputs},
        "prior": {
            nm: {"dist": dist, "params": list(b), "box": box[i].tolist()}
            for i, (nm, dist, b) in enumerate(zip(names, emulator.design.dists, emulator.design.bounds))
        },
        "d": emulator.d,
        "fixed": emulator.design.fixed_values(),
        "seeds": emulator.seeds.tolist(),
        "train_points": int(len(emulator.samples)),
    }
    return DesignPosterior(
        names,
        named(flat.mean(axis=0)),
        named(flat.std(axis=0, ddof=1)),
        {nm: [float(a), float(b)] for nm, a, b in zip(names, lo, hi)},
        named(result.r_hat),
        named(result.ess),
        named([m for m, _ in prior_moments]),
        named([s for _, s in prior_moments]),
        result.samples,
        result.divergences,
        result.acceptance,
        problems,
        reach,
        likelihood,
        result,
    )


def check_design_posterior(
    design,
    observations,
    seeds,
    settings=Settings(),
    out=None,
    *,
    train_N=16,
    n_chains=4,
    n_warmup=500,
    n_samples=1000,
    key=0,
    observed_n=1,
    d=None,
    sample_seed=0,
    kernel="matern52",
    target_acceptance=0.8,
) -> tuple:
    """Every argument of :func:`design_posterior` that can be checked before any simulation
    (:class:`jaxpd.checks.ParameterError` naming it); returns the observed outputs."""
    outputs, _, _ = check_observations(observations)
    _check_fit_args(design, seeds, settings, train_N, d, sample_seed, kernel)
    _check_sampler_args(n_chains, n_warmup, n_samples, key, observed_n, target_acceptance)
    if out is not None and not isinstance(out, (str, Path)):
        raise ParameterError(f"out must be a folder (a path) or None, got {out!r}")
    return outputs


def design_posterior(
    design: Design,
    observations,
    seeds,
    settings: Settings = Settings(),
    out=None,
    *,
    train_N: int = 16,
    n_chains: int = 4,
    n_warmup: int = 500,
    n_samples: int = 1000,
    key=0,
    observed_n: int = 1,
    d: float | None = None,
    sample_seed: int = 0,
    kernel: str = "matern52",
    target_acceptance: float = 0.8,
    dense_mass: bool = False,
    lanes=None,
    workers=None,
    progress: bool = False,
    executor=None,
) -> DesignPosterior:
    """The posterior over ``design.names`` given ``observations`` (a list of ``(output, value[,
    se])``, all at the design's fixed values): every argument is checked first
    (:class:`jaxpd.checks.ParameterError` naming it), then :func:`fit_design_emulator` (the
    observed outputs, ``train_N``, ``seeds``, ``settings``, ``out``) and
    :func:`posterior_from_emulator`. See the module docstring."""
    outputs = check_design_posterior(
        design,
        observations,
        seeds,
        settings,
        out,
        train_N=train_N,
        n_chains=n_chains,
        n_warmup=n_warmup,
        n_samples=n_samples,
        key=key,
        observed_n=observed_n,
        d=d,
        sample_seed=sample_seed,
        kernel=kernel,
        target_acceptance=target_acceptance,
    )
    emulator = fit_design_emulator(
        design,
        outputs,
        seeds,
        settings,
        out,
        train_N=train_N,
        d=d,
        sample_seed=sample_seed,
        kernel=kernel,
        lanes=lanes,
        workers=workers,
        progress=progress,
        executor=executor,
    )
    return posterior_from_emulator(
        emulator,
        observations,
        observed_n=observed_n,
        n_chains=n_chains,
        n_warmup=n_warmup,
        n_samples=n_samples,
        key=key,
        target_acceptance=target_acceptance,
        dense_mass=dense_mass,
    )
