"""Accuracy against ground truth: CMU walks and a pendulum, every solver method available.

Scenes: the CMU clips 131_01 and 131_02 (from ``../shared/mocap`` or $POSEFIT_MOCAP), 150
frames at 30 fps, seen by a side-on pinhole at 5 m, the same view orthographic, and a top-down
orthographic view; the whole body (body17, thorax at shoulder height as in Human3.6M, so the
thorax-shoulder segments stretch by up to ±7 % like a real collarbone; body17-rigid, every segment
one BVH bone, where exact recovery is possible; both with the knee and elbow hinges of
configs/body17.toml as ``[[limits]]`` unless ``--no-limits``) and the right arm alone (no
hinge: its elbow's axis needs the left shoulder); a spherical pendulum
filmed from above. Gaussian pixel noise σ ∈ {0, 0.5, 1, 2} px. Every method that imports is run:
the naive closed form (tree-depth sign rule; first-frame hints; the TRUE per-frame signs from
an oracle) and the optimize fit (when ``posefit.solvers.fit`` exists), each with the scale
estimated (smallest feasible) and given; and the per-frame least-squares baseline
(``bench/baseline.py``: Ipopt per frame warm-started from the previous one, scale given).
A failing row is reported, not fatal.

Metrics (posefit.metrics): MPJPE (mm, root-relative, camera frame, over reconstructed
non-root markers), the same allowing one global depth reflection, wrong depth signs (% of
segment-frames with |ΔZ| ≥ 0.05 L in the truth), failed frames (% with any marker empty),
and the scale found over the true one. With ``--seeds N`` every noisy row is the median over
N noise draws.

    PYTHONPATH=src python bench/accuracy.py --quick
    PYTHONPATH=src python bench/accuracy.py --out bench/results.md
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import posefit
from posefit.io.atomic import atomic_text
from posefit.metrics import (
    align,
    failed_fraction,
    mpjpe_mm,
    mpjpe_reflected_mm,
    near_plane_fraction,
    sign_changes_per_second,
    wrong_sign_fraction,
)
from posefit.mocap import load_clip
from posefit.model import ScaleSpec
from posefit.scale import closed_form_scale
from posefit.synthetic import Scene, mocap_scene, pendulum_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline import per_frame_fit

REPO = Path(__file__).resolve().parents[1]
# BVH frame each 150-frame window (600 frames at 120 fps) starts at: where the walks are.
CLIP_START = {"131_01": 300, "131_02": 240}
VIEWS = {"side": "side pinhole 5 m", "side_ortho": "side orthographic", "top": "top orthographic"}


@dataclass(frozen=True)
class Variant:
    """One way of solving: ``method`` naive/optimize; ``scale`` "est" or "given"; ``hints``:
    the truth's depth signs at frame 0 for every segment; ``oracle``: the truth's signs in
    every frame (naive only)."""

    method: str
    scale: str
    hints: bool = False
    oracle: bool = False

    @property
    def label(self) -> str:
        return "naive+oracle" if self.oracle else self.method

    @property
    def hint_label(self) -> str:
        return "oracle" if self.oracle else ("frame 0" if self.hints else "-")


def available_methods() -> list[str]:
    methods = ["naive"] if importlib.util.find_spec("posefit.solvers.naive") else []
    if importlib.util.find_spec("posefit.solvers.fit"):
        methods += ["optimize", "per-frame"]
    return methods


def variants(methods: list[str], quick: bool) -> list[Variant]:
    out = []
    for method in methods:
        if method == "per-frame":  # the baseline needs the scale given
            out += [Variant(method, "given", False), Variant(method, "given", True)]
            continue
        for scale in ("est", "given"):
            for hints in (False, True):
                if quick and method == "naive" and scale == "est" and hints:
                    continue
                out.append(Variant(method, scale, hints))
    if "naive" in methods:
        out += [Variant("naive", "given", oracle=True), Variant("naive", "est", oracle=True)]
    return out


def run(scene: Scene, variant: Variant) -> dict[str, Any]:
    """Solve ``scene`` one way and score it; raises whatever the solver raises."""
    hints = scene.truth_hints(0) if variant.hints else ()
    config = scene.config(given=variant.scale == "given", hints=hints)
    options: dict[str, Any] = {}
    if variant.oracle:
        options["signs"] = scene.true_signs()
    start = time.perf_counter()
    if variant.method == "per-frame":
        est = per_frame_fit(scene.tracks, config)
        wall = time.perf_counter() - start
        signs = wrong_sign_fraction(scene.truth.xyz, est, scene.skeleton.parents)
        return {
            "mpjpe": mpjpe_mm(scene.truth.xyz, est),
            "mpjpe_refl": mpjpe_reflected_mm(scene.truth.xyz, est),
            "wrong": 100.0 * signs.fraction,
            "failed": 100.0 * failed_fraction(est),
            "scale_ratio": 1.0,
            "time": wall,
        }
    result = posefit.solve(scene.tracks, config, method=variant.method, **options)
    wall = time.perf_counter() - start
    truth = scene.truth.xyz
    est = result.poses.xyz
    if est.shape != truth.shape:
        aligned = align(scene.truth, result.poses)
        truth, est = aligned.truth, aligned.estimate
    signs = wrong_sign_fraction(truth, est, scene.skeleton.parents)
    if result.scale is not None:
        scale_ratio = result.scale / scene.true_scale
    elif result.root_depth is not None and scene.root_depth is not None:
        scale_ratio = float(np.nanmedian(scene.root_depth) / np.nanmedian(result.root_depth))
    else:
        scale_ratio = float("nan")
    return {
        "mpjpe": mpjpe_mm(truth, est),
        "mpjpe_refl": mpjpe_reflected_mm(truth, est),
        "wrong": 100.0 * signs.fraction,
        "failed": 100.0 * failed_fraction(est),
        "scale_ratio": scale_ratio,
        "time": wall,
    }


def scene_specs(args) -> list[dict[str, Any]]:
    """What to build: one dict of mocap_scene/pendulum_scene arguments and labels per scene."""
    specs = []
    for clip in args.clips:
        for marker_set in args.markers:
            for view in args.views:
                for sigma in args.sigmas:
                    specs.append(
                        {"kind": "mocap", "clip": clip, "markers": marker_set, "view": view,
                         "sigma": sigma}
                    )  # fmt: skip
    if args.pendulum:
        for sigma in args.sigmas:
            specs.append({"kind": "pendulum", "sigma": sigma})
    return specs


def build(spec: dict[str, Any], clips: dict[str, Any], seed: int, args) -> Scene:
    if spec["kind"] == "pendulum":
        return pendulum_scene(sigma=spec["sigma"], n_frames=args.frames, fps=args.fps, seed=seed)
    marker_set = "arm" if spec["markers"] == "arm" else None
    mapping = "rigid" if spec["markers"] == "body17-rigid" else "h36m"
    return mocap_scene(
        clips[spec["clip"], mapping],
        spec["view"],
        marker_set=marker_set,
        sigma=spec["sigma"],
        n_frames=args.frames,
        fps=args.fps,
        start=CLIP_START.get(spec["clip"], 0),
        seed=seed,
        limits=args.limits,
    )


def fmt(value: float, digits: int = 1) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


HEADER = (
    "| scene | markers | view | σ px | method | scale | hints | MPJPE mm | MPJPE refl. mm "
    "| wrong sign % | failed % | scale/true | s | note |"
)
RULE = "|" + "---|" * 14


def row_text(spec: dict[str, Any], v: Variant, m: dict[str, Any] | None, note: str) -> str:
    if spec["kind"] == "pendulum":
        scene, markers, view = "pendulum", "anchor+bob", "top orthographic"
    else:
        scene, markers, view = spec["clip"], spec["markers"], VIEWS[spec["view"]]
    m = m or {}
    cells = [
        scene,
        markers,
        view,
        f"{spec['sigma']:g}",
        v.label,
        v.scale,
        v.hint_label,
        fmt(m.get("mpjpe")),
        fmt(m.get("mpjpe_refl")),
        fmt(m.get("wrong")),
        fmt(m.get("failed")),
        fmt(m.get("scale_ratio"), 3),
        fmt(m.get("time"), 2),
        note,
    ]
    return "| " + " | ".join(cells) + " |"


def _pick(records, **want):
    """The scored records whose spec/variant fields equal ``want`` (views/markers: sets)."""
    out = []
    for spec, v, m, _note in records:
        if m is None:
            continue
        fields = {**spec, "method": v.method, "scale": v.scale, "hints": v.hints,
                  "oracle": v.oracle}  # fmt: skip
        if all(
            (fields.get(k) in w) if isinstance(w, set) else fields.get(k) == w
            for k, w in want.items()
        ):
            out.append(m)
    return out


def targets(records) -> str:
    """The issue's targets, checked on whatever rows ran."""
    side = {"side", "side_ortho"}
    checks = [
        ("optimize, σ 1, side views, body17, frame-0 hints: MPJPE ≤ 50 mm", "mpjpe", 50.0,
         dict(kind="mocap", view=side, sigma=1.0, markers="body17", method="optimize",
              hints=True, oracle=False)),
        ("the same: wrong signs ≤ 5 %", "wrong", 5.0,
         dict(kind="mocap", view=side, sigma=1.0, markers="body17", method="optimize",
              hints=True, oracle=False)),
        ("optimize, σ 1, side views, body17, no hints: MPJPE (reported)", "mpjpe", None,
         dict(kind="mocap", view=side, sigma=1.0, markers="body17", method="optimize",
              hints=False)),
        ("optimize, σ 0, scale given, rigid skeletons (orthographic): ≤ 1 mm", "mpjpe", 1.0,
         dict(kind="mocap", view="side_ortho", sigma=0.0, markers={"body17-rigid", "arm"},
              method="optimize", scale="given")),
        ("optimize, pendulum, scale given, σ 1: ≤ 5 mm", "mpjpe", 5.0,
         dict(kind="pendulum", sigma=1.0, method="optimize", scale="given")),
        ("naive + oracle signs, σ 1, side views, body17 (issue: about 100-130 mm)", "mpjpe", None,
         dict(kind="mocap", view=side, sigma=1.0, markers="body17", oracle=True, scale="est")),
        ("per-frame least squares, σ 1, side views, body17, hints (issue: 110-350 mm)", "mpjpe",
         None, dict(kind="mocap", view=side, sigma=1.0, markers="body17", method="per-frame",
                    hints=True)),
        ("the same: wrong signs (issue: 40-50 %)", "wrong", None,
         dict(kind="mocap", view=side, sigma=1.0, markers="body17", method="per-frame",
              hints=True)),
    ]  # fmt: skip
    lines = ["| target | rows | median | worst | verdict |", "|---|---|---|---|---|"]
    for label, key, limit, want in checks:
        values = [m[key] for m in _pick(records, **want) if np.isfinite(m[key])]
        if not values:
            lines.append(f"| {label} | 0 | — | — | not run |")
            continue
        worst = max(values)
        verdict = "—" if limit is None else ("met" if worst <= limit else "NOT met")
        lines.append(
            f"| {label} | {len(values)} | {np.median(values):.1f} | {worst:.1f} | {verdict} |"
        )
    return "\n".join(lines)


