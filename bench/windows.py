"""The fit over many windows of the CMU walks: how often it meets the target, not one draw.

``bench/accuracy.py`` scores one 150-frame window per clip, and one wrong plane-passing
decision flips a segment for the rest of its window, so a single row swings by tens of
millimetres with the noise draw or the window. Here every row is 18 solves: 150-frame windows
(30 fps) starting at BVH frames 0, 130, 260, 395 of 131_01 and 0, 160, 320, 480, 648 of 131_02,
two noise draws each; body17 (thorax-shoulder non-rigid), scale or root depth given (``--scale
est``: estimated, the smallest feasible scale or the apparent-size depth curve). Rows: the
view, first-frame hints or none, and the limits: ``all`` (the knee and elbow hinges, the trunk's
perpendiculars and parallel and the hip and shoulder distances of configs/body17.toml),
``hinges`` (the hinges and the trunk's limits) or ``none``.
Table: median and mean MPJPE (mm), mean wrong depth signs (%), share of windows ≤ 50 mm.
``--hints "most tilted"``: each segment's truth hint at the frame where it is most tilted out
of the image plane instead of frame 0. ``--hints "frame 0 + asked"`` (or ``"none + asked"``):
then the fit's hint requests (``posefit solve --suggest-hints``) are answered from the truth,
except where the true segment is within 0.2 L of the image plane (nobody can tell there),
and the fit runs again with those hints added: what a user checking the frames posefit names
gets.

``--yaws 30 60``: the side views turned by those degrees toward the direction of travel
(90: the subject walks toward the camera); ``--distance 2.5``: the side cameras that near
(m); ``--no-sign-repair``: the pinhole fits without their sign repair (stage 5).
``--limits noperp``: all without the trunk's perpendiculars and parallel; ``plain``: also
without the knees' cones (session 11's limits). ``--occlusion none self``: also with the
markers the body hides from the camera removed from the tracks
(:func:`posefit.synthetic.self_occlusion`: behind the torso or another limb, as a video loses
them), with the share of marker-frames hidden and left empty in the result; MPJPE is then over
the markers the result places.

    PYTHONPATH=src python bench/windows.py [--jobs 2] [--views side_ortho top side]
        [--limits all noperp plain hinges none] [--yaws 0 30 60] [--distance 5]
        [--no-sign-repair] [--occlusion none self]
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import posefit
from posefit.hint_requests import result_hint_requests
from posefit.metrics import mpjpe_mm, wrong_sign_fraction
from posefit.mocap import load_clip
from posefit.model import Hint
from posefit.synthetic import mocap_scene, self_occlusion, without

REPO = Path(__file__).resolve().parents[1]
STARTS = {"131_01": (0, 130, 260, 395), "131_02": (0, 160, 320, 480, 648)}
_CLIPS: dict[str, object] = {}
CLEAR = 0.2  # |ΔZ| / L from which a user answering a hint request can tell the way
LIMITS = {
    "all": "knees, elbows, trunk, distances",
    "noperp": "knees, elbows, distances",
    "plain": "knees (no cone), elbows, distances",
    "hinges": "knees, elbows, trunk",
    "none": "none",
}


def _solve(args: tuple) -> tuple[float, float, int, int, float, float]:
    """MPJPE mm, wrong signs %, the hint requests made and answered (0, 0 unless asked),
    and the marker-frames hidden and left empty (%)."""
    (folder, clip_name, start, view, yaw, sigma, seed, hints, limits, occlusion, scale, distance,
     repair) = args  # fmt: skip
    given_scale = scale == "given"
    logging.getLogger("posefit").setLevel(logging.ERROR)
    if clip_name not in _CLIPS:
        _CLIPS[clip_name] = load_clip(Path(folder) / f"scaled_{clip_name}.bvh")
    sc = mocap_scene(
        _CLIPS[clip_name],
        view,
        sigma=sigma,
        start=start,
        seed=seed,
        limits=limits != "none",
        distances=limits in ("all", "noperp", "plain"),
        yaw=yaw,
        distance=distance,
    )
    hidden = np.zeros(sc.tracks.uv.shape[:2], dtype=bool)
    if occlusion == "self":
        hidden = self_occlusion(sc)
        sc = without(sc, hidden)
    tables = [dict(x) for x in sc.limits]
    if limits in ("noperp", "plain"):
        tables = [x for x in tables if x.get("type") not in ("perpendicular", "parallel")]
    if limits == "plain":
        tables = [{k: v for k, v in x.items() if k != "cone"} for x in tables]
    first, asked = hints.split(" + ") if " + " in hints else (hints, None)
    given = {"frame 0": sc.truth_hints(0), "most tilted": sc.tilted_hints(), "none": ()}
    options = {"limits": tables, "fit": {"sign_repair": repair}}
    config = sc.config(given=given_scale, hints=given[first], options=options)
    result = posefit.solve(sc.tracks, config, method="optimize")
    made = answered = 0
    if asked:
        requests = result_hint_requests(result, config)
        answers = answer_requests(sc, requests)
        made, answered = len(requests), len(answers)
        config = sc.config(given=given_scale, hints=config.hints + answers, options=options)
        result = posefit.solve(sc.tracks, config, method="optimize")
    est = result.poses.xyz
    wrong = wrong_sign_fraction(sc.truth.xyz, est, sc.skeleton.parents).fraction
    empty = 100.0 * float(np.isnan(est[:, 1:, 2]).mean())
    return mpjpe_mm(sc.truth.xyz, est), 100.0 * wrong, made, answered, 100 * hidden.mean(), empty


def answer_requests(scene, requests, clear: float = CLEAR) -> tuple:
    """The truth's answers to the fit's hint requests, as a user looking at the video would
    give them: none where the true segment is within ``clear`` of its length of the image
    plane (there nobody can tell which way it points)."""
    xyz, frames = scene.truth.xyz, scene.tracks.frames
    markers = scene.skeleton.markers
    out = []
    for r in requests:
        i = int(np.searchsorted(frames, r.frame))
        v = xyz[i, markers.index(r.child)] - xyz[i, markers.index(r.parent)]
        if abs(v[2]) >= clear * np.linalg.norm(v):
            out.append(Hint(r.frame, r.child, "toward" if v[2] < 0 else "away"))
    return tuple(out)


def mocap_clips() -> tuple[Path, list[str]]:
    """The folder of the CMU clips (``POSEFIT_MOCAP``, else ``../shared/mocap``) and which of
    STARTS' clips it holds."""
    folder = Path(os.environ.get("POSEFIT_MOCAP", REPO.parent / "shared" / "mocap"))
    return folder, [n for n in STARTS if (folder / f"scaled_{n}.bvh").exists()]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--views", nargs="+", default=["side_ortho", "side", "top"])
    p.add_argument(
        "--yaws",
        nargs="+",
        type=float,
        default=[0.0],
        help="degrees the side views are turned toward the direction of travel (90: ahead)",
    )
    p.add_argument("--sigma", type=float, default=1.0)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--jobs", type=int, default=2, help="worker processes")
    p.add_argument("--limits", nargs="+", choices=LIMITS, default=list(LIMITS))
    p.add_argument(
        "--scale",
        choices=["given", "est"],
        default="given",
        help="the scale or root depth given (the true scale; the pinhole root depth's median "
        "over the window), or estimated (smallest feasible; pinhole: the apparent-size curve)",
    )
    p.add_argument(
        "--hints",
        nargs="+",
        choices=["frame 0", "most tilted", "none", "frame 0 + asked", "none + asked"],
        default=["frame 0", "none"],
        help="truth hints at frame 0, at each segment's most tilted frame, or none; "
        '"+ asked": then the truth answers the fit\'s hint requests (posefit solve '
        "--suggest-hints), and the fit runs again",
    )
    p.add_argument("--distance", type=float, default=5.0, help="m, the side cameras' distance")
    p.add_argument(
        "--occlusion",
        nargs="+",
        choices=["none", "self"],
        default=["none"],
        help="self: the markers the body hides from the camera removed from the tracks",
    )
    p.add_argument(
        "--no-sign-repair",
        action="store_true",
        help="pinhole: without the fit's sign repair ([fit] sign_repair = false)",
    )
    args = p.parse_args(argv)
    folder, names = mocap_clips()
    if not names:
        print(f"no CMU clips in {folder}: set POSEFIT_MOCAP", file=sys.stderr)
        return 1
    views = [(view, yaw) for view in args.views for yaw in (args.yaws if view != "top" else [0.0])]
    rows = [
        (view, hints, limits, occlusion)
        for view in views
        for hints in args.hints
        for limits in args.limits
        for occlusion in args.occlusion
    ]
    occluded = "self" in args.occlusion
    extra = (args.distance, not args.no_sign_repair)
    jobs = [
        (row, (str(folder), n, st, *row[0], args.sigma, seed, *row[1:], args.scale, *extra))
        for row in rows
        for n in names
        for st in STARTS[n]
        for seed in range(args.seeds)
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as ex:
        results = list(ex.map(_solve, [a for _, a in jobs], chunksize=4))
    print(
        f"\nbody17, σ {args.sigma:g} px, scale/root depth "
        f"{'given' if args.scale == 'given' else 'estimated'}; side cameras at "
        f"{args.distance:g} m{'' if not args.no_sign_repair else ', no sign repair'}; "
        f"{len(jobs) // len(rows)} windows x draws per row ({time.perf_counter() - t0:.0f} s)\n"
    )
    print(
        "| view | hints | limits | "
        + ("occlusion | hidden / empty % | " if occluded else "")
        + "MPJPE median mm | MPJPE mean mm | wrong signs % | ≤ 50 mm "
        "| requests per window, median (range), answered |"
    )
    print("|---|---|---|" + ("---|---:|" if occluded else "") + "---:|---:|---:|---:|---|")
    for row in rows:
        r = np.array([res for (rw, _), res in zip(jobs, results, strict=True) if rw == row])
        print(
            f"| {row[0][0]}{f' {row[0][1]:g}°' if row[0][1] else ''} | {row[1]} | "
            f"{LIMITS[row[2]]} | "
            + (f"{row[3]} | {r[:, 4].mean():.1f} / {r[:, 5].mean():.1f} | " if occluded else "")
            + f"{np.median(r[:, 0]):.1f} | "
            f"{r[:, 0].mean():.1f} | {r[:, 1].mean():.1f} | {100 * (r[:, 0] <= 50).mean():.0f} % | "
            + (
                f"{np.median(r[:, 2]):.0f} ({r[:, 2].min():.0f}-{r[:, 2].max():.0f}), "
                f"{np.median(r[:, 3]):.0f} |"
                if " + " in row[1]
                else "— |"
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
