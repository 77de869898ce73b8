"""The options several commands share, each with its default in its help: the settings of
:class:`jaxpd.Settings` (:func:`settings_args`), one simulation's parameters and seed
(:func:`point_args`), the layout of a study's runs (:func:`layout_args`) and the output folders
(:func:`folder_args`)."""

from __future__ import annotations

import functools
from pathlib import Path

__all__ = ["settings_args", "point_args", "layout_args", "folder_args"]


@functools.cache
def _ball_cells(shells: int) -> int:
    """Cells of the default 3-D ball, for the help text: counted once per process, not once per
    command (counting builds the ball)."""
    from ..model.packing3d import n_cells_for_shells

    return n_cells_for_shells(shells)


def settings_args(p, rings: int | None = None):
    """The options of :class:`jaxpd.Settings`, with its defaults (``rings`` overrides the lattice's)."""
    from ..model.packing import PACKINGS, n_cells_for_rings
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
        "--dtype", choices=("float64", "float32"), default=s.dtype, help=f"floating-point precision (default {s.dtype})"
    )


def point_args(p):
    """One simulation's parameters (defaults those of :class:`jaxpd.Params`) and seed (``simulate``, ``animate``)."""
    from ..model.params import Params

    p.add_argument(
        "--delta", type=float, default=Params().delta, help=f"horizon factor δ > 1 (Eq. 1; default {Params().delta:g})"
    )
    p.add_argument(
        "--alpha", type=float, default=Params().alpha, help=f"shrinkage α in (0, 1] (Eq. 7; default {Params().alpha:g})"
    )
    p.add_argument(
        "--beta",
        type=float,
        default=Params().beta,
        help=f"initial size spread β >= 0 (Eq. 8; default {Params().beta:g})",
    )
    p.add_argument("--d", type=float, default=0.5, help="fraction of dying cells in [0, 1] (default 0.5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise ω(r) (default 0)")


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
    settings with a 3-ring lattice (``sweep``, ``animate``)."""
    holds = f": {holds}" if holds else ""
    p.add_argument("--out", type=Path, default=Path(out), help=f"output folder{holds} (default {out})")
    p.add_argument("--figures", type=Path, default=None, help=f"folder for {figures} (default OUT)")
    settings_args(p, rings=3)
