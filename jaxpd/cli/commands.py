"""The commands of ``jaxpd`` (:mod:`jaxpd.cli` parses the arguments): each checks every argument
before any work, raising :class:`jaxpd.ParameterError` with one line naming it, then calls the
API, writes its files and prints. Returns the exit code (0 done, 3 the result is undefined)."""

from __future__ import annotations

import sys
import time

from .checks import (
    _check_memory,
    _finite,
    _integer,
    _layout_check,
    _out,
    _read_csv,
    _scene_size,
    _settings,
    _size_record,
    _sweep_folders,
    _values_arg,
)
from .cluster import check as check_cluster
from .cluster import connect
from .sobol import cmd_sobol

__all__ = ["COMMANDS", "cmd_simulate", "cmd_sobol", "cmd_sweep", "cmd_animate", "cmd_calibrate", "cmd_design"]


def cmd_simulate(args) -> int:
    import numpy as np

    from ..checks import ParameterError
    from ..io import write_json
    from ..model.params import Params, validate_params
    from ..model.scene import draw_noise, load_scene, scene_cells
    from ..model.status import Status
    from ..solve.driver import simulate

    if args.scene is not None:
        if args.packing != "hex":
            raise ParameterError("--scene gives the positions itself; leave out --packing with it")
        if args.shells is not None:
            raise ParameterError("--scene gives the positions itself; leave out --shells with it")
        positions, noise = load_scene(args.scene)
        settings = _settings(args, positions.shape[-1])
    else:
        settings = _settings(args)
    params = validate_params(Params(args.delta, args.alpha, args.beta))
    if args.scene is not None:
        d = float(np.mean(noise.dying))
    else:
        _check_memory(scene_cells(settings), settings)
        positions, d = None, args.d
        noise = draw_noise(args.seed, scene_cells(settings), d, settings.packing, settings.material.r0)
    n_cells = len(noise.omega)
    if positions is not None:
        _check_memory(n_cells, settings, positions, what=f"scene file {args.scene}")
    _out(args.out)
    t0 = time.perf_counter()
    result = simulate(params, noise, settings, positions)
    g = float(result.g)
    seconds = time.perf_counter() - t0
    status = Status.of(result.status)
    out = args.out
    record = {
        "g": g,
        "status": status.name.lower(),
        "message": status.message,
        "params": {"delta": args.delta, "alpha": args.alpha, "beta": args.beta, "d": d},
        "seed": None if args.scene else args.seed,
        "scene": str(args.scene)
        if args.scene
        else (
            f"hexagonal lattice, rings={settings.rings}"
            if settings.packing == "hex"
            else f"{settings.packing} packing, {_scene_size(settings)}"
        ),
        "dimension": int(np.shape(result.positions)[-1]),
        "n_cells": n_cells,
        "n_dying": int(np.sum(noise.dying)),
        "n_survivors": int(np.sum(result.alive)),
        "load_steps": int(result.load_steps),
        "relaxations": int(result.relaxations),
        "dr_iterations": int(result.dr_iterations),
        "residual": float(result.residual),
        "F": np.asarray(result.F),
        "J": float(result.J),
        "max_neighbours": int(result.max_neighbours),
        "settings": {
            "g_inc": settings.g_inc,
            "tol": settings.tol,
            "max_iterations": settings.max_iterations,
            "dtype": settings.dtype,
            "capacity": settings.capacity,
        },
        "seconds": seconds,
    }
    write_json(out / "result.json", record)
    from ..figures.plots import plot_population

    plot_population(
        result, noise.dying, out / "population.png", title=f"δ={args.delta}, α={args.alpha}, β={args.beta}, d={d:.2f}"
    )
    g_text = f"{g:.6f}" if np.isfinite(g) else "undefined (NaN)"
    print(f"g = {g_text}   status: {status.name.lower()} ({status.message})")
    print(
        f"{n_cells} cells, {record['n_survivors']} survivors, {record['load_steps']} load steps, "
        f"{record['dr_iterations']} relaxation iterations, {seconds:.2f} s"
    )
    print(f"wrote {out / 'result.json'} and {out / 'population.png'}")
    return 0 if status.ok else 3


