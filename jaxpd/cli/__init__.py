"""The ``jaxpd`` command line: the parser, ``main`` and its exit codes. Each command is one module
of this package (``simulate``, ``sobol``, ``sweep``, ``animate``, ``design``, ``calibrate``) with
its ``HELP`` line, ``add_arguments(parser)`` and the ``cmd_*`` function that runs it; the options
several commands share are in :mod:`jaxpd.cli.options`."""

from __future__ import annotations

import argparse
import sys

from . import animate, calibrate, design, observe, scene, simulate, sobol, sweep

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


_COMMANDS = {
    "simulate": (simulate, simulate.cmd_simulate),
    "sobol": (sobol, sobol.cmd_sobol),
    "sweep": (sweep, sweep.cmd_sweep),
    "animate": (animate, animate.cmd_animate),
    "design": (design, design.cmd_design),
    "calibrate": (calibrate, calibrate.cmd_calibrate),
    "scene": (scene, scene.cmd_scene),
    "observe": (observe, observe.cmd_observe),
}
"""Each command's module (its ``HELP``, ``add_arguments`` and ``DESCRIPTION`` where it has one)
and the function that runs it, in the order ``jaxpd --help`` lists them."""


def _parser() -> argparse.ArgumentParser:
    """``jaxpd`` and one subparser per command, each with the options its module adds."""
    parser = argparse.ArgumentParser(
        prog="jaxpd", description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, _) in _COMMANDS.items():
        p = sub.add_parser(name, help=module.HELP)
        module.add_arguments(p)
        if getattr(module, "DESCRIPTION", None):
            p.description = module.DESCRIPTION
    return parser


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


_WITHOUT_JAX = ("design", "scene")
"""The commands that compile nothing (they read and write design files, or read label images): no
compile cache, no JAX."""


def _run(args) -> int:
    if args.command not in _WITHOUT_JAX:
        from ..solve.compiled import use_compile_cache

        # before the first compile: a second run reads its programs from the disk instead of compiling them
        use_compile_cache()
    from ..checks import ParameterError
    from ..studies.chunks import StudyError
    from .cluster import closing

    try:
        with closing(args):  # a cluster the command starts is closed when it ends
            return _COMMANDS[args.command][1](args)
    except (ParameterError, StudyError) as exc:
        print(f"jaxpd {args.command}: error: {exc}", file=sys.stderr)
        return 2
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
    except Exception as exc:
        if not _calibration_failed(exc):
            raise
        print(f"jaxpd {args.command}: error: {exc}", file=sys.stderr)
        return 3


def _calibration_failed(exc: Exception) -> bool:
    """Whether ``exc`` is a :class:`jaxpd.inference.calibrate.CalibrationError`: looked up where it
    was raised from, so that a command that calibrates nothing does not import the inference
    layer (optax, scipy) to catch it."""
    calibrate = sys.modules.get("jaxpd.inference.calibrate")
    return calibrate is not None and isinstance(exc, calibrate.CalibrationError)


if __name__ == "__main__":
    sys.exit(main())
