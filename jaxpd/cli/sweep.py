"""``jaxpd sweep``: the parameter sweeps of Section 4.2 (``--figure 5|6|all``: Figs. 5 and 6) or
(``--x NAME --values LIST``) any output against any model input, one curve per value of
``--curves``, the other inputs fixed by ``--design FILE`` or their defaults; both through
:mod:`jaxpd.studies.sweeps`. Its options (:func:`add_arguments`) and its run (:func:`cmd_sweep`):
every option is checked before any folder is made."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..checks import ParameterError
from .checks import _check_study_memory, _finite, _integer, _layout_check, _out, _scene_d, _settings_record
from .cluster import check as check_cluster
from .cluster import cluster_args, connect
from .options import folder_args, scene_args

__all__ = ["HELP", "add_arguments", "cmd_sweep"]

_FIGURE_ONLY = ("figure", "alphas", "deltas", "betas", "delta_fixed", "beta_fixed", "ds", "fig6_alphas")
_FIGURE_ONLY += ("fig6_delta", "fig6_beta", "holdout")
"""The options of the Figs. 5–6 mode (``--figure``)."""

_ANY_ONLY = ("values", "curves", "curve_values", "output", "design")
"""The options of a sweep of any input (``--x``)."""

HELP = (
    "parameter sweeps of Section 4.2: Fig. 5 (g against alpha) and Fig. 6 (g against "
    "d), or (--x NAME) any input against any output"
)


# --------------------------------------------------------------------------- the options


def add_arguments(p) -> None:
    """The options of ``jaxpd sweep``: the figures' lists and fixed values, the seeds, the chunks,
    the folders, the settings and the cluster; then those of a sweep of any input (``--x``)."""
    p.add_argument("--figure", choices=("5", "6", "all"), default="all", help="which sweep to run (default all)")
    p.add_argument("--seeds", type=int, default=4, help="seeds per point (default 4; the paper used 200)")
    p.add_argument(
        "--seed-start", type=int, default=0, help="first seed (seeds are seed-start … seed-start+seeds-1; default 0)"
    )
    p.add_argument("--alphas", default="0.3:1.0:8", help="Fig. 5 alphas: list or lo:hi:n (default 0.3:1.0:8)")
    p.add_argument("--deltas", default="1.01,1.08,1.15", help="Fig. 5 upper: deltas (default 1.01,1.08,1.15)")
    p.add_argument("--betas", default="0,0.5,1", help="Fig. 5 lower: betas (default 0,0.5,1)")
    p.add_argument("--delta-fixed", type=float, default=1.08, help="Fig. 5 lower: delta (default 1.08)")
    p.add_argument("--beta-fixed", type=float, default=0.5, help="Fig. 5 upper: beta (default 0.5)")
    p.add_argument("--ds", default="0.1:0.9:9", help="Fig. 6: dying fractions d (default 0.1:0.9:9)")
    p.add_argument("--fig6-alphas", default="0.3,0.5,0.7,1.0", help="Fig. 6: alphas (default 0.3,0.5,0.7,1.0)")
    p.add_argument("--fig6-delta", type=float, default=1.08, help="Fig. 6: delta (default 1.08)")
    p.add_argument("--fig6-beta", type=float, default=0.5, help="Fig. 6: beta (default 0.5)")
    p.add_argument(
        "--holdout",
        type=float,
        default=0.2,
        help="fraction of Fig. 6 points held out to test the surrogate (default 0.2)",
    )
    p.add_argument("--chunk-size", type=int, default=1024, help="simulations per checkpoint chunk (default 1024)")
    p.add_argument("--lanes", type=int, default=None, help="worker lanes per device (default 16 on a CPU)")
    p.add_argument("--cache", type=Path, default=None, help="folder of the cached studies (default OUT/cache)")
    folder_args(p, "out/sweep", "sweep.json, PNGs", "the PNGs")
    scene_args(p)
    cluster_args(p)
    p.description = "Fig. 5 and Fig. 6 sweeps, cached on disk (a rerun recomputes nothing)."
    _any_sweep_args(p)


def _any_sweep_args(p) -> None:
    """``jaxpd sweep --x NAME``: a sweep of any input, the mode chosen by ``--x`` (``--figure`` then
    has no default, so that giving both is refused)."""
    from ..studies.design import MODEL_INPUTS
    from ..studies.outputs import OUTPUTS

    inputs = ", ".join(MODEL_INPUTS)
    p.add_argument(
        "--x",
        default=None,
        metavar="NAME",
        help=f"a sweep of any input instead of the figures: the input on the x-axis ({inputs})",
    )
    p.add_argument("--values", default=None, metavar="LIST", help="--x: its values, list or lo:hi:n")
    p.add_argument("--curves", default=None, metavar="NAME", help="--x: one curve per value of this input")
    p.add_argument("--curve-values", default=None, metavar="LIST", help="--curves: its values, list or lo:hi:n")
    p.add_argument(
        "--output",
        nargs="+",
        default=None,
        metavar="NAME",
        help=f"--x: the output(s) on the y-axis ({', '.join(OUTPUTS)}; default g, or the design file's)",
    )
    p.add_argument(
        "--design",
        type=Path,
        default=None,
        metavar="FILE",
        help="--x: a design file whose [fixed] values hold the other inputs (default: their defaults)",
    )
    p.set_defaults(figure_defaults={k: p.get_default(k) for k in _FIGURE_ONLY[1:]})
    p.set_defaults(figure=None)
    p.description += (
        " With --x NAME --values LIST: any output (--output) against any model input, one curve per "
        "value of --curves, written to sweep.json and sweep.png."
    )


# --------------------------------------------------------------------------- checks


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def _values_arg(text: str, name: str) -> list:
    """A list of numbers: ``"0.3,0.5,1"`` or ``"lo:hi:n"`` (``n`` evenly spaced, ends included)."""
    try:
        if ":" in text:
            lo, hi, n = text.split(":")
            if int(n) < 1:
                raise ValueError
            return [float(v) for v in np.round(np.linspace(float(lo), float(hi), int(n)), 6)]
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(
            f"--{name} must be a comma list like 0.3,0.5,1 or lo:hi:n like 0.3:1:8, got {text!r}"
        ) from None


def _folders(args):
    """A sweep's seeds and folders, each checked writable: ``(seeds, out, cache, figures)``, the
    cache ``OUT/cache`` and the figures ``OUT`` unless given."""
    seeds = list(range(args.seed_start, args.seed_start + args.seeds))
    figures = _out(args.figures, "figures") if args.figures else None
    cache = _out(args.cache, "cache") if args.cache else None
    out = _out(args.out)
    return seeds, out, cache or out / "cache", figures or out


def _figure_mode(args) -> bool:
    """Whether ``jaxpd sweep`` runs the Figs. 5–6 sweeps (no ``--x``; ``--figure`` then defaults to
    all) rather than a sweep of any input; refuses options of both modes together."""
    defaults = {"figure": None, **getattr(args, "figure_defaults", {})}
    if args.x is None:
        given = [_flag(k) for k in _ANY_ONLY if getattr(args, k, None) is not None]
        if given:
            them = "it" if len(given) == 1 else "them"
            raise ParameterError(f"{', '.join(given)}: only for a sweep of any input; give --x NAME with {them}")
        if args.figure is None:
            args.figure = "all"
        return True
    given = [_flag(k) for k in _FIGURE_ONLY if k in defaults and getattr(args, k) != defaults[k]]
    if given:
        raise ParameterError(
            f"--x and {', '.join(given)} are two kinds of sweep: --figure 5|6 (and its options) "
            "draws the paper's figures, --x NAME --values LIST sweeps any input; give one"
        )
    return False


def _design_file(args):
    """The fixed values and outputs of ``--design FILE`` (``{}``, ``None`` without one); a file that
    varies an input the sweep neither sweeps nor draws as curves is refused."""
    from ..studies.design_file import load_design

    if args.design is None:
        return {}, None
    design = load_design(args.design)
    swept = {args.x, args.curves}
    for name in design.names:
        if name not in swept:
            raise ParameterError(
                f"--design {args.design}: names: the file varies {name}, which this sweep neither "
                f"sweeps (--x {args.x}) nor draws as curves (--curves); fix it in [fixed] instead"
            )
    fixed = design.fixed_values()
    for name in swept:
        if name in fixed:
            raise ParameterError(f"--design {args.design}: fixed: {name} is swept here, so the file cannot fix it")
    return fixed, design.outputs


def _sweep_arguments(args):
    """The checked arguments of :func:`jaxpd.studies.sweeps.sweep` from the options: ``(panel,
    outputs)``, as :func:`jaxpd.studies.sweep_study.check_sweep` returns them."""
    from ..studies.sweep_study import check_sweep

    if args.values is None:
        raise ParameterError(f"--x {args.x} needs --values, the points of the sweep (0.3,0.5,1 or lo:hi:n)")
    x_values = _values_arg(args.values, "values")
    curve_values = None if args.curve_values is None else _values_arg(args.curve_values, "curve-values")
    fixed, file_outputs = _design_file(args)
    outputs = args.output or file_outputs or ("g",)
    labels = ("--x", "--values", "--curves", "--curve-values", "--output", f"--design {args.design}: fixed")
    return check_sweep(args.x, x_values, args.curves, curve_values, outputs, fixed, labels=labels)


def _figure_panels(args) -> dict:
    """The checked panels of the figures ``--figure`` asks for: ``{"5": (upper, lower), "6": panel}``."""
    from ..studies.sweeps import fig5_panels, fig6_panel

    if not 0.0 < args.holdout < 1.0:
        raise ParameterError(f"--holdout must lie in (0, 1), got {args.holdout}")
    for name in ("delta-fixed", "beta-fixed", "fig6-delta", "fig6-beta"):
        _finite(args, name)
    panels = {}
    if args.figure in ("5", "all"):
        values = [_values_arg(getattr(args, n), n) for n in ("alphas", "deltas", "betas")]
        labels = {
            "alphas": "--alphas",
            "deltas": "--deltas",
            "betas": "--betas",
            "fixed": "--delta-fixed, --beta-fixed",
        }
        panels["5"] = fig5_panels(*values, args.delta_fixed, args.beta_fixed, labels)
    if args.figure in ("6", "all"):
        ds, alphas = _values_arg(args.ds, "ds"), _values_arg(args.fig6_alphas, "fig6-alphas")
        labels = {"ds": "--ds", "alphas": "--fig6-alphas", "fixed": "--fig6-delta, --fig6-beta"}
        panels["6"] = fig6_panel(ds, alphas, args.fig6_delta, args.fig6_beta, labels)
    return panels


# --------------------------------------------------------------------------- running


def _start(args):
    """The settings, seeds, folders and executor of a sweep whose options are checked:
    ``(settings, seeds, out, cache, figures, run, scene)``, ``run`` the run options of the sweep's
    study, ``scene`` that of ``--scene`` (``None`` without it)."""
    from ..studies.runner import RunOptions
    from .checks import _study_scene

    settings, scene = _study_scene(args)
    over_d = args.figure in ("6", "all") if args.x is None else "d" in (args.x, args.curves)
    if over_d and scene is not None and scene.keep_dying:
        raise ParameterError(
            f"--scene-dying keeps the dying cells of {scene.name} (d = {scene.d:.6g}) for every seed, so a sweep "
            "over d has one point: give --figure 5, or --x and --curves other than d, or leave --scene-dying out"
        )
    _check_study_memory(settings, scene, lanes=args.lanes)
    executor = connect(args)
    seeds, out, cache, figures = _folders(args)
    run = RunOptions(chunk_size=args.chunk_size, lanes=args.lanes, progress=True, executor=executor)
    return settings, seeds, out, cache, figures, run, scene


def _record(settings, seeds, cache, scene=None) -> dict:
    """The head of sweep.json: the scene's size (or its file), the settings that shape the numbers, the cache."""
    from .checks import _size_record

    size = _size_record(settings) if scene is None else {"scene": scene.name, "n_cells": scene.n_cells}
    return {"size": {**size, "seeds": seeds}, "settings": _settings_record(settings), "cache": str(cache)}