def cmd_sweep(args) -> int:
    from .design_sweep import cmd_any_sweep, figure_mode

    check_cluster(args)
    if not figure_mode(args):
        return cmd_any_sweep(args)
    import numpy as np

    from ..checks import ParameterError, check_fraction
    from ..figures.plots import plot_fig5, plot_fig6
    from ..inference.surrogate import fit_surrogate
    from ..io import write_json
    from ..model.params import Params, validate_params
    from ..model.scene import scene_cells
    from ..studies import sweeps

    settings = _settings(args)
    _integer(args, "seeds", 1)
    _integer(args, "seed-start", 0)
    _integer(args, "chunk-size", 1)
    _layout_check(args)
    if not 0.0 < args.holdout < 1.0:
        raise ParameterError(f"--holdout must lie in (0, 1), got {args.holdout}")
    # every list and every point is checked before the first simulation
    alphas, deltas, betas = (_values_arg(getattr(args, n), n) for n in ("alphas", "deltas", "betas"))
    ds, fig6_alphas = _values_arg(args.ds, "ds"), _values_arg(args.fig6_alphas, "fig6-alphas")
    for name, values in (
        ("alphas", alphas),
        ("deltas", deltas),
        ("betas", betas),
        ("ds", ds),
        ("fig6-alphas", fig6_alphas),
    ):
        if not values or not all(np.isfinite(values)):
            raise ParameterError(f"--{name} must list finite numbers, got {getattr(args, name.replace('-', '_'))!r}")
    for name in ("delta-fixed", "beta-fixed", "fig6-delta", "fig6-beta"):
        _finite(args, name)

    def check(names, what):
        try:
            what()
        except ParameterError as exc:
            raise ParameterError(f"{names}: {exc}") from None

    if args.figure in ("5", "all"):
        rows = np.asarray(
            [(dl, a, args.beta_fixed) for dl in deltas for a in alphas]
            + [(args.delta_fixed, a, b) for b in betas for a in alphas]
        )
        check(
            "--alphas, --deltas, --betas, --delta-fixed, --beta-fixed",
            lambda: validate_params(Params(rows[:, 0], rows[:, 1], rows[:, 2])),
        )
    if args.figure in ("6", "all"):
        check("--ds", lambda: [check_fraction(d) for d in ds])
        check(
            "--fig6-alphas, --fig6-delta, --fig6-beta",
            lambda: validate_params(
                Params(
                    np.full(len(fig6_alphas), args.fig6_delta),
                    np.asarray(fig6_alphas),
                    np.full(len(fig6_alphas), args.fig6_beta),
                )
            ),
        )
    _check_memory(scene_cells(settings), settings, lanes=args.lanes)
    executor = connect(args)
    seeds, out, cache, figures = _sweep_folders(args)
    common = dict(chunk_size=args.chunk_size, lanes=args.lanes, progress=True, executor=executor)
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
    }
    written = []
    if args.figure in ("5", "all"):
        s5 = sweeps.sweep_alpha(
            alphas,
            deltas,
            betas,
            seeds,
            settings,
            cache,
            delta_fixed=args.delta_fixed,
            beta_fixed=args.beta_fixed,
            **common,
        )
        record["fig5"] = sweeps.record_alpha(s5)
        written.append(plot_fig5(s5, figures / "sweep_fig5.png"))
        print(
            f"Fig. 5: {len(s5.alphas)} alphas × ({len(s5.delta_curves)} deltas + {len(s5.beta_curves)} betas) × "
            f"{len(seeds)} seeds on {s5.n_cells} cells; {s5.computed_chunks} of {s5.n_chunks} chunks computed, "
            f"{record['fig5']['n_failed']} simulations did not converge (left out of the means)"
        )
    if args.figure in ("6", "all"):
        s6 = sweeps.sweep_death(
            ds, fig6_alphas, seeds, settings, cache, delta=args.fig6_delta, beta=args.fig6_beta, **common
        )
        try:
            sur = fit_surrogate(s6, kind="rbf", holdout=args.holdout)
        except ValueError as exc:
            print(f"surrogate skipped: {exc}")
            sur = None
        record["fig6"] = sweeps.record_death(s6, sur)
        written.append(plot_fig6(s6, sur, figures / "sweep_fig6.png"))
        below = record["fig6"]["below_A2"]
        print(
            f"Fig. 6: {len(s6.ds)} d × {len(s6.alphas)} alphas × {len(seeds)} seeds on {s6.n_cells} cells; "
            f"{s6.computed_chunks} of {s6.n_chunks} chunks computed, {record['fig6']['n_failed']} did not converge"
        )
        if sur is not None:
            e = sur.fit_error
            print(
                f"surrogate: held-out RMSE {e['holdout_rmse']:.4f} (max {e['holdout_max_abs']:.4f}) on "
                f"{e['n_test']} points; smoothing {sur.smoothing:g}"
            )
        print(
            f"{len(below)} points with the seed mean below A2"
            + (
                ": " + ", ".join(f"α={b['alpha']:g} d={b['d']:.3f} (by {b['margin']:.3f})" for b in below)
                if below
                else ""
            )
        )
    write_json(out / "sweep.json", record)
    print("wrote " + ", ".join(str(p) for p in [out / "sweep.json", *written]))
    return 0


