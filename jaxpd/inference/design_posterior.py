"""The posterior over a study design's own names (any of :data:`jaxpd.studies.design.MODEL_INPUTS`,
any number of them; Table 1's ``(δ, α, β)`` by default) given observations of any outputs at any
death fractions, sampled on the one emulator (:mod:`jaxpd.inference.emulator`).

The likelihood is that of :mod:`jaxpd.inference.posterior`, over the observations keyed by
``(output, d)`` (a curve ``g(d)``, several outputs, or both):

    y ~ N(μ(θ), Σ(θ)),   Σ_ij = ρ_ij s_i(θ) s_j(θ) / n + δ_ij (e_i²(θ) + se_i²)

``y`` the observations (:class:`jaxpd.inference.observations.Observations`), ``n`` the tissues
each averages, ``μ`` and ``s`` the emulated seed mean and seed spread of observation ``i``'s
output at its ``d``, ``ρ`` their correlation over seeds (one tissue gives all of them; pooled over
the design points), ``e²`` the mean GP's predictive variance and ``se`` each observation's own
standard error. The prior is the design's distributions truncated to its box
(:mod:`jaxpd.inference.prior`), and the draws come from :func:`jaxpd.inference.sampling.sample`
(NUTS where the extra is installed) with its diagnostics (split R̂, bulk ESS, divergences). The
result is :class:`jaxpd.inference.result.Posterior`, its intervals
:data:`jaxpd.inference.result.INTERVAL`; a name the observations cannot inform is said so
(:func:`jaxpd.inference.identification.identification`).

* :func:`design_posterior`: every argument checked, then simulate, fit and sample.
* :func:`jaxpd.inference.emulator.fit_emulator` and :func:`posterior_from_emulator`: the two halves.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..model.params import Settings
from ..studies.design import DEFAULT_VALUES, Design
from ..studies.runner import RunOptions
from .emulator import Emulator, Training, check_fit_args, fit_emulator, predict
from .identification import identification
from .observations import Observations, check_observations, reach
from .posterior import log_likelihood
from .prior import log_prior, prior_arrays, prior_summary
from .result import Posterior, from_draws
from .sampling import Sampler, sample

__all__ = ["JOINT_SAMPLER", "check_design_posterior", "posterior_from_emulator", "design_posterior"]

JOINT_SAMPLER = Sampler("metropolis", 4, 1500, 3000, None)
"""The Table-1 joint posterior's sampler (:func:`jaxpd.inference.calibrate.calibrate`'s): the
random walk, as its coverage benchmark (docs/posterior.md) was measured, 4 chains of 1500 warm-up
steps and 3000 draws; key ``None``: ``jax.random.PRNGKey(0)``."""


# --------------------------------------------------------------------------- the log density


def _observed_moments(x, groups, order):
    """Emulated seed mean, emulator variance and seed spread of every observation at names ``x``
    (k,): ``groups`` one ``(mean GP, spread GP, d inputs (n_j, 0 or 1))`` per observed output,
    ``order`` the observations' places in the groups' concatenation."""
    out = []
    for mean_gp, spread_gp, dd in groups:
        X = jnp.concatenate([jnp.broadcast_to(x, (dd.shape[0], x.shape[0])), dd], axis=1)
        out.append([t[:, 0] for t in predict((mean_gp,), (spread_gp,), X)])
    return tuple(jnp.concatenate(t)[order] for t in zip(*out))


def _log_posterior(x, data):
    """Log likelihood (the module docstring) plus log prior at ``x`` (k,)."""
    groups, order, corr, y, ov, n, prior = data
    m, v, s = _observed_moments(x, groups, order)
    return log_likelihood(m, s, corr, v, y, ov, n) + log_prior(x, prior)


# --------------------------------------------------------------------------- the posterior


def _columns(emulator: Emulator, obs: Observations) -> list:
    """The emulator's column ``(d, output)`` of each observation (an output not emulated, or a
    ``d`` not simulated, refused)."""
    missing = [o for o in dict.fromkeys(obs.outputs) if o not in emulator.outputs]
    if missing:
        raise ParameterError(
            f"observations: {', '.join(missing)} not emulated (the emulator has {', '.join(emulator.outputs)})"
        )
    cols = [emulator.column(o, d) for o, d in obs.keys()]
    if len(set(cols)) != len(cols):
        raise ParameterError("observations: one (output, d) is observed twice (once at the design's d, once by value)")
    return cols


def _groups(emulator: Emulator, obs: Observations):
    """The log density's ``groups`` and ``order`` (:func:`_observed_moments`)."""
    keys, groups, where = obs.keys(), [], []
    for o in dict.fromkeys(obs.outputs):
        idx = [i for i, key in enumerate(keys) if key[0] == o]
        dd = (
            [[float(emulator.d[emulator.d_index(keys[i][1])])] for i in idx] if len(emulator.d) > 1 else [[]] * len(idx)
        )
        j = emulator.outputs.index(o)
        groups.append((emulator.mean[j], emulator.spread[j], jnp.asarray(np.asarray(dd, float).reshape(len(idx), -1))))
        where += idx
    return tuple(groups), jnp.asarray(np.argsort(where))


