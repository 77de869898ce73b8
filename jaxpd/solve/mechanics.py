"""What the mechanisms ``dying_stiffness`` and ``adhesion`` (:mod:`jaxpd.model.mechanisms`) change
in a running job's forces: each cell's own moduli once death has begun, and the springs that tie
every alive cell to its reference position after growth (docs/model.md, "Mechanisms beyond the
paper"). A job without them (its ``JobConst`` fields ``None``) gets its arguments back untouched,
with no arithmetic, so its compiled program is the paper's.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..model.forces import cell_moduli, substrate_force, substrate_stiffness
from .state import GROW, JobConst

__all__ = ["cell_material", "with_substrate", "substrate_density"]


def cell_material(mat, const: JobConst, phase):
    """The moduli of the force density of a relaxation in ``phase``: the job's ``mat``, or with
    ``dying_stiffness`` each cell's own (κ, μ times its factor ``const.stiffness``, which is 1
    during growth: a dying cell softens from its first death load step on)."""
    if const.stiffness is None:
        return mat
    return cell_moduli(mat, jnp.where(phase == GROW, 1.0, const.stiffness))


def _adhesion(const: JobConst, phase, alive):
    """Each cell's spring ``a`` in ``phase``: none during growth (its reference position is not yet
    defined) and none on a removed cell."""
    return jnp.where((phase != GROW) & alive, const.adhesion, 0.0)


def with_substrate(L, y, y_ref, const: JobConst, phase, alive, mat):
    """The force density ``L`` (N, D) at ``y`` plus the substrate's springs to ``y_ref``
    (:func:`jaxpd.model.forces.substrate_force`, κ the job's ``mat``'s); ``L`` itself without
    ``adhesion``."""
    if const.adhesion is None:
        return L
    return L + substrate_force(y, y_ref, _adhesion(const, phase, alive), mat)


def substrate_density(bound, const: JobConst, phase, alive, mat):
    """The stiffness bound ``bound`` (N,) of the fictitious density with each cell's spring added
    (``a κ / r0²`` on its diagonal); ``bound`` itself without ``adhesion``."""
    if const.adhesion is None:
        return bound
    return bound + substrate_stiffness(_adhesion(const, phase, alive), mat)
