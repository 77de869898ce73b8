"""Material constants, model parameters and solver settings, validated once at the boundary.

Everything here is checked in plain Python *before* any tracing, so a bad value raises a
:class:`ParameterError` that names the parameter and its allowed range instead of turning into a
NaN or a hang inside a compiled loop.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..checks import ParameterError, check_all_finite, check_finite, check_integers
from .inputs import TABLE, check_inputs
from .packing import PACKINGS

if TYPE_CHECKING:  # the annotations only: importing JAX is left to the modules that compute
    import jax

__all__ = [
    "Material",
    "MaterialParams",
    "MaterialState",
    "material_state",
    "validate_material",
    "Params",
    "Settings",
    "validate_params",
    "setting_names",
    "shrink_steps",
]


@dataclasses.dataclass(frozen=True)
class Material:
    """Table A.1: Young's modulus ``E`` (kPa), Poisson ratio ``nu``, cell radius ``r0`` (μm),
    critical stretch ``s_max``; ``n = 3`` is the dimension of the constitutive law."""

    E: float = TABLE["E"].default
    nu: float = TABLE["nu"].default
    r0: float = 5.0
    s_max: float = TABLE["s_max"].default
    n: int = 3

    @property
    def kappa(self) -> float:
        """Bulk modulus ``E / (3 (1 - 2ν))`` entering (A.12)."""
        return self.E / (3.0 * (1.0 - 2.0 * self.nu))

    @property
    def mu(self) -> float:
        """Shear modulus ``E / (2 (1 + ν))`` entering (A.12)."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def volume0(self) -> float:
        """Reference cell volume ``ΔV0 = 4/3 π r0³`` of (A.3)."""
        return 4.0 / 3.0 * math.pi * self.r0**3

    def validate(self) -> "Material":
        """Check the inputs of the model table (``E``, ``nu``, ``s_max``) on their rows, ``r0 > 0``
        and ``n = 3``."""
        validate_material(MaterialParams(self.E, self.nu, self.s_max))
        check_finite("r0", self.r0)
        if self.r0 <= 0:
            raise ParameterError(f"r0 must be > 0 (μm), got {self.r0}")
        if self.n != 3:
            raise ParameterError(f"n must be 3 (cells are 3-D objects in (A.3)), got {self.n}")
        return self


class Params(NamedTuple):
    """The model's epistemic parameters (paper Table 1): horizon factor ``delta`` (Eq. 1),
    shrinkage ``alpha`` (Eq. 7) and initial size spread ``beta`` (Eq. 8).

    Fields may be Python floats or JAX arrays (traced, batched, differentiated)."""

    delta: float = TABLE["delta"].default
    alpha: float = TABLE["alpha"].default
    beta: float = TABLE["beta"].default


class MaterialParams(NamedTuple):
    """The material inputs that may vary per job (Table A.1): Young's modulus ``E`` (kPa),
    Poisson ratio ``nu`` and critical stretch ``s_max``. Fields are numbers or arrays (one per
    job; traced, batched, differentiated), or ``None`` for the value of ``Settings.material``.
    The cell radius ``r0`` and the dimension ``n`` fix the scene and stay in the static
    :class:`Material`."""

    E: float | None = None
    nu: float | None = None
    s_max: float | None = None

    def filled(self, material: "Material") -> "MaterialParams":
        """Every ``None`` field replaced by the value of ``material``."""
        return MaterialParams(*(getattr(material, k) if v is None else v for k, v in zip(self._fields, self)))


# a pytree registered in jaxpd.model.forces, where JAX is imported: this module (whose Settings the
# command line's parser reads) imports without JAX
@dataclasses.dataclass(frozen=True)
class MaterialState:
    """The constants of (A.5)–(A.14) that the force density reads, as a pytree: ``kappa``,
    ``mu`` and ``s_max`` are (traced) leaves, one job's each; ``r0`` and ``n`` are static.
    It has the attributes of :class:`Material` that :mod:`jaxpd.model.forces` uses, so the
    force density takes either."""

    kappa: jax.Array
    mu: jax.Array
    s_max: jax.Array
    r0: float = dataclasses.field(default=5.0, metadata=dict(static=True))
    n: int = dataclasses.field(default=3, metadata=dict(static=True))

    @property
    def volume0(self) -> float:
        """Reference cell volume ``ΔV0 = 4/3 π r0³`` of (A.3)."""
        return 4.0 / 3.0 * math.pi * self.r0**3


