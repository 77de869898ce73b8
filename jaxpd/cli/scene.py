"""``jaxpd scene``: a scene file from a segmented microscope image (a label image), with the
picture of how the model reads it and a record of what was measured (:mod:`jaxpd.model.labels`)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["HELP", "add_arguments", "cmd_scene"]

HELP = "a scene from a segmented image (label image): writes scene.npz, its picture and record"

DESCRIPTION = """\
Read a label image (TIFF, PNG or .npy: one positive integer per cell or nucleus, 0 for
background; a 2-D image or a 3-D stack) and write the scene 'jaxpd simulate --scene' and the
studies' --scene read: the labels' centroids in μm, each cell's measured radius (over the model's
r0 = 5 μm, the scene's radius array) and the dying cells. Simulate a tissue with --beta 0: its cells
start at their measured sizes, and the first relaxation takes the measured positions to the model's
equilibrium. --one-radius gives every cell the radius r0 instead, the scene scaled so that its
median measured radius is r0. Needs the images extra: pip install 'jaxpd[images]'."""


def add_arguments(p) -> None:
    """The options of ``jaxpd scene``: the image, its pixel or voxel size, what a label is, the dying cells."""
    p.add_argument("--labels", type=Path, required=True, help="label image: .tif/.tiff, .png or .npy")
    p.add_argument("--pixel-size", type=float, default=None, help="2-D images: the pixel's side in μm (> 0)")
    p.add_argument(
        "--voxel-size", default=None, help="3-D stacks: the voxel's sides Z,Y,X in μm, each > 0 (e.g. 2,0.5,0.5)"
    )
    p.add_argument(
        "--kind",
        choices=("cells", "nuclei"),
        default="cells",
        help="what a label is: a whole cell (its size the equivalent radius of its area, in 3-D its volume) "
        "or a nucleus (its cell the Voronoi region of the centroids within --max-radius) (default cells)",
    )
    p.add_argument(
        "--max-radius",
        type=float,
        default=None,
        help="--kind nuclei: the farthest a nucleus's cell reaches, μm (default twice the median nucleus radius)",
    )
    p.add_argument(
        "--dying",
        default=None,
        help="the dying cells: labels separated by commas (3,17,42), or a second label image whose positive "
        "pixels cover them (e.g. caspase-positive cells; a cell dies when it covers more than half of it)",
    )
    p.add_argument("--d", type=float, default=None, help="instead of --dying: the fraction of dying cells, in [0, 1]")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise ω(r) and of the --d draw (default 0)")
    p.add_argument(
        "--drop-border",
        action="store_true",
        help="leave out the labels touching the image's edge (default: kept; their sizes are cut by the edge)",
    )
    p.add_argument(
        "--allow-pieces",
        action="store_true",
        help="accept a scene the horizon splits into separate clusters (default: refused, naming the isolated labels)",
    )
    p.add_argument(
        "--one-radius",
        action="store_true",
        help="give every cell the model's radius r0 = 5 μm, the positions scaled so that the median measured "
        "radius is r0 (default: each cell its own measured radius, the positions in μm as measured)",
    )
    p.add_argument(
        "--out", type=Path, default=Path("scene.npz"), help="scene file (default scene.npz; also .json, .png)"
    )


def _spacing(args, ndim: int):
    """The pixel size (2-D) or voxel size Z,Y,X (3-D) of the flags, refused when it is the other one's."""
    from ..checks import ParameterError

    if ndim == 2:
        if args.voxel_size is not None:
            raise ParameterError("--voxel-size is for 3-D stacks; a 2-D image takes --pixel-size")
        if args.pixel_size is None:
            raise ParameterError("a 2-D image needs --pixel-size (μm)")
        return args.pixel_size
    if args.voxel_size is None:
        raise ParameterError("a 3-D stack needs its voxel size: --voxel-size Z,Y,X (μm)")
    try:
        return tuple(float(v) for v in args.voxel_size.split(","))
    except ValueError:
        raise ParameterError(f"--voxel-size must be three numbers Z,Y,X in μm, got {args.voxel_size!r}") from None


def _dying(text):
    """``--dying``: ``None``, a label image (a file that exists) or the list of labels."""
    from ..checks import ParameterError
    from ..model.labels import read_labels

    if text is None:
        return None
    if Path(text).is_file():
        return read_labels(text)
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(f"--dying must be labels separated by commas or an image file, got {text!r}") from None