def facts(clips: dict, args) -> str:
    """The scenes' own difficulty, beside the issue's "measured facts": depth-sign flips per
    second per segment, segment-frames within ±0.1 L of the image plane, and the plain smallest
    feasible scale over the true one at σ 0, 1, 2 px (median of 5 noise draws)."""
    lines = [
        "| scene | view | sign flips /s/segment | within ±0.1 L % | min-feasible scale / true, "
        "σ = 0 / 1 / 2 px |",
        "|---|---|---|---|---|",
    ]
    rows = [(name, view) for (name, mapping) in clips if mapping == "h36m" for view in args.views]
    rows += [("pendulum", "top")] if args.pendulum else []
    for name, view in rows:
        ratios = []
        for sigma in (0.0, 1.0, 2.0):
            draws = []
            for seed in range(5 if sigma else 1):
                spec = (
                    {"kind": "pendulum", "sigma": sigma}
                    if name == "pendulum"
                    else {"kind": "mocap", "clip": name, "markers": "body17", "view": view,
                          "sigma": sigma}
                )  # fmt: skip
                scene = build(spec, clips, seed, args)
                est = closed_form_scale(
                    scene.tracks, scene.skeleton, ScaleSpec("min_feasible"), scene.camera
                )
                draws.append(est.scale / scene.true_scale)
            ratios.append(float(np.median(draws)))
        truth = scene.truth.xyz
        parents = scene.skeleton.parents
        label = "top orthographic" if name == "pendulum" else VIEWS[view]
        lines.append(
            f"| {name} | {label} | {sign_changes_per_second(truth, parents, args.fps):.2f} "
            f"| {100 * near_plane_fraction(truth, parents):.0f} "
            f"| {' / '.join(f'{r:.3f}' for r in ratios)} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="one clip, σ 0 and 1, fewer rows")
    p.add_argument("--targets", action="store_true", help="only the rows the issue's targets use")
    p.add_argument("--out", type=Path, help="also write the markdown table here")
    p.add_argument("--mocap", type=Path, help="folder of scaled_131_0x.bvh")
    p.add_argument("--clips", nargs="*", default=["131_01", "131_02"])
    p.add_argument(
        "--markers",
        nargs="+",
        default=["body17", "body17-rigid", "arm"],
        choices=["body17", "body17-rigid", "arm"],
    )
    p.add_argument("--views", nargs="+", default=list(VIEWS), choices=list(VIEWS))
    p.add_argument("--sigmas", nargs="+", type=float, default=[0.0, 0.5, 1.0, 2.0])
    p.add_argument("--methods", nargs="+", help="default: every importable method")
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--seeds", type=int, default=1, help="noise draws per noisy row (median)")
    p.add_argument("--no-pendulum", dest="pendulum", action="store_false")
    p.add_argument("--no-facts", dest="facts", action="store_false", help="skip scene stats")
    p.add_argument(
        "--no-limits",
        dest="limits",
        action="store_false",
        help="body17 configs without the knee and elbow hinges of configs/body17.toml",
    )
    args = p.parse_args(argv)
    if args.quick:
        args.clips = args.clips[-1:]
        args.sigmas = [0.0, 1.0]
        args.markers = [m for m in args.markers if m != "body17-rigid"] or args.markers
    if args.targets:
        args.sigmas = [0.0, 1.0]
        args.markers = ["body17", "body17-rigid", "arm"]
        args.views = ["side", "side_ortho"]
    logging.getLogger("posefit").setLevel(logging.ERROR)
    mocap = args.mocap or Path(os.environ.get("POSEFIT_MOCAP", REPO.parent / "shared" / "mocap"))
    clips = {}
    for name in args.clips:
        path = mocap / f"scaled_{name}.bvh"
        if path.exists():
            for mapping in ("h36m", "rigid"):
                clips[name, mapping] = load_clip(path, mapping=mapping)
        else:
            print(f"skipping clip {name}: {path} not found", file=sys.stderr)
    args.clips = sorted({name for name, _ in clips})
    methods = args.methods or available_methods()
    missing = [m for m in ("naive", "optimize") if m not in methods]
    specs = scene_specs(args)
    todo = variants(methods, args.quick)
    records: list[tuple[dict[str, Any], Variant, dict[str, float] | None, str]] = []
    t0 = time.perf_counter()
    for n, spec in enumerate(specs, start=1):
        seeds = range(args.seeds if spec["sigma"] > 0 else 1)
        try:
            scenes = [build(spec, clips, seed, args) for seed in seeds]
        except Exception as exc:  # a scene that cannot be built is a row, not a crash
            records.append((spec, Variant("-", "-"), None, f"scene: {exc}"))
            continue
        for v in todo:
            runs, note = [], ""
            for scene in scenes:
                try:
                    runs.append(run(scene, v))
                except Exception as exc:
                    note = f"{type(exc).__name__}: {exc}".replace("|", "/")[:120]
            merged = {k: float(np.median([r[k] for r in runs])) for k in runs[0]} if runs else None
            records.append((spec, v, merged, note))
        print(f"[{n}/{len(specs)}] {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    lines = [HEADER, RULE] + [row_text(*r) for r in records]
    text = "\n".join(lines) + "\n"
    notes = [
        f"Methods run: {', '.join(methods)}"
        + (f"; not available: {', '.join(missing)}" if missing else ""),
        f"{args.frames} frames at {args.fps:g} fps from BVH frame "
        + ", ".join(f"{c} {CLIP_START.get(c, 0)}" for c in args.clips)
        + f"; noise draws per noisy row: {args.seeds} (median); body17 limits: "
        + ("knee and elbow hinges." if args.limits else "none (--no-limits)."),
        "scale est: the smallest feasible scale (pinhole: the root depth it implies); given: the"
        " true orthographic scale, or the pinhole root depth's median over the window.",
        "body17: thorax at the CMU Neck joint (thorax-shoulder non-rigid, ±7 %);"
        " body17-rigid: every segment one BVH bone.",
    ]
    text += "\n" + "\n".join(f"- {s}" for s in notes) + "\n"
    text += "\n" + targets(records) + "\n"
    if args.facts:
        text += "\n" + facts(clips, args) + "\n"
    print(text)
    if args.out:
        with atomic_text(args.out) as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
