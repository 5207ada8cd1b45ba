"""A tester's ground-truth scenes, solved four ways: what a user gets, and what hints buy.

The scenes (pendulums, a double pendulum, an arm, a skater's arms) are the tester's probe
(scene generator and runner kept out of the repo), rebuilt here in memory with the same
motions, cameras, noise draws and config values, then solved through posefit's Python API:
the default fit without hints, the fit and the closed form (``naive``) with a hint per
segment at frame 0 read from the truth, and the hint-request loop (the fit without hints,
its ``result_hint_requests`` answered from the truth except where the true segment lies
within 0.2 L of the image plane, solved again with those hints). Table: MPJPE (mm, non-root
markers) / wrong depth signs (% of all segment-frames, none left out as near the plane:
the tester's scoring), the requests / answered / answered otherwise than the fit read them,
and the number of warnings of the fit without hints.

    PYTHONPATH=src python bench/probe.py            # 18 scenes, about 10 s
    PYTHONPATH=src python bench/probe.py --quick    # 6 of them, about 4 s

World: z up, metres; views: ``top`` looks down, ``side`` looks along world +y, ``yawNN`` is
``side`` turned NN degrees about z. Images are 1920 x 1080 px, f 1400 px; an orthographic
scale is f / distance; σ 1 px, seed 0 unless the row says otherwise.

Session 16's tester ran these scenes through the CLI from CSV files; where the scenes are
the same, every cell of its log is the same here to the printed digit (the arm reach's
wrong signs 0.4-0.8 points lower: its truth CSV rounded a ΔZ of 1e-17 m at the frames
where the upper arm hangs straight down to 0, counted wrong whatever the estimate). The
120 fps pendulum and the 60 fps double pendulum are cut to 300 frames here.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools

import numpy as np

from posefit.config import parse_config
from posefit.hint_requests import result_hint_requests
from posefit.metrics import mpjpe_mm, wrong_sign_fraction
from posefit.model import Config, Hint, Result, Tracks
from posefit.pipeline import solve

G = 9.81  # m/s²
IMAGE = (1920, 1080)  # px
FOCAL = 1400.0  # px
ANSWER_TILT = 0.2  # |ΔZ| / L below which the truth leaves a request unanswered

SKELETONS = {  # root, (parent, child) segments
    "pendulum": ("anchor", [("anchor", "bob")]),
    "double": ("pivot", [("pivot", "m1"), ("m1", "m2")]),
    "arm": ("right_shoulder", [("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist")]),
    "skater": (
        "right_shoulder",
        [
            ("right_shoulder", "right_elbow"),
            ("right_elbow", "right_wrist"),
            ("right_shoulder", "left_shoulder"),
            ("left_shoulder", "left_elbow"),
            ("left_elbow", "left_wrist"),
        ],
    ),
}


# ---------------------------------------------------------------- motions (world, root at 0)
def rk4(f, y0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(F, n) states at times ``t`` (s) from ``y0``, RK4 steps of at most 0.2 ms; a 6-state
    (spherical pendulum) is projected back onto its sphere after every step."""
    ys, y = [y0], y0.copy()
    for i in range(len(t) - 1):
        n = max(1, int(np.ceil((t[i + 1] - t[i]) / 2e-4)))
        h = (t[i + 1] - t[i]) / n
        for _ in range(n):
            k1 = f(y)
            k2 = f(y + h / 2 * k1)
            k3 = f(y + h / 2 * k2)
            k4 = f(y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if y.size == 6:
                r = y[:3] / np.linalg.norm(y[:3]) * np.linalg.norm(y0[:3])
                v = y[3:] - (y[3:] @ r) / (r @ r) * r
                y = np.concatenate([r, v])
        ys.append(y)
    return np.array(ys)


def frame_times(T: float, fps: float) -> np.ndarray:
    return np.arange(round(T * fps)) / fps


def pendulum(L: float, theta0: float, T: float, fps: float, az0: float = 0.0) -> dict:
    """A spherical pendulum of length ``L`` m released at ``theta0`` degrees from hanging, in
    the vertical plane at azimuth ``az0`` degrees; marker -> (F, 3) m."""
    th, az = np.radians(theta0), np.radians(az0)
    r0 = L * np.array([np.sin(th) * np.cos(az), np.sin(th) * np.sin(az), -np.cos(th)])
    g = np.array([0, 0, -G])

    def f(y):
        r, v = y[:3], y[3:]
        lam = -(r @ g + v @ v) / (L * L)
        return np.concatenate([v, g + lam * r])

    y = rk4(f, np.concatenate([r0, np.zeros(3)]), frame_times(T, fps))
    return {"anchor": np.zeros((len(y), 3)), "bob": y[:, :3]}


def double_pendulum(L1: float, L2: float, th1: float, th2: float, T: float, fps: float) -> dict:
    """A planar double pendulum (unit masses, lengths m, released at rest at ``th1``, ``th2``
    degrees from hanging) swinging in the world x-z plane; marker -> (F, 3) m."""
    m1 = m2 = 1.0

    def f(y):
        a1, a2, w1, w2 = y
        d = a1 - a2
        den = 2 * m1 + m2 - m2 * np.cos(2 * d)
        dw1 = (
            -G * (2 * m1 + m2) * np.sin(a1)
            - m2 * G * np.sin(a1 - 2 * a2)
            - 2 * np.sin(d) * m2 * (w2**2 * L2 + w1**2 * L1 * np.cos(d))
        ) / (L1 * den)
        dw2 = (
            2
            * np.sin(d)
            * (w1**2 * L1 * (m1 + m2) + G * (m1 + m2) * np.cos(a1) + w2**2 * L2 * m2 * np.cos(d))
        ) / (L2 * den)
        return np.array([w1, w2, dw1, dw2])

    y = rk4(f, np.array([np.radians(th1), np.radians(th2), 0, 0.0]), frame_times(T, fps))
    down = np.array([0, 0, 1.0])
    ex = np.array([1.0, 0, 0])
    p1 = L1 * (np.sin(y[:, :1]) * ex - np.cos(y[:, :1]) * down)
    p2 = p1 + L2 * (np.sin(y[:, 1:2]) * ex - np.cos(y[:, 1:2]) * down)
    return {"pivot": np.zeros_like(p1), "m1": p1, "m2": p2}


def sph(az, el) -> np.ndarray:
    """(..., 3) unit vectors at azimuth ``az`` (rad, about z from +x), elevation ``el``."""
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)


