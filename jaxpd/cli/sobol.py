"""``jaxpd sobol``: the fixed study (:func:`jaxpd.studies.sobol_study.run_sobol_study`), the
adaptive one (:func:`jaxpd.studies.adaptive.run_adaptive_study`) and the emulated one
(:func:`jaxpd.inference.emulated_sobol.run_emulated_sobol`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..checks import is_power_of_two
from .checks import _check_study_memory, _counts, _design, _out, _scene_d, _settings, _study_scene, _study_size
from .cluster import check as check_cluster
from .cluster import chunk_threads, cluster_args, connect
from .options import layout_args, scene_args, settings_args

if TYPE_CHECKING:  # the runner imports JAX: the parser is built without it, so `jaxpd --help` is quick
    from ..studies.runner import RunOptions

__all__ = ["HELP", "add_arguments", "cmd_sobol"]

HELP = "the stochastic Sobol study (Method 2 and Method 1) of the paper's design, or of your own (--design FILE)"


def add_arguments(p) -> None:
    """The options of ``jaxpd sobol``: the design and its size, the adaptive and emulated modes,
    the chunks and layout, the folder, the settings and the cluster."""
    from ..studies.chunks import CHUNK

    p.add_argument(
        "--N",
        type=int,
        default=None,
        help="Saltelli base samples, a power of two (C = N (D + 2), 6 N for "
        "Table 1; default 64, adaptive: the start, default 16)",
    )
    p.add_argument(
        "--R",
        type=int,
        default=None,
        help="seeds (repeated stochastic runs; default 8, adaptive: the start, default 2)",
    )
    p.add_argument(
        "--target-ci",
        default=None,
        help="adaptive: grow N and R until every targeted index has a 95%% "
        "interval half-width <= this (needs --budget)",
    )
    p.add_argument("--budget", default=None, help="adaptive: the most simulations the design may hold")
    p.add_argument(
        "--targets",
        nargs="+",
        default=None,
        metavar="METHOD.KEY",
        help="adaptive: the indices the target covers (default all: method1.S1 method1.ST method2.S1 method2.ST)",
    )
    p.add_argument(
        "--d",
        type=float,
        default=None,
        help="fraction of dying cells (default 0.5, the paper's; a design file may fix or vary it instead)",
    )
    p.add_argument(
        "--design",
        type=Path,
        default=None,
        metavar="FILE",
        help="the study design, a TOML file (inputs varied and their ranges, inputs fixed, outputs; "
        "'jaxpd design' prints the default, Table 1)",
    )
    p.add_argument("--sample-seed", type=int, default=0, help="seed of the Sobol sequence scrambling (default 0)")
    p.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        help=f"simulations per checkpoint chunk (default {CHUNK}; a resumed study keeps its own)",
    )
    p.add_argument("--repair", action="store_true", help="recompute damaged checkpoints instead of refusing them")
    layout_args(p)
    p.add_argument(
        "--emulator",
        action="store_true",
        help="emulated indices: simulate only the Saltelli design of --train-N base points x R seeds, "
        "fit Gaussian-process emulators (per seed and of the seed mean), analyse them on a "
        "design of --N-eval base points, with DGSM",
    )
    p.add_argument(
        "--train-N", type=int, default=16, help="--emulator: simulated base samples, a power of two (default 16)"
    )
    p.add_argument(
        "--N-eval", type=int, default=4096, help="--emulator: emulated base samples, a power of two (default 4096)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (resumes if rerun; default out/sobol, with --emulator out/sobol_emulated, "
        "adaptive out/sobol_adaptive)",
    )
    settings_args(p)
    scene_args(p)
    cluster_args(p, workers=False)


def cmd_sobol(args) -> int:
    """Check every option once, before any work (the design, ``d`` and the settings where they
    are made), then run the study the options ask for and report it."""
    from ..checks import ParameterError

    check_cluster(args)
    adaptive = args.target_ci is not None or args.budget is not None or args.targets is not None
    if adaptive and args.emulator:
        raise ParameterError("--emulator and --target-ci/--budget are two kinds of study; choose one")
    if adaptive and args.scene is not None:
        raise ParameterError(
            "--scene runs the fixed and the emulated study; the adaptive one (--target-ci) runs on a packing"
        )
    given = args.d
    design, args.d = _design(args)  # refused here, before any folder is made
    if args.out is None:
        args.out = Path("out/sobol_adaptive" if adaptive else "out/sobol_emulated" if args.emulator else "out/sobol")
    if adaptive:
        return _cmd_adaptive_sobol(args, design)
    args.N, args.R = 64 if args.N is None else args.N, 8 if args.R is None else args.R
    settings, scene = _study_scene(args)
    args.d = _scene_d(scene, given, args.d, design)
    _counts(args, R=1, sample_seed=0)  # the run knobs are checked by RunOptions, as it is made
    if args.emulator:
        for name in ("train-N", "N-eval"):
            value = getattr(args, name.replace("-", "_"))
            if not is_power_of_two(value, 2):
                raise ParameterError(f"--{name} must be a power of two >= 2 (Sobol balance), got {value}")
        args.N = args.train_N
    n_samples = design.n_samples(args.N)  # refuses an N that is no power of two
    _check_study_memory(settings, scene, workers=args.workers, lanes=args.lanes)
    _chunk_size_check(args)
    options = _on_cluster(_run_options(args), args)
    _out(args.out)
    if args.emulator:
        return _sobol_emulated(args, (settings, scene), n_samples, design, options)
    return _sobol_fixed(args, (settings, scene), n_samples, design, options)


def _chunk_size_check(args) -> None:
    """``--chunk-size``: given, else the begun study's own, else the default; a resume keeps its own."""
    from ..checks import ParameterError
    from ..studies.runner import CHUNK, stored_chunk_size

    stored = stored_chunk_size(args.out / "study")  # read once: the default and the resume check
    if args.chunk_size is None:
        args.chunk_size = stored or CHUNK
    if stored is not None and stored != args.chunk_size:
        raise ParameterError(
            f"--chunk-size {args.chunk_size}: the study in {args.out} was begun with chunk size "
            f"{stored}; leave --chunk-size out to resume it, or use a new --out"
        )


