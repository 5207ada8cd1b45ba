"""Video front end benchmark: tracking speed, centroid accuracy, identity keeping on the CMU
walk, calibration accuracy, and video -> 3D against tracks from the truth (the arm; the
walk with every marker drawn and with the markers the body hides left undrawn).

Run: PYTHONPATH=src /work/venv/bin/python bench/tracking.py [--quick] [--window N]
[--no-repair] (``--window 0``: identities settled frame by frame only, as before parting
markers were settled over an episode; ``--no-repair``: without the identity repair).
Prints tables (medians over repeats where timed). Targets (issue 5): >= 100 frames/s at
1280x720, centroid RMS < 0.3 px, no identity swaps on the walk, fx/fy/cx/cy within 0.5 %,
reprojection RMS < 0.3 px, video -> 3D MPJPE within 10 % of the tracks-from-truth result.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from posefit.config import parse_config
from posefit.metrics import mpjpe_mm
from posefit.model import Camera, Tracks
from posefit.pipeline import solve
from posefit.video.boards import Charuco
from posefit.video.calibrate import calibrate_camera
from posefit.video.detect import detect_markers
from posefit.video.render import (
    board_poses,
    charuco_poses,
    marker_truth,
    pixel_rays,
    render_charuco,
    render_chessboard,
    render_markers,
    write_video,
)
from posefit.video.scenes import arm
from posefit.video.track import TrackOptions, associate, track_video

SIZE = (1280, 720)
DEPTH = 3.0  # m, the nearest marker: the walker fills about two thirds of the frame height
CAMERA = Camera(
    "pinhole",
    fx=1000.0,
    fy=1000.0,
    cx=643.5,
    cy=357.5,
    distortion=(-0.12, 0.05, 0.001, -0.0008, 0.0),
)
# Noise draws of the tracks from the truth per row of the walk's video -> 3D table: one
# draw's MPJPE varies by 20 % (its sign decisions), more than the target's 10 %.
TRUTH_DRAWS = 3
MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "mocap" / "scaled_131_01.bvh"


def table(title: str, header: list[str], rows: list[list[object]]) -> None:
    cells = [header] + [[f"{v:.3f}" if isinstance(v, float) else str(v) for v in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    print(f"\n{title}")
    for k, r in enumerate(cells):
        print("| " + " | ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) + " |")
        if k == 0:
            print("|" + "|".join("-" * (w + 2) for w in widths) + "|")


def walk_scene(step: int = 4, yaw_deg: float = 45.0):
    """The CMU walk (body17) in camera coordinates (OpenCV axes), 30 fps, seen from
    ``yaw_deg`` off the side (0: side-on, the hips hide each other all along; 45: front-
    oblique, arms and legs crossing in the image; 90: from the front)."""
    from posefit.mocap import load_clip

    clip = load_clip(MOCAP, "body17")
    world = clip.world[::step]
    # BVH world: Y up, walking along +Z. Camera X = world +Z, camera Y = world -Y (down),
    # camera Z = X x Y = world +X: the camera looks across the walk from x = -3.5 m.
    cam = np.stack([world[..., 2], -world[..., 1], world[..., 0]], axis=-1)
    centre = np.array([np.mean(cam[..., 0]), np.mean(cam[..., 1]), 0.0])
    cam = cam - centre + np.array([0.0, 0.0, DEPTH - np.min(cam[..., 2])])
    mid = cam.mean(axis=(0, 1))
    a = np.radians(yaw_deg)
    turn = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    cam = (cam - mid) @ turn.T + mid
    from posefit.model import Segment
    from posefit.skeleton import make_skeleton

    lengths = np.median(
        np.linalg.norm(
            world[:, [clip.markers.index(c) for _, c in clip.pairs]]
            - world[:, [clip.markers.index(p) for p, _ in clip.pairs]],
            axis=-1,
        ),
        axis=0,
    )
    skeleton = make_skeleton(
        clip.pairs[0][0],
        [Segment(p, c, float(L)) for (p, c), L in zip(clip.pairs, lengths, strict=True)],
    )
    order = [clip.markers.index(m) for m in skeleton.markers]
    return skeleton, cam[:, order], clip.fps / step


def centroid_rms(uv_det: np.ndarray, uv_true: np.ndarray, mask: np.ndarray) -> float:
    err = np.linalg.norm(uv_det - uv_true, axis=-1)[mask]
    return float(np.sqrt(np.nanmean(err**2)))


def detection_rms(dets, uv_true: np.ndarray, mask: np.ndarray, tol: float = 3.0) -> float:
    """RMS px from each true centre in ``mask`` (F, M) to the nearest detection within
    ``tol`` px: the detector's accuracy, whatever the identities."""
    err = []
    for f, m in zip(*np.nonzero(mask), strict=True):
        if len(dets[f]):
            e = float(np.min(np.linalg.norm(dets[f].xy - uv_true[f, m], axis=1)))
            if e < tol:
                err.append(e)
    return float(np.sqrt(np.mean(np.square(err)))) if err else float("nan")


