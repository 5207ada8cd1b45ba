"""``posefit synth``: a rendered marker video with its 3D truth, true 2D tracks and config."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import ConfigError, InputError
from ..io import write_poses, write_tracks
from ..io.atomic import OutputBatch, atomic_path, atomic_text, check_output, output_batch
from ..model import Camera, Poses, Skeleton, Tracks
from .boards import Charuco
from .calibrate import camera_toml
from .colors import parse_colors
from .commands import _board, board_length
from .render import (
    Occluder,
    board_poses,
    charuco_poses,
    marker_truth,
    pixel_rays,
    render_charuco,
    render_chessboard,
    render_markers,
    write_video,
)
from .scenes import SCENES

log = logging.getLogger("posefit")


def add_synth_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", choices=sorted(SCENES), help="the motion to film")
    p.add_argument("-o", "--output", required=True, help="video file (.avi lossless, .mp4)")
    p.add_argument("--frames", type=int, default=120)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--size", default="1280x720", help="WIDTHxHEIGHT pixels")
    p.add_argument("--focal", type=float, default=1000.0, help="fx = fy, pixels")
    p.add_argument(
        "--distortion",
        default="-0.12,0.05,0.001,-0.0008,0",
        help="OpenCV coefficients k1,k2,p1,p2[,k3] (0 for none)",
    )
    p.add_argument("--radius", type=float, default=0.02, help="marker radius, metres")
    p.add_argument(
        "--blur",
        type=float,
        default=0.0,
        help="Gaussian blur sigma of the video's frames, pixels (board images stay sharp)",
    )
    p.add_argument("--noise", type=float, default=0.0, help="pixel noise sigma, grey levels")
    p.add_argument(
        "--occlude",
        action="store_true",
        help="during the middle fifth of the frames a vertical bar (the image's height, six "
        "marker radii wide) at the last marker's median x hides every marker behind it: the "
        "last one, and whichever others pass there (the pendulum's pivot, the arm's elbow)",
    )
    p.add_argument("--boards", type=int, default=0, help="also render N board images")
    p.add_argument(
        "--board",
        default="9x6",
        help="chessboard inner corners COLSxROWS; with --charuco, squares (e.g. 10x7)",
    )
    p.add_argument("--square", type=float, default=0.04, help="board square, metres")
    p.add_argument(
        "--charuco",
        metavar="DICT",
        help="render ChArUco boards with this OpenCV dictionary instead (a third of them "
        "partly outside the image)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--colors",
        help='marker colours in skeleton order, e.g. "black,red,blue" (names as in '
        "[track.colors]); also written to the config's [track.colors]",
    )
    p.set_defaults(func=run_synth)


MAX_BLUR_PX = 100.0


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size: expected WIDTHxHEIGHT like 1280x720, got {text!r}") from None
    if w < 16 or h < 16:
        raise InputError(f"--size: too small: {text!r}")
    return w, h


def distortion_fold_px(camera: Camera) -> float:
    """px from the principal point where the radial distortion of ``camera`` stops growing
    with the ray's angle (``r (1 + k1 r² + k2 r⁴ + k3 r⁶)`` at its first maximum; inf where it
    grows up to 3 focal lengths out): a lens model that folds there maps no ray beyond it."""
    k = list(camera.distortion) + [0.0] * 5
    k1, k2, k3 = k[0], k[1], k[4]
    r = np.linspace(0.0, 3.0, 3001)  # undistorted radius, in focal lengths
    rd = r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6)
    falls = np.flatnonzero(np.diff(rd) <= 0)
    return float(rd[falls[0]] * min(camera.fx, camera.fy)) if falls.size else math.inf


def synth_camera(size: tuple[int, int], focal: float, distortion: tuple[float, ...]) -> Camera:
    """A pinhole camera with the principal point a little off centre (as real ones are)."""
    w, h = size
    return Camera(
        "pinhole", fx=focal, fy=focal, cx=w / 2 + 3.5, cy=h / 2 - 2.5, distortion=distortion
    )


def config_toml(
    skeleton: Skeleton, camera: Camera, points: np.ndarray, colors: tuple[str, ...] = ()
) -> str:
    """A config for the scene: its segments, the camera with the root's true (median) depth,
    a depth hint per segment at frame 0 taken from the truth (the "known kind of motion"),
    and the markers' ``colors`` (names) as ``[track.colors]`` if any."""
    lines = [f'root = "{skeleton.root}"', ""]
    for s in skeleton.segments:
        lines += ["[[segments]]", f'parent = "{s.parent}"', f'child = "{s.child}"']
        lines += [f"length = {s.length}", ""]
    for k, s in enumerate(skeleton.segments):
        parent = skeleton.parents[k]
        toward = points[0, k + 1, 2] < points[0, parent, 2]
        lines += ["[[hints]]", "frame = 0", f'child = "{s.child}"']
        lines += [f'depth = "{"toward" if toward else "away"}"', ""]
    if colors:
        lines += ["[track.colors]"]
        lines += [f'{m} = "{c}"' for m, c in zip(skeleton.markers, colors, strict=True)] + [""]
    depth = float(np.median(points[:, 0, 2]))
    return "\n".join(lines) + "\n" + camera_toml(dataclasses.replace(camera, root_depth=depth))


