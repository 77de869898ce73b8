"""The one emulator of every sampled posterior: Gaussian processes of the seed mean and of the seed
spread (the standard deviation over seeds) of each observed output over a study design's own names
(the dummy γ enters nothing and is left out), fitted to the design's simulations at one or several
death fractions.

At one death fraction the GPs are over the names alone; at several (a curve ``g(d)``) ``d`` is one
more input of each GP, on ``[min d, max d]``, since a curve is one smooth function of it. The
Table-1 joint posterior of ``(δ, α, β)`` is the default design (:data:`jaxpd.studies.design.TABLE1`)
with ``g`` at the observed death fractions. The correlation over seeds between every simulated
``(output, d)`` is pooled over the design points (:func:`jaxpd.studies.seeds.pooled_correlation`):
one tissue gives every output at every ``d``, its dying subsets nested across ``d``.

* :func:`fit_emulator`: simulate ``design.sample(train_N)`` × ``seeds`` through
  :func:`jaxpd.studies.runner.run_study` (resumable under ``out/study``) and fit.
* :func:`emulator_from_simulations`: fit to simulations made elsewhere (a benchmark's cache, the
  Sobol design of :func:`jaxpd.inference.calibrate.calibrate`'s joint posterior).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, check_integer, is_integer, is_power_of_two
from ..model.params import Settings
from ..studies.design import DEFAULT_VALUES, TABLE1, Design
from ..studies.outputs import OUTPUTS, is_constant
from ..studies.runner import RunOptions
from ..studies.seeds import masked_moments, pooled_correlation
from .gp import KERNELS, fit_gp, gp_loo, gp_mean, gp_predict

__all__ = ["Emulator", "Training", "fit_emulator", "emulator_from_simulations", "check_fit_args"]

_MIN_TRAIN = 8
"""The fewest training points (``train_N (D + 2)`` rows) an emulator is fitted to."""


class Training(NamedTuple):
    """The emulator's training design: ``design.sample(train_N, seed=sample_seed)`` (``train_N`` a
    power of two, Sobol balance), its GPs of ``kernel`` (:data:`jaxpd.inference.gp.KERNELS`)."""

    train_N: int = 16
    sample_seed: int = 0
    kernel: str = "matern52"


class Emulator(NamedTuple):
    """GPs of the seed mean (``mean``) and seed spread (``spread``) of each of ``outputs`` over the
    design's ``names`` (and ``d`` where several death fractions ``d`` were simulated) on ``box``,
    fitted to ``per_seed`` (R, C, D, K) at ``samples`` (C, k); ``corr`` (D K, D K) the correlation
    over seeds of the columns ``(d, output)``, d-major; ``fit_error`` per output (the mean GP's
    leave-one-out RMSE, leaving out a whole design point with all its ``d``, the rms standardised
    error and the seed means' sd); ``seeds`` of the simulations."""

    design: Design
    outputs: tuple
    d: np.ndarray
    box: np.ndarray
    samples: np.ndarray
    per_seed: np.ndarray
    mean: tuple
    spread: tuple
    corr: np.ndarray
    fit_error: dict
    seeds: np.ndarray

    @property
    def names(self) -> tuple:
        return self.design.names

    def column(self, output: str, d) -> int:
        """The column of ``corr`` of ``output`` at death fraction ``d`` (``None``: the one simulated)."""
        return self.d_index(d) * len(self.outputs) + self.outputs.index(output)

    def d_index(self, d) -> int:
        """Which simulated death fraction ``d`` is (``None``: the only one); refused when none is."""
        if d is None and len(self.d) == 1:
            return 0
        hit = np.flatnonzero(np.abs(self.d - (np.nan if d is None else d)) <= 1e-9)
        if not len(hit):
            at = "at the design's d" if d is None else f"at d = {d:g}"
            raise ParameterError(
                f"observations: an observation {at}, but the simulations are at d = "
                f"{', '.join(f'{x:g}' for x in self.d)}; observe at those"
            )
        return int(hit[0])

    def inputs(self, x, d):
        """The GP inputs of names ``x`` (m, k) at death fraction ``d`` (one number, or ``None``)."""
        x = jnp.atleast_2d(jnp.asarray(x, float))
        if len(self.d) == 1:
            return x
        return jnp.concatenate([x, jnp.full((x.shape[0], 1), float(self.d[self.d_index(d)]))], axis=1)

    def predict(self, x, d=None):
        """Seed mean, emulator variance and seed spread of every output at names ``x`` (m, k) and
        death fraction ``d``: each (m, K)."""
        return predict(self.mean, self.spread, self.inputs(x, d))


def predict(means, spreads, X):
    """Seed mean, predictive variance and seed spread (floored at 1e-6) of the GPs ``means`` and
    ``spreads`` at ``X`` (m, k), each (m, K): the one prediction of every GP emulator."""
    mv = [gp_predict(gp, X) for gp in means]
    s = jnp.stack([gp_mean(gp, X) for gp in spreads], axis=-1)
    return (jnp.stack([m for m, _ in mv], axis=-1), jnp.stack([v for _, v in mv], axis=-1), jnp.maximum(s, 1e-6))


# --------------------------------------------------------------------------- checks


def _check_seeds(seeds) -> np.ndarray:
    if is_integer(seeds):
        check_integer("seeds", seeds, 2)
        return np.arange(int(seeds))
    if (
        isinstance(seeds, (str, bytes))
        or not isinstance(seeds, (list, tuple, np.ndarray))
        or not all(is_integer(s) and s >= 0 for s in seeds)
        or len(seeds) < 2
        or len(set(map(int, seeds))) != len(seeds)
    ):
        raise ParameterError(
            "seeds must be a count >= 2 or a list of at least 2 distinct integers >= 0 (the seed "
            f"spread needs two), got {seeds!r}"
        )
    return np.asarray(seeds, int)


def _check_d(design: Design, d) -> tuple:
    """The death fractions to simulate: ``d`` (a number or a list of distinct numbers in [0, 1]),
    else the design's fixed ``d``, else 0.5; a design that varies or fixes ``d`` takes no other."""
    varied, fixed = "d" in design.names, design.fixed_values().get("d")
    if d is None:
        return (float(fixed if fixed is not None else DEFAULT_VALUES["d"]),)
    values = [d] if np.ndim(d) == 0 else list(np.asarray(d, object).ravel())
    if not values or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not 0.0 <= x <= 1.0 for x in values):
        raise ParameterError(f"d (the death fractions simulated) must be numbers in [0, 1], got {d!r}")
    if len(set(values)) != len(values):
        raise ParameterError(f"d (the death fractions simulated) must be distinct, got {values}")
    if varied or (fixed is not None and values != [fixed]):
        raise ParameterError(f"d: the design {'varies d' if varied else f'fixes d = {fixed:g}'}; leave d out")
    return tuple(sorted(map(float, values)))


