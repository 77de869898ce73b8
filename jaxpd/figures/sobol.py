"""Pictures of Sobol studies: Fig. 4's convergence panels, the adaptive study's trajectory and the
indices of several outputs side by side.

Both draw whatever inputs their record names (in its order), so they serve any design; the
legends name each input by its symbol in the table of inputs (:mod:`jaxpd.model.inputs`),
written as math text that matplotlib can always parse (:func:`math_symbol`)."""

from __future__ import annotations

import re

import numpy as np
from matplotlib.figure import Figure

from ..io import save_figure
from ..model.inputs import symbols as table_symbols

__all__ = ["math_symbol", "plot_convergence", "plot_trajectory", "plot_indices"]

COLOURS = {"delta": "tab:blue", "alpha": "tab:red", "beta": "tab:green", "dummy": "tab:grey"}


def _names(per_name: dict) -> list[str]:
    return list(per_name)


def _symbol(name: str, symbols: dict | None) -> str:
    """The symbol of input ``name``: from ``symbols`` if given, else from the table of inputs."""
    return (table_symbols() if symbols is None else symbols).get(name, name)


def _escape(match) -> str:
    """One character that math text reads as markup, escaped (a backslash has its own name)."""
    return r"\backslash{}" if match.group(0) == "\\" else "\\" + match.group(0)


def math_symbol(symbol: str) -> str:
    """``symbol`` as the inside of a math-text subscript: a raw name such as ``s_max`` would be a
    double subscript (``S_s_max``, which matplotlib refuses), so its first ``_`` becomes a braced
    subscript (``s_{max}``) and every character math text treats specially is escaped."""
    escaped = [re.sub(r"[_$%#{}^\\]", _escape, part) for part in symbol.split("_", 1)]
    return escaped[0] if len(escaped) == 1 else f"{escaped[0]}_{{{escaped[1]}}}"


def _index_label(letter: str, name: str, symbols: dict | None) -> str:
    """``$S_{α}$``: an index of input ``name`` as math text that always parses."""
    return f"${letter}_{{{math_symbol(_symbol(name, symbols))}}}$"


def _colour(name: str, i: int) -> str:
    """A parameter's colour: Table 1's own, else the i-th of matplotlib's cycle."""
    return COLOURS.get(name, f"C{i % 10}")


def _limits(panel: dict, intervals: bool) -> tuple[float, float]:
    """The y-range of a convergence panel: [−0.05, 1.05] widened to hold every estimate (and, with
    ``intervals``, every end of the drawn intervals)."""
    signs = (-1, 0, 1) if intervals else (0,)
    values = [
        np.asarray(panel[k][n], float) + s * np.asarray(panel[k + "_conf"][n], float)
        for k in ("S1", "ST")
        for n in panel[k]
        for s in signs
    ]
    finite = np.concatenate([v.ravel() for v in values])
    finite = finite[np.isfinite(finite)]
    low, high = (min(-0.05, finite.min()), max(1.05, finite.max())) if finite.size else (-0.05, 1.05)
    pad = 0.03 * (high - low) if (low, high) != (-0.05, 1.05) else 0.0
    return low - pad, high + pad


def _lines(ax, x, panel: dict, symbols: dict | None) -> None:
    """A panel of several sizes: each index against the size, ``S`` solid, ``T`` dashed."""
    for i, n in enumerate(_names(panel["S1"])):
        ax.plot(x, panel["S1"][n], "-o", ms=3, color=_colour(n, i), label=_index_label("S", n, symbols))
        ax.plot(x, panel["ST"][n], "--s", ms=3, color=_colour(n, i), label=_index_label("T", n, symbols))


def _points(ax, x, label: str, panel: dict, symbols: dict | None) -> None:
    """A panel of one size: each index a point with its 95% interval, side by side (one column of
    dots at one x would hide them behind each other)."""
    names = _names(panel["S1"])
    for i, n in enumerate(names):
        for k, (key, marker) in enumerate((("S1", "o"), ("ST", "s"))):
            value, conf = float(panel[key][n][0]), float(panel[key + "_conf"][n][0])
            ax.errorbar(
                2 * i + k,
                value,
                yerr=np.nan_to_num(conf),
                fmt=marker,
                ms=4,
                capsize=3,
                color=_colour(n, i),
                label=_index_label("S" if key == "S1" else "T", n, symbols),
            )
    ax.set_xticks(np.arange(2 * len(names)), [_index_label(t, n, symbols) for n in names for t in "ST"])
    ax.set_xlim(-0.8, 2 * len(names) - 0.2)
    ax.set_xlabel(f"{label} = {x[0]} only: each index with its 95% interval")


