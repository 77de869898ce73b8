"""The warnings of every Sobol analysis (fixed, adaptive, emulated), in one place: pure
functions of the indices and the outputs, which the studies write into their records under
``warnings`` and the command line prints.

Three rules, each giving a list of warnings (a dict with ``kind``, ``message`` and the numbers behind it):

* :func:`range_warnings`: an index outside :data:`INDEX_RANGE` (a Sobol index lies in [0, 1];
  the estimators' noise may leave it by a little, not by more than 0.1);
* :func:`order_warnings`: a first-order index above its total beyond both intervals
  (``S − S_conf > T + T_conf``), which no model allows;
* :func:`outlier_warnings`: simulations whose output lies more than :data:`OUTLIER_MADS` median
  absolute deviations (MAD) from the output's median, each with its sample, seed and the
  ``jaxpd simulate`` command that reruns it (:func:`rerun_command`). The median and the MAD are
  those of every converged simulation of the study, so one run far from all others stands out
  even where the design spreads the output widely (a uniform spread lies within 2 MAD).

:func:`hint` turns the warnings into one line saying what to do next; :func:`study_warnings`
applies the rules to a Sobol study's record, :func:`sweep_warnings` (outliers only: a sweep has no
indices) to sweeps.
"""

from __future__ import annotations

import shlex

import numpy as np

from ..model.inputs import defaults, model_inputs, symbols
from ..model.packing import PACKING_DIMS
from ..model.params import Settings

__all__ = [
    "INDEX_RANGE",
    "OUTLIER_MADS",
    "input_flag",
    "range_warnings",
    "order_warnings",
    "outliers",
    "point_values",
    "rerun_command",
    "outlier_warnings",
    "MORE",
    "hint",
    "with_hint",
    "study_warnings",
    "sweep_warnings",
    "warning_lines",
]

INDEX_RANGE = (-0.1, 1.1)
"""Where an estimated index may lie without a warning: [0, 1] widened by the estimators' noise."""

OUTLIER_MADS = 5.0
"""How many median absolute deviations from the median make a simulation an outlier (on a normal
sample, 5 MAD is 3.4 standard deviations)."""

_LISTED = 10
"""The most outliers listed one by one per output (the worst first; the count is always given)."""


def input_flag(name: str) -> str:
    """The ``jaxpd simulate`` flag of model input ``name``: ``--delta``, ``--s-max``."""
    return "--" + name.replace("_", "-")


def _label(key: str, name: str) -> str:
    """An index as the tables print it: ``S_α`` (``key`` ``S1``) or ``T_α`` (``ST``)."""
    return f"{'S' if key == 'S1' else 'T'}_{symbols().get(name, name)}"


def _where(method: str, output: str) -> str:
    return f"{output}, Method {method[-1]}"


def range_warnings(indices: dict, method: str, output: str, low: float = INDEX_RANGE[0], high: float = INDEX_RANGE[1]):
    """Each index of ``indices`` (``{"S1", "ST": {name: value}}``, with ``*_conf`` half-widths if
    known) outside ``[low, high]``, as a warning of kind ``index_range``."""
    found = []
    for key in ("S1", "ST"):
        for name, value in indices[key].items():
            if np.isfinite(value) and not low <= value <= high:
                conf = indices.get(key + "_conf", {}).get(name, np.nan)
                text = f"{_label(key, name)} = {value:.2f} ± {conf:.2g} ({_where(method, output)}) lies outside"
                found.append(
                    {
                        "kind": "index_range",
                        "output": output,
                        "method": method,
                        "index": f"{key}.{name}",
                        "value": float(value),
                        "message": f"{text} [{low:g}, {high:g}]",
                    }
                )
    return found


def order_warnings(indices: dict, method: str, output: str):
    """Each input whose first-order index lies above its total beyond both intervals
    (``S − S_conf > T + T_conf``), as a warning of kind ``first_above_total``."""
    found = []
    for name, s in indices["S1"].items():
        t = indices["ST"][name]
        s_conf, t_conf = (indices.get(k + "_conf", {}).get(name, 0.0) for k in ("S1", "ST"))
        if s - s_conf > t + t_conf:
            found.append(
                {
                    "kind": "first_above_total",
                    "output": output,
                    "method": method,
                    "index": name,
                    "S1": float(s),
                    "ST": float(t),
                    "message": f"{_label('S1', name)} = {s:.2f} ± {s_conf:.2g} lies above {_label('ST', name)} = "
                    f"{t:.2f} ± {t_conf:.2g} beyond both intervals ({_where(method, output)})",
                }
            )
    return found