def isolated(uv: np.ndarray, r: np.ndarray, visible: np.ndarray, clear: float = 3.0) -> np.ndarray:
    """(F, M) bool: visible markers whose disc is ``clear`` px from every other disc."""
    d = np.linalg.norm(uv[:, :, None] - uv[:, None, :], axis=-1)
    gap = d - r[:, :, None] - r[:, None, :]
    np.einsum("fmm->fm", gap)[:] = np.inf
    return visible & (np.nan_to_num(gap, nan=np.inf).min(axis=2) > clear)


RADIUS = 0.015  # m: 3 cm markers, 3 to 5 px in radius here


def bench_speed_and_accuracy(tmp: Path, quick: bool, options: TrackOptions) -> None:
    rows_acc, rows_speed = [], []
    videos: dict[int, tuple] = {}
    radius = RADIUS
    for yaw, noise, blur in (
        (45, 0.0, 0.0),
        (45, 2.0, 0.0),
        (45, 5.0, 1.0),
        (30, 2.0, 0.0),
        (60, 2.0, 0.0),
        (90, 2.0, 0.0),
        (0, 2.0, 0.0),
    ):
        skeleton, pts, fps = walk_scene(yaw_deg=yaw)
        if quick:
            pts = pts[:80]
        F, M = pts.shape[:2]
        frames = list(render_markers(pts, CAMERA, SIZE, radius, noise=noise, blur=blur, seed=1))
        uv, vis = marker_truth(pts, CAMERA, SIZE, radius)
        r = 0.5 * (CAMERA.fx + CAMERA.fy) * radius / pts[..., 2]
        iso = isolated(uv, r, vis)
        t0 = time.perf_counter()
        dets = [detect_markers(f) for f in frames]
        t_detect = time.perf_counter() - t0
        labels = Tracks(skeleton.markers, np.array([0]), uv[:1], np.ones((1, M)))
        t0 = time.perf_counter()
        tracks, _summary = associate(dets, skeleton, options, labels)
        t_assoc = time.perf_counter() - t0
        ok = np.isfinite(tracks.uv[..., 0])
        rms = detection_rms(dets, uv, iso)
        swaps, episodes = count_swaps(tracks.uv, uv, vis)
        gaps = int((vis & ~ok).sum())
        own = int((ok & (np.linalg.norm(tracks.uv - uv, axis=-1) < 3.0)).sum())
        invented = int((~vis & ok).sum())
        rows_acc.append(
            [
                yaw,
                noise,
                blur,
                f"{F}x{M}",
                rms,
                f"{swaps} ({episodes})",
                int((ok & vis).sum()),
                own,
                int(vis.sum()),
                gaps,
                invented,
            ]
        )
        rows_speed.append([yaw, noise, blur, F / t_detect, F / t_assoc, F / (t_detect + t_assoc)])
        if noise == 2.0 and yaw in (45, 0):
            videos[yaw] = (skeleton, pts, uv, vis)
            write_video(tmp / f"walk{yaw}.mp4", frames, fps)
            write_video(tmp / f"walk{yaw}.avi", frames, fps)
    table(
        "Tracking the CMU walk 131_01 (body17, 3 cm markers, 1280x720, labels at frame 0): "
        "centroid error of the detections of isolated markers; swaps: marker-frames on "
        "another marker's spot "
        "(episodes); on own spot: tracked within 3 px of the marker's own true centre",
        ["view yaw", "noise", "blur px", "frames x markers", "centroid RMS px", "swaps", "tracked",
         "on own spot", "visible", "visible not tracked", "tracked not visible"],
        rows_acc,
    )  # fmt: skip
    table(
        "Speed on decoded frames (frames/s, one core)",
        ["view yaw", "noise", "blur px", "detect", "associate", "detect + associate"],
        rows_speed,
    )
    rows = []
    for yaw, (skeleton, pts, uv, vis) in sorted(videos.items(), reverse=True):
        F, M = pts.shape[:2]
        labels = Tracks(skeleton.markers, np.array([0]), uv[:1], np.ones((1, M)))
        for video in (tmp / f"walk{yaw}.mp4", tmp / f"walk{yaw}.avi"):
            times = []
            for _ in range(3 if yaw == 45 else 1):
                t0 = time.perf_counter()
                tracks, _ = track_video(str(video), skeleton, options, labels)
                times.append(time.perf_counter() - t0)
            bare, _ = track_video(str(video), skeleton, replace(options, repair=False), labels)
            with_repair = "{} ({})".format(*count_swaps(tracks.uv, uv, vis))
            without = "{} ({})".format(*count_swaps(bare.uv, uv, vis))
            rows.append([yaw, video.suffix, F / float(np.median(times)), with_repair, without])
    table(
        "End to end, decode included (posefit track; frames/s: median of 3 at 45 deg), 2 px "
        "noise: swapped marker-frames (episodes) with the identity repair and without",
        ["view yaw", "file", "frames/s", "swaps", "swaps, no repair"],
        rows,
    )