def _reach(emulator: Emulator, obs: Observations):
    """:func:`jaxpd.inference.observations.reach` with the range of the simulated seed means of
    each observation's ``(output, d)`` and the likelihood sd at its widest (seed spread / n,
    emulator variance and se², largest over the design points)."""
    finite = np.isfinite(emulator.per_seed)
    mean = np.where(finite, emulator.per_seed, 0).sum(0) / np.maximum(finite.sum(0), 1)  # (C, D, K)
    simulated, sd_total = [], []
    for (o, d), ov in zip(obs.keys(), obs.variances):
        i, j = emulator.d_index(d), emulator.outputs.index(o)
        _, v, s = (np.asarray(t)[:, j] for t in emulator.predict(emulator.samples, d))
        simulated.append(mean[finite[:, :, i, j].any(axis=0), i, j])
        sd_total.append(float(np.sqrt(s.max() ** 2 / obs.n + v.max() + ov)))
    return reach(obs, simulated, sd_total)


def _likelihood(emulator: Emulator, obs: Observations, corr, priors) -> dict:
    """The noise terms, the emulators' errors and the prior, for the record."""
    return {
        "observed_n": obs.n,
        "observed_se": np.sqrt(obs.variances).tolist(),
        "corr_across_observations": corr.tolist(),
        "outputs": list(obs.outputs),
        "emulator": {o: emulator.fit_error[o] for o in dict.fromkeys(obs.outputs)},
        "prior": dict(zip(emulator.names, priors)),
        "d": emulator.d.tolist(),
        "fixed": emulator.design.fixed_values(),
        "seeds": emulator.seeds.tolist(),
        "train_points": int(len(emulator.samples)),
    }


def posterior_from_emulator(emulator: Emulator, observations, *, sampler: Sampler = Sampler(), progress=False):
    """The posterior over the emulator's names given ``observations``
    (:func:`jaxpd.inference.observations.check_observations`; every observed output must be
    emulated, at a simulated ``d``), sampled by ``sampler`` (:func:`jaxpd.inference.sampling.sample`:
    NUTS where the extra is installed; ``progress`` shows its bar). An observation further than
    the reach margin outside what the simulations reach is refused (:class:`jaxpd.checks.ParameterError`)."""
    obs = check_observations(observations)
    cols = _columns(emulator, obs)
    sampler = sampler.checked()
    records = _reach(emulator, obs)
    corr = emulator.corr[np.ix_(cols, cols)]
    prior = prior_arrays(emulator.design)
    groups, order = _groups(emulator, obs)
    data = (groups, order, jnp.asarray(corr), jnp.asarray(obs.values), jnp.asarray(obs.variances), float(obs.n), prior)
    k = len(emulator.names)
    draws = sample(_log_posterior, emulator.box[:k], sampler, data, progress=progress)
    priors = prior_summary(emulator.design, emulator.box[:k])
    constant = [
        f"{o} does not vary over the design (beyond rounding): its observation says nothing about the names"
        for o in dict.fromkeys(obs.outputs)
        if emulator.fit_error[o]["constant"]
    ]
    likelihood = _likelihood(emulator, obs, corr, priors)
    post = from_draws(
        emulator.names,
        draws,
        [p["sd"] for p in priors],
        obs,
        likelihood,
        warmup=sampler.n_warmup,
        problems=constant,
        reach=records,
    )
    _, _, spread = _observed_moments(jnp.asarray([post.median[n] for n in post.names]), groups, order)
    likelihood["identification"], sentences = identification(post, np.asarray(spread))
    return post._replace(problems=[*post.problems, *sentences])


