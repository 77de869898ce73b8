"""One status enum for every simulation; each member carries a message a person can read."""

from __future__ import annotations

import enum

import numpy as np

__all__ = ["Status", "MISSING", "status_counts", "failure_record"]

MISSING = -1  # the status a study stores for a job whose chunk has not been computed (yet, or by this process)


class Status(enum.IntEnum):
    """Outcome of one simulation (``Result.status`` holds the integer code).

    Only ``CONVERGED`` comes with a defined ``g``; every other member explains a NaN ``g`` or
    a result that must not be used."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    NEIGHBOUR_OVERFLOW = 2
    NONFINITE = 3
    TOO_FEW_SURVIVORS = 4
    SINGULAR_REFERENCE = 5
    NONPOSITIVE_JACOBIAN = 6
    DEGENERATE_REFERENCE = 7
    NON_AFFINE = 8

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def ok(self) -> bool:
        return self is Status.CONVERGED

    @classmethod
    def of(cls, code) -> "Status":
        """The member for an integer code (a Python int or a 0-d array)."""
        return cls(int(code))


def status_counts(codes, *, include_converged: bool = False) -> dict:
    """How many of ``codes`` (status codes, any shape) have each status, by the member's name in
    lower case, in the enum's order and only those that occur; ``"missing"`` last counts
    :data:`MISSING`. ``CONVERGED`` is left out unless ``include_converged``: by default this
    counts the failures."""
    codes = np.asarray(codes)
    out = {s.name.lower(): int(np.sum(codes == s)) for s in Status if include_converged or s != Status.CONVERGED}
    out["missing"] = int(np.sum(codes == MISSING))
    return {k: v for k, v in out.items() if v}


def failure_record(codes) -> dict:
    """What a study's record says of its failures: ``n_failed`` (every simulation whose status
    is not ``CONVERGED``, missing ones included) and ``failed_by_status`` (:func:`status_counts`)."""
    codes = np.asarray(codes)
    return {"n_failed": int(np.sum(codes != Status.CONVERGED)), "failed_by_status": status_counts(codes)}


_MESSAGES = {
    Status.CONVERGED: "every relaxation reached the tolerance; g is defined",
    Status.MAX_ITERATIONS: (
        "a relaxation reached Settings.max_iterations before the tolerance; raise max_iterations "
        "or tol (a tolerance below the dtype's resolution cannot be reached)"
    ),
    Status.NEIGHBOUR_OVERFLOW: (
        "a cell had more horizon partners than the neighbour capacity; raise Settings.capacity"
    ),
    Status.NONFINITE: "positions or forces became non-finite during a relaxation",
    Status.TOO_FEW_SURVIVORS: (
        "fewer than D + 1 cells survived (3 in 2-D, 4 in 3-D), so F (Eq. 11) and g are undefined"
    ),
    Status.SINGULAR_REFERENCE: (
        "the survivors' reference positions are collinear (coplanar in 3-D): Λ0 Λ0ᵀ (Eq. 11) is singular, g undefined"
    ),
    Status.NONPOSITIVE_JACOBIAN: (
        "the survivors were scrambled so that J = det F <= 0 (Eq. 12): g = J^(1/D) - 1 is undefined"
    ),
    Status.DEGENERATE_REFERENCE: (
        "the survivors' reference positions are nearly collinear (nearly coplanar in 3-D): the smallest "
        "over the largest eigenvalue of their second-moment matrix is below 0.01, so F (Eq. 11) is "
        "fitted to a line (in 3-D a plane or a line) and g is undefined"
    ),
    Status.NON_AFFINE: (
        "the survivors rearranged instead of shrinking together: the affine map F of Eq. (11) leaves more "
        "than half of the RMS spread of their final positions unexplained (fit_residual > 0.5), so g does "
        "not describe a shrinkage and is undefined"
    ),
}