def on_other(uv_tr: np.ndarray, uv_true: np.ndarray, tol: float = 3.0) -> np.ndarray:
    """(F, M) index of the marker whose true spot track m sits on (not its own), else -1."""
    F, M = uv_tr.shape[:2]
    out = np.full((F, M), -1)
    for f in range(F):
        for m in range(M):
            if not np.isfinite(uv_tr[f, m, 0]):
                continue
            d = np.linalg.norm(uv_true[f] - uv_tr[f, m], axis=-1)
            own = d[m] if np.isfinite(d[m]) else np.inf
            d[m] = np.inf
            if own > tol and np.nanmin(d) < tol:
                out[f, m] = int(np.nanargmin(d))
    return out


# A marker scheme a gait lab would stick on: the left side red, the right side blue, and
# along the midline neighbours alternating black and green (BGR).
SIDE_COLORS = {"left": (40, 40, 220), "right": (220, 60, 30)}
MIDLINE = {"spine": (50, 160, 30), "neck": (50, 160, 30)}
INK = (30, 30, 30)


def marker_colors(markers: tuple[str, ...]) -> np.ndarray:
    """(M, 3) BGR of :data:`SIDE_COLORS` / :data:`MIDLINE` per marker name."""
    return np.array([SIDE_COLORS.get(m.split("_")[0], MIDLINE.get(m, INK)) for m in markers])


def _colour_walk(yaw: float, quick: bool):
    """The walk seen from ``yaw`` (shortened with ``quick``): skeleton, points, fps, the
    true image positions and visibility, frame-0 labels and the markers' colours."""
    skeleton, pts, fps = walk_scene(yaw_deg=yaw)
    if quick:
        pts = pts[:80]
    M = pts.shape[1]
    uv, vis = marker_truth(pts, CAMERA, SIZE, RADIUS)
    labels = Tracks(skeleton.markers, np.array([0]), uv[:1], np.ones((1, M)))
    return skeleton, pts, fps, uv, vis, labels, marker_colors(skeleton.markers)


