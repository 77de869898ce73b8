"""Gaussian-process emulators of a study design's outputs over its own names, for the posterior
of :mod:`jaxpd.inference.design_posterior`.

The design's training design ``design.sample(train_N)`` × ``seeds`` is simulated through
:func:`jaxpd.studies.runner.run_study` (resumable under ``out/study``) at the design's fixed
values; for every output asked for, one GP of the seed mean and one of the seed spread (the
standard deviation over seeds) are fitted over the names' box (:func:`jaxpd.inference.gp.fit_gp`;
the dummy γ enters nothing and is left out), and the outputs' correlation over seeds is pooled
over the design points (:func:`jaxpd.studies.seeds.pooled_correlation`).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, check_integer, is_integer, is_power_of_two
from ..model.params import Settings
from ..studies.design import DEFAULT_VALUES, Design
from ..studies.outputs import OUTPUTS, is_constant
from ..studies.runner import RunOptions
from ..studies.seeds import masked_moments, pooled_correlation
from .gp import KERNELS, fit_gp, gp_loo, gp_mean, gp_predict

__all__ = ["DesignEmulator", "Training", "fit_design_emulator"]

_MIN_TRAIN = 8
"""The fewest training points (``train_N (D + 2)`` rows) an emulator is fitted to."""


class Training(NamedTuple):
    """The emulator's training design: ``design.sample(train_N, seed=sample_seed)`` (``train_N`` a
    power of two, Sobol balance), its GPs of ``kernel`` (:data:`jaxpd.inference.gp.KERNELS`)."""

    train_N: int = 16
    sample_seed: int = 0
    kernel: str = "matern52"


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


def _check_d(design: Design, d):
    varied, fixed = "d" in design.names, design.fixed_values().get("d")
    if d is None:
        return fixed if fixed is not None else DEFAULT_VALUES["d"]
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0.0 <= d <= 1.0:
        raise ParameterError(f"d (the death fraction of every simulation) must be a number in [0, 1], got {d!r}")
    if varied or (fixed is not None and fixed != d):
        raise ParameterError(f"d: the design {'varies d' if varied else f'fixes d = {fixed:g}'}; leave d out")
    return float(d)


def _check_fit_args(design, seeds, settings, training: Training, d):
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


# --------------------------------------------------------------------------- the emulator


class DesignEmulator(NamedTuple):
    """GPs of the seed mean (``mean``) and seed spread (``spread``) of each of ``outputs`` over
    the design's ``names`` on ``box`` (k, 2), fitted to ``per_seed`` (R, C, K) at ``samples``
    (C, k); ``corr`` (K, K) the outputs' correlation over seeds; ``fit_error`` per output (the
    mean GP's leave-one-out RMSE, rms standardised error and the seed means' sd); ``d`` and
    ``seeds`` of the simulations."""

    design: Design
    outputs: tuple
    box: np.ndarray
    samples: np.ndarray
    per_seed: np.ndarray
    mean: tuple
    spread: tuple
    corr: np.ndarray
    fit_error: dict
    d: float
    seeds: np.ndarray

    @property
    def names(self) -> tuple:
        return self.design.names

    def predict(self, x):
        """Seed mean, emulator variance and seed spread of every output at ``x`` (m, k): each (m, K)."""
        return _predict(self.mean, self.spread, jnp.atleast_2d(jnp.asarray(x, float)))


def _predict(means, spreads, X):
    """Seed mean, predictive variance and seed spread (floored at 1e-6) of the GPs ``means`` and
    ``spreads`` at ``X`` (m, k), each (m, K): the one prediction of every GP emulator."""
    mv = [gp_predict(gp, X) for gp in means]
    s = jnp.stack([gp_mean(gp, X) for gp in spreads], axis=-1)
    return (jnp.stack([m for m, _ in mv], axis=-1), jnp.stack([v for _, v in mv], axis=-1), jnp.maximum(s, 1e-6))


def _output_table(outputs, data, samples, d, settings, design):
    """Every output of ``outputs`` of the study's simulations, (R, C, K)."""
    from ..model.scene import scene_cells

    values = design.output_values(data, samples, d, scene_cells(settings), outputs)
    return np.stack([values[o] for o in outputs], axis=-1)