def arm(kind: str, T: float, fps: float, L1: float = 0.30, L2: float = 0.25) -> dict:
    """A right arm: ``reach`` (from hanging to pointing forward and back, 0.5 Hz) or
    ``circles`` (a straight-ish arm circling in a plane 30° off the x-z plane, 0.8 Hz)."""
    t = frame_times(T, fps)
    if kind == "reach":
        s = 0.5 - 0.5 * np.cos(2 * np.pi * 0.5 * t)
        u = sph(np.full_like(t, np.pi / 2 + 0.3), -np.pi / 2 + s * (np.pi / 2 + 0.2))
        f_el = -np.pi / 2 + s * (np.pi / 2 + 0.2) + 1.4 * np.sin(np.pi * s) + 0.1
        w = sph(np.pi / 2 + 0.3 - 0.4 * np.sin(np.pi * s), f_el)
    else:
        ph = 2 * np.pi * 0.8 * t
        a = np.radians(30)
        u = np.cos(ph)[:, None] * [np.cos(a), np.sin(a), 0] + np.sin(ph)[:, None] * [0, 0, 1.0]
        u = u * 0.95 + np.array([0, 0.3, 0]) * 0.3
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        w = u + np.array([0, 0.25, 0])
        w /= np.linalg.norm(w, axis=1, keepdims=True)
    elbow = L1 * u
    return {"right_shoulder": np.zeros_like(u), "right_elbow": elbow, "right_wrist": elbow + L2 * w}