def _short(values) -> list[str]:
    """``values`` for printing: 3 significant digits (0.363333 as 0.363), more only where 3 would
    print two different values alike. The values themselves are not changed."""
    values = [float(v) for v in values]
    for digits in range(3, 17):
        texts = [f"{v:.{digits}g}" for v in values]
        if len(set(texts)) == len(set(values)):
            return texts
    return [repr(v) for v in values]


def _summary(s) -> list[str]:
    """One line per output and curve: the mean ± standard error at every point (the points and
    curve values rounded for printing only, :func:`_short`)."""
    lines, xs = [], _short(s.x_values)
    curves = [cv for cv in next(iter(s.lines.values())) if cv is not None]
    curve_texts = dict(zip(curves, _short(curves)))
    for o, per in s.lines.items():
        for cv, ln in per.items():
            where = "" if cv is None else f" ({s.curves} = {curve_texts[cv]})"
            points = ", ".join(f"{x}: {m:.4g} ± {e:.2g}" for x, m, e in zip(xs, ln.mean, ln.se))
            lines.append(f"{o} against {s.x}{where}: {points}")
    return lines


def _run_any(args) -> int:
    """``jaxpd sweep --x NAME --values LIST``: writes sweep.json and sweep.png in ``--out``."""
    from ..figures.plots import plot_sweep
    from ..io import write_json
    from ..studies.index_warnings import sweep_warnings, warning_lines
    from ..studies.sweeps import record_sweep, sweep

    panel, outputs = _sweep_arguments(args)
    settings, seeds, out, cache, figures, run, scene = _start(args)
    x, x_values, curves, curve_values, fixed = panel
    curve_values = None if curves is None else curve_values
    on = dict(fixed=fixed, d=_scene_d(scene, None, 0.5), options=run, scene=scene)
    s = sweep(x, x_values, curves, curve_values, outputs, seeds, settings, cache, **on)
    record = {
        **_record(settings, seeds, cache, scene),
        "sweep": record_sweep(s),
        "warnings": sweep_warnings([s], settings, scene),
    }
    write_json(out / "sweep.json", record)
    picture = plot_sweep(s, figures / "sweep.png")
    print(
        f"{len(x_values)} values of {x} × {len(s.curve_values)} curve(s) × {len(seeds)} seeds on {s.n_cells} "
        f"cells; {s.computed_chunks} of {s.n_chunks} chunks computed, {s.n_failed} simulations did not converge "
        "(left out of the means)"
    )
    print("\n".join(_summary(s)))
    print("".join(line + "\n" for line in warning_lines(record["warnings"])), end="")
    print(f"wrote {out / 'sweep.json'}, {picture}")
    return 0


