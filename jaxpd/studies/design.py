"""The study design: which model inputs vary, on which ranges and distributions, which stay
fixed, and which outputs are analysed (Section 3, Appendix B); the names, ranges and symbols
come from the one table of model inputs (:mod:`jaxpd.model.inputs`).

:class:`Design` is modelled on SALib's ``ProblemSpec``: ``names``, ``bounds``, ``dists``
(SALib's names), plus ``outputs`` and ``fixed``; a dummy ``γ ∈ [0, 1]`` that enters nothing is
appended unless ``dummy=False``. :data:`TABLE1` is the paper's design (Table 1: δ, α, β
uniform, the output g); :func:`problem` and :func:`sample` are its SALib problem and Saltelli
samples. A design file is TOML with the same keys (:meth:`Design.to_toml`; read by
:func:`jaxpd.studies.design_file.load_design`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..checks import ParameterError, is_power_of_two, non_finite
from ..model import inputs
from ..model.inputs import ALLOWED, DEFAULT_VALUES, DUMMY, MODEL_INPUTS, PARAM_RANGES, SYMBOLS, TABLE1_INPUTS
from ..model.params import setting_names

__all__ = [
    "INPUTS",
    "NAMES",
    "D",
    "SYMBOLS",
    "PARAM_RANGES",
    "problem",
    "sample",
    "Design",
    "TABLE1",
    "MODEL_INPUTS",
    "ALLOWED",
    "DEFAULT_VALUES",
    "DesignError",
    "check_outputs",
]

# Derived lists of the one table of model inputs (jaxpd.model.inputs), for the studies that read them.
INPUTS = TABLE1_INPUTS  # the model inputs of Table 1, in this order everywhere
NAMES = (*INPUTS, DUMMY)  # with the dummy γ on [0, 1] that enters nothing
D = len(NAMES)

_DISTS = {
    # SALib's name: (number of bound values, what they mean)
    "unif": (2, "[low, high]"),
    "triang": (3, "[low, high, peak as a fraction of the width in [0, 1)]"),
    "norm": (2, "[mean, standard deviation]"),
    "truncnorm": (4, "[low, high, mean, standard deviation]"),
    "lognorm": (2, "[mean, standard deviation] of the logarithm"),
}
"""The distributions a design may give an input, with SALib's names and bound layouts."""

_HINTS = {  # what to use instead, for a distribution whose support reaches outside an input's range
    "norm": "; norm has unbounded support, use truncnorm with bounds inside it",
    "lognorm": "; lognorm is for inputs allowed all of (0, inf)",
}


class DesignError(ParameterError):
    """A design that cannot be run; the message names the file (if any), the key and what is allowed."""


def _support(dist: str, b: tuple) -> tuple[float, float]:
    """The interval a distribution's samples can take."""
    if dist in ("unif", "triang", "truncnorm"):
        return b[0], b[1]
    if dist == "lognorm":
        return 0.0, math.inf
    return -math.inf, math.inf


def _is_list(value, length=None) -> bool:
    """A list or tuple (not a string), of ``length`` entries where that is given."""
    return isinstance(value, (list, tuple)) and (length is None or len(value) == length)


def _check_names(names, known: tuple, settings: tuple, fail) -> tuple:
    """The varied inputs, each a model input of the table (``known``), once; a setting or the dummy refused."""
    if not _is_list(names) or not names:
        fail("names", f"must be a non-empty list of model inputs ({', '.join(known)}), got {names!r}")
    for n in names:
        if n in settings:
            fail(
                "names",
                f"{n!r} is a setting that fixes the compiled computation (its shape or its path), "
                "so it is fixed per study: set it on the command line (--"
                + n.replace("_", "-")
                + ") or in Settings, one study per value",
            )
        if n == DUMMY:
            fail("names", "the dummy γ is added by itself (dummy = true); leave it out of names")
        if n not in known:
            fail("names", f"unknown input {n!r}; the inputs are {', '.join(known)}")
    if len(set(names)) != len(names):
        fail("names", f"each input may appear once, got {list(names)}")
    return tuple(str(n) for n in names)