def cmd_animate(args) -> int:
    import numpy as np

    from ..checks import ParameterError
    from ..figures.animation import animate
    from ..io import write_json
    from ..model.params import Params, validate_params
    from ..model.scene import draw_noise, scene_cells
    from ..model.status import Status

    settings = _settings(args)
    validate_params(Params(args.delta, args.alpha, args.beta))
    _integer(args, "frames", 2)
    _integer(args, "frame-every", 1)
    if not (_finite(args, "fps") > 0):
        raise ParameterError(f"--fps must be > 0, got {args.fps}")
    if args.still is not None and not -args.frames <= args.still < args.frames:
        raise ParameterError(
            f"--still must index one of the at most {args.frames} GIF frames "
            f"(-{args.frames} … {args.frames - 1}), got {args.still}"
        )
    _check_memory(scene_cells(settings), settings, workers=1)
    noise = draw_noise(args.seed, scene_cells(settings), args.d, settings.packing, settings.material.r0)
    figures = _out(args.figures, "figures") if args.figures else args.out
    _out(args.out)
    a = animate(
        Params(args.delta, args.alpha, args.beta),
        noise,
        settings,
        figures,
        n_frames=args.frames,
        fps=args.fps,
        frame_every=args.frame_every,
        still=args.still,
    )
    status = Status.of(a.result.status)
    g = float(a.result.g)
    write_json(
        args.out / "animation.json",
        {
            "g": g,
            "status": status.name.lower(),
            "params": {"delta": args.delta, "alpha": args.alpha, "beta": args.beta, "d": args.d},
            "seed": args.seed,
            "rings": settings.rings,
            "n_cells": len(noise.omega),
            "n_frames": a.n_frames,
            "frame_load_steps": a.load_steps,
            "load_steps": int(a.result.load_steps),
            "files": [str(a.gif), str(a.snapshot), str(a.frame)],
        },
    )
    g_text = f"{g:.6f}" if np.isfinite(g) else "undefined (NaN)"
    print(
        f"g = {g_text}   status: {status.name.lower()};  {a.n_frames} frames over {int(a.result.load_steps)} load steps"
    )
    print(f"wrote {a.gif}, {a.snapshot}, {a.frame}, {args.out / 'animation.json'}")
    return 0 if status.ok else 3


