"""Pictures of a population: cells drawn as circles of their radii.

Every picture is a :class:`matplotlib.figure.Figure` written straight to a file: no pyplot, no
window, and matplotlib's backend is left as the user set it (nothing here needs a display)."""

from __future__ import annotations

import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from .io import save_figure

__all__ = ["draw_cells", "legend_handles", "plot_population", "plot_calibration"]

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


def plot_population(result, dying, path, *, r0=5.0, title=None):
    """Two panels: the reference population after initial growth (dying cells marked) and the
    final one (survivors filled, removed cells as dashed outlines of their last radius)."""
    dying = np.asarray(dying, bool)
    alive = np.asarray(result.alive, bool)
    fig = Figure(figsize=(10, 5), constrained_layout=True)
    axes = fig.subplots(1, 2)
    initial_colours = [COLOURS["dying"] if d else COLOURS["survivor"] for d in dying]
    draw_cells(axes[0], result.reference_positions, r0 * np.asarray(result.initial_size), initial_colours)
    axes[0].set_title(f"initial: {len(dying)} cells, {int(dying.sum())} will die")
    final_colours = [COLOURS["survivor"] if a else COLOURS["removed"] for a in alive]
    draw_cells(axes[1], result.positions, r0 * np.asarray(result.size), final_colours, dashed=~alive)
    g = float(result.g)
    axes[1].set_title(f"final: {int(alive.sum())} survivors, g = {g:.4f}" if np.isfinite(g) else "final: g undefined")
    lo = np.minimum(np.min(result.reference_positions, 0), np.min(result.positions, 0)) - 2 * r0
    hi = np.maximum(np.max(result.reference_positions, 0), np.max(result.positions, 0)) + 2 * r0
    for ax in axes:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    handles = legend_handles()
    axes[1].legend(handles=handles, loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    save_figure(fig, path, dpi=110)
    return path


def plot_calibration(fit, observed, d, path):
    """Left: loss and α per optimiser step. Right: observed g against the fitted model (the
    surrogate of the seed mean) over α, one curve per death fraction (method "relaxed" has no
    curve: the observations are drawn at the estimate)."""
    observed, d = np.atleast_1d(observed), np.atleast_1d(d)
    fig = Figure(figsize=(10, 4), constrained_layout=True)
    ax1, ax2 = fig.subplots(1, 2)
    steps = np.arange(len(fit.history["loss"]))
    ax1.semilogy(steps, np.maximum(fit.history["loss"], 1e-20), "k-o", ms=3, label="loss")
    ax1.set_xlabel("optimiser step")
    ax1.set_ylabel("mean squared misfit")
    twin = ax1.twinx()
    twin.plot(steps, fit.history["alpha"], "C1-s", ms=3)
    twin.set_ylabel("α", color="C1")
    ax1.set_title(f"α = {fit.alpha:.3f} ± {fit.alpha_std:.3f} ({fit.method})")
    for i, dd in enumerate(np.unique(d)):
        if fit.surrogate is not None:
            grid = np.linspace(*fit.surrogate.alpha_range, 200)
            ax2.plot(grid, np.asarray(fit.surrogate(grid, np.full_like(grid, dd))), f"C{i}-", label=f"model, d = {dd:.2f}")
        sel = d == dd
        ax2.plot(np.full(sel.sum(), fit.alpha), observed[sel], f"C{i}o", ms=8, label=f"observed, d = {dd:.2f}")
    ax2.axvline(fit.alpha, color="k", ls=":", lw=1)
    ax2.set_xlabel("α")
    ax2.set_ylabel("population growth g")
    ax2.legend(fontsize=8)
    save_figure(fig, path, dpi=110)
    return path
