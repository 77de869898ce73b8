"""Cells drawn as circles of their radii, in the colours of their kind (survivor, dying,
removed): the pieces every population picture shares."""

from __future__ import annotations

import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

__all__ = ["COLOURS", "legend_handles", "draw_cells"]

COLOURS = {"survivor": "#4C9BE8", "dying": "#E8704C", "removed": "#B0B0B0"}


def legend_handles() -> list:
    """Legend entries for the three kinds of cell (:data:`COLOURS`)."""
    return [Line2D([], [], marker="o", ls="", color=c, label=k) for k, c in COLOURS.items()]


def draw_cells(ax, positions, radii, colours, *, alpha=0.85, dashed=None):
    """Draw circles of ``radii`` at ``positions`` on ``ax``; ``dashed`` (bool per cell) draws an
    unfilled dashed outline instead (for removed cells)."""
    positions = np.asarray(positions)
    dashed = np.zeros(len(positions), bool) if dashed is None else np.asarray(dashed)
    filled = [Circle(p, r) for p, r, d in zip(positions, radii, dashed) if not d]
    fc = [c for c, d in zip(colours, dashed) if not d]
    ax.add_collection(PatchCollection(filled, facecolors=fc, edgecolors="k", linewidths=0.4, alpha=alpha))
    ghosts = [Circle(p, r) for p, r, d in zip(positions, radii, dashed) if d]
    if ghosts:
        ax.add_collection(
            PatchCollection(ghosts, facecolors="none", edgecolors=COLOURS["removed"], linestyles="--", linewidths=0.6)
        )
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (μm)")
    ax.set_ylabel("y (μm)")