def _tally(tracks: Tracks, uv: np.ndarray, vis: np.ndarray, frames_per_s: float) -> list:
    """Swapped marker-frames (episodes), tracked visible marker-frames, and a speed."""
    swaps, episodes = count_swaps(tracks.uv, uv, vis)
    ok = np.isfinite(tracks.uv[..., 0])
    return [f"{swaps} ({episodes})", int((ok & vis).sum()), f"{frames_per_s:.0f}"]


def bench_colors(tmp: Path, quick: bool, options: TrackOptions) -> None:
    """The walk with the markers told apart by colour (``[track.colors]``) against the same
    discs all one grey: swaps, tracked marker-frames, detection speed on decoded frames;
    then the coloured discs written to a video file and tracked end to end, with and
    without the colours."""
    import cv2

    rows = []
    views = ((0, 2.0, 0.0), (30, 2.0, 0.0), (45, 2.0, 0.0), (45, 5.0, 1.0), (60, 2.0, 0.0),
             (90, 2.0, 0.0))  # fmt: skip
    for yaw, noise, blur in views:
        skeleton, pts, _fps, uv, vis, labels, colors = _colour_walk(yaw, quick)
        row = [yaw, noise, blur]
        for use in (False, True):
            paint = colors if use else None
            frames = list(
                render_markers(pts, CAMERA, SIZE, RADIUS, noise=noise, blur=blur, seed=1,
                               colors=paint)
            )  # fmt: skip
            t0 = time.perf_counter()
            dets = [
                detect_markers(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), None, None, f)
                if use
                else detect_markers(f)
                for f in frames
            ]
            speed = len(frames) / (time.perf_counter() - t0)
            opts = replace(options, colors=tuple(map(tuple, colors)) if use else ())
            tracks, _ = associate(dets, skeleton, opts, labels)
            row += _tally(tracks, uv, vis, speed)
        rows.append(row)
    table(
        "Colour-coded markers on the walk (left red, right blue, spine and neck green, the "
        "rest black), labels at frame 0: swapped marker-frames (episodes), tracked visible "
        "marker-frames, detection frames/s on decoded 1280x720 frames",
        [
            "yaw", "noise", "blur", "grey swaps", "grey tracked", "grey det/s",
            "colour swaps", "colour tracked", "colour det/s",
        ],
        rows,
    )  # fmt: skip
    rows = []
    for yaw in (0, 45):
        skeleton, pts, fps, uv, vis, labels, colors = _colour_walk(yaw, quick)
        for ext in (".mp4", ".avi"):
            video = tmp / f"walk_colors_{yaw}{ext}"
            frames = render_markers(pts, CAMERA, SIZE, RADIUS, noise=2.0, seed=1, colors=colors)
            write_video(video, frames, fps)
            row = [yaw, ext]
            for use in (False, True):
                opts = replace(options, colors=tuple(map(tuple, colors)) if use else ())
                t0 = time.perf_counter()
                tracks, _ = track_video(str(video), skeleton, opts, labels)
                row += _tally(tracks, uv, vis, len(pts) / (time.perf_counter() - t0))
            rows.append(row)
    table(
        "The coloured walk from a video file (2 px noise), `posefit track` end to end: read "
        "in grey or with [track.colors]; swapped marker-frames (episodes), tracked, frames/s",
        [
            "yaw", "file", "grey swaps", "grey tracked", "grey fps", "colour swaps",
            "colour tracked", "colour fps",
        ],
        rows,
    )  # fmt: skip


def count_swaps(
    uv_tr: np.ndarray, uv_true: np.ndarray, vis: np.ndarray, tol: float = 3.0
) -> tuple[int, int]:
    """Marker-frames where a track sits on another marker's true position, not its own, and
    the number of such episodes (a swap that lasts counts once)."""
    on = on_other(uv_tr, uv_true, tol) >= 0
    episodes = int(on[0].sum() + (on[1:] & ~on[:-1]).sum())
    return int(on.sum()), episodes


