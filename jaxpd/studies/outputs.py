"""The outputs a study can analyse, each computed from the numbers the study runner keeps per
simulation (:data:`jaxpd.studies.runner.FIELDS`): the population growth g (Eq. 12, the
default), the area ratio J, the anisotropy of the shrinkage, how far the survivors' motion is
from an affine map (the fit residual), the survivors' mean bonds and their change (the
connectivity), the population's stiffness after death over before (relaxed, and affine beside it:
:mod:`jaxpd.model.stiffness`, computed only for a study that asks for it), the surviving fraction
and the cost (load steps, relaxation iterations).

Every output is NaN where the simulation did not converge (its status says why), so the
analyses leave out the same simulations for every output. An output that does not vary over
a design (seed by seed within :data:`CONSTANT_RTOL`, as g does when only ``E`` varies) is
reported as constant instead of being given indices of rounding noise.
"""

from __future__ import annotations

import numpy as np

from ..model.status import Status

__all__ = ["OUTPUTS", "output_values", "is_constant", "constant_record", "CONSTANT_RTOL"]

OUTPUTS = {
    "g": "population growth g = sqrt(det F) - 1 of the survivors (Eq. 12; cbrt in 3-D scenes)",
    "J": "area ratio J = det F of the survivors (Eq. 11; the volume ratio in 3-D scenes)",
    "anisotropy": "ratio of F's principal stretches, largest over smallest (1: the shrinkage is isotropic)",
    "fit_residual": (
        "relative residual of F's affine fit to the survivors' motion, 0 to 1 (0: they shrank together; "
        "above 0.5 the status is non_affine)"
    ),
    "connectivity": "mean intact bonds per survivor at the end (its alive partners within its horizon)",
    "connectivity_change": "connectivity over its value in the reference configuration, after initial growth",
    "stiffness": (
        "relaxed bulk modulus of the population after death over before: its outer boundary cells held on an "
        "isotropic stretch, the others relaxed (computed only when asked for)"
    ),
    "stiffness_born": "affine (Born) bulk modulus after death over before: every cell on the stretch, none relaxed",
    "survivors": "surviving fraction of the cells (every dying cell is removed in a converged run)",
    "load_steps": "death load steps the simulation took",
    "iterations": "relaxation iterations in all (the cost)",
}
"""Output name → what it is."""

CONSTANT_RTOL = 1e-4
"""An output whose spread over the design, seed by seed (max − min over each seed's converged
simulations), is at most this fraction of its largest magnitude (absolute, below 1) is constant
over the design: the relaxation does not resolve a seed's g finer (at the default tolerance a
seed's g lies within ~1e-4 of its tightly relaxed value, docs/accuracy.md; rounding amplified by
the path moves it as much, tests/test_inputs.py). The seeds' own spread is not the design's."""


def output_values(name: str, data: dict, dying_counts=None, n_cells: int | None = None) -> np.ndarray:
    """Output ``name`` of every simulation of a study, shape ``[R, C]`` like ``data["g"]``, NaN
    where the simulation did not converge. ``data``: the runner's arrays (:data:`FIELDS`);
    ``dying_counts`` ``[R, C]`` (or broadcastable) and ``n_cells`` for ``"survivors"``."""
    ok = np.asarray(data["status"]) == Status.CONVERGED
    if name == "g":
        return np.asarray(data["g"], float)
    if name == "J":
        value = np.asarray(data["J"], float)
    elif name == "anisotropy":
        from ..model.deformation import anisotropy  # JAX on first use: the command line's parser reads OUTPUTS

        value = anisotropy(np.asarray(data["F"], float))
    elif name == "fit_residual":
        value = np.asarray(data["fit_residual"], float)
    elif name == "connectivity":
        value = np.asarray(data["connectivity"], float)
    elif name == "connectivity_change":
        value = np.asarray(data["connectivity"], float) / np.asarray(data["reference_connectivity"], float)
    elif name in ("stiffness", "stiffness_born"):
        if name not in data:
            raise ValueError(f"the study kept no {name}: run it with {name!r} among its outputs")
        value = np.asarray(data[name], float)
    elif name == "survivors":
        if dying_counts is None or n_cells is None:
            raise ValueError("the surviving fraction needs the dying cells' counts and the number of cells")
        value = np.broadcast_to(1.0 - np.asarray(dying_counts, float) / n_cells, ok.shape)
    elif name == "load_steps":
        value = np.asarray(data["load_steps"], float)
    elif name == "iterations":
        value = np.asarray(data["dr_iterations"], float)
    else:
        raise ValueError(f"unknown output {name!r}; the outputs are {', '.join(OUTPUTS)}")
    return np.where(ok, value, np.nan)


def is_constant(values) -> bool:
    """Whether ``values`` ``[R, C]`` (NaN left out) do not vary over the design beyond
    :data:`CONSTANT_RTOL`, seed by seed (see there)."""
    v = np.asarray(values, float)
    rows = [row[np.isfinite(row)] for row in np.atleast_2d(v)]
    rows = [row for row in rows if row.size]
    if not rows:
        return False
    return all(float(row.max() - row.min()) <= CONSTANT_RTOL * max(1.0, float(np.abs(row).max())) for row in rows)


def constant_record(values, consequence: str = "no indices") -> dict:
    """What a study reports of an output that is constant over its design (:func:`is_constant`):
    its mean and spread over the converged simulations, and a note ending in ``consequence``."""
    v = np.asarray(values, float)
    finite = v[np.isfinite(v)]
    return {
        "constant": float(finite.mean()),
        "spread": float(finite.max() - finite.min()),
        "note": f"does not vary over the design (beyond rounding); {consequence}",
    }