def _fig5(panels, seeds, settings, cache, run, figures, scene=None):
    """Fig. 5's two sweeps (on ``scene``'s cells where given), their records and picture, and its
    line of the printout: ``(record, picture, sweeps)``."""
    from ..figures.plots import plot_fig5
    from ..studies.sweeps import record_sweep, sweep_alpha

    (upper, lower), n = panels, len(seeds)
    fixed = dict(delta_fixed=lower.fixed["delta"], beta_fixed=upper.fixed["beta"], d=_scene_d(scene, None, 0.5))
    fig5 = sweep_alpha(
        upper.x_values,
        upper.curve_values,
        lower.curve_values,
        seeds,
        settings,
        cache,
        **fixed,
        options=run,
        scene=scene,
    )
    record = {s.curves: record_sweep(s) for s in fig5}
    picture = plot_fig5(fig5, figures / "sweep_fig5.png")
    s = fig5[0]
    print(
        f"Fig. 5: {len(s.x_values)} alphas × ({len(upper.curve_values)} deltas + {len(lower.curve_values)} betas) × "
        f"{n} seeds on {s.n_cells} cells; {s.computed_chunks} of {s.n_chunks} chunks computed, "
        f"{sum(p.n_failed for p in fig5)} simulations did not converge (left out of the means)"
    )
    return record, picture, fig5


