"""The No-U-Turn sampler (blackjax's NUTS after its Stan-style window adaptation) for a density
on a box (some or all of its sides infinite), several chains vmapped in one compiled call, with the standard
convergence diagnostics of :mod:`jaxpd.inference.diagnostics` (the rank-normalised split ``R̂``
and the bulk effective sample size): the sampler of :func:`jaxpd.inference.sampling.sample` where
the ``nuts`` extra is installed (the random walk of :mod:`jaxpd.inference.mcmc` mixes ever more
slowly as the names grow).

A box ``lo < x < hi`` is sampled in ``z = logit((x − lo)/(hi − lo))`` with the log-Jacobian
``Σ log(hi − lo) + log σ(z) + log σ(−z)`` added, so every draw lies inside the box and the
sampler sees a smooth density on R^k (a uniform prior on the box is ``logdensity`` plus
nothing). blackjax and arviz-stats are the ``nuts`` extra (``pip install 'jaxpd[nuts]'``)."""

from __future__ import annotations

import functools
import sys
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError, check_integer, check_real
from .diagnostics import Draws, bulk_ess, split_r_hat

__all__ = ["sample_nuts", "MIN_WARMUP", "MIN_SAMPLES"]

MIN_WARMUP, MIN_SAMPLES = 20, 10  # below 20 steps blackjax's window adaptation tunes no mass matrix


def _blackjax():
    try:
        import blackjax
    except ImportError as error:
        raise ImportError("jaxpd.inference.nuts needs blackjax and arviz-stats: pip install 'jaxpd[nuts]'") from error
    return blackjax


def available() -> bool:
    """Whether the ``nuts`` extra (blackjax, arviz-stats) is installed."""
    try:
        import arviz_stats  # noqa: F401
        import blackjax  # noqa: F401
    except ImportError:
        return False
    return True


def _check_key(key):
    try:
        typed = jnp.issubdtype(key.dtype, jax.dtypes.prng_key)
        raw = key.dtype == jnp.uint32 and key.shape == (2,)
    except AttributeError:
        typed = raw = False
    if not (typed and key.shape == ()) and not raw:
        raise ParameterError(f"key must be one JAX random key (jax.random.key(seed)), got {key!r}")
    return key if typed else jax.random.wrap_key_data(key)


def _check_args(logdensity, initial_positions, n_warmup, n_samples, bounds, target_acceptance):
    if not callable(logdensity):
        raise ParameterError(f"logdensity must be a function of a position (dim,), got {logdensity!r}")
    x0 = check_real("initial_positions", initial_positions)
    if x0.ndim != 2 or x0.shape[0] < 2 or x0.shape[1] < 1:
        raise ParameterError(
            f"initial_positions must be an array (chains, dim) with chains >= 2 and dim >= 1, got shape {x0.shape}"
        )
    if not np.all(np.isfinite(x0)):
        raise ParameterError("initial_positions must be finite numbers")
    check_integer("n_warmup", n_warmup, MIN_WARMUP)
    check_integer("n_samples", n_samples, MIN_SAMPLES)
    if (
        isinstance(target_acceptance, bool)
        or not isinstance(target_acceptance, (int, float))
        or not 0.0 < target_acceptance < 1.0
    ):
        raise ParameterError(f"target_acceptance must be a number in (0, 1), got {target_acceptance!r}")
    dim = x0.shape[1]
    box = np.tile([-np.inf, np.inf], (dim, 1)) if bounds is None else check_real("bounds", bounds)
    if box.shape != (dim, 2):
        raise ParameterError(f"bounds must be (dim, 2) = ({dim}, 2) rows [lo, hi], got shape {box.shape}")
    free = (box[:, 0] == -np.inf) & (box[:, 1] == np.inf)
    ok = free | (np.isfinite(box).all(axis=1) & (box[:, 0] < box[:, 1]))
    if not ok.all():
        row = int(np.flatnonzero(~ok)[0])
        raise ParameterError(
            f"bounds[{row}] must be finite with lo < hi (or [-inf, inf]: unbounded), got {box[row].tolist()}"
        )
    outside = ~((x0 > box[:, 0]) & (x0 < box[:, 1]))
    if outside.any():
        c, i = map(int, np.argwhere(outside)[0])
        raise ParameterError(
            f"initial_positions[{c}, {i}] = {x0[c, i]} must lie strictly inside bounds[{i}] = "
            f"({box[i, 0]}, {box[i, 1]})"
        )
    return x0, box


