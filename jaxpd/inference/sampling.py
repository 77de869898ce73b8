"""One sampler interface for every posterior: :class:`Sampler` (which sampler, how many chains,
warm-up steps and draws, the random key) and :func:`sample`, a density on a box in, the
:class:`jaxpd.inference.diagnostics.Draws` out.

``method="nuts"``: the No-U-Turn sampler of :mod:`jaxpd.inference.nuts` (blackjax), the default
wherever the ``nuts`` extra is installed (``method="auto"``). ``method="metropolis"``: the
random walk of :mod:`jaxpd.inference.mcmc`, the documented fallback without the extra (it needs
no dependency, and mixes ever more slowly as the names grow). The Table-1 posterior of
``(δ, α, β)`` beside :func:`jaxpd.inference.calibrate.calibrate`'s fit asks for the random walk by
name (:data:`jaxpd.inference.design_posterior.JOINT_SAMPLER`): its coverage benchmark
(docs/posterior.md) was measured with it."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import numpy as np

from ..checks import ParameterError, check_integer, is_integer
from . import nuts
from .diagnostics import Draws
from .mcmc import metropolis

__all__ = ["Sampler", "METHODS", "sample"]

METHODS = ("auto", "nuts", "metropolis")


class Sampler(NamedTuple):
    """How a posterior is sampled: ``method`` (:data:`METHODS`; ``"auto"``: NUTS where the extra is
    installed, else the random walk), ``n_chains`` chains of ``n_warmup`` adaptation steps and
    ``n_samples`` draws each, ``key`` (an integer >= 0, a JAX random key, or ``None``: ``PRNGKey(0)``), and NUTS's
    ``target_acceptance`` and ``dense_mass`` (the random walk tunes towards acceptance 0.3)."""

    method: str = "auto"
    n_chains: int = 4
    n_warmup: int = 500
    n_samples: int = 1000
    key: object = 0
    target_acceptance: float = 0.8
    dense_mass: bool = False

    def checked(self) -> Sampler:
        """The same settings with ``method`` resolved and ``key`` a JAX key; each field checked
        (:class:`jaxpd.checks.ParameterError` naming it)."""
        if self.method not in METHODS:
            raise ParameterError(f"method (the sampler) must be one of {METHODS}, got {self.method!r}")
        check_integer("n_chains", self.n_chains, 2)
        check_integer("n_warmup", self.n_warmup, nuts.MIN_WARMUP)
        check_integer("n_samples", self.n_samples, nuts.MIN_SAMPLES)
        t = self.target_acceptance
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 < t < 1.0:
            raise ParameterError(f"target_acceptance must be a number in (0, 1), got {t!r}")
        method = ("nuts" if nuts.available() else "metropolis") if self.method == "auto" else self.method
        return self._replace(method=method, key=_key(self.key), dense_mass=bool(self.dense_mass))


def _key(key):
    """An integer → ``jax.random.key(key)``; ``None`` → ``jax.random.PRNGKey(0)``; a JAX key is kept
    as it is (checked)."""
    if key is None:
        return nuts._check_key(jax.random.PRNGKey(0))
    if is_integer(key):
        if key < 0:
            raise ParameterError(f"key must be an integer >= 0 or a JAX random key, got {key!r}")
        return jax.random.key(int(key))
    nuts._check_key(key)
    return key


def sample(log_density: Callable, box, sampler: Sampler, data=(), *, progress: bool = False) -> Draws:
    """Draws from ``log_density(x, data)`` on ``box`` (k, 2) rows ``[lo, hi]`` by ``sampler``
    (checked here). NUTS starts each chain at a random point of the box's middle half (the first
    half of the split key) and runs on the second half; the random walk starts uniformly in the
    box from ``key``. ``log_density`` is static (one compilation per function and shapes): pass
    what changes from call to call in the pytree ``data``. ``progress``: NUTS shows its warm-up and
    sampling on a bar (the random walk, one short compiled call, none)."""
    s = sampler.checked()
    box = np.asarray(box, float)
    if s.method == "metropolis":
        return metropolis(
            log_density,
            box[:, 0],
            box[:, 1],
            key=s.key,
            data=data,
            chains=int(s.n_chains),
            warmup=int(s.n_warmup),
            samples=int(s.n_samples),
        )
    k_start, k_run = jax.random.split(nuts._check_key(s.key))
    u = np.asarray(jax.random.uniform(k_start, (int(s.n_chains), len(box)), minval=0.25, maxval=0.75))
    starts = box[:, 0] + u * (box[:, 1] - box[:, 0])
    return nuts.sample_nuts(
        log_density,
        starts,
        int(s.n_warmup),
        int(s.n_samples),
        k_run,
        box,
        data=data,
        target_acceptance=float(s.target_acceptance),
        dense_mass=s.dense_mass,
        progress=bool(progress),
    )