def check_fit_args(design, seeds, settings, training: Training, d):
    """Every argument of :func:`fit_emulator` (:class:`jaxpd.checks.ParameterError` naming it);
    returns the seeds and the death fractions to simulate."""
    train_N, sample_seed, kernel = training
    if not isinstance(design, Design):
        raise ParameterError(f"design must be a jaxpd.studies.design.Design, got {design!r}")
    seeds = _check_seeds(seeds)
    if not isinstance(settings, Settings):
        raise ParameterError(f"settings must be a jaxpd.Settings, got {settings!r}")
    settings.validate()
    if not is_power_of_two(train_N, 1):
        raise ParameterError(f"train_N must be a positive power of two (Sobol balance), got {train_N!r}")
    if train_N * (design.D + 2) < _MIN_TRAIN:
        raise ParameterError(
            f"train_N = {train_N} gives {train_N * (design.D + 2)} training points for "
            f"{design.D} columns; an emulator needs at least {_MIN_TRAIN}"
        )
    check_integer("sample_seed", sample_seed, 0)
    if kernel not in KERNELS:
        raise ParameterError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    return seeds, _check_d(design, d)


# --------------------------------------------------------------------------- fitting


def _output_table(outputs, data, samples, ds, settings, design, scene=None):
    """Every output of ``outputs`` of the study's simulations at each of ``ds`` (on ``scene``'s
    cells where given), (R, C, D, K)."""
    from ..studies.study_scene import study_cells

    per_d = []
    for i, d in enumerate(ds):
        at_d = data if len(ds) == 1 else {k: v[i] for k, v in data.items()}
        values = design.output_values(at_d, samples, d, study_cells(settings, scene), outputs)
        per_d.append(np.stack([values[o] for o in outputs], axis=-1))
    return np.stack(per_d, axis=2)