def _sobol_fixed(args, scene, n_samples, design, options: RunOptions) -> int:
    """``jaxpd sobol``: :func:`jaxpd.studies.sobol_study.run_sobol_study` of the design on ``scene``
    (the settings and the scene file, ``None`` for the packing), its tables printed."""
    from ..studies import sobol, sobol_study

    (settings, scene), run = scene, dict(sample_seed=args.sample_seed, options=options, design=design)
    print(
        f"Sobol study{_over(design)}: N = {args.N} (C = {n_samples} samples) × R = {args.R} seeds = "
        f"{n_samples * args.R} simulations of {_study_size(settings, scene)}; checkpoints in {args.out}"
    )
    study = sobol_study.run_sobol_study(args.N, args.R, args.d, settings, args.out, **run, scene=scene)
    n_failed = study.record["n_failed"]
    by_status = ", ".join(f"{k} {v}" for k, v in study.record["failed_by_status"].items() if v)
    failed_text = f"{n_failed} of {study.g.size} simulations did not converge" + (
        f" ({by_status})" if by_status else ""
    )
    if not study.ok:
        print(
            f"{failed_text}; wrote {args.out / 'indices.json'} and {args.out / 'g.npz'} (g and status of every "
            "simulation)"
        )
        print(f"jaxpd sobol: error: the Sobol indices are undefined: {'; '.join(study.undefined)}", file=sys.stderr)
        return 3
    for output, analysis in study.analyses.items():
        if len(study.analyses) > 1:
            print(f"\noutput {output}:")
        if "constant" in analysis:
            print(_constant_line(output, analysis))
        else:
            print(sobol.table(analysis["method1"], analysis["method2"], design.columns, _paper(design, output)))
    print(f"{failed_text} (left out, not averaged in)")
    _print_warnings(study.warnings)
    if study.convergence_skipped is not None:
        print(f"skipped {args.out / 'convergence.png'}: {study.convergence_skipped}")
    print("wrote " + ", ".join(str(f) for f in study.files))
    return 0


