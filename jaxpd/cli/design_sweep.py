"""``jaxpd sweep --x NAME --values LIST``: a sweep of any model input (one curve per value of
``--curves``, any ``--output``, the other inputs fixed by ``--design FILE`` or their defaults),
next to the Figs. 5–6 mode of ``jaxpd sweep --figure``. Every option is checked before any
folder is made."""

from __future__ import annotations

from .checks import _check_memory, _integer, _layout_check, _settings, _size_record, _sweep_folders, _values_arg
from .cluster import connect

__all__ = ["FIGURE_ONLY", "ANY_ONLY", "figure_mode", "sweep_arguments", "cmd_any_sweep"]

FIGURE_ONLY = (
    "figure",
    "alphas",
    "deltas",
    "betas",
    "delta_fixed",
    "beta_fixed",
    "ds",
    "fig6_alphas",
    "fig6_delta",
    "fig6_beta",
    "holdout",
)
"""The options of the Figs. 5–6 mode (``--figure``)."""

ANY_ONLY = ("values", "curves", "curve_values", "output", "design")
"""The options of a sweep of any input (``--x``)."""


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def figure_mode(args) -> bool:
    """Whether ``jaxpd sweep`` runs the Figs. 5–6 sweeps (no ``--x``; ``--figure`` then defaults to
    all) rather than a sweep of any input; refuses options of both modes together."""
    from ..checks import ParameterError

    defaults = {"figure": None, **getattr(args, "figure_defaults", {})}
    if args.x is None:
        given = [_flag(k) for k in ANY_ONLY if getattr(args, k, None) is not None]
        if given:
            them = "it" if len(given) == 1 else "them"
            raise ParameterError(f"{', '.join(given)}: only for a sweep of any input; give --x NAME with {them}")
        if args.figure is None:
            args.figure = "all"
        return True
    given = [_flag(k) for k in FIGURE_ONLY if k in defaults and getattr(args, k) != defaults[k]]
    if given:
        raise ParameterError(
            f"--x and {', '.join(given)} are two kinds of sweep: --figure 5|6 (and its options) "
            "draws the paper's figures, --x NAME --values LIST sweeps any input; give one"
        )
    return False


def _design_file(args):
    """The fixed values and outputs of ``--design FILE`` (``{}``, ``None`` without one); a file that
    varies an input the sweep neither sweeps nor draws as curves is refused."""
    from ..checks import ParameterError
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


def sweep_arguments(args):
    """The checked arguments of :func:`jaxpd.studies.design_sweep.sweep` from the options:
    ``(x, x_values, curves, curve_values, outputs, fixed)``."""
    from ..checks import ParameterError
    from ..studies.design_sweep import check_sweep

    if args.values is None:
        raise ParameterError(f"--x {args.x} needs --values, the points of the sweep (0.3,0.5,1 or lo:hi:n)")
    x_values = _values_arg(args.values, "values")
    curve_values = None if args.curve_values is None else _values_arg(args.curve_values, "curve-values")
    fixed, file_outputs = _design_file(args)
    outputs = args.output or file_outputs or ("g",)
    return check_sweep(
        args.x,
        x_values,
        args.curves,
        curve_values,
        outputs,
        fixed,
        labels=("--x", "--values", "--curves", "--curve-values", "--output"),
    )


def _summary(s) -> list[str]:
    """One line per output and curve: the mean ± standard error at every point."""
    lines = []
    for o, per in s.lines.items():
        for cv, ln in per.items():
            where = "" if cv is None else f" ({s.curves} = {cv:g})"
            points = ", ".join(f"{x:g}: {m:.4g} ± {e:.2g}" for x, m, e in zip(s.x_values, ln.mean, ln.se))
            lines.append(f"{o} against {s.x}{where}: {points}")
    return lines


def cmd_any_sweep(args) -> int:
    """``jaxpd sweep --x NAME --values LIST``: writes sweep.json and sweep.png in ``--out``."""
    from ..figures.plots import plot_sweep
    from ..io import write_json
    from ..model.scene import scene_cells
    from ..studies.design_sweep import record_sweep, sweep

    settings = _settings(args)
    _integer(args, "seeds", 1)
    _integer(args, "seed-start", 0)
    _integer(args, "chunk-size", 1)
    _layout_check(args)
    x, x_values, curves, curve_values, outputs, fixed = sweep_arguments(args)
    _check_memory(scene_cells(settings), settings, lanes=args.lanes)
    executor = connect(args)
    seeds, out, cache, figures = _sweep_folders(args)
    s = sweep(
        x,
        x_values,
        curves,
        None if curves is None else curve_values,
        outputs,
        seeds,
        settings,
        cache,
        fixed=fixed,
        chunk_size=args.chunk_size,
        lanes=args.lanes,
        progress=True,
        executor=executor,
    )
    record = {
        "size": {**_size_record(settings), "seeds": seeds},
        "settings": {
            "g_inc": settings.g_inc,
            "tol": settings.tol,
            "max_iterations": settings.max_iterations,
            "dtype": settings.dtype,
            "capacity": settings.capacity,
        },
        "cache": str(cache),
        "sweep": record_sweep(s),
    }
    write_json(out / "sweep.json", record)
    picture = plot_sweep(s, figures / "sweep.png")
    n_failed = record["sweep"]["n_failed"]
    print(
        f"{len(x_values)} values of {x} × {len(s.curve_values)} curve(s) × {len(seeds)} seeds on {s.n_cells} "
        f"cells; {s.computed_chunks} of {s.n_chunks} chunks computed, {n_failed} simulations did not converge "
        "(left out of the means)"
    )
    print("\n".join(_summary(s)))
    print(f"wrote {out / 'sweep.json'}, {picture}")
    return 0