def bench_calibration(quick: bool) -> None:
    """Chessboard and ChArUco (the same 9x6 inner corners, 4 cm squares) through one camera:
    15 whole-board views each, then ChArUco with 5 of them replaced by partial views (30-70 %
    of the corners in the image, the board cut by an edge)."""
    rows = []
    rays = pixel_rays(CAMERA, SIZE, 3)
    charuco = Charuco((10, 7), 0.04, 0.03, "DICT_4X4_50")
    kinds = ("chessboard", "charuco", "charuco 10+5 partial")
    for seed in range(2 if quick else 5):
        for kind in kinds:
            if kind == "chessboard":
                poses = board_poses(15, CAMERA, SIZE, (9, 6), 0.04, seed=seed)
                images = [render_chessboard(CAMERA, SIZE, (9, 6), 0.04, *p, rays) for p in poses]
                board = None
            else:
                partial = 5 if "partial" in kind else 0
                poses = charuco_poses(15 - partial, CAMERA, SIZE, charuco, seed, partial)
                images = [render_charuco(CAMERA, SIZE, charuco, *p, rays) for p in poses]
                board = charuco
            t0 = time.perf_counter()
            res = calibrate_camera(images, (9, 6), 0.04) if board is None else (
                calibrate_camera(images, board)
            )  # fmt: skip
            dt = time.perf_counter() - t0
            c = res.camera
            errs = [
                100 * (getattr(c, k) / getattr(CAMERA, k) - 1) for k in ("fx", "fy", "cx", "cy")
            ]
            rows.append(
                [kind, seed, res.views_used, sum(res.points), *errs, res.rms, c.distortion[0], dt]
            )
    header = ["board", "seed", "views", "corners", "fx %", "fy %", "cx %", "cy %", "RMS px", "k1",
              "time s"]  # fmt: skip
    table(
        "Calibration, 15 rendered views at 1280x720 (true k1 = -0.12), 9x6 inner corners: "
        "chessboard, ChArUco 10x7 squares DICT_4X4_50; errors in %",
        header,
        rows,
    )
    summary = []
    for kind in kinds:
        mine = np.array([r[4:9] for r in rows if r[0] == kind], float)
        summary.append([kind, *np.median(np.abs(mine[:, :4]), axis=0), np.abs(mine[:, :4]).max(),
                        float(np.median(mine[:, 4]))])  # fmt: skip
    table(
        "Calibration summary over seeds: median absolute error % of each, the worst of all four "
        "over seeds, median RMS",
        ["board", "fx %", "fy %", "cx %", "cy %", "worst %", "RMS px"],
        summary,
    )


