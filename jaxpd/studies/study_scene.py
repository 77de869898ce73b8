"""A scene file as the packing of a study: every seed's jobs on the file's cells.

The file's positions are the packing every seed shares, as the hexagonal lattice is: each seed
draws its own ω and death order over the file's N cells and its dying set from ``d``
(:func:`jaxpd.solve.batch.noises_for_seeds`). With ``keep_dying`` the file's own dying set is
every seed's instead (a tissue whose dying cells were observed), so ``d`` is the file's own
fraction and a study over ``d`` is refused. The file's geometry fields travel with it onto every
seed's noise (:func:`scene_seed_noise`, the one place a seed's noise is drawn over a file's cells).
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np

from ..checks import ParameterError
from ..model.packing import OWN_PACKINGS
from ..model.scene import Noise, load_scene, scene_cells, scene_dim

__all__ = ["StudyScene", "load_study_scene", "scene_seed_noise", "check_study_scene", "study_cells", "study_dim"]

GEOMETRY: tuple[str, ...] = ("radius",)
"""The fields of a scene file's :class:`~jaxpd.model.scene.Noise` that are its geometry, not a
seed's draw: copied from the file onto every seed's noise (each cell's own radius). The
positions travel apart, as the ``positions`` every job shares."""


class StudyScene(NamedTuple):
    """A scene file read for a study: ``positions`` (N, D) μm, ``noise`` the file's ω, dying set and
    geometry fields, ``keep_dying`` whether every seed keeps the file's dying set, ``name`` the file
    (for messages and records)."""

    positions: np.ndarray
    noise: Noise
    keep_dying: bool = False
    name: str = "scene"

    @property
    def n_cells(self) -> int:
        """The scene's cells."""
        return int(len(self.positions))

    @property
    def dim(self) -> int:
        """The scene's dimension, 2 or 3."""
        return int(np.shape(self.positions)[-1])

    @property
    def d(self) -> float:
        """The file's own death fraction: its dying cells over its cells."""
        return float(np.mean(self.noise.dying))

    def key(self) -> str:
        """SHA-256 of what the scene adds to a study's numbers: its positions, its geometry fields
        and, when kept, its dying set; two scenes that differ in any of these never share a cache."""
        h = hashlib.sha256(np.ascontiguousarray(self.positions, np.float64).tobytes())
        for name in GEOMETRY:
            value = getattr(self.noise, name)
            h.update(name.encode() + (b"-" if value is None else np.ascontiguousarray(value, np.float64).tobytes()))
        if self.keep_dying:
            h.update(b"dying" + np.ascontiguousarray(self.noise.dying, bool).tobytes())
        return h.hexdigest()

    def check_d(self, d, what: str = "d") -> float:
        """The death fraction of a study on this scene: ``d`` itself, or with ``keep_dying`` the
        file's own fraction (``d`` ``None`` or equal to it, once or as a list of it; another value,
        or several, refused)."""
        if not self.keep_dying:
            return d
        values = None if d is None else np.unique(np.atleast_1d(np.asarray(d, float)))
        if values is not None and (len(values) > 1 or abs(values[0] - self.d) > 1e-12):
            shown = " ".join(f"{v:g}" for v in np.atleast_1d(np.asarray(d, float)))
            raise ParameterError(
                f"{what} {shown}: the scene {self.name} keeps its own dying set (d = {self.d:.6g}, "
                f"{int(np.sum(self.noise.dying))} of {self.n_cells} cells); leave {what} out, or draw the "
                "dying cells from d per seed (without keeping the file's)"
            )
        return self.d


def load_study_scene(path, keep_dying: bool = False) -> StudyScene:
    """The scene file ``path`` (:func:`jaxpd.model.scene.load_scene`, checked) for a study; a file
    with no dying cell is refused with ``keep_dying``, as its death fraction would be 0."""
    positions, noise = load_scene(path)
    scene = StudyScene(positions, noise, bool(keep_dying), str(path))
    if keep_dying and not np.any(noise.dying):
        raise ParameterError(f"scene file {path}: keeping its dying set needs a dying cell; it marks none")
    return scene


def scene_seed_noise(scene_noise: Noise, seed_noise: Noise, keep_dying: bool = False) -> Noise:
    """Every seed's noise on a scene file's cells: ``seed_noise`` (fields (R, N), each seed's own
    ω, death order and streams) with the file's :data:`GEOMETRY` fields copied onto every seed,
    and with ``keep_dying`` the file's dying set for every seed, its death order then putting
    those cells first (each seed's own order among them and among the others), so the mechanisms
    that read the order (the necrotic fraction) pick among the file's dying cells."""
    n_seeds = np.shape(seed_noise.omega)[0]
    every = lambda v: np.broadcast_to(np.asarray(v), (n_seeds, *np.shape(v))).copy()  # noqa: E731
    fields = {name: every(getattr(scene_noise, name)) for name in GEOMETRY if getattr(scene_noise, name) is not None}
    if keep_dying:
        dying = every(np.asarray(scene_noise.dying, bool))
        order = np.lexsort((seed_noise.rank, ~dying), axis=-1)  # the dying first, each seed's order within
        rank = np.empty_like(order)
        np.put_along_axis(rank, order, np.arange(order.shape[-1])[None], axis=-1)
        fields |= {"dying": dying, "rank": rank}
    return seed_noise._replace(**fields)


def check_study_scene(scene: StudyScene | None, settings, positions=None, d=None, design=None) -> None:
    """Refuse a scene beside ``positions`` or beside a packing that draws every seed its own, and,
    where the scene keeps its dying set, a death fraction ``d`` other than its own or a ``design``
    that varies or fixes ``d``."""
    if scene is None:
        return
    if scene.keep_dying and design is not None and ("d" in design.names or "d" in design.fixed_values()):
        raise ParameterError(
            f"the design sets d, but the scene {scene.name} keeps its own dying set (d = {scene.d:.6g}); "
            "leave d out of the design, or draw the dying cells from d per seed"
        )
    if d is not None:
        scene.check_d(d)
    if positions is not None:
        raise ParameterError("positions are given twice, as positions and as the scene's; give one of them")
    if settings.packing in OWN_PACKINGS:
        raise ParameterError(
            f"packing={settings.packing!r} draws every seed its own positions, and a scene gives them: "
            "leave the packing at its default with a scene"
        )


def study_cells(settings, scene: StudyScene | None = None) -> int:
    """The cells of a study's every job: the scene's, else those of the packing ``settings`` describe."""
    return scene_cells(settings) if scene is None else scene.n_cells


def study_dim(settings, scene: StudyScene | None = None) -> int:
    """The dimension of a study's scene, else that of its packing."""
    return scene_dim(settings) if scene is None else scene.dim
