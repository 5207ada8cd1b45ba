"""The video subcommands of the ``posefit`` CLI: ``track``, ``calibrate``, ``synth``.

``register(subparsers)`` adds them to the lead's parser; each ``run_*`` returns an exit status
and lets a :class:`posefit.errors.PosefitError` propagate for the CLI to print as one line.
Progress goes to standard error from here, never from the library.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..config import load_config
from ..errors import InputError
from ..io import read_tracks, write_tracks
from ..io.atomic import check_output, is_stdout, output_batch


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``track``, ``calibrate`` and ``synth`` to ``subparsers``."""
    p = subparsers.add_parser(
        "track",
        help="find and follow the markers in a video, write a tracks CSV",
        description="Track round contrasting markers through VIDEO and write the tracks CSV "
        "(raw pixels; the config's [camera] distortion is removed later, in the solve). "
        "Detector and association settings come from the config's [track] table.",
    )
    p.add_argument("video", help="the video file")
    p.add_argument("-c", "--config", required=True, help="skeleton TOML naming the markers")
    p.add_argument("-o", "--output", required=True, help="tracks CSV to write")
    p.add_argument(
        "--labels",
        help="tracks CSV placing the markers (approximately) in one frame or more, to tell "
        "them apart; a later frame placing some markers (e.g. two that swapped) puts those "
        "right from there on",
    )
    p.add_argument("--rrd", help="also write a rerun recording of the frames and detections")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run_track)

    p = subparsers.add_parser(
        "calibrate",
        help="camera intrinsics and distortion from chessboard or ChArUco images or a video",
        description="Calibrate a pinhole camera from views of a chessboard, or of a ChArUco "
        "board (--charuco): a folder, glob or text list of images, or a video (frames sampled "
        "evenly). "
        "Writes a [camera] table.",
    )
    p.add_argument(
        "source",
        help="folder, glob ('boards/*.png'), image list (a .txt of image paths, one a line, "
        "relative to its folder) or video file",
    )
    p.add_argument(
        "--board",
        required=True,
        help="chessboard: INNER CORNERS COLSxROWS, e.g. 9x6 for a board of 10x7 squares; "
        "with --charuco: SQUARES COLSxROWS, e.g. 10x7",
    )
    p.add_argument("--square", required=True, type=float, help="square side in metres")
    p.add_argument(
        "--charuco",
        metavar="DICT",
        help="the board is ChArUco, with markers from this OpenCV dictionary, e.g. "
        "DICT_5X5_100 (a view then counts with 6 or more corners: partial boards are used)",
    )
    p.add_argument(
        "--marker",
        type=float,
        metavar="METRES",
        help="ChArUco marker side in metres (default 0.75 x --square)",
    )
    p.add_argument(
        "--legacy",
        action="store_true",
        help="ChArUco board in the layout of OpenCV < 4.6 and calib.io (differs from today's "
        "only for an even number of rows)",
    )
    p.add_argument("-o", "--output", required=True, help="TOML file to write ([camera] table)")
    p.add_argument("--max-views", type=int, default=40, help="frames sampled from a video")
    p.add_argument("--min-views", type=int, default=5, help="boards needed (default 5)")
    p.set_defaults(func=run_calibrate)

    from .synth import add_synth_arguments

    p = subparsers.add_parser(
        "synth",
        help="render a synthetic marker video (and calibration boards) with known 3D truth",
        description="Render round markers moving in 3D through a pinhole camera with "
        "distortion; write the video, the 3D truth (root-relative CSV), the true 2D tracks "
        "and a config; --boards N also renders chessboard (or, with --charuco, ChArUco) images "
        "through the same camera.",
    )
    add_synth_arguments(p)