def skater(T: float, fps: float, spin_hz: float = 1.5) -> dict:
    """Both arms of a spinning skater (root: the right shoulder, shoulders 0.38 m apart),
    spinning about the vertical through the right shoulder with a leaning wobble."""
    t = frame_times(T, fps)
    F, W, L1, L2 = len(t), 0.38, 0.31, 0.23
    psi = 2 * np.pi * spin_hz * t + 0.3 * np.sin(2 * np.pi * 0.4 * t)
    tilt = np.radians(8) * np.sin(2 * np.pi * 0.5 * t)
    ph = 2 * np.pi * 0.7 * t

    def to_world(v):  # (F, 3) body frame -> world: lean about body x, then spin about z
        c, s, ct, st = np.cos(psi), np.sin(psi), np.cos(tilt), np.sin(tilt)
        vy = v[:, 1] * ct - v[:, 2] * st
        vz = v[:, 1] * st + v[:, 2] * ct
        return np.stack([c * v[:, 0] - s * vy, s * v[:, 0] + c * vy, vz], -1)

    ls = np.tile([W, 0, 0.0], (F, 1))
    ru = sph(np.pi / 2 + 0.5 + 0.3 * np.sin(ph), -0.9 + 0.5 * np.sin(ph + 1))
    rf = sph(0.2 + 0.4 * np.sin(ph + 0.5), 0.25 + 0.35 * np.cos(ph))
    lu = sph(np.pi / 2 - 0.5 - 0.3 * np.sin(ph + 0.7), -0.8 + 0.5 * np.sin(ph + 2))
    lf = sph(np.pi - 0.2 - 0.4 * np.sin(ph + 1.1), 0.2 + 0.4 * np.cos(ph + 0.3))
    re, le = ru * L1, ls + lu * L1
    body = {
        "right_shoulder": np.zeros((F, 3)),
        "right_elbow": re,
        "right_wrist": re + rf * L2,
        "left_shoulder": ls,
        "left_elbow": le,
        "left_wrist": le + lf * L2,
    }
    return {name: to_world(v) for name, v in body.items()}


MOTIONS = {"pendulum": pendulum, "double": double_pendulum, "arm": arm, "skater": skater}


@functools.cache
def motion(kind: str, /, **params) -> dict:
    """The (cached, shared between scenes) motion ``kind``; marker -> (F, 3) m, world."""
    return MOTIONS[kind](**params)


# ---------------------------------------------------------------- camera and scene
def camera_rotation(view: str) -> np.ndarray:
    """(3, 3) rows: the camera's X, Y, Z axes in world coordinates."""
    if view == "top":
        return np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])
    R = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    if view.startswith("yaw"):
        a = np.radians(float(view[3:]))
        Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        R = R @ Rz.T
    return R


@dataclasses.dataclass(frozen=True)
class Scene:
    """One probe scene: ``motion`` (kind, params) seen from ``view`` at ``dist`` m through an
    orthographic (scale f / dist) or pinhole camera; ``noise`` px σ; ``gap`` (marker, first
    frame, frames) unseen; ``outliers`` random 30 px jumps of non-root markers; ``kicks``
    (marker, frame, dx, dy px) jumps placed by hand; ``len_err`` relative error of the given
    lengths; ``scale``: None (min_feasible), "given" or a [scale] table."""

    name: str
    skeleton: str
    motion: tuple[str, dict]
    view: str = "side"
    dist: float = 4.0
    pinhole: bool = False
    noise: float = 1.0
    scale: str | dict | None = "given"
    gap: tuple[str, int, int] | None = None
    outliers: int = 0
    kicks: tuple[tuple[str, int, float, float], ...] = ()
    len_err: float = 0.0
    seed: int = 0