def outliers(y, limit: float = OUTLIER_MADS) -> tuple[np.ndarray, float, float]:
    """The simulations of ``y`` ``(R, C)`` (NaN: failed, left out) farther than ``limit`` median
    absolute deviations from the median: ``(cells, median, mad)``, ``cells`` ``(K, 2)`` of
    ``(seed row, sample)`` ordered worst first. An output whose deviations are mostly zero (a
    MAD of 0) has no outliers by this rule."""
    y = np.asarray(y, dtype=float)
    finite = y[np.isfinite(y)]
    if finite.size == 0:
        return np.zeros((0, 2), int), float("nan"), float("nan")
    median = float(np.median(finite))
    mad = float(np.median(np.abs(finite - median)))
    if mad == 0.0:
        return np.zeros((0, 2), int), median, mad
    distance = np.where(np.isfinite(y), np.abs(y - median), 0.0)
    rows, cols = np.nonzero(distance > limit * mad)
    order = np.argsort(-distance[rows, cols], kind="stable")
    return np.stack([rows[order], cols[order]], axis=1), median, mad


def point_values(design, sample, d: float) -> dict:
    """Every model input at one sample (a row of ``design.sample``): the sampled values, the
    design's fixed ones, ``d`` the study's death fraction, the rest their defaults."""
    values = defaults() | {"d": float(d)} | design.fixed_values()
    return values | {n: v for n, v in design.named(sample).items() if n in values}


def _settings_flags(settings: Settings, scene=None) -> list[str]:
    """The command-line flags that give ``settings`` (the size of its packing always, or the scene
    file of ``scene``, a :class:`jaxpd.studies.study_scene.StudyScene`; the others where they
    differ from the defaults)."""
    default = Settings()
    if scene is not None:
        flags = ["--scene", scene.name] + (["--scene-dying"] if scene.keep_dying else [])
    else:
        size = ["--shells", str(settings.shells)] if PACKING_DIMS[settings.packing] == 3 else None
        flags = ["--packing", settings.packing, *(size or ["--rings", str(settings.rings)])]
    for field in ("g_inc", "tol", "max_iterations", "capacity", "dtype"):
        value = getattr(settings, field)
        if value != getattr(default, field):
            flags += ["--" + field.replace("_", "-"), str(value)]
    return flags


def rerun_command(values: dict, seed: int, settings: Settings, out: str = "out/rerun", scene=None) -> str:
    """The ``jaxpd simulate`` command that reruns one simulation: every model input of ``values``
    (:func:`point_values`) as its flag, written to round-trip exactly, the seed and the settings;
    on a ``scene`` its file and the seed drawn over its cells (``--scene-seed``)."""
    words = ["jaxpd", "simulate"]
    for name in model_inputs():
        words += [input_flag(name), repr(float(values[name]))]
    seed_flag = "--seed" if scene is None else "--scene-seed"
    words += [seed_flag, str(int(seed)), *_settings_flags(settings, scene), "--out", out]
    return shlex.join(words)


def outlier_warnings(y, output: str, seeds, point, settings: Settings, limit=OUTLIER_MADS, scene=None):
    """The outliers of output ``y`` ``(R, C)`` (:func:`outliers`; ``seeds`` ``(R,)`` the study's,
    ``point(c)`` every model input of column ``c``, as :func:`point_values` gives them) as
    warnings of kind ``outlier``, the worst :data:`_LISTED` one by one with the command that
    reruns each (on ``scene`` where the study ran on one), then one line counting the rest."""
    cells, median, mad = outliers(y, limit)
    found = []
    for r, c in cells[:_LISTED]:
        seed, value = int(np.asarray(seeds)[r]), float(np.asarray(y)[r, c])
        command = rerun_command(point(int(c)), seed, settings, f"out/rerun_{c}_{seed}", scene)
        found.append(
            {
                "kind": "outlier",
                "output": output,
                "sample": int(c),
                "seed": seed,
                "value": value,
                "command": command,
                "message": f"{output} = {value:.4g} at sample {c}, seed {seed} is {abs(value - median) / mad:.1f} "
                f"median absolute deviations (MAD) from the median {median:.4g}; rerun it: {command}",
            }
        )
    if len(cells) > _LISTED:
        found.append(
            {
                "kind": "outlier",
                "output": output,
                "count": int(len(cells)),
                "message": f"{output}: {len(cells)} outliers in all, the {_LISTED} farthest listed",
            }
        )
    return found