# --------------------------------------------------------------------------- from a design


def _default_d(design: Design, d):
    """The death fraction of an observation that names none: ``d``, else the design's fixed one,
    else the default."""
    return d if d is not None else design.fixed_values().get("d", DEFAULT_VALUES["d"])


def _simulated_d(design: Design, obs: Observations, d):
    """The death fractions to simulate (checked by :func:`jaxpd.inference.emulator.check_fit_args`):
    those the observations name, with :func:`_default_d` for those that name none; ``d`` alone
    when none names one."""
    named = list(dict.fromkeys(x for _, x in obs.keys() if x is not None))
    if not named:
        return d
    if any(x is None for _, x in obs.keys()):
        named = list(dict.fromkeys([*named, _default_d(design, d)]))
    return named


def _scene_d(scene, d):
    """``d``, or where it is not given and ``scene`` keeps its dying set, the scene's own fraction."""
    return scene.d if d is None and scene is not None and scene.keep_dying else d


def check_design_posterior(
    design,
    observations,
    seeds,
    settings=Settings(),
    out=None,
    *,
    training=Training(),
    d=None,
    sampler=Sampler(),
    scene=None,
) -> Observations:
    """Every argument of :func:`design_posterior` that can be checked before any simulation
    (:class:`jaxpd.checks.ParameterError` naming it; a ``scene`` that keeps its dying set takes
    observations at its own death fraction only); returns the observations."""
    from ..studies.study_scene import check_study_scene

    obs = check_observations(observations)
    if not isinstance(design, Design):
        raise ParameterError(f"design must be a jaxpd.studies.design.Design, got {design!r}")
    check_fit_args(design, seeds, settings, training, _simulated_d(design, obs, d))
    check_study_scene(scene, settings, None, _simulated_d(design, obs, _scene_d(scene, d)), design)
    sampler.checked()
    if out is not None and not isinstance(out, (str, Path)):
        raise ParameterError(f"out must be a folder (a path) or None, got {out!r}")
    return obs


def design_posterior(
    design: Design,
    observations,
    seeds,
    settings: Settings = Settings(),
    out=None,
    *,
    training: Training = Training(),
    d: float | None = None,
    sampler: Sampler = Sampler(),
    options: RunOptions = RunOptions(progress=False),
    scene=None,
) -> Posterior:
    """The posterior over ``design.names`` given ``observations`` (a list of ``(output, value[,
    se])`` or ``((output, d), value[, se])``, or :class:`jaxpd.inference.observations.Observations`;
    without a ``d``: at ``d``, else the design's fixed values): every argument is checked first
    (:class:`jaxpd.checks.ParameterError` naming it), then
    :func:`jaxpd.inference.emulator.fit_emulator` (the observed outputs at the observed death
    fractions, ``training``, ``seeds``, ``settings``, ``out``, run as ``options`` says) and
    :func:`posterior_from_emulator` by ``sampler`` (its progress shown as ``options.progress``
    says); ``scene`` (a :class:`jaxpd.studies.study_scene.StudyScene`) puts every simulation on a
    scene file's cells. See the module docstring."""
    checks = dict(training=training, d=d, sampler=sampler, scene=scene)
    obs = check_design_posterior(design, observations, seeds, settings, out, **checks)
    outputs, d = tuple(dict.fromkeys(obs.outputs)), _scene_d(scene, d)
    ds = _simulated_d(design, obs, d)
    run = dict(training=training, d=ds, options=options, scene=scene)
    emulator = fit_emulator(design, outputs, seeds, settings, out, **run)
    if len(emulator.d) > 1:  # beside a curve, an observation without a d is at the default one
        obs = obs._replace(d=np.where(np.isnan(obs.d), float(_default_d(design, d)), obs.d))
    return posterior_from_emulator(emulator, obs, sampler=sampler, progress=options.progress)