def _paper(design, output: str) -> bool:
    """Whether the paper's columns belong beside a table: its Table B.1 is of g under Table 1's design only."""
    from ..studies.design import TABLE1

    return output == "g" and design.key() == TABLE1.key()


def _print_warnings(warnings) -> None:
    """Each warning of an analysis on its own line, the hint last."""
    from ..studies.index_warnings import warning_lines

    for line in warning_lines(warnings):
        print(line)


def _over(design) -> str:
    """What the study varies and analyses, for its first line."""
    return f" over {', '.join(design.names)} ({', '.join(design.outputs)})"


def _run_options(args) -> RunOptions:
    """The run knobs of the flags in one object, which checks them once, as it is made; a refusal
    names the flag (``--workers``, not ``workers``). The executor is added by :func:`_on_cluster`,
    once every option has passed."""
    from ..checks import ParameterError
    from ..studies.runner import RunOptions

    try:
        return RunOptions(
            chunk_size=args.chunk_size, lanes=args.lanes, layout=args.layout, workers=args.workers, repair=args.repair
        )
    except ParameterError:
        _counts(args, chunk_size=1, lanes=1, workers=1)  # the same refusal, worded with the flags
        raise


def _on_cluster(options: RunOptions, args) -> RunOptions:
    """``options`` as they are on this machine; where the flags name a cluster, with its client
    (connected here) and the host threads it leaves to each worker (:func:`jaxpd.cli.cluster.chunk_threads`)."""
    import dataclasses

    client = connect(args)
    return options if client is None else dataclasses.replace(options, workers=chunk_threads(args), executor=client)


def _constant_line(output: str, entry: dict) -> str:
    return (
        f"{output} = {entry['constant']:.6g} for every simulation (spread {entry['spread']:.2g}): it does not vary "
        "over the design, so it has no indices"
    )


def _cmd_adaptive_sobol(args, design) -> int:
    """``jaxpd sobol --target-ci H --budget SIMS``: :func:`jaxpd.studies.adaptive.run_adaptive_study` of the design."""
    from ..checks import ParameterError
    from ..studies import adaptive as ad
    from ..studies.sobol import table

    for name in ("target-ci", "budget"):
        if getattr(args, name.replace("-", "_")) is None:
            raise ParameterError(f"--{name} is missing: the adaptive study needs both --target-ci and --budget")
    N0, R0 = 16 if args.N is None else args.N, 2 if args.R is None else args.R
    targets = ad.TARGETS if args.targets is None else tuple(args.targets)
    settings = _settings(args)
    goal = ad.check_settings(args.target_ci, args.budget, N0, R0, targets, cli=True, design=design)
    H, budget, targets = goal.target_ci, goal.budget, goal.targets
    _counts(args, sample_seed=0)  # d was checked with the design, the run knobs are by RunOptions
    options = _run_options(args)
    _check_study_memory(settings, workers=args.workers, lanes=args.lanes)
    options = _on_cluster(options, args)
    _out(args.out)
    print(
        f"adaptive Sobol study{_over(design)}: half-widths <= {H:g} for {', '.join(targets)} within {budget} "
        f"simulations of {_study_size(settings)}, from N = {N0}, R = {R0}; cached in {args.out / 'blocks'}"
    )
    study = ad.run_adaptive_study(
        goal,  # checked above, with its start and targets: not again
        budget,
        args.d,
        settings,
        args.out,
        sample_seed=args.sample_seed,
        options=options,
        design=design,
    )
    rec, last = study.record, study.record["steps"][-1]
    if last["undefined"]:
        print(f"jaxpd sobol: error: the Sobol indices are undefined: {last['undefined']}", file=sys.stderr)
        return 3
    for output, entry in last["outputs"].items():
        if len(last["outputs"]) > 1:
            print(f"\noutput {output}:")
        if "constant" in entry:
            print(_constant_line(output, entry))
            continue
        m1, m2 = (
            {**entry["indices"][m], **{k + "_conf": v for k, v in entry["half_widths"][m].items()}}
            for m in ("method1", "method2")
        )
        print(table(m1, m2, design.columns, _paper(design, output)))
    _print_warnings(rec.get("warnings", ()))
    print(
        "first-order indices: the minimum-variance mix of SALib's and Janon's estimators "
        "(jaxpd.studies.sobol.first_order_combined); totals: SALib's"
    )
    reached = "target reached" if study.reached else "budget reached (the next doubling would exceed --budget)"
    pred = rec.get("predicted")
    print(
        f"{reached}: N = {rec['N']}, R = {rec['R']}, {rec['simulations']} simulations, "
        f"{rec['compute_seconds']:.0f} s of simulation; "
        + (
            f"the rule predicts the target at N = {pred['N']}, R = {pred['R']} ({pred['simulations']} simulations)"
            if pred
            else "no output varies over the design, so nothing was targeted"
        )
    )
    print(f"wrote {study.files[0]} and {study.files[1]}")
    return 0