def _check_dists(names: tuple, dists, fail) -> tuple:
    """One known distribution per varied input (``None``: all uniform)."""
    dists = ("unif",) * len(names) if dists is None else dists
    if not _is_list(dists, len(names)):
        fail("dists", f"must be a list of {len(names)} distribution names, one per input of names, got {dists!r}")
    for n, dist in zip(names, dists):
        if dist not in _DISTS:
            fail("dists", f"unknown distribution {dist!r} for {n}; the distributions are {', '.join(_DISTS)}")
    return tuple(dists)


def _check_bound(n: str, dist: str, b, fail) -> tuple:
    """One input's bounds: the numbers its distribution needs (their support is checked against
    the input's allowed range with the others', :func:`_check_supports`)."""
    count, layout = _DISTS[dist]
    if not _is_list(b, count):
        fail("bounds", f"{n} ({dist}) needs {count} numbers {layout}, got {b!r}")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in b):
        fail("bounds", f"{n} needs numbers, got {list(b)!r}")
    b = tuple(float(v) for v in b)
    if not all(math.isfinite(v) for v in b):
        fail("bounds", f"{n} needs finite numbers, got {non_finite(b)} in {list(b)!r}")
    if dist in ("unif", "triang", "truncnorm") and not b[0] < b[1]:
        fail("bounds", f"{n}: the low bound {b[0]:g} must be below the high bound {b[1]:g}")
    if dist == "triang" and not 0.0 <= b[2] < 1.0:
        fail("bounds", f"{n}: the triangle's peak {b[2]:g} must be a fraction of the width in [0, 1)")
    if dist in ("norm", "lognorm") and not b[1] > 0:
        fail("bounds", f"{n}: the standard deviation {b[1]:g} must be > 0")
    if dist == "truncnorm" and not b[3] > 0:
        fail("bounds", f"{n}: the standard deviation {b[3]:g} must be > 0")
    return b


def _check_supports(names: tuple, dists: tuple, bounds: tuple, fail) -> None:
    """Every varied input's support inside the range the model allows it, checked against the
    input table in one vectorised pass (:func:`jaxpd.model.inputs.covered`); the first that
    reaches outside is refused."""
    rows = [inputs.TABLE[n] for n in names]
    lows, highs = zip(*(_support(dist, b) for dist, b in zip(dists, bounds)))
    ok = inputs.covered(rows, lows, highs, [dist == "lognorm" for dist in dists])  # lognorm's (0, inf) is open
    if not ok.all():
        i = int(np.argmin(ok))
        row, dist, b = rows[i], dists[i], bounds[i]
        reach = f"{dist} {list(b)} reaches [{lows[i]:g}, {highs[i]:g}]{_HINTS.get(dist, '')}"
        fail("bounds", f"{row.name} ({row.text}) must lie in {row.interval()}, but {reach}")


def _check_fixed(fixed: dict, names: tuple, known: tuple, settings: tuple, fail) -> tuple:
    """The fixed inputs as sorted ``(name, float)`` pairs: model inputs (``known``) not varied, each
    a finite number in its allowed range (checked in one vectorised pass)."""
    for n, v in fixed.items():
        if n in settings:
            fail("fixed", f"{n!r} is a setting, not a model input: set it on the command line or in Settings")
        if n not in known:
            fail("fixed", f"unknown input {n!r}; the inputs are {', '.join(known)}")
        if n in names:
            fail("fixed", f"{n} is both varied (names) and fixed; keep one")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            got = repr(v) if isinstance(v, bool) or not isinstance(v, (int, float)) else non_finite(v)
            fail("fixed", f"{n} must be a finite number, got {got}")
    rows, values = [inputs.TABLE[n] for n in fixed], list(fixed.values())
    for row, v, good in zip(rows, values, inputs.covered(rows, values, values, [False] * len(rows))):
        if not good:
            fail("fixed", f"{row.name} ({row.text}) must lie in {row.interval()}, got {v!r}")
    return tuple(sorted((n, float(v)) for n, v in fixed.items()))


