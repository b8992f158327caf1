"""``lsgsfw render MAP.ply``: render a 3DGS map at one pose to PNG + expected depth and alpha ``.npy``.

Pose and intrinsics come either from a COLMAP model (``--colmap MODEL_DIR --image NAME``; a
distorted camera renders as the pinhole camera of its undistorted images, as the pipeline uses
it) or from the command line (``--pose qw qx qy qz tx ty tz --intrinsics fx fy cx cy --size W H``,
``cam_from_world`` as in COLMAP's images.txt). Next to ``OUT.png`` it writes ``OUT.depth.npy``
(``[H, W]`` float32 expected depth, 0 where nothing was hit) and ``OUT.alpha.npy`` (``[H, W]``).
The renderer is any registered one (``--renderer NAME``, default ``torch``), configured from its
schema defaults and ``--renderer-option KEY=VALUE``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ..errors import OneLineArgumentParser


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineArgumentParser(prog="lsgsfw render", description=__doc__.split("\n\n")[0])
    parser.add_argument("map", type=Path, help="3DGS map (Inria PLY)")
    parser.add_argument("--out", type=Path, required=True, help="output image (.png/.jpg); depth/alpha .npy beside it")
    parser.add_argument("--colmap", type=Path, help="COLMAP model folder (cameras + images, .bin or .txt)")
    parser.add_argument("--image", help="image name in the COLMAP model whose pose and camera to render")
    parser.add_argument("--pose", type=float, nargs=7, metavar=("QW", "QX", "QY", "QZ", "TX", "TY", "TZ"), help="cam_from_world")
    parser.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"))
    parser.add_argument("--size", type=int, nargs=2, metavar=("W", "H"))
    parser.add_argument("--scale", type=float, default=1.0, help="render at this fraction of the camera's resolution")
    parser.add_argument("--background", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("R", "G", "B"))
    parser.add_argument("--renderer", default="torch", help="registered renderer to use (see `lsgsfw plugins`)")
    parser.add_argument(
        "--renderer-option", action="append", default=[], metavar="KEY=VALUE", help="renderer config override (repeatable)"
    )
    parser.add_argument("--sh-degree", type=int, help="SH bands to use (-1: all in the map); sets sh_degree")
    parser.add_argument("--antialiased", action="store_true", help="opacity compensation of the 2D low-pass; sets antialiased")
    return parser


def view_from_colmap(model_dir: Path, image_name: str):
    """(Camera, cam_from_world [4, 4] float64) of image ``image_name`` in the COLMAP model ``model_dir``."""
    from ..io.colmap import pinhole_camera, read_model

    cameras, images, _ = read_model(model_dir, with_points3D=False)
    matches = [img for img in images.values() if img.name == image_name]
    if not matches:
        names = sorted(img.name for img in images.values())
        preview = ", ".join(names[:5]) + (" ..." if len(names) > 5 else "")
        raise SystemExit(f"lsgsfw render: no image named {image_name!r} in {model_dir} ({len(names)} images: {preview})")
    image = matches[0]
    colmap_camera = cameras[image.camera_id]
    if colmap_camera.is_distorted:
        from ..io.undistort import Undistorter

        camera = Undistorter(colmap_camera).camera
    else:
        camera = pinhole_camera(colmap_camera)
    return camera, image.cam_from_world().double()


def view_from_arguments(args):
    from ..geometry import pose_from_qvec_tvec
    from ..types import Camera

    missing = [flag for flag, value in (("--intrinsics", args.intrinsics), ("--size", args.size)) if value is None]
    if missing:
        raise SystemExit(f"lsgsfw render: --pose needs {' and '.join(missing)}")
    qvec, tvec = args.pose[:4], args.pose[4:]
    if np.linalg.norm(qvec) < 1e-12:
        raise SystemExit(f"lsgsfw render: --pose quaternion {qvec} has zero norm")
    width, height = args.size
    if width < 1 or height < 1:
        raise SystemExit(f"lsgsfw render: --size {width} {height} must be positive")
    fx, fy, cx, cy = args.intrinsics
    if not (fx > 0 and fy > 0 and np.isfinite([fx, fy, cx, cy]).all()):  # NaN fails the comparisons too
        raise SystemExit(f"lsgsfw render: --intrinsics {fx} {fy} {cx} {cy} needs finite values and focal lengths > 0")
    camera = Camera.from_fxfycxcy(width, height, fx, fy, cx, cy)
    return camera, pose_from_qvec_tvec(qvec, tvec)


def build_renderer(args):
    """The renderer ``--renderer`` built through the registry from its schema defaults and the
    overrides; an unknown name or key fails with what is available."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from ..plugin import UnknownComponentError, get_registry

    overrides = list(args.renderer_option)
    if args.sh_degree is not None:
        overrides.append(f"sh_degree={args.sh_degree}")
    if args.antialiased:
        overrides.append("antialiased=true")
    try:  # the registry merges the options onto the renderer's schema: an unknown key or a bad value fails there
        return get_registry().create("renderer", OmegaConf.merge({"name": args.renderer}, OmegaConf.from_dotlist(overrides)))
    except UnknownComponentError as exc:
        raise SystemExit(f"lsgsfw render: {exc}") from None
    except OmegaConfBaseException as exc:
        raise SystemExit(f"lsgsfw render: bad option for renderer {args.renderer!r}: {exc}") from None


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def output_paths(out: Path) -> tuple[Path, Path, Path]:
    """(image, depth .npy, alpha .npy) paths for ``--out``."""
    stem = out.with_suffix("")
    return out, Path(f"{stem}.depth.npy"), Path(f"{stem}.alpha.npy")


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if (args.colmap is None) == (args.pose is None):
        raise SystemExit("lsgsfw render: give either --colmap MODEL_DIR --image NAME or --pose ... --intrinsics ... --size W H")
    if args.colmap is not None and not args.image:
        raise SystemExit("lsgsfw render: --colmap needs --image NAME")
    if args.out.suffix.lower() not in IMAGE_SUFFIXES:
        raise SystemExit(f"lsgsfw render: --out {args.out} needs an image extension ({', '.join(IMAGE_SUFFIXES)})")
    if not 0 < args.scale < float("inf"):
        raise SystemExit(f"lsgsfw render: --scale {args.scale} must be finite and > 0")

    from ..io.images import write_image
    from ..io.ply import read_ply

    renderer = build_renderer(args)  # before reading the map: a bad option fails at once
    camera, cam_from_world = view_from_colmap(args.colmap, args.image) if args.colmap else view_from_arguments(args)
    if args.scale != 1.0:
        camera = camera.scaled(args.scale)
    scene = read_ply(args.map)
    start = time.perf_counter()
    with torch.no_grad():
        out = renderer.render(scene, camera, cam_from_world, background=torch.tensor(args.background))
    seconds = time.perf_counter() - start
    image_path, depth_path, alpha_path = output_paths(args.out)
    write_image(image_path, out.rgb)
    np.save(depth_path, out.depth.float().numpy())
    np.save(alpha_path, out.alpha.float().numpy())
    print(
        f"{image_path}: {camera.width}x{camera.height}, {out.num_visible} of {len(scene)} Gaussians visible, "
        f"{1000 * seconds:.0f} ms; depth {depth_path.name}, alpha {alpha_path.name}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
