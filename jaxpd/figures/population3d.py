"""The population picture of a 3-D scene: mid-plane slices beside 3-D views.

Each sphere of radius ``R`` whose centre lies at height ``z`` cuts the mid-plane ``z = z0`` (the
mean height of the cells drawn) in a disc of radius ``sqrt(R² − (z − z0)²)``; the slices show
those discs, coloured as in 2-D (survivors, dying, removed as dashed outlines), and the 3-D
views show every centre as a dot sized by its radius."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..io import save_figure
from .cells import COLOURS, draw_cells, legend_handles

__all__ = ["mid_plane_slice", "plot_population_3d"]


def mid_plane_slice(positions, radii, z0: float | None = None):
    """The discs the spheres (centres (N, 3), ``radii`` (N,)) cut in the plane ``z = z0``
    (default the mean height): ``(mask, in-plane centres (N, 2), disc radii (N,))``; ``mask``
    marks the spheres that reach the plane."""
    y = np.asarray(positions, float)
    radii = np.asarray(radii, float)
    z0 = float(np.mean(y[:, 2])) if z0 is None else float(z0)
    h2 = radii * radii - (y[:, 2] - z0) ** 2
    mask = h2 > 0
    return mask, y[:, :2], np.sqrt(np.where(mask, h2, 0.0))


def _slice(ax, positions, radii, colours, dashed, z0):
    mask, centres, disc = mid_plane_slice(positions, radii, z0)
    draw_cells(ax, centres[mask], disc[mask], [c for c, m in zip(colours, mask) if m], dashed=np.asarray(dashed)[mask])


def _view(ax, positions, radii, colours, dashed, r0):
    y = np.asarray(positions, float)
    shown = ~np.asarray(dashed, bool)
    sizes = 30.0 * (np.asarray(radii, float) / r0) ** 2
    ax.scatter(
        y[shown, 0],
        y[shown, 1],
        y[shown, 2],
        s=sizes[shown],
        c=[c for c, s in zip(colours, shown) if s],
        edgecolors="k",
        linewidths=0.2,
        alpha=0.8,
        depthshade=True,
    )
    if np.any(~shown):
        ax.scatter(y[~shown, 0], y[~shown, 1], y[~shown, 2], s=4, c="#B0B0B0", alpha=0.4)
    ax.set_xlabel("x (μm)")
    ax.set_ylabel("y (μm)")
    ax.set_zlabel("z (μm)")


def plot_population_3d(result, dying, path, *, r0=5.0, title=None):
    """Four panels: the mid-plane slice (``z = z0``, the reference cells' mean height) of the
    reference population after initial growth (dying cells marked) and of the final one
    (survivors filled, removed cells as dashed outlines of their last radius), and below each a
    3-D view of every cell (removed ones as small grey dots)."""
    dying = np.asarray(dying, bool)
    alive = np.asarray(result.alive, bool)
    ref, fin = np.asarray(result.reference_positions, float), np.asarray(result.positions, float)
    z0 = float(np.mean(ref[:, 2]))
    z_shown = round(z0, 1) + 0.0  # no "-0.0" in the titles
    fig = Figure(figsize=(10, 10), constrained_layout=True)
    top = [fig.add_subplot(2, 2, 1), fig.add_subplot(2, 2, 2)]
    bottom = [fig.add_subplot(2, 2, 3, projection="3d"), fig.add_subplot(2, 2, 4, projection="3d")]
    initial = [COLOURS["dying"] if d else COLOURS["survivor"] for d in dying]
    final = [COLOURS["survivor"] if a else COLOURS["removed"] for a in alive]
    r_initial, r_final = r0 * np.asarray(result.initial_size), r0 * np.asarray(result.size)
    none = np.zeros(len(dying), bool)
    _slice(top[0], ref, r_initial, initial, none, z0)
    _slice(top[1], fin, r_final, final, ~alive, z0)
    _view(bottom[0], ref, r_initial, initial, none, r0)
    _view(bottom[1], fin, r_final, final, ~alive, r0)
    g = float(result.g)
    top[0].set_title(f"initial, slice z = {z_shown:.1f} μm: {len(dying)} cells, {int(dying.sum())} will die")
    top[1].set_title(
        f"final, slice z = {z_shown:.1f} μm: {int(alive.sum())} survivors, "
        + (f"g = {g:.4f}" if np.isfinite(g) else "g undefined")
    )
    bottom[0].set_title("initial, 3-D view")
    bottom[1].set_title("final, 3-D view (removed cells grey)")
    lo = np.minimum(ref.min(0), fin.min(0)) - 2 * r0
    hi = np.maximum(ref.max(0), fin.max(0)) + 2 * r0
    for ax in top:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    for ax in bottom:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
    top[1].legend(handles=legend_handles(), loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    save_figure(fig, path, dpi=110)
    return path