@dataclasses.dataclass(frozen=True)
class Design:
    """A study design: ``names`` (model inputs, :data:`MODEL_INPUTS`) varied on ``bounds`` with
    ``dists`` (SALib's: ``unif`` by default, :data:`_DISTS`), ``fixed`` values of inputs that do not
    vary (a mapping, stored as sorted pairs), ``outputs`` analysed (:data:`jaxpd.studies.outputs.OUTPUTS`),
    and a ``dummy`` γ on [0, 1] appended to the sampled columns. Validated on construction:
    a bad design raises :class:`DesignError` (``source`` names its file in the message).
    The inputs, their ranges and defaults are the rows of :mod:`jaxpd.model.inputs`."""

    names: tuple = INPUTS
    bounds: tuple = tuple(PARAM_RANGES[n] for n in INPUTS)
    dists: tuple | None = None
    outputs: tuple = ("g",)
    fixed: tuple = ()
    dummy: bool = True
    source: str | None = dataclasses.field(default=None, compare=False)

    def __post_init__(self):
        where = f"design file {self.source}: " if self.source else "design: "

        def fail(key, msg):
            raise DesignError(f"{where}{key}: {msg}")

        known, settings = inputs.model_inputs(), setting_names()  # once, for the names and the fixed values
        names = _check_names(self.names, known, settings, fail)
        dists = _check_dists(names, self.dists, fail)
        if not _is_list(self.bounds, len(names)):
            fail("bounds", f"must be a list of {len(names)} entries, one per input of names, got {self.bounds!r}")
        bounds = tuple(_check_bound(n, dist, b, fail) for n, dist, b in zip(names, dists, self.bounds))
        _check_supports(names, dists, bounds, fail)
        if not _is_list(self.outputs) or not self.outputs:
            fail("outputs", f"must be a non-empty list of outputs, got {self.outputs!r}")
        outputs = check_outputs(self.outputs, lambda msg: fail("outputs", msg))
        fixed = _check_fixed(dict(self.fixed), names, known, settings, fail)
        if not isinstance(self.dummy, bool):
            fail("dummy", f"must be true or false, got {self.dummy!r}")
        for key, value in (("names", names), ("dists", dists), ("bounds", bounds), ("outputs", outputs)):
            object.__setattr__(self, key, value)  # a frozen dataclass
        object.__setattr__(self, "fixed", fixed)

    # -- what a study needs ------------------------------------------------------------------
    @property
    def columns(self) -> tuple:
        """The sampled columns: ``names``, then ``"dummy"`` when the design has one."""
        return self.names + (("dummy",) if self.dummy else ())

    @property
    def D(self) -> int:
        """Columns per sample (the Saltelli blocks are ``D + 2`` rows)."""
        return len(self.columns)

    def fixed_values(self) -> dict:
        """``fixed`` as a dict."""
        return dict(self.fixed)

    def problem(self) -> dict:
        """A fresh SALib problem dict of the sampled columns (no ``dists`` key when every input is
        uniform, as SALib's own default, so Table 1 samples exactly as before)."""
        bounds = [list(b) for b in self.bounds] + ([list(_dummy_range())] if self.dummy else [])
        out = {"num_vars": self.D, "names": list(self.columns), "bounds": bounds}
        if any(dist != "unif" for dist in self.dists):
            out["dists"] = list(self.dists) + (["unif"] if self.dummy else [])
        return out

    def n_samples(self, N: int) -> int:
        """Rows of :meth:`sample` of ``N`` base points, ``N (D + 2)``, without drawing them; an
        ``N`` that is no power of two is refused as :meth:`sample` refuses it."""
        if not is_power_of_two(N, 1):
            raise ParameterError(f"N must be a positive power of two (Sobol balance), got N={N!r}")
        return int(N) * (self.D + 2)

    def sample(self, N: int, seed: int = 0) -> np.ndarray:
        """Saltelli samples ``(N (D + 2), D)`` of the sampled columns (:func:`sample` for Table 1)."""
        self.n_samples(N)  # refuses an N that is no power of two
        from SALib.sample import sobol as sobol_sample  # SALib, scipy and matplotlib load when first used

        return sobol_sample.sample(self.problem(), int(N), calc_second_order=False, seed=seed)

    def box(self) -> np.ndarray:
        """``(D, 2)``: the range of each sampled column (a lognormal's central 99.9%), the box the
        emulators scale their inputs to."""
        rows = []
        for dist, b in zip(self.dists, self.bounds):
            if dist in ("unif", "triang", "truncnorm"):
                rows.append((b[0], b[1]))
            elif dist == "lognorm":
                rows.append((math.exp(b[0] - 3.29 * b[1]), math.exp(b[0] + 3.29 * b[1])))
            else:
                rows.append((b[0] - 3.29 * b[1], b[0] + 3.29 * b[1]))
        return np.asarray(rows + ([_dummy_range()] if self.dummy else []), dtype=float)

    @property
    def uniform(self) -> tuple:
        """Whether each sampled column is uniform (the dummy is)."""
        return tuple(dist == "unif" for dist in self.dists) + ((True,) if self.dummy else ())

    def named(self, values) -> dict:
        """``{column name: float}`` of one value per sampled column."""
        return {n: float(v) for n, v in zip(self.columns, values)}

    @property
    def is_table1(self) -> bool:
        """The paper's design (today's studies, with their fingerprints)."""
        return self == TABLE1

    def key(self) -> dict:
        """What a study's fingerprint takes from the design (the outputs are analysis only)."""
        return {
            "names": list(self.columns),
            "bounds": [list(b) for b in self.bounds],
            "dists": list(self.dists),
            "fixed": dict(self.fixed),
        }

    def record(self) -> dict:
        """The design as written into ``study.json`` and the studies' records."""
        return {
            "names": list(self.names),
            "bounds": [list(b) for b in self.bounds],
            "dists": list(self.dists),
            "outputs": list(self.outputs),
            "fixed": dict(self.fixed),
            "dummy": self.dummy,
        }

    def dying_counts(self, samples, d: float, n_cells: int) -> np.ndarray:
        """The number of dying cells of each sample ``(C,)``, behind the surviving fraction:
        ``round(d N)`` (as the noise draws them, :func:`jaxpd.model.scene.draw_noise`) at the
        sample's own ``d`` where the design varies it, else at its fixed ``d`` or ``d``."""
        if "d" in self.columns:
            ds = np.asarray(samples, float)[:, self.columns.index("d")]
        else:
            ds = np.full(len(samples), self.fixed_values().get("d", d), float)
        return np.array([int(round(float(x) * n_cells)) for x in ds])

    def output_values(self, data: dict, samples, d: float, n_cells: int, outputs=None) -> dict:
        """Every output of ``outputs`` (default the design's) of a study's simulations, ``{name:
        [R, C]}`` (:func:`jaxpd.studies.outputs.output_values`; the dying counts where needed)."""
        from .outputs import output_values

        outputs = self.outputs if outputs is None else tuple(outputs)
        counts = self.dying_counts(samples, d, n_cells) if "survivors" in outputs else None
        return {o: output_values(o, data, counts, n_cells) for o in outputs}

    def with_outputs(self, outputs) -> "Design":
        return dataclasses.replace(self, outputs=tuple(outputs))

    def to_toml(self, comments: bool = True) -> str:
        """The design as a TOML file that :func:`jaxpd.studies.design_file.load_design` reads back
        to an equal design."""

        num = lambda v: repr(float(v))  # noqa: E731
        lines = []
        if comments:
            lines += [
                "# jaxpd study design (TOML, SALib's key names). Inputs: " + ", ".join(inputs.model_inputs()) + ".",
                "# dists: " + "; ".join(f"{k} {_DISTS[k][1]}" for k in _offered_dists()) + ".",
                "# outputs (any of them in outputs = [...]):",
            ] + [f"#   {name}: {text}" for name, text in _output_names(texts=True)]
        for key in ("names", "dists", "outputs"):
            lines.append(f"{key} = [" + ", ".join(f'"{n}"' for n in getattr(self, key)) + "]")
        lines.insert(-2, "bounds = [" + ", ".join("[" + ", ".join(num(v) for v in b) + "]" for b in self.bounds) + "]")
        lines += [f"dummy = {'true' if self.dummy else 'false'}", "", "[fixed]"]
        if comments:
            rest = [n for n in inputs.model_inputs() if n not in self.names and n not in dict(self.fixed)]
            lines.append(
                "# inputs that do not vary; one not named here takes its default (d from --d, the material "
                "from Table A.1):"
            )
            shown = [(r, f" {r.unit}" if r.unit else "") for r in map(inputs.row, rest)]  # each with its range
            lines += [f"# {r.name} = {num(r.default)}  # allowed {r.interval()}{u}: {r.text}" for r, u in shown]
        lines += [f"{n} = {num(v)}" for n, v in self.fixed]
        return "\n".join(lines) + "\n"

    def death_fraction(self, d: float) -> float:
        """The death fraction of this design's studies: the one it fixes, else the study's ``d``."""
        return self.fixed_values().get("d", d)