def material_state(inputs: MaterialParams | None, material: "Material") -> "MaterialState | Material":
    """The force density's constants of one job from its ``E``, ``nu``, ``s_max`` (no ``None``):
    the bulk modulus ``κ = E / (3 (1 − 2ν))`` and the shear modulus ``μ = E / (2 (1 + ν))`` of
    (A.12), with ``r0`` and ``n`` of the static ``material``. Pure and differentiable.
    ``inputs=None`` gives the static ``material`` itself (its Python numbers)."""
    if inputs is None:
        return material
    E, nu, s_max = inputs
    return MaterialState(
        kappa=E / (3.0 * (1.0 - 2.0 * nu)), mu=E / (2.0 * (1.0 + nu)), s_max=s_max, r0=material.r0, n=material.n
    )


def validate_material(inputs: MaterialParams) -> MaterialParams:
    """Check every field on its row of the input table (:mod:`jaxpd.model.inputs`: ``E > 0``,
    ``-1 < nu < 0.5``, ``s_max > 0``, all finite, any shape; ``None`` fields are left as they
    are). Values must be concrete (call this outside jit)."""
    m = MaterialParams(*inputs)
    _check_fields(m)
    return m


def _check_fields(tree) -> None:
    """Check every field of ``tree`` (a NamedTuple whose fields are inputs of the table) that is
    not ``None`` on its row, in one call (:func:`jaxpd.model.inputs.check_inputs`: a value that is
    no finite number first, then the first outside its range, in field order)."""
    check_inputs({name: value for name, value in zip(tree._fields, tree) if value is not None})