class _Progress:
    """A progress line on standard error, redrawn at most ten times a second."""

    def __init__(self, label: str, enabled: bool = True):
        self.label, self.enabled, self.last = label, enabled and sys.stderr.isatty(), 0.0

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self.last < 0.1 and done < total):
            return
        self.last = now
        width = 30
        fill = int(width * done / max(total, 1))
        sys.stderr.write(f"\r{self.label} [{'#' * fill}{'.' * (width - fill)}] {done}/{total}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def run_track(args: argparse.Namespace) -> int:
    from .track import track_options, track_video

    _refuse_overwrite([args.video, args.config, args.labels], [args.output, args.rrd])
    config = load_config(args.config)
    options = track_options(config)
    labels = read_tracks(args.labels) if args.labels else None
    progress = _Progress("tracking", not args.quiet)
    start = time.perf_counter()
    try:
        tracks, summary = track_video(
            args.video, config.skeleton, options, labels, progress, camera=config.camera
        )
    finally:
        progress.close()
    elapsed = time.perf_counter() - start
    # The tracks and the recording land together or neither does.
    with output_batch():
        write_tracks(args.output, tracks)
        if args.rrd:
            from .recording import record_tracking

            record_tracking(
                args.rrd, args.video, tracks, options.detector(), color=bool(options.colors)
            )
    # Tracks written to standard output must not get the summary mixed into them.
    say = sys.stderr if is_stdout(args.output) else sys.stdout
    print(
        f"tracked {len(tracks.markers)} marker(s) over {tracks.n_frames} frames "
        f"in {elapsed:.1f} s ({tracks.n_frames / max(elapsed, 1e-9):.0f} frames/s) -> "
        f"{args.output}",
        file=say,
    )
    for line in summary.lines():
        print("  " + line, file=say)
    if args.rrd:
        print(f"recording -> {args.rrd}", file=say)
    return 0


def run_calibrate(args: argparse.Namespace) -> int:
    from .boards import Charuco, Chessboard
    from .calibrate import calibrate_camera, write_camera_toml
    from .reader import image_files, read_images

    cols_rows = _board(args.board)
    for flag, value in (("--min-views", args.min_views), ("--max-views", args.max_views)):
        if value < 1:
            raise InputError(f"{flag} must be at least 1, got {value}")
    board_length("--square", args.square)
    if args.marker is not None:
        board_length("--marker", args.marker)
    if args.charuco is None:
        if args.marker is not None or args.legacy:
            flag = "--marker" if args.marker is not None else "--legacy"
            raise InputError(f"{flag} is for a ChArUco board: give --charuco DICT too")
        board: Chessboard | Charuco = Chessboard(cols_rows, args.square)
    else:
        marker = 0.75 * args.square if args.marker is None else args.marker
        board = Charuco(cols_rows, args.square, marker, args.charuco, args.legacy)
    # -o naming one of the images (board_00.png of the folder given) replaced it with TOML
    _refuse_overwrite([args.source, *(image_files(args.source) or [])], [args.output])
    images, names = read_images(args.source, args.max_views)
    result = calibrate_camera(images, board, names=names, min_views=args.min_views)
    write_camera_toml(args.output, result)
    cam = result.camera
    say = sys.stderr if is_stdout(args.output) else sys.stdout
    print(
        f"calibrated from {result.views_used} of {len(images)} views "
        f"({sum(result.points)} corners): reprojection RMS {result.rms:.3f} px",
        file=say,
    )
    print(
        f"  fx={cam.fx:.2f} fy={cam.fy:.2f} cx={cam.cx:.2f} cy={cam.cy:.2f} px, "
        f"distortion={[round(d, 5) for d in cam.distortion]} -> {args.output}",
        file=say,
    )
    return 0


def _refuse_overwrite(inputs: list[str | None], outputs: list[str | None]) -> None:
    ins = {Path(p).resolve() for p in inputs if p}
    outs: set[Path] = set()
    for out in outputs:
        if not out:
            continue
        if Path(out).resolve() in ins:
            raise InputError("refusing to overwrite an input file", path=out)
        if Path(out).resolve() in outs:
            raise InputError("given for two outputs: each needs its own file", path=out)
        outs.add(Path(out).resolve())
        check_output(out)


BOARD_LENGTHS_M = (1e-4, 10.0)  # a board's square or marker side: 0.1 mm to 10 m


def board_length(flag: str, value: float) -> float:
    """``value`` (metres) if it is a board's square or marker side, else :class:`InputError`
    (OpenCV's calibration failed on an assertion with 1e300 or inf, or 1e-300)."""
    lo, hi = BOARD_LENGTHS_M
    if not lo <= value <= hi:
        raise InputError(
            f"{flag} must be a positive length in metres, {lo:g} to {hi:g}: got {value:g}"
        )
    return value


def _board(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--board: expected COLSxROWS like 9x6, got {text!r}") from None
    if cols < 2 or rows < 2:
        raise InputError(f"--board: need at least 2x2, got {text!r}")
    return cols, rows


def main(argv: list[str] | None = None) -> int:
    """A stand-alone entry for these commands (tests; the real CLI is posefit.cli)."""
    from ..errors import PosefitError

    parser = argparse.ArgumentParser(prog="posefit")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except PosefitError as exc:
        print(f"posefit: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
