"""Pictures: a population (cells drawn as circles of their radii), a calibration, and the sweeps
of :mod:`jaxpd.studies.sweeps` (Figs. 5 and 6, and a sweep of any input), and a posterior.

Every picture is a :class:`matplotlib.figure.Figure` written straight to a file: no pyplot, no
window, and matplotlib's backend is left as the user set it (nothing here needs a display)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..io import save_figure
from ..model.deformation import a1, a2
from ..model.inputs import symbols
from .cells import COLOURS, draw_cells, legend_handles
from .population3d import plot_population_3d

__all__ = [
    "draw_cells",
    "legend_handles",
    "plot_population",
    "plot_calibration",
    "plot_posterior",
    "plot_fig5",
    "plot_fig6",
    "plot_sweep",
]


def plot_population(result, dying, path, *, r0=5.0, title=None):
    """Two panels: the reference population after initial growth (dying cells marked) and the
    final one (survivors filled, removed cells as dashed outlines of their last radius). A 3-D
    scene gets mid-plane slices beside 3-D views (:func:`jaxpd.figures.population3d.plot_population_3d`)."""
    if np.shape(result.positions)[-1] == 3:
        return plot_population_3d(result, dying, path, r0=r0, title=title)
    dying = np.asarray(dying, bool)
    alive = np.asarray(result.alive, bool)
    # host copies: np.min of a JAX array would compile a reduction
    ref, fin = np.asarray(result.reference_positions, float), np.asarray(result.positions, float)
    fig = Figure(figsize=(10, 5), constrained_layout=True)
    axes = fig.subplots(1, 2)
    initial_colours = [COLOURS["dying"] if d else COLOURS["survivor"] for d in dying]
    draw_cells(axes[0], ref, r0 * np.asarray(result.initial_size), initial_colours)
    axes[0].set_title(f"initial: {len(dying)} cells, {int(dying.sum())} will die")
    final_colours = [COLOURS["survivor"] if a else COLOURS["removed"] for a in alive]
    draw_cells(axes[1], fin, r0 * np.asarray(result.size), final_colours, dashed=~alive)
    g = float(result.g)
    axes[1].set_title(f"final: {int(alive.sum())} survivors, g = {g:.4f}" if np.isfinite(g) else "final: g undefined")
    lo = np.minimum(ref.min(0), fin.min(0)) - 2 * r0
    hi = np.maximum(ref.max(0), fin.max(0)) + 2 * r0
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
            ax2.plot(
                grid, np.asarray(fit.surrogate(grid, np.full_like(grid, dd))), f"C{i}-", label=f"model, d = {dd:.2f}"
            )
        sel = d == dd
        ax2.plot(np.full(sel.sum(), fit.alpha), observed[sel], f"C{i}o", ms=8, label=f"observed, d = {dd:.2f}")
    ax2.axvline(fit.alpha, color="k", ls=":", lw=1)
    ax2.set_xlabel("α")
    ax2.set_ylabel("population growth g")
    ax2.legend(fontsize=8)
    save_figure(fig, path, dpi=110)
    return path


# --------------------------------------------------------------------------- sweeps (Figs. 5 and 6)


def _sweep_errorbars(ax, s, label, fmt):
    """The ``g`` curves of sweep ``s``, mean ± std over the converged seeds, as Figs. 5 and 6 draw them."""
    for v, c in s.lines["g"].items():
        failed = int(c.n_failed.sum())
        text = label.format(v) + (f" ({failed} failed)" if failed else "")
        ax.errorbar(c.x, c.mean, yerr=np.nan_to_num(c.std), fmt=fmt, ms=4, capsize=3, lw=1.2, label=text)


def plot_posterior(post, path, *, implied=None):
    """The posterior (:class:`jaxpd.inference.posterior.Posterior`): of α alone, its density with the 90%
    interval shaded; jointly, a pairs plot of the draws (histograms on the diagonal). ``implied``:
    values to mark per name (e.g. the α where the surrogate meets the observation)."""
    implied = implied or {}
    label = {"delta": "δ", "alpha": "α", "beta": "β"}
    if post.grid is not None:
        fig = Figure(figsize=(6, 4), constrained_layout=True)
        ax = fig.subplots()
        lo, hi = post.ci90["alpha"]
        inside = (post.grid >= lo) & (post.grid <= hi)
        ax.plot(post.grid, post.density, "k-", lw=1.2)
        ax.fill_between(
            post.grid[inside], post.density[inside], color="#4C9BE8", alpha=0.4, label=f"90%: [{lo:.3f}, {hi:.3f}]"
        )
        ax.axvline(post.median["alpha"], color="#4C9BE8", lw=1, label=f"median {post.median['alpha']:.3f}")
        if "alpha" in implied:
            ax.axvline(
                implied["alpha"],
                color="#E8704C",
                ls="--",
                lw=1.2,
                label=f"implied by the observation {implied['alpha']:.3f}",
            )
        ax.set_xlabel("cell shrinkage α")
        ax.set_ylabel("posterior density")
        ax.set_title("g = " + ", ".join(f"{y:.3f} (d = {x:.2f})" for y, x in zip(post.observed, post.d)), fontsize=9)
        ax.legend(fontsize=8)
    else:
        k = len(post.names)
        fig = Figure(figsize=(2.6 * k, 2.6 * k), constrained_layout=True)
        axes = fig.subplots(k, k, squeeze=False)
        box = {n: p["box"] for n, p in post.likelihood["prior"].items()}
        for i, ni in enumerate(post.names):
            for j, nj in enumerate(post.names):
                ax = axes[i, j]
                if j > i:
                    ax.set_axis_off()
                    continue
                if i == j:
                    ax.hist(post.samples[:, i], bins=40, range=box[ni], density=True, color="#4C9BE8")
                    ax.set_title(
                        f"{label[ni]}: {post.median[ni]:.3f} [{post.ci90[ni][0]:.3f}, {post.ci90[ni][1]:.3f}]",
                        fontsize=8,
                    )
                else:
                    ax.plot(post.samples[::10, j], post.samples[::10, i], ".", ms=1, color="#4C9BE8", alpha=0.3)
                    ax.set_xlim(box[nj])
                    ax.set_ylim(box[ni])
                for name, axis in ((nj, ax.axvline),) + (((ni, ax.axhline),) if i != j else ()):
                    if name in implied:
                        axis(implied[name], color="#E8704C", ls="--", lw=1)
                if i == k - 1:
                    ax.set_xlabel(label[nj])
                if j == 0 and i > 0:
                    ax.set_ylabel(label[ni])
    save_figure(fig, path, dpi=100)
    return path


def plot_fig5(panels, path):
    """Fig. 5 of the two sweeps (:class:`jaxpd.studies.sweeps.Sweep`) that
    :func:`jaxpd.studies.sweeps.sweep_alpha` returns: upper, ``g`` against ``α`` for each ``δ``;
    lower, for each ``β``; mean ± std."""
    upper, lower = panels
    fig = Figure(figsize=(6.4, 7.2), constrained_layout=True)
    axes = fig.subplots(2, 1, sharex=True)
    _sweep_errorbars(axes[0], upper, "δ = {:g}", "-o")
    _sweep_errorbars(axes[1], lower, "β = {:g}", "-s")
    axes[0].set_title(f"β = {upper.fixed['beta']:g}, d = {upper.d:g}: δ varied")
    axes[1].set_title(f"δ = {lower.fixed['delta']:g}, d = {lower.d:g}: β varied")
    for ax in axes:
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel("population growth g")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[1].set_xlabel("cell shrinkage α")
    fig.suptitle(f"{upper.n_cells} cells, mean ± std over {len(upper.seeds)} seeds", fontsize=10)
    save_figure(fig, path, dpi=100)
    return path


def _a2_curve(ax, dd, dim, style):
    """Curve A2 of Eq. 16 of the scene's dimension on ``ax``: ``(1 − d)^(1/D) − 1``."""
    label = "A2: g = √(1−d) − 1" if dim == 2 else "A2: g = (1 − d)^(1/3) − 1"
    ax.plot(dd, a2(dd, dim=dim), style, lw=1, label=label)