def build(sc: Scene) -> tuple[Tracks, dict, dict]:
    """The scene's tracks (px, rounded as the tester's CSV), its config as a parsed TOML
    document, and the truth, marker -> (F, 3) m root-relative in camera axes. The noise and
    outliers are drawn in the tester's order, so a seed gives the tester's numbers."""
    rng = np.random.default_rng(sc.seed)
    root, segs = SKELETONS[sc.skeleton]
    world = motion(sc.motion[0], **sc.motion[1])
    R = camera_rotation(sc.view)
    names = list(world)
    F = len(next(iter(world.values())))
    cx, cy = IMAGE[0] / 2, IMAGE[1] / 2
    root_c = np.array([0.0, 0.0, sc.dist])
    truth = {n: world[n] @ R.T for n in names}
    scale = FOCAL / sc.dist
    uv = {}
    for n in names:
        if sc.pinhole:
            P = truth[n] + root_c
            uv[n] = np.stack([cx + FOCAL * P[:, 0] / P[:, 2], cy + FOCAL * P[:, 1] / P[:, 2]], -1)
        else:
            uv[n] = np.stack([cx + scale * truth[n][:, 0], cy + scale * truth[n][:, 1]], -1)
        if sc.noise > 0:
            uv[n] = uv[n] + rng.normal(0, sc.noise, uv[n].shape)
    seen = {n: np.ones(F, bool) for n in names}
    if sc.gap:
        m, first, n_frames = sc.gap
        seen[m][first : first + n_frames] = False
    others = [n for n in names if n != root]
    for _ in range(sc.outliers):
        n = others[rng.integers(len(others))]
        i = int(rng.integers(5, F - 5))
        ang = rng.uniform(0, 2 * np.pi)
        uv[n][i] += 30 * np.array([np.cos(ang), np.sin(ang)])
    for n, i, dx, dy in sc.kicks:
        uv[n][i] += (dx, dy)
    xy = np.stack([np.where(seen[n][:, None], np.round(uv[n], 3), np.nan) for n in names], 1)
    tracks = Tracks(tuple(names), np.arange(F), xy, np.isfinite(xy[..., 0]).astype(float))

    def length(p, c):
        true = float(np.median(np.linalg.norm(world[c] - world[p], axis=1)))
        return round(true * (1 + sc.len_err), 5)

    doc: dict = {
        "root": root,
        "segments": [{"parent": p, "child": c, "length": length(p, c)} for p, c in segs],
    }
    if sc.pinhole:
        doc["camera"] = {"model": "pinhole", "fx": FOCAL, "fy": FOCAL, "cx": cx, "cy": cy}
        if sc.scale == "given":
            doc["camera"]["root_depth"] = sc.dist
    else:
        doc["camera"] = {"model": "orthographic"}
        if sc.scale == "given":
            doc["camera"]["scale"] = round(scale, 4)
    if isinstance(sc.scale, dict):
        doc["scale"] = sc.scale
    return tracks, doc, truth


# ---------------------------------------------------------------- solving and scoring
def score(result: Result, truth: np.ndarray, parents: np.ndarray) -> tuple[float, float]:
    """MPJPE (mm) and wrong depth signs (% of all segment-frames) of ``result`` against
    ``truth`` (F, M, 3) m in skeleton order."""
    est = result.poses.xyz
    wrong = wrong_sign_fraction(truth, est, parents, near=0.0).fraction
    return mpjpe_mm(truth, est), 100 * wrong


def frame0_hints(truth: np.ndarray, config: Config) -> tuple[Hint, ...]:
    """One hint per segment at frame 0, the true way it points."""
    sk = config.skeleton
    dz = truth[0, 1:, 2] - truth[0, sk.parents, 2]
    return tuple(
        Hint(0, s.child, "toward" if d < 0 else "away")
        for s, d in zip(sk.segments, dz, strict=True)
    )


def hint_loop(
    tracks: Tracks, config: Config, fit: Result, truth: np.ndarray
) -> tuple[Result, tuple[int, int, int]]:
    """``fit``'s hint requests answered from ``truth`` (F, M, 3) m (none where the true segment
    is within ``ANSWER_TILT`` L of the image plane) and the fit solved again with them; the
    result and (requests, answered, answered otherwise than the fit read it)."""
    sk = config.skeleton
    requests = result_hint_requests(fit, config)
    answers, fixed = [], 0
    for r in requests:
        k = sk.segment_of(r.child)
        dz = truth[r.frame, k + 1, 2] - truth[r.frame, sk.parents[k], 2]
        if abs(dz) >= ANSWER_TILT * sk.lengths[k]:
            answers.append(Hint(r.frame, r.child, "toward" if dz < 0 else "away"))
            fixed += answers[-1].depth != r.depth
    config = dataclasses.replace(config, hints=config.hints + tuple(answers))
    return solve(tracks, config), (len(requests), len(answers), fixed)


