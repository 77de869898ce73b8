"""Pictures of one death process from the states the simulation recorded (``Result.frames``).

:func:`record` runs one simulation with ``Settings(frames=..., frame_every=...)`` so that every
relaxed state the pictures need is stored by the simulation itself (after the initial growth,
after each ``frame_every``-th death load step, and at the end); nothing is re-run. From those
frames :func:`write_gif` writes a GIF (matplotlib's Pillow writer) and :func:`write_snapshot` a
before/after PNG. Cells are circles of their current radii ``r0 (1 + g)``, coloured by state
(:data:`jaxpd.figures.plots.COLOURS`): survivor (alive, not dying), dying (alive, shrinking), removed
(a dashed outline of its last radius where it was removed). A 3-D scene is drawn as its mid-plane
slice (:func:`jaxpd.figures.population3d.mid_plane_slice`, at the mean height of the cells after
growth): the discs the spheres cut in it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.figure import Figure

from ..checks import ParameterError, is_integer
from ..io import atomic_path, save_figure
from ..model.params import Params, Settings, shrink_steps, validate_params
from ..model.scene import Noise
from ..solve.driver import Result, simulate
from .plots import COLOURS, draw_cells, legend_handles
from .population3d import mid_plane_slice

__all__ = ["Animation", "record", "write_gif", "write_snapshot", "animate"]


class Animation(NamedTuple):
    """What :func:`animate` wrote: ``gif``, ``snapshot`` and ``frame`` paths, ``n_frames`` in the
    GIF, the death ``load_steps`` shown in each GIF frame, and the simulation's ``result``."""

    gif: Path
    snapshot: Path
    frame: Path | None
    n_frames: int
    load_steps: list
    result: Result


def _max_load_steps(alpha: float, noise: Noise, beta: float, g_inc: float) -> int:
    """An upper bound on the death load steps: the largest dying cell, of size
    ``(1 + β ω)^(1/3)``, shrinks by ``1 + g_inc`` per step until it reaches ``α``; with oncosis
    (α > 1) the smallest swells by ``1 − g_inc`` per step until it does."""
    dying = np.asarray(noise.dying, bool)
    if not dying.any():
        return 0
    omega = np.asarray(noise.omega)[dying]
    slowest = float(np.cbrt(1.0 + beta * (np.min(omega) if alpha > 1.0 else np.max(omega))))
    return max(1, math.ceil(float(shrink_steps(alpha, g_inc, slowest))) + 1)


def record(
    params: Params, noise: Noise, settings: Settings = Settings(), positions=None, *, frame_every: int = 1
) -> Result:
    """One simulation whose ``Result.frames`` holds the reference state after growth, every
    ``frame_every``-th death load step and the end: enough slots for the whole process
    (:func:`_max_load_steps`)."""
    params = validate_params(Params(*(float(v) for v in params)))
    if not is_integer(frame_every) or frame_every < 1:
        raise ParameterError(f"frame_every must be an integer >= 1, got {frame_every!r}")
    steps = _max_load_steps(params.alpha, noise, params.beta, settings.g_inc)
    slots = steps // frame_every + 3
    import dataclasses

    settings = dataclasses.replace(settings, frames=int(slots), frame_every=int(frame_every))
    return simulate(params, noise, settings, positions)


def _frame_indices(frames) -> np.ndarray:
    """Slots of ``frames`` that hold a recorded state, in order (unused slots have load step −1)."""
    return np.flatnonzero(np.asarray(frames.load_step) >= 0)


def _pick_frames(available: np.ndarray, n: int) -> np.ndarray:
    """``n`` of ``available`` evenly spaced, always the first and the last (all if fewer)."""
    if not is_integer(n) or n < 2:
        raise ParameterError(f"frames must be an integer >= 2 (the first and the last state), got {n!r}")
    if len(available) <= n:
        return np.asarray(available)
    return np.asarray(available)[np.round(np.linspace(0, len(available) - 1, n)).astype(int)]


def _limits(frames, r0):
    idx = _frame_indices(frames)
    y = np.asarray(frames.y)[idx]
    size = np.asarray(frames.size)[idx]
    reach = r0 * np.max(size) + r0 * 0.5
    return (y[..., 0].min() - reach, y[..., 0].max() + reach), (y[..., 1].min() - reach, y[..., 1].max() + reach)


def _draw_frame(ax, frames, k: int, dying, *, r0: float = 5.0, limits=None, title: str | None = None):
    """Draw recorded state ``k`` of ``frames`` on ``ax`` (a 3-D scene: its mid-plane slice)."""
    dying = np.asarray(dying, bool)
    alive = np.asarray(frames.alive)[k]
    colours = [
        COLOURS["removed"] if not a else COLOURS["dying"] if d else COLOURS["survivor"] for a, d in zip(alive, dying)
    ]
    y, radii = np.asarray(frames.y)[k], r0 * np.asarray(frames.size)[k]
    if y.shape[-1] == 3:
        z0 = float(np.mean(np.asarray(frames.y)[_frame_indices(frames)[0], :, 2]))
        shown, y, radii = mid_plane_slice(y, radii, z0)
        y, radii, colours, alive_drawn = y[shown], radii[shown], [c for c, s in zip(colours, shown) if s], alive[shown]
        draw_cells(ax, y, radii, colours, dashed=~alive_drawn)
    else:
        draw_cells(ax, y, radii, colours, dashed=~alive)
    if limits is not None:
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
    step = int(np.asarray(frames.load_step)[k])
    n_dying = int(np.sum(alive & dying))
    ax.set_title(title or f"load step {step}: {int(alive.sum())} alive, {n_dying} dying", fontsize=10)


def _legend(ax):
    ax.legend(handles=legend_handles(), loc="upper right", fontsize=7)


