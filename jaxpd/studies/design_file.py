"""A study design's file and its other sources: the TOML design file (SALib's key names, read with
the standard library's ``tomllib``) and a SALib problem dict or ``ProblemSpec``, each turned into
a :class:`jaxpd.studies.design.Design`, refused with a :class:`jaxpd.studies.design.DesignError`
that names the file and the key."""

from __future__ import annotations

import re
from pathlib import Path

from ..model.inputs import DUMMY
from .design import Design, DesignError

__all__ = ["load_design", "parse_design", "design_from_problem"]

_KEYS = ("names", "bounds", "dists", "outputs", "fixed", "dummy")


def parse_design(text: str, source: str = "<text>") -> Design:
    """A :class:`Design` from the text of a TOML design file (keys :data:`_KEYS`)."""
    import tomllib

    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"design file {source}: not valid TOML: {_toml_error(str(exc), text)}") from None
    unknown = [k for k in raw if k not in _KEYS]
    if unknown:
        raise DesignError(f"design file {source}: {unknown[0]}: unknown key; the keys are {', '.join(_KEYS)}")
    if "names" not in raw or "bounds" not in raw:
        missing = "names" if "names" not in raw else "bounds"
        raise DesignError(f"design file {source}: {missing}: missing; a design needs names and bounds")
    fixed = raw.get("fixed", {})
    if not isinstance(fixed, dict):
        raise DesignError(f"design file {source}: fixed: must be a table of input = value, got {fixed!r}")
    return Design(
        names=raw["names"],
        bounds=raw["bounds"],
        dists=raw.get("dists"),
        outputs=raw.get("outputs", ["g"]),
        fixed=tuple(fixed.items()),
        dummy=raw.get("dummy", True),
        source=source,
    )


_WHERE = re.compile(r"\(at (?:line (\d+), column (\d+)|end of document)\)$")
_STATEMENT = re.compile(r"\s*(\[|[A-Za-z0-9_\"'.-]+\s*=)")


def _toml_error(message: str, text: str) -> str:
    """``tomllib``'s message, placed on the line at fault: a value left open (an unclosed array, a
    missing bracket) is noticed where the next statement or the end of the file begins, a line or
    more after the mistake, so such an error names the line where the open value began."""
    found = _WHERE.search(message)
    if found is None:
        return message
    lines = text.splitlines()
    noticed = int(found.group(1)) if found.group(1) else len(lines) + 1
    if found.group(2) not in (None, "1") or (noticed <= len(lines) and not _STATEMENT.match(lines[noticed - 1])):
        return message  # noticed inside a line, or at a line that begins no statement: that line is at fault
    before = [i for i in range(min(noticed - 1, len(lines))) if _STATEMENT.match(lines[i])]
    if not before:
        return message
    begun = before[-1]
    what = message[: found.start()].rstrip()
    return f"{what} at line {begun + 1} ({lines[begun].strip()[:60]}), noticed at {found.group(0)[4:-1]}"


def load_design(path) -> Design:
    """Read a design file (TOML); a missing, unreadable or malformed file raises :class:`DesignError`."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise DesignError(f"design file {path}: cannot be read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise DesignError(f"design file {path}: not a text (UTF-8) file") from None
    return parse_design(text, str(path))


def design_from_problem(problem: dict, fixed: dict | None = None, outputs=("g",)) -> Design:
    """The :class:`Design` of a SALib problem dict (or ``ProblemSpec``) whose names are model
    inputs (:data:`jaxpd.model.inputs.MODEL_INPUTS`), a last name ``"dummy"`` being the dummy γ; ``fixed`` values
    for inputs it does not vary. Refused (:class:`DesignError`) as a design file would be."""
    try:
        names, bounds = list(problem["names"]), [list(b) for b in problem["bounds"]]
    except (KeyError, TypeError):
        raise DesignError("problem: must be a SALib problem with names and bounds") from None
    dists = problem.get("dists") if hasattr(problem, "get") else None
    dummy = bool(names) and names[-1] == DUMMY
    if dummy:
        names, bounds = names[:-1], bounds[:-1]
        dists = None if dists is None else list(dists)[:-1]
    if DUMMY in names:
        raise DesignError("problem: names: the dummy may only be the last name (it is the last column)")
    return Design(
        names=tuple(names),
        bounds=tuple(tuple(b) for b in bounds),
        dists=None if dists is None else tuple(dists),
        outputs=tuple(outputs),
        fixed=tuple((fixed or {}).items()),
        dummy=dummy,
    )
