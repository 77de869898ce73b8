"""``jaxpd calibrate``: fit ``α`` to observed population shrinkage ``g`` (one value or a ``g(d)``
curve) through a surrogate of the seed-mean ``g`` (:func:`jaxpd.inference.calibrate.calibrate`),
with ``--posterior`` its posterior; or (``--study-design FILE``, or ``--design FILE``) the posterior
over the names a design file varies given observed outputs ``--observe OUTPUT[@D]=VALUE[:SE] ...``
(:func:`jaxpd.inference.design_posterior.design_posterior`; the output folder gets
``posterior.json``, the marginals ``posterior.png`` and the study's checkpoints, ``study/``).
Every option is checked before any work. ``--design`` is always a design file; the joint model's
point count is ``--design-points``."""

from __future__ import annotations

import sys
from pathlib import Path

from ..checks import ParameterError
from .checks import _check_study_memory, _integer, _layout_check, _out, _read_csv, _scene_d, _study_scene, _study_size
from .cluster import check as check_cluster
from .cluster import cluster_args, connect
from .options import scene_args, settings_args

__all__ = ["HELP", "add_arguments", "cmd_calibrate", "cmd_design_posterior"]

HELP = (
    "fit alpha to observed population shrinkage g (one value or a g(d) curve) "
    "through a surrogate of the seed-mean g, or (--study-design FILE) the "
    "posterior of a design file's inputs given observed outputs"
)


def add_arguments(p) -> None:
    """The options of ``jaxpd calibrate``: the observations, the fixed parameters, the surrogate,
    the posteriors (``--posterior``, ``--joint``, ``--study-design``), the folder, the settings and
    the cluster."""
    from ..model.params import Params

    p.add_argument("--observed-g", type=float, nargs="+", default=None, help="observed g, one per --d")
    p.add_argument(
        "--d",
        type=float,
        nargs="+",
        default=None,
        help="death fraction(s) of the observations (default 0.5; with --scene-dying the scene file's own)",
    )
    p.add_argument("--csv", type=Path, default=None, help="CSV file with columns d,g (replaces --d/--observed-g)")
    p.add_argument(
        "--delta", type=float, default=Params().delta, help=f"horizon factor δ (held fixed; default {Params().delta:g})"
    )
    p.add_argument(
        "--beta",
        type=float,
        default=Params().beta,
        help=f"initial size spread β (held fixed; default {Params().beta:g})",
    )
    p.add_argument("--seeds", type=int, default=64, help="seeds R averaged in the model (default 64)")
    p.add_argument("--grid", type=int, default=15, help="α values simulated for the surrogate (default 15)")
    p.add_argument("--steps", type=int, default=50, help="most optimiser steps (default 50)")
    p.add_argument("--lanes", type=int, default=None, help="worker lanes per device")
    p.add_argument("--posterior", action="store_true", help="also the posterior of α (posterior.json, posterior.png)")
    p.add_argument(
        "--observed-se",
        type=float,
        nargs="+",
        default=None,
        help="measurement standard error of the observed g (one, or one per --d; default none)",
    )
    p.add_argument("--observed-n", type=int, default=1, help="tissues the observed g averages (default 1)")
    p.add_argument("--joint", action="store_true", help="with --posterior: the joint posterior of (δ, α, β)")
    p.add_argument(
        "--design-points",
        type=int,
        default=64,
        metavar="N",
        help="with --joint: simulated (δ, α, β) points of the joint model (default 64)",
    )
    _design_posterior_args(p)
    p.add_argument("--out", type=Path, default=Path("out/calibrate"), help="output folder (default out/calibrate)")
    settings_args(p)
    scene_args(p)
    cluster_args(p)


def _design_posterior_args(p) -> None:
    """The options of the posterior over a design file's names (``--study-design FILE``)."""
    p.add_argument(
        "--design",
        type=Path,
        default=None,
        metavar="FILE",
        help="a design file, as --study-design FILE (a point count is --design-points N)",
    )
    p.add_argument(
        "--study-design",
        type=Path,
        default=None,
        metavar="FILE",
        help="instead, the posterior over the names the design file FILE varies (as 'jaxpd design' "
        "prints it), given --observe, by NUTS on emulators of its training design",
    )
    p.add_argument(
        "--observe",
        nargs="+",
        default=None,
        metavar="OUTPUT[@D]=VALUE[:SE]",
        help="with --study-design: observed outputs, at the design's fixed values or at death fraction "
        "D, e.g. g=-0.21:0.01 anisotropy=1.12:0.02, or a curve g@0.3=-0.1 g@0.5=-0.2 g@0.7=-0.3 "
        "(SE: the measurement's standard error; default none)",
    )
    p.add_argument(
        "--train-N",
        type=int,
        default=16,
        help="with --study-design: simulated base samples, a power of two (default 16)",
    )
    p.add_argument("--chains", type=int, default=4, help="with --study-design: NUTS chains (default 4)")
    p.add_argument(
        "--warmup", type=int, default=500, help="with --study-design: adaptation steps per chain (default 500)"
    )
    p.add_argument("--draws", type=int, default=1000, help="with --study-design: draws per chain (default 1000)")