def _analysis_warnings(methods: dict, y, output: str, samples, seeds, design, d: float, settings, scene=None) -> list:
    """Every warning of one output's analysis: :func:`range_warnings` and :func:`order_warnings`
    of each method of ``methods`` (``{"method1": indices, ...}``; ``None`` entries skipped), then
    :func:`outlier_warnings` of its values ``y`` ``(R, C)`` (on ``scene``, where given)."""
    found = []
    for method, indices in methods.items():
        if indices is not None and "S1" in indices:
            found += range_warnings(indices, method, output) + order_warnings(indices, method, output)
    point = lambda c: point_values(design, samples[c], d)  # noqa: E731
    return found + outlier_warnings(y, output, seeds, point, settings, scene=scene)


MORE = "more base samples (--N) or seeds (--R)"
"""What a fixed study runs more of to sharpen its indices (the adaptive and emulated studies say their own)."""


def hint(warnings: list, more: str = MORE) -> str | None:
    """What to do about ``warnings``, in one line (``None`` when there are none); ``more`` says
    what the study runs more of."""
    kinds = {w["kind"] for w in warnings}
    if not kinds:
        return None
    parts = []
    if kinds & {"index_range", "first_above_total"}:
        parts.append(f"impossible indices come from too few simulations: run {more}")
    if "outlier" in kinds:
        parts.append("a few simulations may drive the indices: look at each outlier with the command printed beside it")
    return "; ".join(parts)


def with_hint(warnings: list, more: str = MORE) -> list:
    """``warnings`` and, when there are any, a last entry of kind ``hint`` holding :func:`hint`'s line."""
    line = hint(warnings, more)
    return list(warnings) + ([{"kind": "hint", "message": line}] if line else [])


def study_warnings(
    entries: dict, values: dict, samples, seeds, design, d: float, settings: Settings, more: str = MORE, scene=None
) -> list:
    """Every output's warnings (:func:`_analysis_warnings`) of a study whose record holds
    ``entries`` (``{output: {"method1", "method2": indices}}``, or ``{"constant": …}`` for an
    output that does not vary, skipped) and ``values`` (``{output: (R, C)}``): each output's
    also under its entry's ``warnings``; all of them returned, the hint last (``more``: what the
    study runs more of, :func:`hint`; ``scene`` the scene file the study ran on, for the rerun commands)."""
    found = []
    for output, entry in entries.items():
        if "constant" not in entry:
            methods = {m: entry.get(m) for m in ("method1", "method2")}
            run = (samples, seeds, design, d, settings, scene)
            entry["warnings"] = _analysis_warnings(methods, values[output], output, *run)
            found += entry["warnings"]
    return with_hint(found, more)


def warning_lines(warnings) -> list[str]:
    """Each warning as the command line prints it, ``warning: …``, the hint as ``hint: …``."""
    return [f"{'hint' if w['kind'] == 'hint' else 'warning'}: {w['message']}" for w in warnings]


def sweep_warnings(sweeps, settings: Settings, scene=None) -> list:
    """The outliers of every output of each of ``sweeps`` (:class:`jaxpd.studies.sweeps.Sweep`;
    :func:`outlier_warnings` over all its points and seeds, ``sample`` numbering the points curve
    by curve), each with the command that reruns it (on ``scene``, the sweeps' scene file, where
    given); the hint last. A sweep has no indices, so these are its only warnings."""
    found = []
    for s in sweeps:
        keys, n = list(next(iter(s.lines.values()))), len(s.x_values)
        base = {**defaults(), "d": s.d, **s.fixed}

        def point(c, s=s, keys=keys, n=n, base=base):
            curve = {} if keys[c // n] is None else {s.curves: float(keys[c // n])}
            return {**base, s.x: float(s.x_values[c % n]), **curve}

        for o, per in s.lines.items():
            y = np.concatenate([per[k].per_seed for k in keys], axis=1)  # (R, curves × points)
            found += outlier_warnings(y, o, s.seeds, point, settings, scene=scene)
    return with_hint(found)
