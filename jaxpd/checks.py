"""The argument-check kit shared by the library and the command line: one way to refuse a bad
value, before any work starts, with one line that names the parameter and the values allowed.

Every refusal is a :class:`ParameterError` (a ``ValueError``). The command line words the same
checks with its option names (``--N`` instead of ``N``); the checks themselves live here."""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ParameterError",
    "is_integer",
    "is_power_of_two",
    "check_integer",
    "check_integers",
    "check_finite",
    "check_all_finite",
    "check_number",
    "check_fraction",
    "check_real",
    "show",
    "non_finite",
]


class ParameterError(ValueError):
    """A parameter outside its allowed range; the message names the parameter and the range."""


def is_integer(value) -> bool:
    """A Python or NumPy integer, not a bool (``True`` is no count)."""
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def is_power_of_two(value, minimum: int = 1) -> bool:
    """An integer ``>= minimum`` that is a power of two."""
    return is_integer(value) and value >= minimum and not value & (value - 1)


def check_integer(name: str, value, minimum: int) -> int:
    """``value`` must be an integer ``>= minimum``; returns it."""
    if not is_integer(value) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return value


def check_integers(values: dict) -> None:
    """Each ``name: (value, minimum)`` of ``values`` must be an integer ``>= minimum``
    (:func:`check_integer`), checked in order, in one call."""
    for name, (value, minimum) in values.items():
        check_integer(name, value, minimum)


def non_finite(a, what: str = "index") -> str | None:
    """The first entry of the float array ``a`` that is no finite number, named as what it is
    (``NaN``, ``inf``, ``-inf``), with its place (``NaN at index 3``, ``what`` naming the axis:
    ``cell``) when ``a`` holds more than one value; ``None`` when every entry is finite."""
    a = np.asarray(a, dtype=float)
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size == 0:
        return None
    value = a.flat[bad[0]]
    text = "NaN" if np.isnan(value) else ("inf" if value > 0 else "-inf")
    if a.size == 1:
        return text
    place = np.unravel_index(bad[0], a.shape)
    return f"{text} at {what} {place[0] if len(place) == 1 else tuple(int(i) for i in place)}"


def check_finite(name: str, value) -> None:
    """Every entry of ``value`` must be a finite number; a NaN or an infinity is named as such."""
    try:
        bad = non_finite(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a finite number, got {value!r}") from None
    if bad is not None:
        raise ParameterError(f"{name} must be a finite number, got {bad}")


def check_all_finite(values: dict) -> None:
    """Every entry of each ``name: value`` of ``values`` must be a finite number
    (:func:`check_finite`), checked in order, in one call."""
    for name, value in values.items():
        check_finite(name, value)


def check_number(name: str, value) -> float:
    """``value`` as a float (a bool, a string or ``None`` is refused)."""
    try:
        if isinstance(value, bool):
            raise ValueError
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None


def check_fraction(d, name: str = "d") -> float:
    """The fraction of dying cells: a number in ``[0, 1]``; returns it as a float."""
    try:
        d = float(d)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number in [0, 1], got {d!r}") from None
    if not math.isfinite(d) or not (0.0 <= d <= 1.0):
        raise ParameterError(f"{name} (fraction of dying cells) must lie in [0, 1], got {non_finite(d) or d}")
    return d


def check_real(name: str, values) -> np.ndarray:
    """``values`` as float64, refusing what is not real numbers (strings, complex, objects)."""
    a = np.asarray(values)
    if a.dtype.kind not in "iuf":
        raise ParameterError(f"{name} must hold real numbers, got values of type {a.dtype}")
    return a.astype(np.float64)


def show(a: np.ndarray):
    """An array in a message: its value when it has one, else its range; a NaN or an infinity is
    named as such, with its place (:func:`non_finite`)."""
    bad = non_finite(a) if np.asarray(a).dtype.kind in "iufb" else None
    if bad is not None:
        return bad
    return a.item() if a.size == 1 else f"values in [{a.min()}, {a.max()}]"
