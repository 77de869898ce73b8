"""The ``jaxpd`` command line: the parser, ``main`` and its exit codes; what each command does is in
``jaxpd.cli.commands`` and ``jaxpd.cli.sobol``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]

DESCRIPTION = """\
Simulate how cell death shrinks a tissue: a stochastic peridynamic agent-based model (Lejeune
et al.), each load step relaxed to equilibrium; g = sqrt(det F) - 1 of the surviving cells
(in 3-D scenes, --packing fcc or disordered3d or a scene of (N, 3) positions: cbrt(det F) - 1).
Run 'jaxpd COMMAND --help' for a command's options."""

EPILOG = """\
exit codes: 0 done; 2 refused before any work (a bad option, a damaged or foreign checkpoint, an
output that cannot be written), with one line naming what is wrong; 3 the computation ran but its
result is undefined (what was computed is written, the status says why); 130 interrupted by
Ctrl-C (finished chunks are kept: rerun the same command to resume)."""


def _settings_args(p, rings: int | None = None):
    """The options of :class:`jaxpd.Settings`, with its defaults (``rings`` overrides the lattice's)."""
    from ..model.packing import PACKINGS, n_cells_for_rings
    from ..model.packing3d import n_cells_for_shells
    from ..model.params import Settings

    s = Settings()
    rings = s.rings if rings is None else rings
    # the sizes default to None so that a 3-D scene can refuse the 2-D one (and the reverse)
    p.set_defaults(rings_default=rings)
    p.add_argument(
        "--rings",
        type=int,
        default=None,
        help=f"2-D packings: hexagonal rings of the lattice (default {rings}: {n_cells_for_rings(rings)} cells)",
    )
    p.add_argument(
        "--shells",
        type=int,
        default=None,
        help=f"3-D packings (fcc, disordered3d): lattice spacings of the ball's radius (default {s.shells}: "
        f"{n_cells_for_shells(s.shells)} cells)",
    )
    p.add_argument(
        "--packing",
        choices=PACKINGS,
        default=s.packing,
        help=f"initial population: hex lattice, or every seed its own disordered packing of as many "
        f"cells; in 3-D the face-centred-cubic ball (fcc) or every seed its own disordered ball "
        f"(disordered3d) (default {s.packing})",
    )
    p.add_argument("--g-inc", type=float, default=s.g_inc, help=f"shrink increment of Eq. (6) (default {s.g_inc})")
    p.add_argument(
        "--tol",
        type=float,
        default=s.tol,
        help=f"relaxation tolerance (default {s.tol:g}: where g stops changing, see the accuracy page)",
    )
    p.add_argument(
        "--max-iterations",
        type=int,
        default=s.max_iterations,
        help=f"iteration cap per relaxation (default {s.max_iterations})",
    )
    p.add_argument("--capacity", type=int, default=s.capacity, help="neighbour slots per cell (default: automatic)")
    p.add_argument("--dtype", choices=("float64", "float32"), default=s.dtype)


def _points_or_file(text: str):
    """``--design`` of ``calibrate``: a number of points (an integer), or a design file's path."""
    try:
        return int(text)
    except ValueError:
        return Path(text)


def _point_args(p):
    """One simulation's parameters (defaults those of :class:`jaxpd.Params`) and seed (``simulate``, ``animate``)."""
    from ..model.params import Params

    p.add_argument("--delta", type=float, default=Params().delta, help="horizon factor δ > 1 (Eq. 1)")
    p.add_argument("--alpha", type=float, default=Params().alpha, help="shrinkage α in (0, 1] (Eq. 7)")
    p.add_argument("--beta", type=float, default=Params().beta, help="initial size spread β >= 0 (Eq. 8)")
    p.add_argument("--d", type=float, default=0.5, help="fraction of dying cells in [0, 1]")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise ω(r)")


def _layout_args(p):
    p.add_argument(
        "--layout",
        choices=("cores", "queue"),
        default=None,
        help="cores: one lean loop per job on every CPU core (default on a CPU); queue: one wide "
        "while loop of --lanes lanes per device (default on an accelerator)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="layout cores: host threads (default: one per core); with --cluster local: worker processes",
    )
    p.add_argument("--lanes", type=int, default=None, help="layout queue: worker lanes per device (picks that layout)")