def _offered_dists() -> tuple[str, ...]:
    """The distributions some model input can take: each bounded one, ``lognorm`` where an input
    is allowed all of ``(0, inf)``, ``norm`` where one is allowed the whole line (none is today)."""
    rows = [inputs.row(n) for n in inputs.model_inputs()]
    fixed_support = ("norm", "lognorm")  # the others' support is their bounds
    return tuple(k for k in _DISTS if k not in fixed_support or any(r.covers(*_support(k, ()), True) for r in rows))


def _dummy_range() -> tuple[float, float]:
    """The dummy γ's range, ``(0.0, 1.0)``, on which the Saltelli samples draw it."""
    return (inputs.TABLE[DUMMY].low, inputs.TABLE[DUMMY].high)


def _output_names(texts: bool = False):
    """The outputs' names (with ``texts``: ``(name, what it is)`` pairs)."""
    from .outputs import OUTPUTS

    return tuple(OUTPUTS.items()) if texts else tuple(OUTPUTS)


def check_outputs(outputs, fail=None) -> tuple:
    """``outputs`` as a tuple of known output names, each once (else :class:`DesignError`)."""
    known = _output_names()
    unknown = [o for o in outputs if o not in known]
    if unknown or len(set(outputs)) != len(outputs):
        msg = f"unknown output {unknown[0]!r}; the outputs are {', '.join(known)}" if unknown else None
        msg = msg or f"each output may appear once, got {list(outputs)}"
        (fail or (lambda m: None))(msg)
        raise DesignError(f"outputs: {msg}")
    return tuple(outputs)


TABLE1 = Design()
"""The paper's design: δ, α, β uniform on Table 1's ranges, the dummy, the output g."""


def problem() -> dict:
    """A fresh SALib problem dict: Table 1's ranges and the dummy ``γ ∈ [0, 1]``."""
    return TABLE1.problem()


def sample(N: int, seed: int = 0) -> np.ndarray:
    """Saltelli samples ``(C, 4)``, ``C = N (D + 2) = 6 N``, from SALib's scrambled Sobol sampler
    with ``calc_second_order=False``; columns in the order of :data:`NAMES`.

    SALib lays the design out in blocks of ``D + 2`` rows per base point ``i`` (``A_i``, the
    ``D`` rows ``AB_i^j``, ``B_i``), and the base points are the first ``N`` points of one
    scrambled Sobol sequence. Hence for a power of two ``N' < N`` the first ``N' (D + 2)`` rows
    equal ``sample(N', seed)``: a prefix of the columns of ``g`` is itself a valid design, which
    :func:`convergence` uses.
    """
    return TABLE1.sample(N, seed)
