"""Random-walk Metropolis in JAX (``jax.lax.scan`` over steps, ``jax.vmap`` over chains) for a
density on a box: the sampler of :func:`jaxpd.inference.sampling.sample` where the ``nuts`` extra
is missing or the random walk is asked for (a few dozen lines, no dependency)."""

from __future__ import annotations

import functools
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .diagnostics import Draws, bulk_ess, split_r_hat

__all__ = ["metropolis"]


def metropolis(
    log_density: Callable,
    lo,
    hi,
    *,
    key,
    data=(),
    chains: int = 4,
    warmup: int = 1500,
    samples: int = 3000,
    target: float = 0.3,
):
    """Random-walk Metropolis in the unit cube ``u = (x − lo)/(hi − lo)`` for ``log_density(x, data)``
    with the uniform prior on the box (``-inf`` outside), ``chains`` chains started uniformly at
    random. ``log_density`` is static (one compilation per function and shapes: pass what changes
    from call to call, e.g. the observation, in the pytree ``data``). Warm-up, in two halves: the
    proposal's scale (isotropic, then per dimension from the first half's spread) adapts towards
    acceptance ``target``; then ``samples`` steps per chain at a fixed proposal. Returns
    the :class:`jaxpd.inference.diagnostics.Draws` (samples (chains, samples, k) in x)."""
    lo, hi = jnp.asarray(lo, float), jnp.asarray(hi, float)
    us, acc = _chains(log_density, data, lo, hi, jax.random.split(key, chains), warmup, samples, target)
    x = np.asarray(lo + us * (hi - lo))  # (chains, samples, k)
    step = np.full(x.shape[0], np.nan)  # the proposal's scale is per dimension, not one step size
    return Draws(x, split_r_hat(x), bulk_ess(x), float(np.mean(acc)), 0, step, "random-walk Metropolis (jax.lax.scan)")


@functools.partial(jax.jit, static_argnames=("log_density", "warmup", "samples", "target"))
def _chains(log_density, data, lo, hi, keys, warmup, samples, target):
    k = lo.shape[0]

    def logp(u):
        inside = jnp.all((u >= 0) & (u <= 1))
        value = log_density(lo + jnp.clip(u, 0, 1) * (hi - lo), data)
        return jnp.where(inside & jnp.isfinite(value), value, -jnp.inf)

    def step(carry, key, adapt):
        u, lp, log_scale, scale = carry
        k1, k2 = jax.random.split(key)
        prop = u + jnp.exp(log_scale) * scale * jax.random.normal(k1, (k,))
        lp_prop = logp(prop)
        ratio = jnp.exp(jnp.minimum(lp_prop - lp, 0.0))
        accept = jax.random.uniform(k2) < ratio
        u, lp = jnp.where(accept, prop, u), jnp.where(accept, lp_prop, lp)
        log_scale = log_scale + adapt * 0.05 * (ratio - target)
        return (u, lp, log_scale, scale), (u, accept)

    def run_chain(key):
        k0, k1, k2, k3 = jax.random.split(key, 4)
        u0 = jax.random.uniform(k0, (k,))
        carry = (u0, logp(u0), jnp.log(0.2), jnp.ones(k))
        carry, (us, _) = jax.lax.scan(lambda c, kk: step(c, kk, 1.0), carry, jax.random.split(k1, warmup // 2))
        spread = jnp.maximum(jnp.std(us[us.shape[0] // 2 :], axis=0), 1e-3)  # per dimension, unit cube
        carry = (carry[0], carry[1], jnp.log(2.38 / np.sqrt(k)), spread)
        carry, _ = jax.lax.scan(lambda c, kk: step(c, kk, 1.0), carry, jax.random.split(k2, warmup - warmup // 2))
        _, (us, acc) = jax.lax.scan(lambda c, kk: step(c, kk, 0.0), carry, jax.random.split(k3, samples))
        return us, acc.mean()

    return jax.vmap(run_chain)(keys)