def _record(args, scene, model, labels_shape) -> dict:
    """``OUT.json``: what was read and measured, in μm, the model's r0 and the scaling to it
    (1 unless ``--one-radius``)."""
    from ..model.params import Material

    return {
        "labels_file": str(args.labels),
        "image_shape": list(labels_shape),
        "kind": args.kind,
        "n_cells": len(scene.labels),
        "n_dying": int(scene.noise.dying.sum()),
        "labels": scene.labels,
        "radii_um": scene.radii,
        "median_radius_um": scene.r0,
        "radii": "one (r0)" if args.one_radius else "own",
        "scale_to_model": model.r0 / scene.r0 if args.one_radius else 1.0,
        "model_r0_um": Material().r0,
        "border_labels": scene.border,
        "border_dropped": bool(args.drop_border),
        "isolated_labels": scene.isolated,
        "pieces": scene.pieces,
    }


def _picture(path, labels, scene, spacing) -> None:
    """The scene over the image (a 3-D stack: its maximum projection): each cell a circle of its
    measured radius at its centroid, the dying ones red."""
    import numpy as np
    from matplotlib.figure import Figure

    step = np.broadcast_to(np.atleast_1d(spacing), (labels.ndim,))[::-1][:2]  # μm per pixel along x, y
    image = labels if labels.ndim == 2 else labels.max(axis=0)
    fig = Figure(figsize=(6, 6 * image.shape[0] / image.shape[1]), constrained_layout=True)
    ax = fig.add_subplot()
    ax.imshow(image > 0, cmap="Greys", alpha=0.4, extent=(-0.5, image.shape[1] - 0.5, image.shape[0] - 0.5, -0.5))
    for (x, y), r, dies in zip(scene.positions[:, :2] / step, scene.radii / step[0], scene.noise.dying):
        ax.add_patch(_circle((x, y), r, "tab:red" if dies else "tab:blue"))
    ax.set_title(
        f"{len(scene.labels)} cells, {int(scene.noise.dying.sum())} dying (red), median radius {scene.r0:.3g} μm"
    )
    ax.set_xlabel("x (pixels)")
    ax.set_ylabel("y (pixels)")
    fig.savefig(path, dpi=120)


def _circle(centre, radius, colour):
    """One cell of the picture: an outlined disc."""
    from matplotlib.patches import Circle

    return Circle(centre, radius, fill=False, edgecolor=colour, linewidth=1.0)


def cmd_scene(args) -> int:
    """``jaxpd scene``: 0 when the scene is written (every refusal exits 2 before anything is)."""
    import numpy as np

    from ..io import write_json
    from ..model.labels import in_model_units, read_labels, scene_from_labels
    from ..model.params import Material
    from ..model.scene import save_scene

    labels = read_labels(args.labels)
    spacing = _spacing(args, np.ndim(labels))
    scene = scene_from_labels(
        labels,
        spacing,
        args.kind,
        dying=_dying(args.dying),
        d=args.d,
        seed=args.seed,
        drop_border=args.drop_border,
        max_radius=args.max_radius,
        allow_pieces=args.allow_pieces,
    )
    model = in_model_units(scene, Material().r0) if args.one_radius else scene
    save_scene(args.out, model.positions, model.noise)
    write_json(args.out.with_suffix(".json"), _record(args, scene, model, np.shape(labels)))
    _picture(args.out.with_suffix(".png"), np.asarray(labels), scene, spacing)
    cells = f"{len(scene.labels)} cells ({int(scene.noise.dying.sum())} dying) in {np.ndim(labels)}-D"
    if args.one_radius:
        print(
            f"{cells}, median radius {scene.r0:.3g} μm; written scaled by {model.r0 / scene.r0:.4g} so that radius "
            f"is the model's r0 = {model.r0:g} μm (every cell has r0: the measured radii are in "
            f"{args.out.with_suffix('.json')}, not used)"
        )
    else:
        radii = f"radii {scene.radii.min():.3g} to {scene.radii.max():.3g} μm (median {scene.r0:.3g})"
        print(f"{cells}, each at its measured radius: {radii}, over the model's r0 = {Material().r0:g} μm")
    print(
        f"border labels: {len(scene.border)} ({'dropped' if args.drop_border else 'kept'}); cells with no horizon "
        f"partner: {len(scene.isolated)}; pieces: {len(scene.pieces)}"
    )
    print(f"wrote {args.out}, {args.out.with_suffix('.json')}, {args.out.with_suffix('.png')}")
    print(f"next: jaxpd simulate --scene {args.out}" + ("" if args.one_radius else " --beta 0"))
    return 0