def plot_fig6(s, surrogate, path):
    """Fig. 6 of a sweep of ``g`` along ``d`` with ``α`` curves (:class:`jaxpd.studies.sweeps.Sweep`
    ``s``, as :func:`jaxpd.studies.sweeps.sweep_death` returns): upper, ``g`` against the dying
    fraction for each ``α`` with A1 (dashed) and A2 (solid, of the sweep's dimension); lower, the
    ``surrogate`` ``g(d, α)``
    (a :class:`jaxpd.inference.surrogate.Surrogate`, or ``None``) as a contour with the sweep points."""
    fig = Figure(figsize=(6.4, 8.0), constrained_layout=True)
    axes = fig.subplots(2, 1)
    ax = axes[0]
    _sweep_errorbars(ax, s, "α = {:g}", "-o")
    dd = np.linspace(0.0, max(0.95, float(s.x_effective.max())), 100)
    ax.plot(dd, a1(dd), "k--", lw=1, label="A1: g = 0")
    _a2_curve(ax, dd, s.dim, "k-")
    ax.set_xlabel("fraction of dying cells d = round(dN)/N")
    ax.set_ylabel("population growth g")
    ax.set_title(
        f"δ = {s.fixed['delta']:g}, β = {s.fixed['beta']:g}; {s.n_cells} cells, mean ± std over {len(s.seeds)} seeds",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[1]
    if surrogate is not None:
        gd = np.linspace(s.x_effective.min(), s.x_effective.max(), 80)
        ga = np.linspace(min(s.curve_values), max(s.curve_values), 80)
        D, A = np.meshgrid(gd, ga)
        G = surrogate(A, D)
        cs = ax.contourf(D, A, G, levels=14, cmap="viridis")
        ax.contour(D, A, G, levels=cs.levels, colors="k", linewidths=0.3)
        fig.colorbar(cs, ax=ax, label="g (surrogate)")
        e = surrogate.fit_error
        ax.set_title(
            f"RBF surrogate (thin-plate, smoothing {surrogate.smoothing:g}); held-out RMSE "
            f"{e['holdout_rmse']:.3f} on {e['n_test']} points",
            fontsize=9,
        )
    else:
        ax.set_title("surrogate skipped (too few points)", fontsize=9)
    for i, (a, c) in enumerate(s.lines["g"].items()):
        ax.plot(
            c.x,
            np.full_like(c.x, a),
            "o",
            ms=4,
            mfc="w",
            mec="k",
            mew=0.5,
            clip_on=False,
            label="sweep points" if i == 0 else None,
        )
    if surrogate is not None:
        held = surrogate.fit_error["holdout_points"]
        ax.plot(
            [h["d"] for h in held],
            [h["alpha"] for h in held],
            "x",
            color="r",
            ms=7,
            mew=1.5,
            clip_on=False,
            label="held out (error test)",
        )
    ax.legend(fontsize=7, loc="lower left", framealpha=0.8)
    ax.set_xlabel("fraction of dying cells d")
    ax.set_ylabel("cell shrinkage α")
    save_figure(fig, path, dpi=100)
    return path


# --------------------------------------------------------------------------- a sweep of any input


AXIS_LABELS = {
    "delta": "horizon factor δ",
    "alpha": "cell shrinkage α",
    "beta": "initial size spread β",
    "d": "fraction of dying cells d = round(dN)/N",
    "E": "Young's modulus E (kPa)",
    "nu": "Poisson ratio ν",
    "s_max": "critical stretch s_max",
    "g": "population growth g",
    "J": "area ratio J = det F",
    "anisotropy": "anisotropy (largest over smallest stretch)",
    "survivors": "surviving fraction",
    "load_steps": "death load steps",
    "iterations": "relaxation iterations",
}
SYMBOLS = symbols()  # the table of inputs' (plain text here, no math text to parse)


def _sweep_panel(ax, s, output: str):
    """One output of a sweep against x: a line per curve value, its ± standard error band."""
    for i, (cv, ln) in enumerate(s.lines[output].items()):
        failed = int(ln.n_failed.sum())
        label = "" if cv is None else f"{SYMBOLS.get(s.curves, s.curves)} = {cv:g}"
        label = (label + (f" ({failed} failed)" if failed else "")).strip()
        ax.plot(ln.x, ln.mean, "-o", color=f"C{i}", ms=4, lw=1.2, label=label or None)
        ax.fill_between(
            ln.x, ln.mean - np.nan_to_num(ln.se), ln.mean + np.nan_to_num(ln.se), color=f"C{i}", alpha=0.25, lw=0
        )
    if s.x == "d" and output == "g":
        dd = np.linspace(0.0, max(0.95, float(np.max(s.x_effective))), 100)
        _a2_curve(ax, dd, s.dim, "k--")
    ax.set_ylabel(AXIS_LABELS.get(output, output))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)


