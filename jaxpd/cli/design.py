"""``jaxpd design``: print the default study design (Table 1) as a TOML file to edit and pass with
``--design FILE``, or (``--check FILE``) a design file as the studies read it."""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["HELP", "DESCRIPTION", "add_arguments", "cmd_design"]

HELP = "print the default study design (Table 1) as a TOML file to edit and pass with --design"
DESCRIPTION = (
    "Print the paper's study design (Table 1: delta, alpha, beta uniform, the dummy, the output g) "
    "as a TOML design file. Edit it to vary other inputs (d, E, nu, s_max), other ranges or "
    "distributions, or other outputs, and pass it with 'jaxpd sobol --design FILE'."
)


def add_arguments(p) -> None:
    """The one option of ``jaxpd design``: ``--check FILE``."""
    p.add_argument(
        "--check",
        type=Path,
        default=None,
        metavar="FILE",
        help="instead, read the design file FILE and print it as the studies will read it, then a last line "
        "'# FILE: a valid design: ...' (or refuse it with one line saying what is wrong, exit 2)",
    )


def cmd_design(args) -> int:
    """``jaxpd design``: print the default design file, or (``--check FILE``) a design as read."""
    from ..studies.design import TABLE1
    from ..studies.design_file import load_design

    design = TABLE1 if args.check is None else load_design(args.check)
    sys.stdout.write(design.to_toml())
    if args.check is not None:  # a comment, so that the printed design stays a design file
        sys.stdout.write(f"# {_verdict(design, args.check)}\n")
    return 0


def _verdict(design, path) -> str:
    """The verdict on a design file that passed every check: what its studies vary, fix and analyse."""
    fixed = ", ".join(f"{n} = {v:g}" for n, v in design.fixed) or "nothing"
    return (
        f"{path}: a valid design: varies {', '.join(design.names)}{' and the dummy' if design.dummy else ''}, "
        f"fixes {fixed}, analyses {', '.join(design.outputs)}; N base points make N × {design.D + 2} samples"
    )