def run_synth(args: argparse.Namespace) -> int:
    size = _size(args.size)
    if not (args.frames >= 1 and 0 < args.fps < math.inf):
        raise InputError("--frames and --fps must be positive")
    if not 0 < args.focal < math.inf:
        raise InputError(f"--focal must be a positive number of pixels, got {args.focal}")
    if not 0 < args.radius < math.inf:
        raise InputError(f"--radius must be a positive length in metres, got {args.radius}")
    for flag, value in (("--blur", args.blur), ("--noise", args.noise), ("--boards", args.boards)):
        if not 0 <= value < math.inf:
            raise InputError(f"{flag} must be >= 0, got {value}")
    # a sigma of 1e6 px rendered for ever; past 255 grey levels the noise is all there is
    for flag, value, top in (("--blur", args.blur, MAX_BLUR_PX), ("--noise", args.noise, 255)):
        if value > top:
            raise InputError(f"{flag} must be at most {top:g}, got {value:g}")
    if args.boards > 0:
        board_length("--square", args.square)
    if args.seed < 0:
        raise InputError(f"--seed must be a whole number >= 0, got {args.seed}")
    for path in synth_outputs(args.output, args.boards):
        check_output(path)
    try:
        dist = tuple(float(v) for v in args.distortion.split(","))
    except ValueError:
        raise InputError(f"--distortion: not numbers: {args.distortion!r}") from None
    if not all(math.isfinite(d) for d in dist):
        raise InputError(f"--distortion: not finite numbers: {args.distortion!r}")
    if dist == (0.0,):
        dist = ()
    elif len(dist) not in (4, 5, 8, 12, 14):
        raise InputError("--distortion: OpenCV takes 4, 5, 8, 12 or 14 coefficients")
    camera = synth_camera(size, args.focal, dist)
    fold = distortion_fold_px(camera)
    corner = max(
        math.hypot(x - camera.cx, y - camera.cy) for x in (0, size[0]) for y in (0, size[1])
    )
    if fold < corner:
        # a real lens does not fold: boards rendered out there calibrated 0.69 px RMS and cy
        # 1.3 % off (1920x1080, f 1000, k1 -0.3), against 0.11 px where it folds out of view
        log.warning(
            "--distortion %s: with --focal %g the lens model folds back %.0f px from the "
            "image centre, inside the image (its corners are %.0f px out): no ray reaches the "
            "pixels beyond, and calibration from boards there is off; give smaller "
            "coefficients or a longer focal length",
            args.distortion,
            args.focal,
            fold,
            corner,
        )
    board = _board_kind(args) if args.boards > 0 else None
    # Board poses first: boards that do not fit in view must stop us before the video is written.
    board_views = _board_views(args, board, camera, size) if board is not None else None
    skeleton, points = SCENES[args.scene](args.frames, args.fps)
    names: tuple[str, ...] = ()
    paint = None
    if args.colors:
        names = tuple(c.strip() for c in args.colors.split(","))
        if len(names) != skeleton.n_markers:
            raise InputError(
                f"--colors: {len(names)} colour(s) for {skeleton.n_markers} markers "
                f"({', '.join(skeleton.markers)})"
            )
        try:
            paint = parse_colors(dict(zip(skeleton.markers, names, strict=True)), skeleton.markers)
        except ConfigError as exc:
            raise InputError(f"--colors: {exc}") from None
    out = Path(args.output)
    stem = out.with_suffix("")
    boards_folder = Path(f"{stem}_boards")
    occluders = []
    if args.occlude:
        uv_all, _ = marker_truth(points, camera, size, args.radius)
        x = float(np.nanmedian(uv_all[:, -1, 0]))
        half = 3 * args.focal * args.radius / float(np.median(points[:, -1, 2]))
        F = args.frames
        occluders.append(Occluder(x - half, 0, x + half, size[1], 2 * F // 5, 3 * F // 5))
    uv, visible = marker_truth(points, camera, size, args.radius, occluders=occluders)
    _warn_out_of_view(args.scene, skeleton, points, uv, camera, size, args.radius)
    frames = render_markers(
        points,
        camera,
        size,
        args.radius,
        blur=args.blur,
        noise=args.noise,
        occluders=occluders,
        seed=args.seed,
        colors=paint,
    )
    # All outputs land together or none does (a config path that is a folder used to stop
    # the run after the video and both CSVs were written).
    with output_batch() as batch:
        n = write_video(out, frames, args.fps)
        rel = points - points[:, :1]
        idx = np.arange(args.frames)
        write_poses(f"{stem}.truth.csv", Poses(skeleton.markers, idx, rel))
        true_uv = np.where(visible[..., None], uv, np.nan)
        write_tracks(
            f"{stem}.true_tracks.csv",
            Tracks(skeleton.markers, idx, true_uv, visible.astype(float), idx / args.fps),
        )
        with atomic_text(f"{stem}.toml") as fh:
            fh.write(config_toml(skeleton, camera, points, names))
        if board_views is not None:
            _write_boards(board_views, boards_folder, batch)
    print(f"{args.scene}: {n} frames {size[0]}x{size[1]} -> {out}")
    print(f"  truth {stem}.truth.csv, true 2D tracks {stem}.true_tracks.csv, config {stem}.toml")
    if board_views is not None:
        print(f"  {board_views[0]} {board_views[2]} -> {boards_folder}/")
    return 0


def _warn_out_of_view(
    scene: str,
    skeleton: Skeleton,
    points: np.ndarray,
    uv: np.ndarray,
    camera: Camera,
    size: tuple[int, int],
    radius: float,
) -> None:
    """Warn of the markers not wholly in the image in some frames (behind the camera, or
    their disc cut by the edge): the video and the true tracks miss them there, which a
    --size smaller than the default at the default focal length did without a word."""
    W, H = size
    z = points[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 0.5 * (camera.fx + camera.fy) * radius / z
        inside = (z > 0) & np.isfinite(uv).all(axis=-1)
        inside &= (uv[..., 0] - r >= 0) & (uv[..., 0] + r <= W - 1)
        inside &= (uv[..., 1] - r >= 0) & (uv[..., 1] + r <= H - 1)
    out = (~inside).sum(axis=0)
    if out.any():
        F = points.shape[0]
        which = ", ".join(
            f"{m} in {int(n)}" for m, n in zip(skeleton.markers, out, strict=True) if n
        )
        log.warning(
            "%s: markers leave the image (or its edge cuts them) in some of the %d frames: %s; "
            "the video and the true tracks lack them there (a larger --size or a smaller "
            "--focal keeps them in view)",
            scene,
            F,
            which,
        )


def synth_outputs(output: str | Path, boards: int) -> list[Path]:
    """The files ``posefit synth -o OUTPUT`` writes (the first board image for the folder)."""
    stem = Path(output).with_suffix("")
    paths = [Path(output)] + [Path(f"{stem}{end}") for end in _COMPANIONS]
    if boards > 0:
        paths.append(Path(f"{stem}_boards") / _board_name(0))
    return paths


_COMPANIONS = (".truth.csv", ".true_tracks.csv", ".toml")


def _board_name(i: int) -> str:
    return f"board_{i:02d}.png"


def _board_kind(args: argparse.Namespace) -> tuple[int, int] | Charuco:
    """The boards to render: chessboard inner corners (cols, rows), or a ChArUco board."""

    cols_rows = _board(args.board)
    if args.charuco is None:
        return cols_rows
    return Charuco(cols_rows, args.square, 0.75 * args.square, args.charuco)


def _board_views(
    args: argparse.Namespace,
    board: tuple[int, int] | Charuco,
    camera: Camera,
    size: tuple[int, int],
) -> tuple[int, Iterator[np.ndarray], str]:
    """(count, the images rendered lazily, a description) of ``args.boards`` views of
    ``board`` through ``camera``; raises before any rendering if they cannot be placed."""
    rays = pixel_rays(camera, size, 2)
    if isinstance(board, Charuco):
        partial = args.boards // 3
        poses = charuco_poses(args.boards - partial, camera, size, board, args.seed, partial)
        images = (render_charuco(camera, size, board, rv, tv, rays) for rv, tv in poses)
        cols, rows = board.squares
        kind = f"ChArUco boards {cols}x{rows} squares ({partial} partial)"
    else:
        poses = board_poses(args.boards, camera, size, board, args.square, seed=args.seed)
        images = (
            render_chessboard(camera, size, board, args.square, rv, tv, rays) for rv, tv in poses
        )
        kind = f"chessboards {board[0]}x{board[1]}"
    return len(poses), images, kind


def _write_boards(
    views: tuple[int, Iterator[np.ndarray], str], folder: Path, batch: OutputBatch
) -> None:
    """The board images of :func:`_board_views` as ``folder/board_NN.png``; the board images
    of an earlier run beyond these are removed (a calibration reads the whole folder)."""
    import cv2

    n, images, _ = views
    for i, img in enumerate(images):
        path = folder / _board_name(i)
        ok, png = cv2.imencode(".png", img)
        if not ok:
            raise InputError("cannot encode an image", path=path)
        with atomic_path(path) as tmp:
            tmp.write_bytes(png.tobytes())
    if folder.is_dir():
        for old in folder.iterdir():
            match = re.fullmatch(r"board_(\d+)\.png", old.name)
            if match and int(match.group(1)) >= n:
                batch.remove_stale(old)