def _parser():
    from ..model.params import Params
    from ..studies.runner import CHUNK
    from .cluster import cluster_args

    parser = argparse.ArgumentParser(
        prog="jaxpd", description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="one simulation: prints g and writes result.json, population.png")
    _point_args(p)
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        help=".npz with positions (N×2 or N×3), omega, dying (replaces packing and seed)",
    )
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (default ./out)")
    _settings_args(p)

    p = sub.add_parser(
        "sobol",
        help="the stochastic Sobol study (Method 2 and Method 1) of the paper's design, or of your own (--design FILE)",
    )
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
    p.add_argument("--sample-seed", type=int, default=0, help="seed of the Sobol sequence scrambling")
    p.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        help=f"simulations per checkpoint chunk (default {CHUNK}; a resumed study keeps its own)",
    )
    p.add_argument("--repair", action="store_true", help="recompute damaged checkpoints instead of refusing them")
    _layout_args(p)
    p.add_argument(
        "--emulator",
        action="store_true",
        help="emulated indices: simulate only the Saltelli design of --train-N base points x R seeds, "
        "fit Gaussian-process emulators (per seed and of the seed mean), analyse them on a "
        "design of --N-eval base points, with DGSM",
    )
    p.add_argument("--train-N", type=int, default=16, help="--emulator: simulated base samples, a power of two")
    p.add_argument("--N-eval", type=int, default=4096, help="--emulator: emulated base samples, a power of two")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (resumes if rerun; default out/sobol, with --emulator out/sobol_emulated, "
        "adaptive out/sobol_adaptive)",
    )
    _settings_args(p)
    cluster_args(p, workers=False)
    _sweep_parser(sub)
    _animate_parser(sub)

    p = sub.add_parser(
        "design", help="print the default study design (Table 1) as a TOML file to edit and pass with --design"
    )
    p.description = (
        "Print the paper's study design (Table 1: delta, alpha, beta uniform, the dummy, the output g) "
        "as a TOML design file. Edit it to vary other inputs (d, E, nu, s_max), other ranges or "
        "distributions, or other outputs, and pass it with 'jaxpd sobol --design FILE'."
    )
    p.add_argument(
        "--check",
        type=Path,
        default=None,
        metavar="FILE",
        help="instead, read the design file FILE and print it as the studies will read it (or say what is wrong)",
    )

    p = sub.add_parser(
        "calibrate",
        help="fit alpha to observed population shrinkage g (one value or a g(d) curve) "
        "through a surrogate of the seed-mean g, or (--study-design FILE) the "
        "posterior of a design file's inputs given observed outputs",
    )
    p.add_argument("--observed-g", type=float, nargs="+", default=None, help="observed g, one per --d")
    p.add_argument("--d", type=float, nargs="+", default=[0.5], help="death fraction(s) of the observations")
    p.add_argument("--csv", type=Path, default=None, help="CSV file with columns d,g (replaces --d/--observed-g)")
    p.add_argument("--delta", type=float, default=Params().delta, help="horizon factor δ (held fixed)")
    p.add_argument("--beta", type=float, default=Params().beta, help="initial size spread β (held fixed)")
    p.add_argument("--seeds", type=int, default=64, help="seeds R averaged in the model (default 64)")
    p.add_argument("--grid", type=int, default=15, help="α values simulated for the surrogate")
    p.add_argument("--steps", type=int, default=50, help="most optimiser steps")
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
        "--design",
        type=_points_or_file,
        default=64,
        metavar="N|FILE",
        help="with --joint: simulated (δ, α, β) points (default 64); or a design file, as --study-design",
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
        metavar="OUTPUT=VALUE[:SE]",
        help="with --study-design: observed outputs at the design's fixed values, e.g. g=-0.21:0.01 "
        "anisotropy=1.12:0.02 (SE: the measurement's standard error; default none)",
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
    p.add_argument("--out", type=Path, default=Path("out/calibrate"), help="output folder")
    _settings_args(p)
    cluster_args(p)
    return parser