def _fig6(panel, args, seeds, settings, cache, run, figures, scene=None):
    """Fig. 6's sweep (on ``scene``'s cells where given), its surrogate, record and picture, and its
    lines of the printout: ``(record, picture, sweeps)``."""
    from ..figures.plots import plot_fig6
    from ..inference.surrogate import fit_surrogate
    from ..studies.sweeps import record_sweep, sweep_death

    delta, beta = panel.fixed["delta"], panel.fixed["beta"]
    on = dict(delta=delta, beta=beta, options=run, scene=scene)
    s = sweep_death(panel.x_values, panel.curve_values, seeds, settings, cache, **on)
    try:
        sur = fit_surrogate(s, kind="rbf", holdout=args.holdout)
    except ValueError as exc:
        print(f"surrogate skipped: {exc}")
        sur = None
    record = record_sweep(s, sur)
    picture = plot_fig6(s, sur, figures / "sweep_fig6.png")
    print(
        f"Fig. 6: {len(s.x_values)} d × {len(s.curve_values)} alphas × {len(seeds)} seeds on {s.n_cells} cells; "
        f"{s.computed_chunks} of {s.n_chunks} chunks computed, {s.n_failed} did not converge"
    )
    if sur is not None:
        e = sur.fit_error
        print(
            f"surrogate: held-out RMSE {e['holdout_rmse']:.4f} (max {e['holdout_max_abs']:.4f}) on "
            f"{e['n_test']} points; smoothing {sur.smoothing:g}"
        )
    below = ", ".join(f"α={b['alpha']:g} d={b['d']:.3f} (by {b['margin']:.3f})" for b in record["below_A2"])
    print(f"{len(record['below_A2'])} points with the seed mean below A2" + (f": {below}" if below else ""))
    return record, picture, (s,)