def bench_video_to_3d(tmp: Path, quick: bool) -> None:
    skeleton, pts = arm(90 if quick else 240, 30.0)
    lines = [f'root = "{skeleton.root}"']
    for s in skeleton.segments:
        lines += [
            "[[segments]]",
            f'parent = "{s.parent}"',
            f'child = "{s.child}"',
            f"length = {s.length}",
        ]
    lines += ["[[hints]]", "frame = 0", 'child = "elbow"', 'depth = "toward"']
    lines += ["[[hints]]", "frame = 0", 'child = "wrist"', 'depth = "toward"']
    import tomllib

    data = tomllib.loads("\n".join(lines))
    data["camera"] = {
        "model": "pinhole", "fx": CAMERA.fx, "fy": CAMERA.fy, "cx": CAMERA.cx, "cy": CAMERA.cy,
        "distortion": list(CAMERA.distortion), "root_depth": float(pts[0, 0, 2]),
    }  # fmt: skip
    config = parse_config(data)
    truth = pts - pts[:, :1]
    rows = []
    rng = np.random.default_rng(0)
    for radius, noise, blur, ext in (
        (0.02, 2.0, 0.0, ".avi"),
        (0.006, 8.0, 1.0, ".avi"),
        (0.006, 8.0, 1.0, ".mp4"),
    ):
        uv, vis = marker_truth(pts, CAMERA, SIZE, radius)
        video = tmp / f"arm_{radius:g}_{noise:g}{ext}"
        frames = render_markers(pts, CAMERA, SIZE, radius, noise=noise, blur=blur, seed=2)
        write_video(video, frames, 30.0)
        tracks, _ = track_video(str(video), skeleton)
        ok = np.isfinite(tracks.uv[..., 0]) & vis
        rms = centroid_rms(tracks.uv, uv, ok)
        sigma = rms / np.sqrt(2)  # per axis, the same pixel noise as the video path had
        noisy = np.where(vis[..., None], uv + rng.normal(0, sigma, uv.shape), np.nan)
        from_truth = Tracks(skeleton.markers, np.arange(len(pts)), noisy, vis.astype(float))
        label = f"r {1000 * radius:g} mm, noise {noise:g}, blur {blur:g}, {ext}"
        for method in ("naive", "optimize"):
            e_video = solve(tracks, config, method=method).poses.xyz
            e_truth = solve(from_truth, config, method=method).poses.xyz
            both = np.isfinite(e_video).all(axis=(1, 2)) & np.isfinite(e_truth).all(axis=(1, 2))
            m_video = mpjpe_mm(truth[both], e_video[both])
            m_truth = mpjpe_mm(truth[both], e_truth[both])
            rows.append([label, method, rms, int(both.sum()), m_video, m_truth,
                         100 * (m_video / m_truth - 1)])  # fmt: skip
    table(
        "Video -> 3D (arm, true camera, frame-0 hints): MPJPE of the video path against true "
        "tracks with the same pixel noise (frames both leave whole)",
        ["video", "method", "centroid RMS px", "frames", "MPJPE video mm",
         "MPJPE true+noise mm", "diff %"],
        rows,
    )  # fmt: skip


def walk_config(skeleton, pts: np.ndarray) -> object:
    """body17 through :data:`CAMERA` (its distortion), the walk's median root depth given,
    frame-0 hints from the truth, and ``configs/body17.toml``'s kinds of limits (the
    hinges, the trunk's, the hip and shoulder distances: the walk's own)."""
    from posefit.mocap import body_limits

    data = {
        "root": skeleton.root,
        "segments": [
            {"parent": s.parent, "child": s.child, "length": float(s.length)}
            for s in skeleton.segments
        ],
        "camera": {
            "model": "pinhole", "fx": CAMERA.fx, "fy": CAMERA.fy, "cx": CAMERA.cx,
            "cy": CAMERA.cy, "distortion": list(CAMERA.distortion),
            "root_depth": float(np.median(pts[:, 0, 2])),
        },
        "hints": [
            {"frame": 0, "child": s.child,
             "depth": "toward" if pts[0, k + 1, 2] < pts[0, skeleton.parents[k], 2] else "away"}
            for k, s in enumerate(skeleton.segments)
        ],
        "limits": body_limits(pts, skeleton.markers, hinges=True, trunk=True, distances=True),
    }  # fmt: skip
    return parse_config(data)


