"""A whole study design in one jitted call: every parameter sample × every seed (Algorithm 1).

``simulate_batch(samples [C, P], noises [R, N])`` runs the ``R × C`` simulations as one list
of jobs (:func:`jaxpd.solve.driver.run_jobs`, in the layout that suits the backend) and returns results with leading axes ``[R, C]``:
the same noise ω(r) for every sample of seed ``r``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..model.params import Params, Settings
from ..model.scene import Noise, draw_noise, dying_for
from .driver import BatchResult, run_jobs

__all__ = ["BatchResult", "flatten_design", "noises_for_seeds", "params_from_samples", "simulate_batch"]


def noises_for_seeds(seeds, n_cells: int, d: float, packing: str = "hex", r0: float = 5.0) -> Noise:
    """Stack the noise of each seed (:func:`jaxpd.model.scene.draw_noise`): fields of shape (R, N),
    and for ``packing="disordered"`` every seed's packing, ``positions`` (R, N, 2). ``dying`` is
    the dying set of ``d``; ``rank`` (R, N), each seed's death order, gives that of any other
    death fraction (``flatten_design(..., d=...)``, nested across ``d``)."""
    noises = [draw_noise(int(s), n_cells, d, packing, r0) for s in seeds]
    positions = None if noises[0].positions is None else np.stack([z.positions for z in noises])
    return Noise(np.stack([z.omega for z in noises]), np.stack([z.dying for z in noises]), positions,
                 np.stack([z.rank for z in noises]))


def params_from_samples(samples) -> Params:
    """Columns ``delta, alpha, beta`` (a fourth, the dummy γ of the Sobol study, is ignored)."""
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 2 or samples.shape[1] not in (3, 4):
        raise ParameterError(
            f"samples must have shape (C, 3) or (C, 4) with columns delta, alpha, beta[, dummy]; got {samples.shape}"
        )
    return Params(samples[:, 0], samples[:, 1], samples[:, 2])


def flatten_design(samples, noises: Noise, d=None) -> tuple[Params, Noise]:
    """The ``R × C`` jobs of a design as one flat list, seed-major: job ``r C + c`` is sample ``c``
    (row of ``samples``, as for :func:`params_from_samples`) with the noise of seed ``r``
    (``noises`` fields of shape (R, N), and (R, N, 2) for per-seed packings), so every sample of
    a seed sees the same ω(r).

    ``d``: ``None`` keeps the noises' dying sets; a number, or one death fraction per sample
    (C,), gives each job the dying set of its ``d`` from its seed's death order (``noises.rank``,
    :func:`jaxpd.model.scene.dying_for`; nested across ``d``, and equal to the noise's own set
    at the ``d`` it was drawn with)."""
    params = params_from_samples(samples)
    n_samples = params.delta.shape[0]
    omega = np.asarray(noises.omega)
    if omega.ndim != 2:
        raise ParameterError(f"noises must have fields of shape (R, N); got omega of shape {omega.shape}")
    n_seeds = omega.shape[0]
    flat_params = Params(*(np.tile(v, n_seeds) for v in params))
    flat_noise = Noise(*(None if v is None else np.repeat(np.asarray(v), n_samples, axis=0) for v in noises))
    if d is not None:
        flat_noise = flat_noise._replace(dying=job_dying(flat_noise, np.tile(per_sample("d", d, n_samples), n_seeds)))
    return flat_params, flat_noise


def per_sample(name: str, value, n_samples: int) -> np.ndarray:
    """``value`` (a number, or one per sample) as an array of ``n_samples``; refused otherwise."""
    v = np.asarray(value, dtype=float)
    if v.ndim > 1 or (v.ndim == 1 and v.shape[0] != n_samples):
        raise ParameterError(f"{name} must be a number or one value per sample ({n_samples}), got shape {v.shape}")
    return np.broadcast_to(v, (n_samples,))


def job_dying(noise: Noise, d) -> np.ndarray:
    """The dying set of every job of ``noise`` (fields (J, N)) at its death fraction ``d`` (J,),
    from the noise's death order: refused for a noise without one (built by hand)."""
    if noise.rank is None:
        raise ParameterError("d can vary only with noises that carry their death order (Noise.rank, as "
                             "draw_noise and noises_for_seeds give them); a noise built by hand has one dying set")
    return dying_for(noise.rank, d)


def simulate_batch(samples, noises: Noise, settings: Settings = Settings(), positions=None, *,
                   d=None, lanes: int | None = None, devices=None, layout: str | None = None,
                   workers: int | None = None) -> BatchResult:
    """Run every sample (rows of ``samples``) with every seed's noise (``noises`` fields of
    shape (R, N)) in one call; results have leading axes ``[R, C]``. ``d``: ``None`` (the
    noises' dying sets), a death fraction or one per sample (C,), as for :func:`flatten_design`.
    ``layout``, ``workers``, ``lanes`` and ``devices`` as for :func:`jaxpd.solve.driver.run_jobs`
    (on a CPU by default every core runs the lean loop, job after job)."""
    flat_params, flat_noise = flatten_design(samples, noises, d)
    n_seeds, n_samples = np.shape(noises.omega)[0], np.shape(samples)[0]
    batch = run_jobs(flat_params, flat_noise, settings, positions, lanes=lanes, devices=devices, layout=layout,
                     workers=workers)
    shaped = jax.tree_util.tree_map(lambda a: jnp.reshape(a, (n_seeds, n_samples) + a.shape[1:]), batch.result)
    return batch._replace(result=shaped)