def sample_nuts(
    logdensity: Callable,
    initial_positions,
    n_warmup: int,
    n_samples: int,
    key,
    bounds=None,
    *,
    data=None,
    target_acceptance: float = 0.8,
    dense_mass: bool = False,
    progress: bool = False,
) -> Draws:
    """NUTS draws from the unnormalised ``logdensity(x)`` (``logdensity(x, data)`` when ``data``
    is given), ``x`` of shape (dim,), for one chain per row of ``initial_positions`` (chains, dim).

    Each chain runs ``n_warmup`` steps of blackjax's window adaptation (its step size towards the
    mean acceptance ``target_acceptance``, and its inverse mass matrix: diagonal, or dense with
    ``dense_mass``) and then ``n_samples`` NUTS steps; the chains are vmapped and the whole run is
    one jitted function, compiled once per ``logdensity`` and shapes: pass what changes from call
    to call (e.g. an observation) in the pytree ``data``. ``bounds`` (dim, 2) rows ``[lo, hi]``:
    the density lives on that box (the module docstring), and a row ``[-inf, inf]`` leaves its
    dimension unbounded; ``None``: all of R^dim. A box and no box share one compilation.
    ``logdensity`` must be differentiable by JAX and finite at every start. The arguments are
    checked before anything compiles (:class:`jaxpd.checks.ParameterError`, naming the argument
    and the values allowed). ``progress``: a bar on stderr (tqdm) of the warm-up and then the
    sampling steps of all chains (:class:`_Progress`)."""
    x0, box = _check_args(logdensity, initial_positions, n_warmup, n_samples, bounds, target_acceptance)
    key = _check_key(key)
    _blackjax()
    data_args = () if data is None else (data,)
    start = np.asarray(jax.vmap(lambda x: logdensity(x, *data_args))(jnp.asarray(x0)), float)
    if start.shape != (x0.shape[0],):
        raise ParameterError(f"logdensity must return one number per position, got shape {start.shape[1:]}")
    if not np.all(np.isfinite(start)):
        c = int(np.flatnonzero(~np.isfinite(start))[0])
        raise ParameterError(f"logdensity must be finite at every start, got {start[c]} at initial_positions[{c}]")
    lo, hi = box[:, 0], box[:, 1]
    boxed = np.isfinite(lo)
    u = (x0 - np.where(boxed, lo, 0.0)) / np.where(boxed, hi - lo, 1.0)
    z0 = np.where(boxed, np.log(np.where(boxed, u, 0.5)) - np.log1p(-np.where(boxed, u, 0.5)), x0)
    with _Progress(x0.shape[0], n_warmup, n_samples, bool(progress)):
        xs, acc, div, step = _run(
            logdensity,
            data is not None,
            n_warmup,
            n_samples,
            float(target_acceptance),
            bool(dense_mass),
            bool(progress),
            data,
            jnp.asarray(lo),
            jnp.asarray(hi),
            jnp.asarray(z0),
            jax.random.split(key, x0.shape[0]),
        )
        xs = np.asarray(xs)
    return Draws(xs, split_r_hat(xs), bulk_ess(xs), float(np.mean(acc)), int(np.sum(div)), np.asarray(step))


def _to_box(z, lo, hi):
    """``x`` and ``log |dx/dz|`` of the unconstrained ``z``: the logistic map into ``(lo, hi)``
    where the bounds are finite, the identity where they are ``[-inf, inf]`` (chosen with traced
    masks, so a box and no box share one compilation; the other branch sees safe values, so no
    NaN enters the gradient)."""
    boxed = jnp.isfinite(lo)
    base, width = jnp.where(boxed, lo, 0.0), jnp.where(boxed, hi - lo, 1.0)
    x = jnp.where(boxed, base + width * jax.nn.sigmoid(z), z)
    return x, jnp.sum(jnp.where(boxed, jnp.log(width) + jax.nn.log_sigmoid(z) + jax.nn.log_sigmoid(-z), 0.0))