def bench_walk_to_3d(tmp: Path, quick: bool, options: TrackOptions) -> None:
    """The colour-coded walk tracked from a video file and solved, against the true centres
    of the markers the video shows with the tracker's own centroid noise (of the
    marker-frames it tracks on their own marker's spot); with every marker drawn, and with
    the markers the body hides left undrawn (:func:`posefit.synthetic.body_occlusion`),
    labelled at frame 0 where they truly are (``all``, hidden ones too) or only where frame
    0 shows them (``seen``: what a user can click; the others are looked for by colour);
    and the same discs all alike with the body hiding them (every marker placed at frame 0:
    markers alike are not looked for)."""
    from posefit.synthetic import body_occlusion

    rows = []
    for yaw in (0, 45):
        skeleton, pts, fps, uv0, _, labels, colors = _colour_walk(yaw, quick)
        config = walk_config(skeleton, pts)
        truth = pts - pts[:, :1]
        body = body_occlusion(uv0, pts[..., 2], skeleton, CAMERA.fx / pts[:, 0, 2])
        for label, hidden, placing, coloured in (
            ("none", None, "all", True),
            ("the body's", body, "all", True),
            ("the body's", body, "seen", True),
            ("the body's", body, "all", False),  # markers alike: every one must be placed
        ):
            uv, vis = marker_truth(pts, CAMERA, SIZE, RADIUS, hidden=hidden)
            video = tmp / f"walk_hidden_{yaw}_{label[:4]}_{'colour' if coloured else 'grey'}.mp4"
            if not video.exists():
                frames = render_markers(
                    pts, CAMERA, SIZE, RADIUS, noise=2.0, seed=1,
                    colors=colors if coloured else None, hidden=hidden,
                )  # fmt: skip
                write_video(video, frames, fps)
            opts = replace(options, colors=tuple(map(tuple, colors))) if coloured else options
            given = labels
            if placing == "seen":  # what a user can click: the markers frame 0 shows
                shown = np.where(vis[:1, :, None], uv[:1], np.nan)
                given = Tracks(skeleton.markers, np.array([0]), shown, np.ones(vis[:1].shape))
            tracks, _ = track_video(str(video), skeleton, opts, given)
            found = np.isfinite(tracks.uv[..., 0]) & vis
            own = found & (np.linalg.norm(np.nan_to_num(tracks.uv - uv), axis=-1) < 3.0)
            sigma = centroid_rms(tracks.uv, uv, own) / np.sqrt(2)  # per axis
            e_video = solve(tracks, config).poses.xyz
            m_video, m_truth = [], []
            for draw in range(1 if quick else TRUTH_DRAWS):
                rng = np.random.default_rng(draw)
                noisy = np.where(vis[..., None], uv + rng.normal(0, sigma, uv.shape), np.nan)
                from_truth = Tracks(skeleton.markers, np.arange(len(pts)), noisy, vis.astype(float))
                e_truth = solve(from_truth, config).poses.xyz
                both = np.isfinite(e_video[..., 0]) & np.isfinite(e_truth[..., 0])
                m_video.append(mpjpe_mm(np.where(both[..., None], truth, np.nan), e_video))
                m_truth.append(mpjpe_mm(np.where(both[..., None], truth, np.nan), e_truth))
            mv, mt = float(np.median(m_video)), float(np.median(m_truth))
            swaps, episodes = count_swaps(tracks.uv, uv, vis)
            rows.append([
                yaw, "colours" if coloured else "alike", label, placing,
                100 * float((~vis).mean()), f"{swaps} ({episodes})",
                np.sqrt(2) * sigma, 100 * float(np.isfinite(e_video[:, 1:, 0]).mean()),
                mv, f"{mt:.1f} ({min(m_truth):.1f}-{max(m_truth):.1f})", 100 * (mv / mt - 1),
            ])  # fmt: skip
    table(
        "Video -> 3D on the walk (body17, 3 cm markers colour-coded or all alike, 2 px noise, "
        ".mp4; root "
        "depth given, frame-0 hints, the limits): MPJPE over the marker-frames both place; "
        f"true + noise: median (range) of {TRUTH_DRAWS} noise draws, the video's over the "
        "same sets",
        ["yaw", "markers", "hidden", "frame-0 labels", "not visible %", "swaps", "centroid RMS px",
         "placed %",
         "MPJPE video mm", "MPJPE true+noise mm", "diff % (medians)"],
        rows,
    )  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames and seeds")
    parser.add_argument(
        "--window", type=int, default=TrackOptions.window, help="[track] window (0: off)"
    )
    parser.add_argument(
        "--no-repair", dest="repair", action="store_false", help="[track] repair = false"
    )
    args = parser.parse_args()
    options = TrackOptions(window=args.window, repair=args.repair)
    with tempfile.TemporaryDirectory() as tmp:
        if MOCAP.exists():
            bench_speed_and_accuracy(Path(tmp), args.quick, options)
            bench_colors(Path(tmp), args.quick, options)
            bench_walk_to_3d(Path(tmp), args.quick, options)
        else:
            print(f"(CMU clip not found at {MOCAP}: walk benchmarks skipped)", file=sys.stderr)
        bench_calibration(args.quick)
        bench_video_to_3d(Path(tmp), args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