def fit_emulator(
    design: Design,
    outputs,
    seeds,
    settings: Settings = Settings(),
    out=None,
    *,
    training: Training = Training(),
    d=None,
    options: RunOptions = RunOptions(progress=False),
    scene=None,
) -> Emulator:
    """Simulate ``design.sample(train_N, sample_seed)`` (``training``) × ``seeds`` (a count or a
    list) at the death fractions ``d`` (one, or a list: a curve; default the design's fixed ``d``,
    else 0.5) through :func:`jaxpd.studies.runner.run_study` (checkpoints under ``out/study``,
    resumable; ``None`` keeps nothing; run as ``options`` says, e.g. on its ``executor``, a Dask
    client; ``scene``, a :class:`jaxpd.studies.study_scene.StudyScene`: on a scene file's cells) and
    fit the GPs of the seed mean and seed spread of each of ``outputs``."""
    from ..studies.runner import run_study

    outputs = tuple(outputs)
    if not outputs or any(o not in OUTPUTS for o in outputs) or len(set(outputs)) != len(outputs):
        raise ParameterError(f"outputs must be distinct outputs among {', '.join(OUTPUTS)}, got {list(outputs)}")
    seeds, ds = check_fit_args(design, seeds, settings, training, d)
    samples = design.sample(int(training.train_N), seed=int(training.sample_seed))
    where = None if out is None else Path(out) / "study"
    options = options if where is None else options.resuming(where)  # a begun study's chunks, else CHUNK
    study = run_study(
        samples,
        seeds,
        ds[0] if len(ds) == 1 else list(ds),
        settings,
        where,
        options=options,
        design=design,
        scene=scene,
    )
    per_seed = _output_table(outputs, study.data, samples, ds, settings, design, scene)
    return emulator_from_simulations(
        samples, ds, per_seed, design=design, outputs=outputs, seeds=seeds, kernel=training.kernel
    )


def _training_points(X, ds):
    """The GP inputs of every design point at every death fraction, point-major: (C D, k [+ 1])."""
    if len(ds) == 1:
        return X
    return np.concatenate([np.repeat(X, len(ds), axis=0), np.tile(ds, len(X))[:, None]], axis=1)


def _fit_output(X, mean, var, count, name, box, kernel):
    """The mean and spread GPs of one output (seed means ``mean``, variances ``var`` and counts
    ``count`` (C D,) at ``X``) and its fit errors. A point enters both where two seeds converged:
    the spread needs two, and one tissue's value is not the mean of the points beside it."""
    ok = count > 1
    if ok.sum() < _MIN_TRAIN:
        raise ParameterError(
            f"{name}: only {int(ok.sum())} training points have two converged simulations; "
            f"an emulator needs {_MIN_TRAIN}"
        )
    gp = fit_gp(X[ok], mean[ok], box, kernel=kernel)
    spread = fit_gp(X[ok], np.sqrt(var[ok]), box, kernel=kernel)
    return gp, spread, ok


def emulator_from_simulations(
    samples, d, per_seed, *, design: Design = TABLE1, outputs=("g",), seeds=None, kernel: str = "matern52"
) -> Emulator:
    """The :class:`Emulator` of ``design`` (default Table 1's: δ, α, β) fitted to ``per_seed``
    (R, C, D, K; or (R, C, D) for one output) simulated at the design's ``samples`` (C, ≥ k) and
    death fractions ``d`` (D,); ``seeds`` (default ``0 … R − 1``) for the record."""
    k = len(design.names)
    X, ds = np.asarray(samples, float)[:, :k], np.atleast_1d(np.asarray(d, float))
    per_seed = np.asarray(per_seed, float)
    per_seed = per_seed[..., None] if per_seed.ndim == 3 else per_seed
    box = design.box()[:k]
    if len(ds) > 1:
        box = np.concatenate([box, [[ds.min(), ds.max()]]])
    mean, var, count = masked_moments(per_seed, np.isfinite(per_seed))  # (C, D, K)
    points, groups = _training_points(X, ds), np.repeat(np.arange(len(X)), len(ds))
    means, spreads, errors = [], [], {}
    for j, o in enumerate(outputs):
        m, v, n = (a[..., j].ravel() for a in (mean, var, count))
        gp, spread, ok = _fit_output(points, m, v, n, o, box, kernel)
        means.append(gp)
        spreads.append(spread)
        loo_m, loo_v = (np.asarray(a) for a in gp_loo(gp, None if len(ds) == 1 else groups[ok]))
        err = loo_m - m[ok]
        errors[o] = {
            "loo_rmse": float(np.sqrt(np.mean(err**2))),
            "loo_z_rms": float(np.sqrt(np.mean(err**2 / loo_v))),
            "sd_seed_means": float(np.std(m[ok])),
            "train_points": int(ok.sum()),
            "constant": bool(is_constant(per_seed[..., j])),
        }
    R, C = per_seed.shape[:2]
    return Emulator(
        design,
        tuple(outputs),
        ds,
        box,
        X,
        per_seed,
        tuple(means),
        tuple(spreads),
        pooled_correlation(per_seed.reshape(R, C, -1)),
        errors,
        np.arange(R) if seeds is None else np.asarray(seeds),
    )