def fit_design_emulator(
    design: Design,
    outputs,
    seeds,
    settings: Settings = Settings(),
    out=None,
    *,
    training: Training = Training(),
    d: float | None = None,
    options: RunOptions = RunOptions(progress=False),
) -> DesignEmulator:
    """Simulate ``design.sample(train_N, sample_seed)`` (``training``) × ``seeds`` (a count or a
    list) at the design's fixed values (``d``: the design's, else the argument, else 0.5) through
    :func:`jaxpd.studies.runner.run_study` (checkpoints under ``out/study``, resumable; ``None``
    keeps nothing; run as ``options`` says, :class:`jaxpd.studies.runner.RunOptions`, e.g. on
    its ``executor``, a Dask client) and fit the GPs of the seed mean and
    seed spread of each of ``outputs``."""
    from ..studies.runner import run_study

    outputs = tuple(outputs)
    if not outputs or any(o not in OUTPUTS for o in outputs) or len(set(outputs)) != len(outputs):
        raise ParameterError(f"outputs must be distinct outputs among {', '.join(OUTPUTS)}, got {list(outputs)}")
    seeds, d = _check_fit_args(design, seeds, settings, training, d)
    samples = design.sample(int(training.train_N), seed=int(training.sample_seed))
    where = None if out is None else Path(out) / "study"
    options = options if where is None else options.resuming(where)  # a begun study's chunks, else CHUNK
    study = run_study(samples, seeds, d, settings, where, options=options, design=design)
    per_seed = _output_table(outputs, study.data, samples, d, settings, design)
    return _emulator_from_simulations(design, outputs, samples, per_seed, d, seeds, training.kernel)


def _emulator_from_simulations(design, outputs, samples, per_seed, d, seeds, kernel="matern52") -> DesignEmulator:
    """The GPs of :class:`DesignEmulator` fitted to ``per_seed`` (R, C, K) simulated at the design's
    ``samples`` (C, D)."""
    k = len(design.names)
    X, box = np.asarray(samples, float)[:, :k], design.box()[:k]
    per_seed = np.asarray(per_seed, float)
    mean, var, count = masked_moments(per_seed, np.isfinite(per_seed))  # (C, K)
    means, spreads, errors = [], [], {}
    for j, o in enumerate(outputs):
        ok, two = count[:, j] > 0, count[:, j] > 1
        if ok.sum() < _MIN_TRAIN or two.sum() < 2:
            raise ParameterError(
                f"{o}: only {int(ok.sum())} training points have a converged simulation "
                f"({int(two.sum())} with two); an emulator needs {_MIN_TRAIN}"
            )
        gp = fit_gp(X[ok], mean[ok, j], box, kernel=kernel)
        means.append(gp)
        spreads.append(fit_gp(X[two], np.sqrt(var[two, j]), box, kernel=kernel))
        loo_m, loo_v = (np.asarray(a) for a in gp_loo(gp))
        err = loo_m - mean[ok, j]
        errors[o] = {
            "loo_rmse": float(np.sqrt(np.mean(err**2))),
            "loo_z_rms": float(np.sqrt(np.mean(err**2 / loo_v))),
            "sd_seed_means": float(np.std(mean[ok, j])),
            "train_points": int(ok.sum()),
            "constant": bool(is_constant(per_seed[..., j])),
        }
    return DesignEmulator(
        design,
        tuple(outputs),
        box,
        X,
        per_seed,
        tuple(means),
        tuple(spreads),
        pooled_correlation(per_seed),
        errors,
        float(d),
        np.asarray(seeds),
    )