def _design_option(args) -> None:
    """``--design FILE``: the design posterior, as ``--study-design FILE``; a number there is refused,
    naming ``--design-points`` (the joint model's point count)."""
    if args.design is None:
        return
    try:
        n = int(str(args.design))
    except ValueError:
        n = None
    if n is not None:
        raise ParameterError(
            f"--design {args.design}: --design names a design file; give the joint model's point count "
            f"as --design-points {n}"
        )
    if args.study_design is not None:
        raise ParameterError("--design FILE and --study-design FILE name the same thing; give one")
    args.study_design = args.design


def _calibrate_inputs(args):
    """The observations ``(observed g, d)`` of ``jaxpd calibrate`` and every check of its flags,
    before any simulation."""
    import numpy as np

    from ..inference.calibrate import _observations
    from ..model.params import Params, validate_params

    if args.csv is not None:
        observed, d = _read_csv(args.csv)
    elif args.observed_g is None:
        raise ParameterError("give --observed-g (with --d) or --csv")
    else:
        observed, d = np.asarray(args.observed_g), np.asarray([0.5] if args.d is None else args.d)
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
            check_posterior_args(observed, d, args.observed_se, args.observed_n, args.joint, args.design_points)
        except ParameterError as exc:
            text = str(exc).replace("design", "design-points", 1) if str(exc).startswith("design") else str(exc)
            raise ParameterError(f"--{text}" if text.startswith(("observed-", "design")) else text) from None
    return observed, d


def _fit_record(args, fit, observed, d) -> dict:
    """What ``fit.json`` holds: the fitted α, how it was reached, and the observations it fits."""
    import numpy as np

    return {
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
        "scene": None if args.scene is None else str(args.scene),
        "reachable": fit.reachable,
        "group_alphas": fit.group_alphas,
        "history": fit.history,
        "surrogate_holdout_rmse": fit.surrogate.holdout_rmse if fit.surrogate else None,
    }


def _report_posterior(args, fit) -> None:
    """Write ``posterior.json`` and ``posterior.png`` and print the posterior and its problems."""
    from ..figures.plots import plot_posterior
    from ..io import write_json

    p = fit.posterior
    write_json(args.out / "posterior.json", {**p.record(), "alpha_point_estimate": fit.alpha})
    plot_posterior(p, args.out / "posterior.png", implied={"alpha": fit.alpha})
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


def _begin(args, settings, scene=None):
    """After every check and before any simulation: the memory the run needs on the packing or on
    ``scene`` (refused when the machine lacks it), the cluster client (``None`` locally) and the
    output folder, made."""
    _check_study_memory(settings, scene, lanes=args.lanes)
    executor = connect(args)
    _out(args.out)
    return executor


def cmd_calibrate(args) -> int:
    check_cluster(args)
    _design_option(args)
    if getattr(args, "study_design", None) is not None or getattr(args, "observe", None) is not None:
        return cmd_design_posterior(args)
    from ..figures.plots import plot_calibration
    from ..inference.calibrate import AlphaFit, PosteriorRequest, calibrate
    from ..io import write_json
    from ..studies.runner import RunOptions

    settings, scene = _study_scene(args)
    args.d = args.d if scene is None or not scene.keep_dying else [_scene_d(scene, args.d, args.d)]
    observed, d = _calibrate_inputs(args)
    executor = _begin(args, settings, scene)
    print(
        f"calibrating α to {len(observed)} observation(s) with {args.seeds} seeds × {args.grid} α values "
        f"of {_study_size(settings, scene)} (surrogate)"
    )
    request = (
        PosteriorRequest(args.observed_se, args.observed_n, args.joint, args.design_points) if args.posterior else None
    )
    fit = calibrate(
        observed,
        d,
        delta=args.delta,
        beta=args.beta,
        seeds=args.seeds,
        settings=settings,
        fit=AlphaFit(method="surrogate", grid=args.grid, steps=args.steps),
        posterior=request,
        options=RunOptions(lanes=args.lanes, progress=False, executor=executor),
        scene=scene,
    )
    write_json(args.out / "fit.json", _fit_record(args, fit, observed, d))
    plot_calibration(fit, observed, d, args.out / "fit.png")
    if fit.posterior is not None:
        _report_posterior(args, fit)
    print(f"alpha = {fit.alpha:.4f} ± {fit.alpha_std:.4f} after {fit.steps} steps (loss {fit.loss:.2e}): {fit.message}")
    print(f"wrote {args.out / 'fit.json'} and {args.out / 'fit.png'}")
    if not fit.converged:
        print(f"jaxpd calibrate: error: the fit did not converge, alpha is undefined: {fit.message}", file=sys.stderr)
        return 3
    return 0