def plot_convergence(conv: dict, path, symbols: dict | None = None) -> None:
    """Two panels like Fig. 4: indices against ``C`` (upper) and against ``R`` (lower); ``S``
    solid, ``T`` dashed, one colour per parameter (``symbols`` names them in the legend, default
    the table of inputs'). A panel of one size shows each index as a point with its interval;
    the y-axis holds every estimate, however far outside [0, 1]."""
    fig = Figure(figsize=(7, 7), constrained_layout=True)
    axes = fig.subplots(2, 1)
    for ax, x, key, label in ((axes[0], conv["C"], "by_N", "C"), (axes[1], conv["R"], "by_R", "R")):
        if len(x) == 1:
            _points(ax, x, label, conv[key], symbols)
        else:
            _lines(ax, x, conv[key], symbols)
            ax.set_xlabel(label)
        ax.set_ylabel("Sobol index")
        ax.set_ylim(*_limits(conv[key], intervals=len(x) == 1))
        ax.grid(alpha=0.3)
    axes[0].set_title(f"convergence in C (R = {conv['R_all']})")
    axes[1].set_title(f"convergence in R (C = {conv['C_all']})")
    axes[0].legend(ncol=4, fontsize=8)
    save_figure(fig, path, dpi=110)


def plot_trajectory(record: dict, path, symbols: dict | None = None) -> None:
    """Half-widths against simulations, log-log: one line per index and method (colour the
    parameter, solid ``S``/dashed ``T``, circles Method 1/squares Method 2), the target dotted.
    Zero half-widths (the dummy's) cannot be drawn on a log axis and are left out. ``symbols``
    names the inputs in the legend (default: their names)."""
    steps = record["steps"]
    names = _names(next((s["half_widths"]["method1"]["S1"] for s in steps if s["half_widths"]), {}))
    sims = np.array([s["simulations"] for s in steps], float)
    fig = Figure(figsize=(7, 5), constrained_layout=True)
    ax = fig.subplots()
    for method, marker in (("method1", "o"), ("method2", "s")):
        for key, style in (("S1", "-"), ("ST", "--")):
            for i, n in enumerate(names):
                hw = np.array([s["half_widths"][method][key][n] if s["half_widths"] else np.nan for s in steps], float)
                keep = np.isfinite(hw) & (hw > 0)
                if keep.any():
                    label = f"{_index_label('S' if key == 'S1' else 'T', n, symbols)} M{method[-1]}"
                    ax.plot(sims[keep], hw[keep], style, marker=marker, ms=4, color=_colour(n, i), label=label)
    ax.axhline(record["target_ci"], color="k", ls=":", label=f"target {record['target_ci']:g}")
    if len(sims) > 1 and steps[0]["half_widths"]:  # the slope of 1/√(simulations) through the first step's worst
        first = max(v for m in steps[0]["half_widths"].values() for k in m.values() for v in k.values())
        ax.plot(sims, first * np.sqrt(sims[0] / sims), color="0.6", lw=0.8, label="∝ 1/√sims")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"simulations ({steps[0]['C'] // steps[0]['N']} N R)")  # D + 2 rows per base point
    ax.set_ylabel("95% interval half-width")
    ax.set_title(f"adaptive Sobol study: stopped on {record['reason'] or '…'}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(ncol=3, fontsize=7)
    save_figure(fig, path, dpi=110)


def plot_indices(panels: dict, path, symbols: dict | None = None, title: str = "") -> None:
    """One panel per output, one above the other: ``S`` (light) and ``T`` (dark) bars per input with their
    95% half-widths,
    one group of bars per study in the panel (e.g. emulated and simulated). ``panels``:
    ``{output: {study label: {"S1", "ST", "S1_conf", "ST_conf": {name: value}}}}``; an output whose
    value is a string (e.g. "constant") is drawn as that text."""
    n_bars = max(
        (len(next(iter(v.values()))["ST"]) * 2 * len(v) for v in panels.values() if not isinstance(v, str)), default=8
    )
    fig = Figure(
        figsize=(min(max(6.0, 0.16 * n_bars + 1.5), 12.0), 3.0 * max(len(panels), 1) + 0.4), constrained_layout=True
    )
    axes = np.atleast_1d(fig.subplots(max(len(panels), 1), 1, squeeze=False)[:, 0])
    for ax, (output, studies) in zip(axes, panels.items()):
        ax.set_title(output)
        if isinstance(studies, str):
            ax.text(0.5, 0.5, studies, ha="center", va="center", transform=ax.transAxes, wrap=True)
            ax.set_axis_off()
            continue
        names = _names(next(iter(studies.values()))["ST"])
        width = 0.8 / (2 * len(studies))
        x = np.arange(len(names))
        for j, (label, m) in enumerate(studies.items()):
            for k, key in enumerate(("S1", "ST")):
                offset = (2 * j + k - len(studies) + 0.5) * width
                values = np.array([m[key][n] for n in names])
                err = np.array([m.get(key + "_conf", {}).get(n, np.nan) for n in names])
                ax.bar(
                    x + offset,
                    values,
                    width,
                    yerr=np.where(np.isfinite(err), err, 0),
                    capsize=2,
                    color=f"C{j}",
                    alpha=0.45 if key == "S1" else 0.9,
                    label=f"{'S' if key == 'S1' else 'T'}, {label}",
                )
        ax.set_xticks(x, [_symbol(n, symbols) for n in names])
        ax.set_ylim(-0.1, 1.1)
        ax.axhline(0, color="k", lw=0.6)
        ax.grid(alpha=0.3, axis="y")
    for ax in axes:
        ax.set_ylabel("Sobol index (± 95%)")
    axes[0].legend(fontsize=7, ncol=max(1, len(next(iter(panels.values()), {})) // 2) if panels else 1)
    if title:
        fig.suptitle(title)
    save_figure(fig, path, dpi=110)