def _titles(frames, chosen):
    last = chosen[-1]
    out = []
    for k in chosen:
        step = int(np.asarray(frames.load_step)[k])
        alive = np.asarray(frames.alive)[k]
        what = "after growth" if k == chosen[0] else "end" if k == last else f"load step {step}"
        out.append(f"{what}: {int(alive.sum())} alive")
    return out


def write_gif(
    result: Result,
    dying,
    path,
    *,
    n_frames: int = 24,
    fps: float = 6.0,
    r0: float = 5.0,
    title: str | None = None,
    dpi: int = 72,
) -> tuple[Path, list]:
    """A GIF of ``n_frames`` recorded states of ``result.frames`` (evenly spaced in the recording,
    first and last included; all of them if fewer were recorded). Returns the path and the
    frame slots used."""
    from matplotlib.animation import PillowWriter

    frames = result.frames
    chosen = _pick_frames(_frame_indices(frames), n_frames)
    limits = _limits(frames, r0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(5, 5.2), constrained_layout=True)
    ax = fig.subplots()
    writer = PillowWriter(fps=fps)
    with atomic_path(path) as tmp, writer.saving(fig, tmp, dpi):
        for k, text in zip(chosen, _titles(frames, chosen)):
            ax.cla()
            _draw_frame(ax, frames, int(k), dying, r0=r0, limits=limits, title=f"{title}\n{text}" if title else text)
            _legend(ax)
            writer.grab_frame()
    return path, [int(k) for k in chosen]


def write_snapshot(result: Result, dying, path, *, r0: float = 5.0, title: str | None = None):
    """Before/after PNG: the first recorded state (after growth) and the last (the end)."""
    frames = result.frames
    idx = _frame_indices(frames)
    limits = _limits(frames, r0)
    fig = Figure(figsize=(10, 5), constrained_layout=True)
    axes = fig.subplots(1, 2)
    g = float(result.g)
    n_dying = int(np.sum(np.asarray(dying, bool)))
    _draw_frame(
        axes[0],
        frames,
        int(idx[0]),
        dying,
        r0=r0,
        limits=limits,
        title=f"before: {len(np.asarray(dying))} cells, {n_dying} will die",
    )
    end = f"after: {int(np.asarray(frames.alive)[idx[-1]].sum())} survivors, " + (
        f"g = {g:.4f}" if np.isfinite(g) else "g undefined"
    )
    _draw_frame(axes[1], frames, int(idx[-1]), dying, r0=r0, limits=limits, title=end)
    _legend(axes[1])
    if title:
        fig.suptitle(title)
    save_figure(fig, path, dpi=90)
    return Path(path)


def _write_frame(result: Result, dying, k: int, path, *, r0: float = 5.0, title: str | None = None):
    """One recorded state (slot ``k`` of ``result.frames``) as a PNG."""
    frames = result.frames
    fig = Figure(figsize=(5, 5.2), constrained_layout=True)
    ax = fig.subplots()
    step = int(np.asarray(frames.load_step)[k])
    alive = np.asarray(frames.alive)[k]
    text = f"load step {step}: {int(alive.sum())} alive, {int(np.sum(alive & np.asarray(dying, bool)))} dying"
    _draw_frame(ax, frames, k, dying, r0=r0, limits=_limits(frames, r0), title=f"{title}\n{text}" if title else text)
    _legend(ax)
    save_figure(fig, path, dpi=90)
    return Path(path)


def animate(
    params: Params,
    noise: Noise,
    settings: Settings = Settings(),
    out=".",
    *,
    positions=None,
    n_frames: int = 24,
    fps: float = 6.0,
    frame_every: int = 1,
    still: int | None = None,
    prefix: str = "animation",
) -> Animation:
    """Simulate once, recording frames, and write ``{prefix}.gif`` (``n_frames`` states),
    ``{prefix}_before_after.png`` and ``{prefix}_frame.png`` (GIF frame ``still``, default the
    middle one) into ``out``."""
    _pick_frames(np.arange(2), n_frames)  # validate before simulating
    if not (isinstance(fps, (int, float, np.integer, np.floating)) and np.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be a number > 0, got {fps!r}")
    if still is not None and (not is_integer(still)):
        raise ParameterError(f"still must be an integer index of a GIF frame, got {still!r}")
    if still is not None and not -n_frames <= still < n_frames:
        raise ParameterError(
            f"still must index one of the at most {n_frames} GIF frames (-{n_frames} … {n_frames - 1}), got {still}"
        )
    params = Params(*(float(v) for v in params))
    result = record(params, noise, settings, positions, frame_every=frame_every)
    r0 = settings.material.r0
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    title = f"δ={params.delta:g}, α={params.alpha:g}, β={params.beta:g}"
    n_chosen = len(_pick_frames(_frame_indices(result.frames), n_frames))
    k = n_chosen // 2 if still is None else int(still)
    if not -n_chosen <= k < n_chosen:  # checked before anything is written
        raise ParameterError(
            f"still must index one of the {n_chosen} GIF frames (-{n_chosen} … {n_chosen - 1}), got {still}"
        )
    gif, chosen = write_gif(result, noise.dying, out / f"{prefix}.gif", n_frames=n_frames, fps=fps, r0=r0, title=title)
    snapshot = write_snapshot(result, noise.dying, out / f"{prefix}_before_after.png", r0=r0, title=title)
    frame = _write_frame(result, noise.dying, chosen[k], out / f"{prefix}_frame.png", r0=r0, title=title)
    steps = [int(np.asarray(result.frames.load_step)[c]) for c in chosen]
    return Animation(gif=gif, snapshot=snapshot, frame=frame, n_frames=len(chosen), load_steps=steps, result=result)
