"""The options several commands share, each with its default in its help: the settings of
:class:`jaxpd.Settings` (:func:`settings_args`), one simulation's parameters and seed
(:func:`point_args`), the layout of a study's runs (:func:`layout_args`) and the output folders
(:func:`folder_args`)."""

from __future__ import annotations

import functools
from pathlib import Path

__all__ = ["settings_args", "point_args", "layout_args", "folder_args", "scene_args"]


@functools.cache
def _ball_cells(shells: int) -> int:
    """Cells of the default 3-D ball, for the help text: counted once per process, not once per
    command (counting builds the ball)."""
    from ..model.packing3d import n_cells_for_shells

    return n_cells_for_shells(shells)


def settings_args(p):
    """The options of :class:`jaxpd.Settings`, with its defaults (one lattice size for every command)."""
    from ..model.packing import PACKINGS, n_cells_for_rings
    from ..model.params import Settings

    s = Settings()
    rings = s.rings
    # the sizes default to None so that a 3-D scene can refuse the 2-D one (and the reverse)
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
        f"{_ball_cells(s.shells)} cells)",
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
    p.add_argument(
        "--dtype",
        choices=("float64", "float32"),
        default=s.dtype,
        help=f"floating-point precision of the simulation (default {s.dtype}; float32 stalls at the default "
        "--tol and is never faster, see the accuracy page)",
    )


def point_args(p, material: bool = True):
    """One simulation's inputs, one flag per row of the table of inputs (:mod:`jaxpd.model.inputs`:
    ``--delta``, ``--alpha``, ``--beta``, ``--d``, with ``material`` also ``--E``, ``--nu``,
    ``--s-max`` and the mechanisms beyond the paper), each with its allowed range and default in
    its help, and the seed (``simulate``, ``animate``). An input added to the table gets its flag here."""
    from ..model.inputs import rows_entering
    from ..studies.index_warnings import input_flag

    # the mechanisms beyond the paper
    mechanisms = ("Noise.rank", "Noise.necrotic", "Noise.shrink", "Noise.stiffness", "Noise.adhesion")
    where = ("Params", "Noise.dying") + (("MaterialParams", *mechanisms) if material else ())
    for r in (r for w in where for r in rows_entering(w)):
        unit = f", in {r.unit}" if r.unit else ""
        p.add_argument(
            input_flag(r.name),
            dest=r.name,
            type=float,
            default=r.default,
            metavar=r.name.upper(),
            help=f"{r.text}{unit}: must {r.rule()} (default {r.default:g})",
        )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise ω(r) and of the dying cells (default 0)")


def layout_args(p):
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


def folder_args(p, out: str, holds: str, figures: str):
    """``--out`` (default ``out``, getting ``holds``), ``--figures`` (getting ``figures``) and the
    settings (``sweep``, ``animate``)."""
    holds = f": {holds}" if holds else ""
    p.add_argument("--out", type=Path, default=Path(out), help=f"output folder{holds} (default {out})")
    p.add_argument("--figures", type=Path, default=None, help=f"folder for {figures} (default OUT)")
    settings_args(p)


def scene_args(p):
    """``--scene FILE`` and ``--scene-dying`` of the study commands (``sobol``, ``sweep``, ``calibrate``)."""
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        metavar="FILE",
        help="a scene file (.npz of positions N×2 or N×3 in μm, as 'jaxpd scene' or jaxpd.save_scene writes) "
        "as every seed's packing: each seed draws its own ω and death order over its cells and its dying "
        "cells from d, as on the lattice (replaces --packing, --rings, --shells; default: the packing)",
    )
    p.add_argument(
        "--scene-dying",
        action="store_true",
        help="with --scene: every seed keeps the file's own dying cells, so d is the file's fraction "
        "(a --d other than it, and a study over d, are refused; default: drawn from d per seed)",
    )