def _folder_args(p, out: str, holds: str, figures: str):
    """``--out`` (default ``out``, getting ``holds``), ``--figures`` (getting ``figures``) and the
    settings with a 3-ring lattice (``sweep``, ``animate``)."""
    holds = f": {holds}" if holds else ""
    p.add_argument("--out", type=Path, default=Path(out), help=f"output folder{holds} (default {out})")
    p.add_argument("--figures", type=Path, default=None, help=f"folder for {figures} (default OUT)")
    _settings_args(p, rings=3)


def _sweep_parser(sub):
    from .cluster import cluster_args

    p = sub.add_parser(
        "sweep",
        help="parameter sweeps of Section 4.2: Fig. 5 (g against alpha) and Fig. 6 (g against "
        "d), or (--x NAME) any input against any output",
    )
    p.add_argument("--figure", choices=("5", "6", "all"), default="all", help="which sweep to run (default all)")
    p.add_argument("--seeds", type=int, default=4, help="seeds per point (default 4; the paper used 200)")
    p.add_argument("--seed-start", type=int, default=0, help="first seed (seeds are seed-start … seed-start+seeds-1)")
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
        "--holdout", type=float, default=0.2, help="fraction of Fig. 6 points held out to test the surrogate"
    )
    p.add_argument("--chunk-size", type=int, default=1024, help="simulations per checkpoint chunk")
    p.add_argument("--lanes", type=int, default=None, help="worker lanes per device (default 16 on a CPU)")
    p.add_argument("--cache", type=Path, default=None, help="folder of the cached studies (default OUT/cache)")
    _folder_args(p, "out/sweep", "sweep.json, PNGs", "the PNGs")
    cluster_args(p)
    p.description = "Fig. 5 and Fig. 6 sweeps, cached on disk (a rerun recomputes nothing)."
    _any_sweep_args(p)


def _any_sweep_args(p):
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
    p.set_defaults(
        figure_defaults={
            k: p.get_default(k)
            for k in (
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
        }
    )
    p.set_defaults(figure=None)
    p.description += (
        " With --x NAME --values LIST: any output (--output) against any model input, one curve per "
        "value of --curves, written to sweep.json and sweep.png."
    )


def _animate_parser(sub):
    p = sub.add_parser("animate", help="a GIF of one death process and a before/after picture")
    _point_args(p)
    p.add_argument(
        "--frames", type=int, default=24, help="frames of the GIF (default 24; fewer if fewer were recorded)"
    )
    p.add_argument("--frame-every", type=int, default=1, help="record every k-th death load step (default 1)")
    p.add_argument("--fps", type=float, default=6.0, help="GIF frames per second (default 6)")
    p.add_argument(
        "--still", type=int, default=None, help="GIF frame saved as animation_frame.png (default the middle)"
    )
    _folder_args(p, "out/animate", "", "the GIF and PNGs")
    p.description = "One simulation recording its relaxed states (Result.frames); nothing is re-run."


def main(argv=None) -> int:
    """Run one command. Exit codes: 0 done; 2 refused (bad input, a checkpoint that is damaged
    or belongs to another study, an output that cannot be written), with one line naming what is
    wrong; 3 the computation ran but its result is undefined (everything computed is written);
    130 interrupted by Ctrl-C (what finished is kept, the message says how to resume)."""
    args = _parser().parse_args(argv)
    try:
        return _run(args)
    except KeyboardInterrupt as exc:
        text = str(exc) or "interrupted; nothing half-written was kept"
        print(f"\njaxpd {args.command}: {text}", file=sys.stderr)
        return 130


def _run(args) -> int:
    from ..checks import ParameterError
    from ..inference.calibrate import CalibrationError
    from ..studies.runner import StudyError
    from .cluster import closing
    from .commands import COMMANDS

    try:
        with closing(args):  # a cluster the command starts is closed when it ends
            return COMMANDS[args.command](args)
    except (ParameterError, StudyError) as exc:
        print(f"jaxpd {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except CalibrationError as exc:
        print(f"jaxpd {args.command}: error: {exc}", file=sys.stderr)
        return 3
    except OSError as exc:  # disk full, permissions, a path that became a file, ...
        where = f" {exc.filename}" if exc.filename else ""
        print(f"jaxpd {args.command}: error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"jaxpd {args.command}: error: out of memory; use a smaller scene (--rings) or fewer parallel simulations",
            file=sys.stderr,
        )
        return 2


if __name__ == "__main__":
    sys.exit(main())
