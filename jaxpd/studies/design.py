"""The study design of the paper: Table 1's inputs and ranges, the dummy, and their Saltelli
sampling (Section 3, Appendix B). The one home of the names, ranges and symbols that the Sobol
studies, the emulators, calibration and the posterior share."""

from __future__ import annotations

import numpy as np

from ..checks import ParameterError, is_power_of_two

__all__ = ["INPUTS", "NAMES", "D", "SYMBOLS", "PARAM_RANGES", "problem", "sample"]

# Table 1 of the paper: the ranges of the sensitivity analysis.
PARAM_RANGES = {
    "delta": (1.01, 1.15),
    "alpha": (0.3, 1.0),
    "beta": (0.0, 1.0),
}
INPUTS = ("delta", "alpha", "beta")  # the model inputs of Table 1, in this order everywhere
NAMES = (*INPUTS, "dummy")  # with the dummy γ on [0, 1] that enters nothing
D = len(NAMES)
SYMBOLS = {"delta": "δ", "alpha": "α", "beta": "β", "dummy": "γ"}


def problem() -> dict:
    """A fresh SALib problem dict: Table 1's ranges and the dummy ``γ ∈ [0, 1]``."""
    bounds = [list(PARAM_RANGES[n]) for n in NAMES[:3]] + [[0.0, 1.0]]
    return {"num_vars": D, "names": list(NAMES), "bounds": bounds}


def sample(N: int, seed: int = 0) -> np.ndarray:
    """Saltelli samples ``(C, 4)``, ``C = N (D + 2) = 6 N``, from SALib's scrambled Sobol sampler
    with ``calc_second_order=False``; columns in the order of :data:`NAMES`.

    SALib lays the design out in blocks of ``D + 2`` rows per base point ``i`` (``A_i``, the
    ``D`` rows ``AB_i^j``, ``B_i``), and the base points are the first ``N`` points of one
    scrambled Sobol sequence. Hence for a power of two ``N' < N`` the first ``N' (D + 2)`` rows
    equal ``sample(N', seed)``: a prefix of the columns of ``g`` is itself a valid design, which
    :func:`convergence` uses.
    """
    if not is_power_of_two(N, 1):
        raise ParameterError(f"N must be a positive power of two (Sobol balance), got N={N!r}")
    from SALib.sample import sobol as sobol_sample  # SALib, scipy and matplotlib load when first used

    return sobol_sample.sample(problem(), int(N), calc_second_order=False, seed=seed)