class _Progress:
    """The bar of one NUTS run on stderr (tqdm): every chain's steps, warm-up first, then sampling.
    The compiled run calls :func:`_tick` once per chain and step (a host callback compiled in only
    with ``progress``, so the numbers are the same either way); :func:`_tick` reaches the bar of
    the run in progress through :data:`_ACTIVE`, since a cached compilation keeps the callback it
    was traced with."""

    def __init__(self, chains: int, n_warmup: int, n_samples: int, enabled: bool):
        self.totals, self.enabled, self.bar, self.phase = (chains * n_warmup, chains * n_samples), enabled, None, -1

    def __enter__(self):
        global _ACTIVE
        _ACTIVE = self if self.enabled else None
        return self

    def tick(self, phase: int) -> None:
        if self.bar is None or phase != self.phase:
            from tqdm.auto import tqdm

            if self.bar is not None:
                self.bar.close()
            self.phase = phase
            desc = ("NUTS warm-up", "NUTS sampling")[phase]
            self.bar = tqdm(total=self.totals[phase], unit="step", file=sys.stderr, dynamic_ncols=True, desc=desc)
        self.bar.update(1)

    def __exit__(self, *exc):
        global _ACTIVE
        _ACTIVE = None
        if self.bar is not None:
            self.bar.close()


_ACTIVE: _Progress | None = None


def _tick(phase, _position) -> None:
    """The host side of the progress callback: one step of one chain in ``phase`` (0 warm-up, 1 sampling)."""
    if _ACTIVE is not None:
        _ACTIVE.tick(int(phase))


def _counted(algorithm, phase: int, progress: bool):
    """``algorithm`` (blackjax's) whose kernel reports each step to :func:`_tick` when ``progress``."""
    if not progress:
        return algorithm

    class Counted:
        init = staticmethod(algorithm.init)

        @staticmethod
        @functools.wraps(algorithm.build_kernel)
        def build_kernel(*args, **kwargs):
            kernel = algorithm.build_kernel(*args, **kwargs)

            def step(*a, **k):
                state, info = kernel(*a, **k)
                jax.debug.callback(_tick, phase, state.position)
                return state, info

            return step

    return Counted


@functools.partial(
    jax.jit,
    static_argnames=("logdensity", "has_data", "n_warmup", "n_samples", "target_acceptance", "dense_mass", "progress"),
)
def _run(logdensity, has_data, n_warmup, n_samples, target_acceptance, dense_mass, progress, data, lo, hi, z0, keys):
    blackjax = _blackjax()

    def logp(z):
        x, log_jacobian = _to_box(z, lo, hi)
        value = logdensity(x, data) if has_data else logdensity(x)
        return jnp.where(jnp.isfinite(value), value + log_jacobian, -jnp.inf)

    def chain(key, z):
        k_warm, k_draw = jax.random.split(key)
        warmup = blackjax.window_adaptation(
            _counted(blackjax.nuts, 0, progress),
            logp,
            is_mass_matrix_diagonal=not dense_mass,
            target_acceptance_rate=target_acceptance,
            adaptation_info_fn=blackjax.adaptation.base.get_filter_adapt_info_fn(),
        )
        (state, parameters), _ = warmup.run(k_warm, z, num_steps=n_warmup)
        kernel = blackjax.nuts(logp, **parameters)

        def step(state, k):
            state, info = kernel.step(k, state)
            if progress:
                jax.debug.callback(_tick, 1, state.position)
            return state, (_to_box(state.position, lo, hi)[0], info.acceptance_rate, info.is_divergent)

        _, (xs, acc, div) = jax.lax.scan(step, state, jax.random.split(k_draw, n_samples))
        return xs, acc, div, parameters["step_size"]

    return jax.vmap(chain)(keys, z0)