def run(sc: Scene) -> list[str]:
    """The scene's table row, cell by cell (the truth is root-relative by construction)."""
    tracks, doc, truth_d = build(sc)
    config = parse_config(doc, source=sc.name)
    truth = np.stack([truth_d[m] for m in config.skeleton.markers], 1)
    parents = config.skeleton.parents
    hinted = dataclasses.replace(config, hints=frame0_hints(truth, config))
    fit = solve(tracks, config)
    looped, counts = hint_loop(tracks, config, fit, truth)
    cells = [
        score(r, truth, parents)
        for r in (fit, solve(tracks, hinted), solve(tracks, hinted, "naive"), looped)
    ]
    return [
        sc.name,
        str(tracks.n_frames),
        *(f"{m:.1f} / {w:.1f}" for m, w in cells),
        " / ".join(map(str, counts)),
        str(len(fit.warnings)),
    ]


def scenes(quick: bool) -> list[Scene]:
    """The probe's scenes, none longer than 300 frames; ``quick``: six of them."""
    top = ("pendulum", dict(L=0.5, theta0=25, T=6, fps=30))
    side = ("pendulum", dict(L=1.0, theta0=30, T=8, fps=30, az0=40))
    dp = dict(L1=0.4, L2=0.3, th1=60, th2=90)
    circles = ("arm", dict(kind="circles", T=8, fps=30))
    widest = {"source": "widest_segment", "segment": ["right_shoulder", "right_elbow"]}
    wide = {"source": "widest_segment", "segment": ["right_shoulder", "left_shoulder"]}
    P, D, A, K = "pendulum", "double", "arm", "skater"
    out = [
        Scene("pendulum top, scale given", P, top, "top", 2.0),
        Scene("pendulum top, min_feasible", P, top, "top", 2.0, scale=None),
        Scene("pendulum side, σ 0", P, side, noise=0.0),
        Scene("pendulum side", P, side),
        Scene("pendulum side, 15 fps", P, ("pendulum", {**side[1], "T": 20, "fps": 15})),
        Scene("pendulum side, 120 fps", P, ("pendulum", {**side[1], "T": 2.5, "fps": 120})),
        Scene("pendulum side, 30 px at frame 30", P, side, kicks=(("bob", 30, 30.0, 0.0),)),
        Scene("pendulum side, 3 outliers", P, side, outliers=3),
        Scene("pendulum side, lengths +3 %", P, side, len_err=0.03),
        Scene("pendulum side, lengths -3 %", P, side, len_err=-0.03),
        Scene("pendulum side, 1 s gap", P, side, gap=("bob", 100, 30)),
        Scene("pendulum side, pinhole 3 m", P, side, dist=3.0, pinhole=True),
        Scene("double pendulum yaw 40°, 30 fps", D, (D, {**dp, "T": 8, "fps": 30}), "yaw40"),
        Scene("double pendulum yaw 40°, 60 fps", D, (D, {**dp, "T": 5, "fps": 60}), "yaw40"),
        Scene("arm reach side, σ 0", A, (A, dict(kind="reach", T=8, fps=30)), dist=3, noise=0),
        Scene("arm reach side", A, (A, dict(kind="reach", T=8, fps=30)), dist=3),
        Scene("arm circles side, widest", A, circles, dist=3, scale=widest),
        Scene("skater top, widest", K, (K, dict(T=6, fps=30)), "top", 5.0, scale=wide),
    ]
    if quick:
        keep = (0, 2, 6, 12, 15, 17)
        out = [out[i] for i in keep]
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="six scenes only")
    args = p.parse_args()
    print(
        "| scene | frames | optimize | frame-0 hints | naive, frame-0 hints | hint loop "
        "| requests / answered / corrected | warnings |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for sc in scenes(args.quick):
        print("| " + " | ".join(run(sc)) + " |", flush=True)
    print("\nMPJPE mm / wrong depth signs % (all segment-frames); warnings: of `optimize`.")


if __name__ == "__main__":
    main()
