"""``jaxpd observe``: the observed shrinkage ``g`` of a before/after pair of label images, with its
bootstrap standard error, for ``jaxpd calibrate`` (:mod:`jaxpd.model.pairs`)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["HELP", "add_arguments", "cmd_observe"]

HELP = "observed g of a before/after pair of label images: writes observed.json for jaxpd calibrate"

DESCRIPTION = """\
Measure a tissue's shrinkage from two label images of it, before and after cell death: Eq. (11)'s
F and g = sqrt(det F) - 1 (3-D: cbrt) over the cells present in both, a bootstrap standard error
over those cells, the fit's residual and which cells died (present before, gone after). Prints
the 'jaxpd calibrate' command that fits alpha to it. Needs the images extra: pip install 'jaxpd[images]'."""


def add_arguments(p) -> None:
    """The options of ``jaxpd observe``: the two images, how cells are matched, the pixel or voxel size."""
    from ..model.pairs import MATCHES, MIN_COMMON

    p.add_argument("--before", type=Path, required=True, help="label image before cell death (.tif/.tiff, .png, .npy)")
    p.add_argument("--after", type=Path, required=True, help="label image after cell death, of the same tissue")
    p.add_argument(
        "--match",
        choices=MATCHES,
        default="labels",
        help="pair the cells by their label (tracked segmentations) or by the nearest centroid once the "
        f"translation is removed (default labels); at least {MIN_COMMON} cells must be in both",
    )
    p.add_argument("--pixel-size", type=float, default=None, help="2-D images: the pixel's side in μm (> 0)")
    p.add_argument("--voxel-size", default=None, help="3-D stacks: the voxel's sides Z,Y,X in μm, each > 0")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap resamples (default 0)")
    p.add_argument("--out", type=Path, default=Path("out/observe"), help="output folder (default out/observe)")


def _cells(path, args):
    """The centroids (μm), labels and median radius of one image of the pair."""
    import numpy as np

    from ..model.labels import read_labels, scene_from_labels
    from .scene import _spacing

    labels = read_labels(path)
    scene = scene_from_labels(labels, _spacing(args, np.ndim(labels)), allow_pieces=True)
    return scene.positions, scene.labels, scene.r0


def cmd_observe(args) -> int:
    """``jaxpd observe``: 0 when g is defined, 3 when the pair's fit is degenerate (written all the same)."""
    from ..io import write_json
    from ..model.pairs import observe_pair
    from .checks import _out

    before, labels_before, r0 = _cells(args.before, args)
    after, labels_after, _ = _cells(args.after, args)
    seen = observe_pair(before, after, labels_before, labels_after, args.match, reach=r0, seed=args.seed)
    _out(args.out)  # after the pair's refusals: a refused pair leaves no folder behind
    write_json(args.out / "observed.json", {"before": str(args.before), "after": str(args.after), **seen._asdict()})
    print(
        f"g = {seen.g:.6f} ± {seen.se:.2g} (bootstrap over {len(seen.common)} cells in both)   status: {seen.status}"
        f"   fit residual {seen.fit_residual:.3g}"
    )
    print(f"{len(seen.died)} of {len(labels_before)} cells died (d = {seen.d:.3g}): labels {seen.died[:20].tolist()}")
    print(f"wrote {args.out / 'observed.json'}")
    if seen.status != "converged":
        return 3
    size = f"--pixel-size {args.pixel_size:g}" if args.voxel_size is None else f"--voxel-size {args.voxel_size}"
    scene = args.out / "scene.npz"
    print("next, the posterior of α for this tissue, on its own scene:")
    print(f"  jaxpd scene --labels {args.before} {size} --out {scene}")
    print(
        f"  jaxpd calibrate --d {seen.d:.4g} --observed-g {seen.g:.6g} --observed-se {seen.se:.3g} --posterior "
        f"--scene {scene}"
    )
    return 0