def plot_sweep(s, path, outputs=None):
    """A sweep of any input (:class:`jaxpd.studies.sweeps.Sweep` ``s``): each of
    ``outputs`` (default all of the sweep's) against ``x``, one panel each, a line per curve
    value with its mean ± standard error band over the converged seeds; A2 of Eq. 16 dashed
    where ``x`` is ``d`` and the output ``g``."""
    outputs = tuple(s.outputs if outputs is None else outputs)
    fig = Figure(figsize=(6.4, 2.2 + 2.6 * len(outputs)), constrained_layout=True)
    axes = np.atleast_1d(fig.subplots(len(outputs), 1, sharex=True, squeeze=False)[:, 0])
    for ax, output in zip(axes, outputs):
        _sweep_panel(ax, s, output)
    axes[-1].set_xlabel(AXIS_LABELS.get(s.x, s.x))
    held = {**({} if "d" in (s.x, s.curves) else {"d": s.d}), **s.fixed}
    fixed = ", ".join(f"{SYMBOLS.get(k, k)} = {v:g}" for k, v in sorted(held.items()))
    fig.suptitle(
        f"{s.n_cells} cells, mean ± standard error over {len(s.seeds)} seeds" + (f"; {fixed}" if fixed else ""),
        fontsize=10,
    )
    save_figure(fig, path, dpi=100)
    return path