_OTHER = (("observed_g", "--observed-g"), ("csv", "--csv"), ("posterior", "--posterior"), ("joint", "--joint"))


def _parse_observe(items) -> list:
    """``OUTPUT[@D]=VALUE[:SE]`` per item → ``[(output or (output, d), value[, se])]`` (a malformed
    item refused, naming ``--observe``)."""
    out = []
    for item in items:
        key, eq, rest = item.partition("=")
        name, at, d = key.partition("@")
        value, colon, se = rest.partition(":")
        try:
            numbers = [float(value)] + ([float(se)] if colon else [])
            key = (name, float(d)) if at else name
        except ValueError:
            numbers = None
        if not eq or not name or numbers is None:
            raise ParameterError(
                f"--observe {item!r}: give OUTPUT=VALUE or OUTPUT=VALUE:SE, at a death fraction "
                "OUTPUT@D=VALUE[:SE], e.g. g=-0.21:0.01 or g@0.3=-0.1"
            )
        out.append((key, *numbers))
    return out


def cmd_design_posterior(args) -> int:
    from ..figures.marginals import plot_marginals
    from ..inference.design_posterior import check_design_posterior, design_posterior
    from ..inference.emulator import Training
    from ..inference.observations import check_observations
    from ..inference.sampling import Sampler
    from ..io import write_json
    from ..studies.design_file import load_design
    from ..studies.runner import RunOptions

    if args.study_design is None:
        raise ParameterError("--observe needs --study-design FILE (the design whose names the posterior is over)")
    given = [flag for attr, flag in _OTHER if getattr(args, attr)]
    if given:
        raise ParameterError(f"--study-design takes its observations from --observe; leave out {', '.join(given)}")
    if not args.observe:
        raise ParameterError("--study-design needs --observe OUTPUT=VALUE[:SE] (one or more)")
    if args.d is not None:
        raise ParameterError(
            "--d: with --study-design each observation carries its death fraction (--observe "
            "OUTPUT@D=VALUE), or fix d in the design file's [fixed] table"
        )
    observations = _parse_observe(args.observe)
    design = load_design(args.study_design)
    settings, scene = _study_scene(args)
    _scene_d(scene, None, None, design)  # a kept dying set and a design that sets d: refused, naming --scene-dying
    sampler = dict(
        training=Training(train_N=args.train_N),
        sampler=Sampler(n_chains=args.chains, n_warmup=args.warmup, n_samples=args.draws),
    )
    try:
        observations = check_observations(observations, args.observed_n)
        check_design_posterior(design, observations, args.seeds, settings, args.out, **sampler, scene=scene)
    except ParameterError as exc:
        text = str(exc)
        for api, flag in (
            ("n_chains", "--chains"),
            ("n_warmup", "--warmup"),
            ("n_samples", "--draws"),
            ("train_N", "--train-N"),
            ("observed-n", "--observed-n"),
            ("seeds", "--seeds"),
            ("observations", "--observe"),
        ):
            if text.startswith(api):
                text = flag + text[len(api) :]
                break
        raise ParameterError(text) from None
    executor = _begin(args, settings, scene)
    print(
        f"posterior over {', '.join(design.names)} given "
        f"{', '.join(o if d is None else f'{o}@{d:g}' for o, d in observations.keys())}: "
        f"{args.train_N} base samples × {args.seeds} seeds of {_study_size(settings, scene)}, then NUTS"
    )
    post = design_posterior(
        design,
        observations,
        args.seeds,
        settings,
        args.out,
        options=RunOptions(lanes=args.lanes, progress=True, executor=executor),
        **sampler,
        scene=scene,
    )
    write_json(args.out / "posterior.json", post.record())
    plot_marginals(post, args.out / "posterior.png")
    for n in post.names:
        lo, hi = post.ci90[n]
        print(
            f"{n} = {post.median[n]:.4g} (median), 90% [{lo:.4g}, {hi:.4g}], sd/prior sd "
            f"{post.sd[n] / post.prior_sd[n]:.2f}, R-hat {post.diagnostics['r_hat'][n]:.3f}, "
            f"ESS {post.diagnostics['ess'][n]:.0f}"
        )
    print(f"wrote {args.out / 'posterior.json'} and {args.out / 'posterior.png'}")
    for problem in post.problems:
        print(f"jaxpd calibrate: warning: {problem}", file=sys.stderr)
    return 0