def cmd_sweep(args) -> int:
    """``jaxpd sweep``: the figures (``--figure``; sweep.json and sweep_fig5/6.png in ``--out``) or
    a sweep of any input (``--x``; sweep.json and sweep.png)."""
    from ..io import write_json
    from ..studies.index_warnings import sweep_warnings, warning_lines

    check_cluster(args)
    _integer(args, "seeds", 1)
    _integer(args, "seed-start", 0)
    _integer(args, "chunk-size", 1)
    _layout_check(args)
    if not _figure_mode(args):
        return _run_any(args)
    panels = _figure_panels(args)  # every list and every point is checked before the first simulation
    settings, seeds, out, cache, figures, run, scene = _start(args)
    record, written, sweeps = _record(settings, seeds, cache, scene), [], []
    if "5" in panels:
        record["fig5"], picture, drawn = _fig5(panels["5"], seeds, settings, cache, run, figures, scene)
        written, sweeps = [*written, picture], [*sweeps, *drawn]
    if "6" in panels:
        record["fig6"], picture, drawn = _fig6(panels["6"], args, seeds, settings, cache, run, figures, scene)
        written, sweeps = [*written, picture], [*sweeps, *drawn]
    record["warnings"] = sweep_warnings(sweeps, settings, scene)
    print("".join(line + "\n" for line in warning_lines(record["warnings"])), end="")
    write_json(out / "sweep.json", record)
    print("wrote " + ", ".join(str(p) for p in [out / "sweep.json", *written]))
    return 0