@dataclasses.dataclass(frozen=True)
class Settings:
    """Everything that fixes the compiled computation (hashable: a static jit argument).

    - ``g_inc``: shrink increment of Eq. (6) per load step (< 0; oncosis, α > 1, swells by ``−g_inc``).
      Part of the model, see docs/accuracy.md.
    - ``tol``: relaxation converges when ``max_j ‖ΔV_j L_j‖ r0 / (κ ΔV0) < tol``.
    - ``max_iterations``: cap on the iterations of one relaxation; hitting it is reported.
    - ``growth_steps``: equal increments in which the initial growth of Eq. (8) is applied.
    - ``capacity``: neighbour slots per cell (``None``: derived from the scene).
    - ``rings``: hexagonal rings of the default lattice (used when no positions are given);
      the disordered packing has as many cells, ``1 + 3 rings (rings + 1)``.
    - ``packing``: the initial population, ``"hex"`` (the hexagonal lattice, the same for every
      seed) or ``"disordered"`` (every seed its own disordered packing in a disc at the
      lattice's density, drawn with its noise: :mod:`jaxpd.model.packing`); in 3-D ``"fcc"``
      (a face-centred-cubic ball of ``shells`` shells) or ``"disordered3d"`` (every seed its own
      disordered packing in a ball of as many cells: :mod:`jaxpd.model.packing3d`).
    - ``shells``: lattice spacings of the radius of the 3-D ball (``"fcc"``, ``"disordered3d"``;
      ``rings`` is the size of the 2-D packings).
    - ``dtype``: ``"float64"`` or ``"float32"``.
    - ``removal_window``: 0 (the paper's model) or the width ``w`` of the differentiable
      relaxation: dying cells shrink to ``α − w/2`` and fade out of their bonds smoothly while
      ``1 + g`` crosses ``[α − w/2, α + w/2]`` (experimental: :mod:`jaxpd.experimental.relaxation`).
    - ``horizon_edge``: 0 (the paper's model) or the relative width ``ε`` of a smooth horizon
      edge, a bond weight falling from 1 at ``(1 − ε) δ*`` to 0 at ``δ*``, frozen per load step.
    - ``frames``: record the relaxed population (positions, sizes, alive) at up to ``frames``
      moments (``Result.frames``): after the initial growth, after every ``frame_every``-th
      death load step, and, always in the last slot, at the end. 0 records nothing.
    - ``density_margin``: the fictitious density is ``margin × ¼ ×`` the Gershgorin bound on
      the stiffness at the start of each relaxation; tension builds up during a relaxation, and
      with margin 1 seven of ten seeds at (δ, α, β) = (1.15, 0.3, 1) stalled at the iteration cap.
    - ``density_rule``: the stiffness bound behind the fictitious density: ``"gershgorin"``
      (the model's: per-component row sums of the stiffness, :func:`jaxpd.model.forces.stiffness_bound`)
      or ``"pairwise"`` (a per-bond bound added to both ends,
      :func:`jaxpd.model.forces.pairwise_stiffness_bound`). It changes the relaxation path, so the
      equilibrium a multistable seed lands in (benchmarks/density_rule.py measures both).
    - ``material``: the :class:`Material`; its ``E``, ``nu`` and ``s_max`` are the values of the
      jobs that do not set their own (``run_jobs(..., material=MaterialParams(...))``: per-job
      values are traced, so they do not recompile), ``r0`` and ``n`` fix the scene.
    - ``derivatives``: also compute ``Result.dg = (∂g/∂δ, ∂g/∂α, ∂g/∂β, ∂g/∂ν)`` by implicit
      differentiation of every equilibrium, carried forward through the load steps
      (:mod:`jaxpd.solve.derivatives` computes it; docs/calibration.md explains what it means for the paper's model).
    """

    g_inc: float = -0.02
    tol: float = 1e-7
    max_iterations: int = 100_000
    growth_steps: int = 5
    capacity: int | None = None
    rings: int = 5
    packing: str = "hex"
    shells: int = 2
    dtype: str = "float64"
    removal_window: float = 0.0
    horizon_edge: float = 0.0
    frames: int = 0
    frame_every: int = 1
    derivatives: bool = False
    density_margin: float = 1.5
    density_rule: str = "gershgorin"
    material: Material = Material()

    def validate(self) -> "Settings":
        """Check every field, once: a frozen ``Settings`` that passed remembers it, so the driver's
        check of settings the command line or a study already checked is free (a changed copy,
        ``dataclasses.replace``, is a new object and is checked anew). Returns ``self``."""
        if self.__dict__.get("_checked"):
            return self
        numbers = ("g_inc", "tol", "density_margin", "removal_window", "horizon_edge")
        check_all_finite({name: getattr(self, name) for name in numbers})
        if not (-1.0 < self.g_inc < 0.0):
            raise ParameterError(f"g_inc must lie in (-1, 0) (a shrink), got {self.g_inc}")
        if self.tol <= 0:
            raise ParameterError(f"tol must be > 0, got {self.tol}")
        whole = ("max_iterations", "growth_steps", "rings", "shells", "frame_every")
        counts = {n: (getattr(self, n), 1) for n in whole}
        counts |= {"frames": (self.frames, 2)} if self.frames != 0 else {}
        check_integers(counts | ({"capacity": (self.capacity, 1)} if self.capacity is not None else {}))
        if self.packing not in PACKINGS:
            raise ParameterError(f"packing must be one of {', '.join(PACKINGS)}, got {self.packing!r}")
        if self.density_margin < 1.0:
            raise ParameterError(f"density_margin must be >= 1 (ADR stability), got {self.density_margin}")
        if self.density_rule not in ("gershgorin", "pairwise"):
            raise ParameterError(f"density_rule must be 'gershgorin' or 'pairwise', got {self.density_rule!r}")
        if not isinstance(self.derivatives, bool):
            raise ParameterError(f"derivatives must be True or False, got {self.derivatives!r}")
        if not (0.0 <= self.removal_window < 2.0):
            raise ParameterError(f"removal_window must lie in [0, 2) (and below 2 alpha), got {self.removal_window}")
        if not (0.0 <= self.horizon_edge < 1.0):
            raise ParameterError(f"horizon_edge must lie in [0, 1), got {self.horizon_edge}")
        if self.dtype not in ("float64", "float32"):
            raise ParameterError(f"dtype must be 'float64' or 'float32', got {self.dtype!r}")
        self.material.validate()
        object.__setattr__(self, "_checked", True)  # not a field: equality, hash and repr ignore it
        return self