def cmd_calibrate(args) -> int:
    from pathlib import Path

    from ..checks import ParameterError

    check_cluster(args)
    if isinstance(args.design, Path):  # --design FILE: the design posterior, as --study-design FILE
        if args.study_design is not None:
            raise ParameterError("--design FILE and --study-design FILE name the same thing; give one")
        args.study_design, args.design = args.design, 64
    if getattr(args, "study_design", None) is not None or getattr(args, "observe", None) is not None:
        from .design_posterior import cmd_design_posterior

        return cmd_design_posterior(args)
    import numpy as np

    from ..figures.plots import plot_calibration
    from ..inference.calibrate import AlphaFit, PosteriorRequest, _observations, calibrate
    from ..io import write_json
    from ..model.params import Params, validate_params
    from ..model.scene import scene_cells

    settings = _settings(args)
    if args.csv is not None:
        observed, d = _read_csv(args.csv)
    elif args.observed_g is None:
        raise ParameterError("give --observed-g (with --d) or --csv")
    else:
        observed, d = np.asarray(args.observed_g), np.asarray(args.d)
    observed, d = _observations(observed, d)
    _integer(args, "seeds", 2)
    _integer(args, "steps", 1)
    _integer(args, "grid", 6)  # the surrogate's degree 4 in alpha needs 6 values (one held out to test)
    _layout_check(args)
    validate_params(Params(args.delta, 0.5, args.beta))
    if args.joint and not args.posterior:
        raise ParameterError("--joint needs --posterior")
    if args.posterior:
        from ..inference.observations import check_posterior_args

        try:
            check_posterior_args(observed, d, args.observed_se, args.observed_n, args.joint, args.design)
        except ParameterError as exc:
            raise ParameterError(f"--{exc}" if str(exc).startswith(("observed-", "design")) else str(exc)) from None
    _check_memory(scene_cells(settings), settings, lanes=args.lanes)
    executor = connect(args)
    _out(args.out)
    print(
        f"calibrating α to {len(observed)} observation(s) with {args.seeds} seeds × {args.grid} α values "
        f"of {_scene_size(settings)} (surrogate)"
    )
    request = PosteriorRequest(args.observed_se, args.observed_n, args.joint, args.design) if args.posterior else None
    fit = calibrate(
        observed,
        d,
        delta=args.delta,
        beta=args.beta,
        seeds=args.seeds,
        settings=settings,
        fit=AlphaFit(method="surrogate", grid=args.grid, steps=args.steps),
        posterior=request,
        lanes=args.lanes,
        executor=executor,
    )
    record = {
        "alpha": fit.alpha,
        "alpha_std": fit.alpha_std,
        "steps": fit.steps,
        "loss": fit.loss,
        "method": fit.method,
        "converged": fit.converged,
        "message": fit.message,
        "delta": args.delta,
        "beta": args.beta,
        "observed": {"d": np.asarray(d), "g": np.asarray(observed)},
        "seeds": args.seeds,
        "reachable": fit.reachable,
        "group_alphas": fit.group_alphas,
        "history": fit.history,
        "surrogate_holdout_rmse": fit.surrogate.holdout_rmse if fit.surrogate else None,
    }
    write_json(args.out / "fit.json", record)
    plot_calibration(fit, observed, d, args.out / "fit.png")
    if fit.posterior is not None:
        from ..figures.plots import plot_posterior

        write_json(args.out / "posterior.json", {**fit.posterior.record(), "alpha_point_estimate": fit.alpha})
        plot_posterior(fit.posterior, args.out / "posterior.png", implied={"alpha": fit.alpha})
        p = fit.posterior
        print(
            "posterior: "
            + "; ".join(
                f"{n} = {p.median[n]:.4f}, 90% [{p.ci90[n][0]:.4f}, {p.ci90[n][1]:.4f}], "
                f"sd/prior sd {p.sd[n] / p.prior_sd[n]:.2f}"
                for n in p.names
            )
        )
        print(f"wrote {args.out / 'posterior.json'} and {args.out / 'posterior.png'}")
        for warning in p.problems:
            print(f"jaxpd calibrate: warning: {warning}", file=sys.stderr)
    print(f"alpha = {fit.alpha:.4f} ± {fit.alpha_std:.4f} after {fit.steps} steps (loss {fit.loss:.2e}): {fit.message}")
    print(f"wrote {args.out / 'fit.json'} and {args.out / 'fit.png'}")
    if not fit.converged:
        print(f"jaxpd calibrate: error: the fit did not converge, alpha is undefined: {fit.message}", file=sys.stderr)
        return 3
    return 0


def cmd_design(args) -> int:
    """``jaxpd design``: print the default design file, or (``--check FILE``) a design as read."""
    from ..studies.design import TABLE1
    from ..studies.design_file import load_design

    design = TABLE1 if args.check is None else load_design(args.check)
    sys.stdout.write(design.to_toml())
    return 0


COMMANDS = {
    "simulate": cmd_simulate,
    "sobol": cmd_sobol,
    "sweep": cmd_sweep,
    "animate": cmd_animate,
    "calibrate": cmd_calibrate,
    "design": cmd_design,
}
