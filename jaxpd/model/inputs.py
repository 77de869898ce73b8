"""The model's inputs, one row each: the one table that the parameter checks, the study
design, the job builder and the docs' table of inputs (:func:`markdown_table`) read.

A row (:class:`Input`) gives an input's name, its default, the range the model allows, its
symbol and unit, its range in the paper's Table 1 where it has one, a short text, and where it
enters the physics (``enters``: the field of a job's pytrees that carries it). Everything else
is derived from :data:`TABLE`: the names a design may use, the defaults, the allowed ranges
and the checks' messages. Adding a model input is one row here plus its physics (the field it
enters and the code that reads it).

The last row, the dummy ``γ`` of the Sobol studies, is a column of a design that no
simulation reads (it enters nothing); it is not a model input.

The functions read :data:`TABLE` when called, so a row added to it (a test's fixture does) is
seen by every check; the constants below (:data:`MODEL_INPUTS`, :data:`ALLOWED`, …) are the
same, taken once at import, for readers that want a plain value.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..checks import ParameterError, check_finite, show

__all__ = [
    "Input",
    "TABLE",
    "DUMMY",
    "ENTERS",
    "row",
    "rows_entering",
    "input_names",
    "model_inputs",
    "table1_inputs",
    "allowed",
    "defaults",
    "symbols",
    "check_input",
    "check_inputs",
    "covered",
    "markdown_table",
    "INPUT_NAMES",
    "MODEL_INPUTS",
    "TABLE1_INPUTS",
    "ALLOWED",
    "DEFAULT_VALUES",
    "SYMBOLS",
    "PARAM_RANGES",
]

ENTERS = {
    "Params": "the epistemic parameters (jaxpd.model.params.Params)",
    "MaterialParams": "the per-job material (jaxpd.model.params.MaterialParams)",
    "Noise.dying": "the dying set, from each seed's death order (jaxpd.model.scene.dying_for)",
    "Noise.rank": "the death order, from the seed's stream z (jaxpd.model.mechanisms.correlated_rank)",
    "Noise.necrotic": "the dying cells that die by necrosis (jaxpd.model.mechanisms.necrotic_cells)",
    "Noise.shrink": "each dying cell's factor on α, from the seed's stream u (jaxpd.model.mechanisms)",
    "Noise.stiffness": "each dying cell's factor on E from its death on (jaxpd.model.mechanisms)",
    "Noise.adhesion": "each cell's spring to the substrate after growth (jaxpd.model.mechanisms)",
    None: "nothing (a column no simulation reads)",
}
"""Where an input may enter the physics: a field of one of a job's pytrees (its name is the
input's), the job's dying set, or nothing."""


@dataclasses.dataclass(frozen=True)
class Input:
    """One model input: ``name`` (a design's key and the field it enters), ``default``, the
    allowed range from ``low`` to ``high`` (each end included where ``low_in``/``high_in``),
    ``symbol`` and ``unit`` (``""``: none), ``text`` (what it is, where the paper defines it),
    ``enters`` (a key of :data:`ENTERS`) and ``table1``, its ``(low, high)`` in the paper's
    Table 1 (``None``: the paper's sensitivity analysis does not vary it)."""

    name: str
    default: float
    low: float
    high: float
    low_in: bool
    high_in: bool
    symbol: str
    unit: str
    text: str
    enters: str | None
    table1: tuple[float, float] | None = None

    def interval(self) -> str:
        """The allowed range as an interval, ``(0, 1]``."""
        return f"{'[' if self.low_in else '('}{self.low:g}, {self.high:g}{']' if self.high_in else ')'}"

    def rule(self) -> str:
        """The allowed range as the checks say it: ``be > 1``, ``be >= 0`` or ``lie in (0, 1]``."""
        if self.high == math.inf and not self.high_in:
            return f"be {'>=' if self.low_in else '>'} {self.low:g}"
        return f"lie in {self.interval()}"

    def inside(self, value) -> np.ndarray:
        """Whether each entry of ``value`` lies in the allowed range (NaN does not)."""
        return _inside(self.low, self.high, self.low_in, self.high_in, value)

    def covers(self, low: float, high: float, open_low: bool = False) -> bool:
        """Whether a distribution's support from ``low`` to ``high`` lies in the allowed range; an
        open end of the support (``open_low``, or an infinite ``high``) may touch an end the range
        leaves out (lognorm's (0, inf) inside (0, inf))."""
        return bool(covered((self,), [low], [high], [open_low])[0])

    def refusal(self, value) -> str:
        """The message that refuses ``value``: the name, the rule, what the input is, the value."""
        where = f"; Table 1 uses {self.table1[0]:g}–{self.table1[1]:g}" if self.table1 and self.name != DUMMY else ""
        unit = f", in {self.unit}" if self.unit else ""
        return f"{self.name} must {self.rule()} ({self.text}{unit}{where}), got {value}"


def _inside(low, high, low_in, high_in, value) -> np.ndarray:
    """Whether each entry of ``value`` lies between ``low`` and ``high`` (each end included where
    ``low_in``/``high_in``); the ends may be arrays, one per entry (NaN lies nowhere)."""
    v = np.asarray(value, dtype=float)
    above = np.where(low_in, v >= low, v > low)
    below = np.where(high_in, v <= high, v < high)
    return above & below


def covered(rows, lows, highs, open_lows) -> np.ndarray:
    """Whether each support from ``lows[i]`` to ``highs[i]`` lies in the allowed range of
    ``rows[i]`` (:meth:`Input.covers`, one bool per row, in one vectorised pass over the rows):
    an open end of a support (``open_lows[i]``, or an infinite high) may touch an end the range
    leaves out."""
    low, high = (np.array([getattr(r, k) for r in rows], float) for k in ("low", "high"))
    low_in, high_in = (np.array([getattr(r, k) for r in rows], bool) for k in ("low_in", "high_in"))
    lows, highs = np.asarray(lows, float), np.asarray(highs, float)
    low_ok = _inside(low, high, low_in, high_in, lows) | (np.asarray(open_lows, bool) & (lows == low))
    return low_ok & (_inside(low, high, low_in, high_in, highs) | ((highs == math.inf) & (high == math.inf)))


DUMMY = "dummy"
"""The name of the Sobol studies' dummy γ, the row that enters nothing."""


def _row(name, default, interval: str, symbol, unit, text, enters, table1=None) -> Input:
    """A row with its allowed range written as an interval, ``"(0, 1]"``, ``"(1, inf)"``."""
    low, high = (float(v) for v in interval[1:-1].split(","))
    return Input(name, default, low, high, interval[0] == "[", interval[-1] == "]", symbol, unit, text, enters, table1)


TABLE: dict[str, Input] = {
    r.name: r
    for r in (
        _row("delta", 1.08, "(1, inf)", "δ", "", "the horizon factor δ of Eq. 1", "Params", (1.01, 1.15)),
        _row("alpha", 0.5, "(0, 1]", "α", "", "the shrinkage α of Eq. 7", "Params", (0.3, 1.0)),
        _row("beta", 0.5, "[0, inf)", "β", "", "the initial size spread β of Eq. 8", "Params", (0.0, 1.0)),
        _row("d", 0.5, "[0, 1]", "d", "", "the fraction of dying cells", "Noise.dying"),
        _row("E", 1.0, "(0, inf)", "E", "kPa", "Young's modulus E of Table A.1", "MaterialParams"),
        _row("nu", 0.45, "(-1, 0.5)", "ν", "", "the Poisson ratio ν of Table A.1", "MaterialParams"),
        _row("s_max", 1.15, "(0, inf)", "s_max", "", "the critical stretch s_max of (A.7)", "MaterialParams"),
        _row("alpha_spread", 0.0, "[0, 1)", "s", "", "the spread s of each dying cell's α", "Noise.shrink"),
        _row(
            "necrotic_fraction",
            0.0,
            "[0, 1]",
            "q",
            "",
            "the share q of dying cells that die by necrosis",
            "Noise.necrotic",
        ),
        _row("death_length", 0.0, "[0, inf)", "ℓ", "r0", "the correlation length ℓ of the death order", "Noise.rank"),
        _row(
            "dying_stiffness",
            1.0,
            "(0, 100]",
            "k",
            "",
            "the factor k on a dying cell's E from its death on",
            "Noise.stiffness",
        ),
        _row(
            "adhesion",
            0.0,
            "[0, 1000]",
            "a",
            "κ/r0²",
            "the spring a tying each cell to its place after growth",
            "Noise.adhesion",
        ),
        _row(DUMMY, 0.5, "[0, 1]", "γ", "", "the Sobol studies' dummy, read by no simulation", None, (0.0, 1.0)),
    )
}
"""Every model input, one row each, in the order of every list derived from it (and the dummy)."""


def row(name: str) -> Input:
    """The row of input ``name``; an unknown name is refused with the names there are."""
    try:
        return TABLE[name]
    except KeyError:
        raise ParameterError(f"unknown input {name!r}; the inputs are {', '.join(model_inputs())}") from None


def rows_entering(where: str | None) -> tuple[Input, ...]:
    """The rows that enter ``where`` (a key of :data:`ENTERS`), in table order."""
    return tuple(r for r in TABLE.values() if r.enters == where and r.name != DUMMY)


def input_names() -> tuple[str, ...]:
    """The names a design's columns and fixed values may have: every model input and the dummy."""
    return tuple(TABLE)


def model_inputs() -> tuple[str, ...]:
    """Every model input a study may vary (the dummy is not one)."""
    return tuple(n for n in TABLE if n != DUMMY)


def table1_inputs() -> tuple[str, ...]:
    """The inputs the paper's Table 1 varies, in order (δ, α, β)."""
    return tuple(n for n, r in TABLE.items() if r.table1 is not None and n != DUMMY)


def allowed() -> dict:
    """``{input: (low, high, low included, high included, text)}``, every model input."""
    return {n: (r.low, r.high, r.low_in, r.high_in, r.text) for n, r in TABLE.items() if n != DUMMY}


def defaults() -> dict:
    """``{input: default}``, every model input."""
    return {n: r.default for n, r in TABLE.items() if n != DUMMY}


def symbols() -> dict:
    """``{name: symbol}``, the dummy's ``γ`` included."""
    return {n: r.symbol for n, r in TABLE.items()}


def _table1_ranges() -> dict:
    """``{input: (low, high)}`` of the paper's Table 1."""
    return {n: TABLE[n].table1 for n in table1_inputs()}


def check_input(name: str, value) -> None:
    """Refuse ``value`` (a number or an array, concrete) unless every entry is finite and in the
    allowed range of input ``name``: a :class:`ParameterError` naming the input and its range."""
    check_inputs({name: value})


def check_inputs(values: dict) -> None:
    """:func:`check_input` of every ``name: value`` of ``values``, in one call: the first value that
    is no finite number is refused as that, before any value outside its range."""
    refused = []
    for name, value in values.items():
        r = row(name)
        try:
            v = np.asarray(value, dtype=float)
            ok = bool(np.all(np.isfinite(v) & r.inside(v)))
        except (TypeError, ValueError):
            v, ok = value, False
        if not ok:
            refused.append((r, value, v))
    for r, value, _ in refused:
        check_finite(r.name, value)  # what is no finite number is refused as that, first
    if refused:
        raise ParameterError(refused[0][0].refusal(show(refused[0][2])))


def _math(text: str) -> str:
    """``inf`` as ∞ and a minus sign as −, as the docs write them."""
    return text.replace("inf", "∞").replace("-", "−")


def _field(r: Input) -> str:
    """Where row ``r`` enters a job, as the docs' table says it: ``Params.delta``, ``Noise.dying``."""
    if r.enters is None:
        return "nothing"
    return f"`{r.enters}.{r.name}`" if "." not in r.enters else f"`{r.enters}`"


def markdown_table() -> str:
    """The docs' table of model inputs (``docs/own_study.md``), one line per row of
    :data:`TABLE` but the dummy: name, what it is, default, allowed range, where it enters a job.
    The page holds this text between two markers and a test keeps them equal, so a row added
    here is a row there."""
    lines = ["| input | what | default | allowed | enters |", "| --- | --- | --- | --- | --- |"]
    for r in TABLE.values():
        if r.name != DUMMY:
            default = f"{r.default:g}" + (f" {r.unit}" if r.unit else "")
            lines.append(f"| `{r.name}` | {r.text} | {_math(default)} | {_math(r.interval())} | {_field(r)} |")
    return "\n".join(lines) + "\n"


INPUT_NAMES = input_names()
MODEL_INPUTS = model_inputs()
TABLE1_INPUTS = table1_inputs()
ALLOWED = allowed()
DEFAULT_VALUES = defaults()
SYMBOLS = symbols()
PARAM_RANGES = _table1_ranges()