def validate_params(params: Params) -> Params:
    """Check every field on its row of the input table (:mod:`jaxpd.model.inputs`: ``delta > 1``,
    ``0 < alpha <= 1.5`` (above 1 oncosis), ``beta >= 0``, all finite, any shape).

    Values must be concrete (call this outside jit); the studies' Table 1 box lies inside."""
    p = Params(*params)
    _check_fields(p)  # every field's finiteness first, then its range
    return p


def setting_names() -> tuple[str, ...]:
    """The names that fix the compiled computation, never a model input: the fields of
    :class:`Settings` (its ``material`` aside) and those of :class:`Material` that are not rows of
    the input table (``r0``, ``n``)."""
    own = tuple(f.name for f in dataclasses.fields(Settings) if f.name != "material")
    return own + tuple(f.name for f in dataclasses.fields(Material) if f.name not in TABLE)


def shrink_steps(alpha, g_inc: float, size=1.0):
    """How many load steps a dying cell of size ``size`` (``1 + g``) takes to shrink to ``α`` at
    ``1 + g_inc`` per step (Eq. 6), as a real number: ``log(α / size) / log(1 + g_inc)``; with
    oncosis (α > 1) to swell to it at ``1 − g_inc`` per step, ``log(α / size) / log(1 − g_inc)``
    (negative for a cell already bigger: it is removed at the first load step). The host driver
    orders jobs longest first by it; the animation bounds its frames with it."""
    alpha = np.asarray(alpha, float)
    ratio = np.log(alpha / size)
    return np.where(alpha > 1.0, ratio / np.log1p(-g_inc), ratio / np.log1p(g_inc))


def available_memory() -> int:
    """Bytes of memory available to a new computation (``MemAvailable``, else physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import os

        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 1 << 62


BYTES_PER_SLOT = 96
"""Estimated bytes per neighbour slot of one running simulation (partner lists, flags, bond
state, forces and the relaxation's work arrays, with room for the compiler's temporaries)."""


def most_partners(positions, r0: float = 5.0) -> int:
    """An upper bound on the partners of any cell of ``positions`` (N, 2) or (N, 3): the cells in
    the 3×3 (3×3×3) block of bins of side ``4 r0`` around it (``4 r0`` covers a horizon up to
    ``δ (1 + g) = 2``). Linear in the number of cells, so it is cheap where an exact count would
    not be."""
    import itertools

    pos = np.asarray(positions, dtype=float)
    if len(pos) < 2:
        return 0
    bins = np.floor((pos - pos.min(axis=0)) / (4.0 * r0)).astype(np.int64) + 1
    width = int(bins[:, 1:].max()) + 2
    weights = width ** np.arange(pos.shape[1] - 1, -1, -1, dtype=np.int64)  # row-major, axis 0 slowest
    keys, counts = np.unique(bins @ weights, return_counts=True)
    block = np.zeros(len(keys), np.int64)
    for offset in itertools.product((-1, 0, 1), repeat=pos.shape[1]):
        shift = int(np.dot(offset, weights))
        where = np.clip(np.searchsorted(keys, keys + shift), 0, len(keys) - 1)
        block += np.where(keys[where] == keys + shift, counts[where], 0)
    best = int(block.max())
    return int(best - 1)


def check_memory(n_cells: int, capacity: int, parallel: int = 1, *, what: str = "the scene") -> int:
    """Refuse a computation that cannot fit in memory: ``parallel`` simulations of ``n_cells``
    cells with ``capacity`` neighbour slots each need about ``BYTES_PER_SLOT`` bytes per slot.
    Returns the estimate in bytes; raises :class:`ParameterError` with it."""
    need = int(BYTES_PER_SLOT) * int(n_cells) * (int(capacity) + 8) * max(int(parallel), 1)
    have = available_memory()
    if need > 0.8 * have:
        raise ParameterError(
            f"{what} needs about {need / 2**30:.3g} GiB ({n_cells} cells × {capacity} neighbour slots × "
            f"{max(int(parallel), 1)} simulations at a time) but {have / 2**30:.3g} GiB are available; "
            "use fewer cells (--rings), a sparser scene or fewer parallel simulations"
        )
    return need
