"""A whole study design in one jitted call: every parameter sample × every seed (Algorithm 1).

``simulate_batch(samples [C, P], noises [R, N])`` runs the ``R × C`` simulations as one list
of jobs (:func:`jaxpd.solve.driver.run_jobs`, in the layout that suits the backend) and returns results with
leading axes ``[R, C]``:
the same noise ω(r) for every sample of seed ``r``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..model import inputs
from ..model.inputs import DUMMY, INPUT_NAMES, TABLE1_INPUTS
from ..model.mechanisms import MECHANISMS, with_mechanisms
from ..model.params import MaterialParams, Params, Settings, setting_names, validate_material, validate_params
from ..model.scene import Noise, draw_noise, dying_for, shared_positions
from .driver import BatchResult, run_jobs
from .state import Jobs

__all__ = [
    "BatchResult",
    "INPUT_NAMES",
    "TABLE1_NAMES",
    "Jobs",
    "design_jobs",
    "flatten_design",
    "noises_for_seeds",
    "simulate_batch",
]

# INPUT_NAMES (from jaxpd.model.inputs): the names a design's columns (and fixed values) may have,
# every model input of the input table and the Sobol study's dummy (a column no simulation reads).

TABLE1_NAMES = (*TABLE1_INPUTS, DUMMY)
"""The columns of the Table 1 design, in order (a design of 3 columns has no dummy)."""


def noises_for_seeds(seeds, n_cells: int, d: float, packing: str = "hex", r0: float = 5.0) -> Noise:
    """Stack the noise of each seed (:func:`jaxpd.model.scene.draw_noise`): fields of shape (R, N),
    and for ``packing="disordered"`` (or ``"disordered3d"``) every seed's packing, ``positions``
    (R, N, 2) (or (R, N, 3)). ``dying`` is
    the dying set of ``d``; ``rank`` (R, N), each seed's death order, gives that of any other
    death fraction (``flatten_design(..., d=...)``, nested across ``d``)."""
    noises = [draw_noise(int(s), n_cells, d, packing, r0) for s in seeds]
    return Noise(*(None if v[0] is None else np.stack(v) for v in zip(*noises)))


def _params_from_samples(samples) -> Params:
    """Columns ``delta, alpha, beta`` (a fourth, the dummy γ of the Sobol study, is ignored)."""
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 2 or samples.shape[1] not in (3, 4):
        raise ParameterError(
            f"samples must have shape (C, 3) or (C, 4) with columns delta, alpha, beta[, dummy]; got {samples.shape}"
        )
    return Params(samples[:, 0], samples[:, 1], samples[:, 2])


def flatten_design(samples, noises: Noise, d=None) -> tuple[Params, Noise]:
    """The ``R × C`` jobs of a design as one flat list, seed-major: job ``r C + c`` is sample ``c``
    (row of ``samples``, as for :func:`_params_from_samples`) with the noise of seed ``r``
    (``noises`` fields of shape (R, N), and (R, N, D) for per-seed packings), so every sample of
    a seed sees the same ω(r).

    ``d``: ``None`` keeps the noises' dying sets; a number, or one death fraction per sample
    (C,), gives each job the dying set of its ``d`` from its seed's death order (``noises.rank``,
    :func:`jaxpd.model.scene.dying_for`; nested across ``d``, and equal to the noise's own set
    at the ``d`` it was drawn with). :func:`design_jobs` is the same for any inputs."""
    _params_from_samples(samples)
    jobs = design_jobs(samples, noises, fixed=None if d is None else {"d": d})
    return jobs.params, jobs.noise


def design_jobs(samples, noises: Noise, names=None, fixed=None, positions=None, r0: float = 5.0) -> Jobs:
    """The ``R × C`` jobs of a design over any model inputs, seed-major as :func:`flatten_design`.

    ``samples`` (C, P): column ``i`` is the input ``names[i]``, a row of the input table
    (:mod:`jaxpd.model.inputs`; ``dummy`` columns are read by no simulation); ``names=None`` is
    Table 1, :data:`TABLE1_NAMES` for 4 columns or its first 3 for 3. ``fixed``: a dict of
    values (a number, or one per sample) for inputs that do not vary. Each input enters the job
    where its row says: the fields of :class:`~jaxpd.model.params.Params` (an input neither
    named nor fixed takes its row's default), those of :class:`~jaxpd.model.params.MaterialParams`
    (neither named nor fixed: ``None``, ``Settings.material``'s) and ``d`` the dying sets (not
    given: the noises' own); the mechanisms beyond the paper the noise's death order, necrotic
    cells and shrink factors (:func:`jaxpd.model.mechanisms.with_mechanisms`, over the initial
    ``positions`` (N, D) of cells of radius ``r0`` where the noises carry none). The default
    arguments give exactly the jobs of the Table 1 design.
    Every value is checked on its row here, before any work."""
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 2:
        raise ParameterError(f"samples must have shape (C, P), one column per input; got {samples.shape}")
    if names is None:
        if samples.shape[1] not in (3, 4):
            raise ParameterError(
                f"samples must have shape (C, 3) or (C, 4) with columns delta, alpha, beta[, dummy] "
                f"(or give names); got {samples.shape}"
            )
        names = (*inputs.table1_inputs(), DUMMY)[: samples.shape[1]]
    values = design_values(samples, tuple(names), dict(fixed or {}))
    omega = np.asarray(noises.omega)
    if omega.ndim != 2:
        raise ParameterError(f"noises must have fields of shape (R, N); got omega of shape {omega.shape}")
    n_seeds, n_samples = omega.shape[0], samples.shape[0]
    per_job = lambda name, default: np.tile(values[name], n_seeds) if name in values else default  # noqa: E731
    params = Params(**{r.name: per_job(r.name, np.full(n_seeds * n_samples, r.default)) for r in _entering("Params")})
    noise = Noise(*(None if v is None else np.repeat(np.asarray(v), n_samples, axis=0) for v in noises))
    for r in _entering("Noise.dying"):
        if r.name in values:
            noise = noise._replace(dying=job_dying(noise, per_job(r.name, None)))
    noise = with_mechanisms(noise, {n: per_job(n, None) for n in MECHANISMS if n in values}, positions, r0)
    material = MaterialParams(**{r.name: per_job(r.name, None) for r in _entering("MaterialParams")})
    validate_params(params)
    validate_material(material)
    return Jobs(params, noise, material)


def _entering(where: str) -> tuple:
    """The rows of the input table that enter ``where`` of a job (:data:`jaxpd.model.inputs.ENTERS`)."""
    return inputs.rows_entering(where)


def design_values(samples, names: tuple, fixed: dict) -> dict:
    """Each input's value per sample (C,), from the columns ``names`` of ``samples`` and the
    ``fixed`` values, each checked on its row of the input table; refuses an unknown name, a
    name given twice, a wrong column count, a value outside its input's range."""
    known, settings = inputs.input_names(), setting_names()
    for name in list(names) + list(fixed):
        if name in settings:
            raise ParameterError(
                f"{name!r} shapes the computation and stays fixed per study: set it in Settings, "
                f"not as a design input (inputs: {', '.join(known)})"
            )
        if name not in known:
            raise ParameterError(f"unknown input {name!r}; the inputs are {', '.join(known)}")
    twice = sorted({n for n in names if list(names).count(n) > 1 and n != DUMMY} | (set(names) & set(fixed)))
    if twice:
        raise ParameterError(f"input(s) {', '.join(twice)} given twice (each is a column of samples or fixed, once)")
    if samples.shape[1] != len(names):
        raise ParameterError(f"samples have {samples.shape[1]} columns but names has {len(names)}: {', '.join(names)}")
    values = {name: samples[:, i] for i, name in enumerate(names) if name != DUMMY}
    values.update({name: per_sample(name, v, samples.shape[0]) for name, v in fixed.items() if name != DUMMY})
    inputs.check_inputs(values)
    return values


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
        raise ParameterError(
            "d can vary only with noises that carry their death order (Noise.rank, as "
            "draw_noise and noises_for_seeds give them); a noise built by hand has one dying set"
        )
    rank = np.asarray(noise.rank)
    if rank.shape != np.shape(noise.omega) or rank.dtype.kind not in "iu":
        raise ParameterError(
            f"Noise.rank must be integers of shape {np.shape(noise.omega)} (one place in the death "
            f"order per cell), got {rank.dtype} of shape {rank.shape}"
        )
    return dying_for(rank, d)


def simulate_batch(
    samples,
    noises: Noise,
    settings: Settings = Settings(),
    positions=None,
    *,
    names=None,
    fixed=None,
    d=None,
    lanes: int | None = None,
    devices=None,
    layout: str | None = None,
    workers: int | None = None,
) -> BatchResult:
    """Run every sample (rows of ``samples``) with every seed's noise (``noises`` fields of
    shape (R, N)) in one call; results have leading axes ``[R, C]``. ``names`` and ``fixed``:
    which input each column is and the values of inputs that do not vary, as for
    :func:`design_jobs` (default: Table 1's columns). ``d``: a death fraction or one per sample
    (C,), the same as ``fixed={"d": d}``; ``None`` keeps the noises' dying sets.
    ``layout``, ``workers``, ``lanes`` and ``devices`` as for :func:`jaxpd.solve.driver.run_jobs`
    (on a CPU by default every core runs the lean loop, job after job)."""
    if d is not None:
        if "d" in (fixed or {}):
            raise ParameterError("d is given twice, as d and in fixed; give one of them")
        fixed = {**(fixed or {}), "d": d}
    scene = positions if positions is not None or noises.positions is not None else shared_positions(settings)
    jobs = design_jobs(samples, noises, names, fixed, scene, settings.material.r0)
    n_seeds, n_samples = np.shape(noises.omega)[0], np.shape(samples)[0]
    batch = run_jobs(
        jobs.params,
        jobs.noise,
        settings,
        positions,
        material=jobs.material,
        lanes=lanes,
        devices=devices,
        layout=layout,
        workers=workers,
    )
    shaped = jax.tree_util.tree_map(lambda a: jnp.reshape(a, (n_seeds, n_samples) + a.shape[1:]), batch.result)
    return batch._replace(result=shaped)