def _sobol_emulated(args, scene, n_samples, design, options: RunOptions) -> int:
    """``jaxpd sobol --emulator``: :func:`jaxpd.inference.emulated_sobol.run_emulated_sobol` on
    ``scene`` (the settings and the scene file, ``None`` for the packing), its tables printed."""
    from ..checks import ParameterError
    from ..inference import emulated_sobol as es
    from ..studies import sobol

    settings, scene = scene
    print(
        f"Emulated Sobol study: train N = {args.N} (C = {n_samples}) × R = {args.R} = {n_samples * args.R} "
        f"simulations of {_study_size(settings, scene)}, emulated on N = {args.N_eval}; checkpoints in {args.out}"
    )
    try:
        rec = es.run_emulated_sobol(
            args.N,
            args.R,
            args.d,
            settings,
            args.out,
            sample_seed=args.sample_seed,
            N_eval=args.N_eval,
            options=options,
            design=design,
            scene=scene,
        )
    except ParameterError as exc:  # every argument was checked: the simulations do not support an emulator
        print(f"jaxpd sobol: error: the emulated indices are undefined: {exc}", file=sys.stderr)
        return 3
    per_output = rec.get("outputs", {design.outputs[0]: rec})
    for output, r in per_output.items():
        if len(per_output) > 1:
            print(f"\noutput {output}:")
        if "constant" in r:
            print(_constant_line(output, r))
            continue
        print(sobol.table(r["method1"], r["method2"], design.columns, _paper(design, output)))
        rem, smooth = r["seed_remainder"], r["method1_smooth"]["ST"]
        print(
            f"Method 1 is that of the mean of these {rem['R']} seeds: its remainder (the seed-mean GP's noise) is "
            f"{rem['share']:.3f} of the variance; without it (R → ∞) T = "
            + ", ".join(f"{sobol.SYMBOLS.get(n, n)} {t:.3f}" for n, t in smooth.items())
        )
        share = r["unexplained_share"]
        for method, u in (("method1", share["method1"]), ("method2", share["method2"])):
            print(
                f"Method {method[-1]} intervals with what the emulator cannot see (the jumps between equilibria, "
                f"{u:.2f} of the variance by leave-one-block-out):"
            )
            for key, letter in (("S1", "S"), ("ST", "T")):
                print(
                    "  "
                    + ", ".join(
                        f"{letter}_{sobol.SYMBOLS.get(n, n)} [{lo:.3f}, {hi:.3f}]"
                        for n, (lo, hi) in r[method][key + "_interval"].items()
                    )
                )
        v = r["validation"]
        print(
            f"leave-one-out RMSE: per seed {v['per_seed_rmse']:.4g} (95% coverage {v['per_seed_coverage95']:.2f}), "
            f"seed mean {v['seed_mean']['rmse']:.4g} (coverage {v['seed_mean']['coverage95']:.2f})"
        )
        print(
            "DGSM bound on T (seed-mean emulator): "
            + ", ".join(f"{sobol.SYMBOLS.get(n, n)} {b:.3f}" for n, b in r["dgsm"]["method1"]["bound_ST"].items())
        )
    _print_warnings(rec.get("warnings", ()))
    print(
        f"{rec['n_failed']} simulations did not converge (left out); wrote {args.out / 'emulated.json'}, "
        f"{args.out / 'g.npz'}"
    )
    return 0
