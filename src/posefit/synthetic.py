"""Known scenes: 3D motion + a camera + pixel noise -> (Tracks, ground-truth Poses).

World points are placed in front of a camera given by its pose (world -> camera rotation and
translation, OpenCV camera axes: X right, Y down, Z forward) and its model (pinhole with
fx, fy, cx, cy, or orthographic with a scale in px/m about a principal point). Three standard
views of a motion-capture clip (BVH world, Y up): a side-on pinhole at about 5 m, the same
view orthographic (scale f / distance, so the image is the same size), and a top-down view
(camera overhead, like the seed paper's figure-skating footage). The truth is what posefit
outputs: root-relative positions in the camera frame, metres.

Also: a spherical pendulum integrated from its exact equations of motion (camera above), and a
smooth two-segment arm motion whose segments cross the image plane.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from scipy.integrate import solve_ivp

from .camera import project_orthographic, project_pinhole
from .mocap import (
    MARKER_SETS,
    Clip,
    body_limits,
    marker_order,
    segment_lengths,
    skeleton_with_lengths,
    tree_order,
)
from .model import TOWARD, Camera, Config, Hint, Poses, ScaleSpec, Skeleton, Tracks
from .skeleton import segment_vectors

Model = Literal["pinhole", "orthographic"]
GRAVITY = 9.81  # m/s^2

# A 1080p camera with a moderate tele lens: a 1.7 m person at 5 m spans about 480 px.
FOCAL_PX = 1400.0
IMAGE_CENTRE = (960.0, 540.0)


@dataclass(frozen=True)
class View:
    """A camera pose and model. ``R`` (3, 3) and ``t`` (3,) m map world to camera:
    x_cam = R x_world + t. ``camera``: a pinhole's intrinsics, or for an orthographic view
    ``Camera(scale=...)``; ``centre`` (2,) px, where an orthographic view puts the point on its
    optical axis (a pinhole uses cx, cy)."""

    R: np.ndarray
    t: np.ndarray
    camera: Camera
    centre: tuple[float, float] = IMAGE_CENTRE
    name: str = ""

    def to_camera(self, world: np.ndarray) -> np.ndarray:
        """(..., 3) world metres -> (..., 3) camera-frame metres."""
        return world @ self.R.T + self.t


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera (R, t) for a camera at ``eye`` looking at ``target`` with ``up`` (world
    direction) pointing up in the image. OpenCV axes: rows of R are the camera's X (right),
    Y (down) and Z (forward) in world coordinates."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    down = -np.asarray(up, dtype=float)
    y = down - (down @ z) * z
    if np.linalg.norm(y) < 1e-9:
        raise ValueError("up is parallel to the viewing direction")
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R = np.stack([x, y, z])
    return R, -R @ eye


def _heading(root: np.ndarray) -> np.ndarray:
    """Unit horizontal (Y-up world) direction along which ``root`` (F, 3) moves most: the
    principal axis of its ground-plane positions, pointing from the first to the last frame;
    +Z when it spreads over less than 0.2 m."""
    ground = root[:, [0, 2]] - root[:, [0, 2]].mean(axis=0)
    _, sv, vt = np.linalg.svd(ground, full_matrices=False)
    if sv[0] / np.sqrt(len(root)) < 0.1:  # RMS spread along the axis, m
        return np.array([0.0, 0.0, 1.0])
    axis = np.array([vt[0, 0], 0.0, vt[0, 1]])
    if axis @ (root[-1] - root[0]) < 0:
        axis = -axis
    return axis


def side_view(
    world: np.ndarray,
    *,
    distance: float = 5.0,
    model: Model = "pinhole",
    focal: float = FOCAL_PX,
    yaw: float = 0.0,
) -> View:
    """A camera at ``distance`` m from the clip's mean root position, level with it, looking
    across the direction of travel (a walk crosses the image). ``world``: (F, M, 3), Y up,
    marker 0 the root. An orthographic view gets scale ``focal / distance`` px/m. ``yaw``:
    degrees the camera is turned about the vertical from there toward the direction of travel
    (90: ahead of the subject, who walks toward it)."""
    root = world[:, 0]
    target = root.mean(axis=0)
    heading = _heading(root)
    side = np.cross(np.array([0.0, 1.0, 0.0]), heading)
    a = np.radians(yaw)
    eye = target + distance * (np.cos(a) * side + np.sin(a) * heading)
    R, t = look_at(eye, target, np.array([0.0, 1.0, 0.0]))
    return _view(R, t, model, focal, distance, f"side {yaw:g} deg" if yaw else "side")


def top_view(
    world: np.ndarray,
    *,
    distance: float = 5.0,
    model: Model = "orthographic",
    focal: float = FOCAL_PX,
) -> View:
    """A camera ``distance`` m above the clip's mean root position looking straight down, the
    direction of travel up in the image. ``world``: (F, M, 3), Y up."""
    root = world[:, 0]
    target = root.mean(axis=0)
    eye = target + np.array([0.0, distance, 0.0])
    R, t = look_at(eye, target, _heading(root))
    return _view(R, t, model, focal, distance, "top")


def _view(R, t, model: Model, focal: float, distance: float, name: str) -> View:
    if model == "pinhole":
        cx, cy = IMAGE_CENTRE
        camera = Camera("pinhole", fx=focal, fy=focal, cx=cx, cy=cy)
        return View(R, t, camera, IMAGE_CENTRE, f"{name} pinhole {distance:g} m")
    if model == "orthographic":
        return View(R, t, Camera(scale=focal / distance), IMAGE_CENTRE, f"{name} orthographic")
    raise ValueError(f"unknown camera model {model!r}")


@dataclass(frozen=True)
class Scene:
    """A synthetic observation with its ground truth.

    ``tracks``: what a tracker would give (px, noise added); ``truth``: (F, M, 3) m,
    root-relative, camera frame; ``skeleton``: the markers' tree with the lengths a user would
    configure; ``camera``: intrinsics only (scale and root depth left to be estimated);
    ``true_scale``: px/m at the root (orthographic: exact; pinhole: f / median root depth);
    ``root_depth``: (F,) m, the root's camera Z (pinhole), or None; ``limits``: the
    ``[[limits]]`` tables its configs carry (hinges and distances the motion obeys);
    ``root_xyz``: (F, 3) m, the root in camera axes (pinhole), or None.
    """

    tracks: Tracks
    truth: Poses
    skeleton: Skeleton
    camera: Camera
    true_scale: float
    root_depth: np.ndarray | None
    fps: float
    view: str = ""
    limits: tuple[dict, ...] = ()
    root_xyz: np.ndarray | None = None

    def config(
        self,
        *,
        given: bool = False,
        hints: tuple[Hint, ...] = (),
        scale: ScaleSpec | None = None,
        options: dict | None = None,
    ) -> Config:
        """A Config for this scene: the scale (or the pinhole's root depth, its median) given
        when ``given``, else ``scale`` or the smallest feasible one; the scene's ``limits``
        unless ``options`` has its own."""
        camera = self.camera
        if given:
            if camera.model == "pinhole":
                camera = replace(camera, root_depth=float(np.median(self.root_depth)))
            else:
                camera = replace(camera, scale=self.true_scale)
            spec = ScaleSpec("given")
        else:
            spec = scale or ScaleSpec("min_feasible")
        options = dict(options or {})
        if self.limits and "limits" not in options:
            options["limits"] = [dict(x) for x in self.limits]
        return Config(self.skeleton, camera, spec, tuple(hints), options, self.view)

    def true_signs(self) -> np.ndarray:
        """(F, M-1) int: +1 where the child is nearer the camera than its parent in the truth
        (the ``signs`` convention of :class:`posefit.model.Result`), else -1."""
        xyz = self.truth.xyz
        dz = xyz[:, 1:, 2] - xyz[:, self.skeleton.parents, 2]
        return np.where(dz < 0, 1, -1)

    def ray_signs(self) -> np.ndarray:
        """(F, M-1) int: +1 where the child is the nearer of the two points of its pixel's
        ray at its segment's length from the parent, else -1: the order a pinhole's two
        readings of a segment have (off the optical axis it is not the camera-Z order of
        :meth:`true_signs`: a segment across its ray lies nearer or farther than its parent
        by where it is in the image alone). Orthographic: :meth:`true_signs`."""
        if self.root_xyz is None:
            return self.true_signs()
        at = self.truth.xyz + self.root_xyz[:, None]  # (F, M, 3) m, camera axes
        child, parent = at[:, 1:], at[:, self.skeleton.parents]
        ray = child / np.linalg.norm(child, axis=-1, keepdims=True)  # through the centre
        along = np.einsum("fki,fki->fk", child - parent, ray)
        return np.where(along < 0, 1, -1)

    def tilted_hints(self) -> tuple[Hint, ...]:
        """One hint per segment at the frame where it is most tilted (:func:`tilted_hints`)."""
        return tilted_hints(self.truth.xyz, self.skeleton, self.tracks.frames)

    def truth_hints(self, frame_index: int = 0) -> tuple[Hint, ...]:
        """One hint per segment: its true depth order at ``frame_index``."""
        signs = self.true_signs()[frame_index]
        frame = int(self.tracks.frames[frame_index])
        return tuple(
            Hint(frame, seg.child, TOWARD if s > 0 else "away")
            for seg, s in zip(self.skeleton.segments, signs, strict=True)
        )


def tilted_hints(xyz: np.ndarray, skeleton: Skeleton, frames: np.ndarray) -> tuple[Hint, ...]:
    """One hint per segment: its true depth order at the frame where it is most tilted out of
    the image plane (where a user would see it point toward or away). ``xyz``: (F, M, 3) m,
    camera axes; ``frames``: (F,) the frame numbers."""
    v = segment_vectors(skeleton, xyz)
    tilt = np.abs(v[..., 2]) / np.linalg.norm(v, axis=-1)
    at = np.argmax(np.nan_to_num(tilt, nan=-1.0), axis=0)
    return tuple(
        Hint(int(frames[f]), seg.child, TOWARD if v[f, k, 2] < 0 else "away")
        for k, (f, seg) in enumerate(zip(at, skeleton.segments, strict=True))
    )


def observe(
    world: np.ndarray,
    skeleton: Skeleton,
    view: View,
    *,
    fps: float,
    sigma: float = 0.0,
    rng: np.random.Generator | None = None,
    missing: float = 0.0,
) -> Scene:
    """Project ``world`` (F, M, 3) m (markers in ``skeleton`` order, root first) through
    ``view`` and add Gaussian pixel noise of ``sigma`` px per coordinate; ``missing`` is the
    probability that an observation is dropped. Frames are numbered 0..F-1 at ``fps``."""
    if world.ndim != 3 or world.shape[1:] != (skeleton.n_markers, 3):
        raise ValueError(f"world must be (F, {skeleton.n_markers}, 3), got {world.shape}")
    rng = np.random.default_rng(0) if rng is None else rng
    cam = view.to_camera(world)
    rel = cam - cam[:, :1]
    F, M = world.shape[:2]
    if view.camera.model == "pinhole":
        if (cam[..., 2] <= 0).any():
            raise ValueError("a marker is behind the camera")
        uv = project_pinhole(cam, view.camera)
        depth = cam[:, 0, 2].copy()
        true_scale = float(np.sqrt(view.camera.fx * view.camera.fy) / np.median(depth))
    else:
        s = float(view.camera.scale)
        root_uv = np.asarray(view.centre) + s * cam[:, 0, :2]
        uv = project_orthographic(rel, root_uv, s)
        depth, true_scale = None, s
    if sigma > 0:
        uv = uv + rng.normal(0.0, sigma, uv.shape)
    weight = np.ones((F, M))
    if missing > 0:
        drop = rng.random((F, M)) < missing
        uv[drop] = np.nan
        weight[drop] = 0.0
    frames = np.arange(F)
    markers = skeleton.markers
    tracks = Tracks(markers, frames, uv, weight, frames / fps, f"synthetic:{view.name}")
    truth = Poses(markers, frames, rel)
    intrinsics = replace(view.camera, scale=None)
    root_xyz = cam[:, 0].copy() if view.camera.model == "pinhole" else None
    return Scene(
        tracks, truth, skeleton, intrinsics, true_scale, depth, fps, view.name, root_xyz=root_xyz
    )


def subsample(world: np.ndarray, fps: float, *, to_fps: float, start: int, n: int) -> np.ndarray:
    """Every (fps / to_fps)-th frame of ``world`` (F, ...) from ``start``, ``n`` of them.

    The step must be a whole number of frames (120 -> 30 fps: every 4th)."""
    step = fps / to_fps
    if abs(step - round(step)) > 1e-3 or round(step) < 1:
        raise ValueError(f"{fps:g} fps cannot be subsampled to {to_fps:g} fps by whole frames")
    step = round(step)
    out = world[start : start + step * n : step]
    if out.shape[0] < n:
        raise ValueError(
            f"only {out.shape[0]} frames at {to_fps:g} fps from frame {start}; {n} asked for"
        )
    return out


def mocap_scene(
    clip: Clip,
    view: Literal["side", "side_ortho", "top"] = "side",
    *,
    marker_set: str | None = None,
    sigma: float = 0.0,
    n_frames: int = 150,
    fps: float = 30.0,
    start: int = 0,
    seed: int = 0,
    distance: float = 5.0,
    limits: bool = True,
    distances: bool = True,
    yaw: float = 0.0,
) -> Scene:
    """A motion-capture clip seen from a standard view, subsampled to ``fps``, ``n_frames``
    frames from BVH frame ``start``; the side views turned by ``yaw`` degrees toward the
    direction of travel (:func:`side_view`).

    ``marker_set`` (e.g. ``"arm"``) keeps only those markers of the clip, seen by the camera
    placed for the whole clip. The skeleton's lengths are the clip's means over all its frames
    (so non-rigid segments are slightly off in most frames, as on a real body). ``limits``:
    its configs carry the knee and elbow hinges (:data:`posefit.mocap.BODY17_HINGES`) and
    the trunk's perpendiculars and twist (:func:`posefit.mocap.trunk_limits`) whose markers
    the set has, as configs/body17.toml does; ``distances``: and the fixed hip and shoulder
    distances (:func:`posefit.mocap.distance_limits`, the clip's means).
    """
    world = subsample(clip.world, clip.fps, to_fps=fps, start=start, n=n_frames)
    if view == "side":
        v = side_view(world, distance=distance, model="pinhole", yaw=yaw)
    elif view == "side_ortho":
        v = side_view(world, distance=distance, model="orthographic", yaw=yaw)
    elif view == "top":
        v = top_view(world, distance=distance, model="orthographic")
    else:
        raise ValueError(f"unknown view {view!r}: use side, side_ortho or top")
    pairs, full = clip.pairs, clip.world
    if marker_set is not None:
        pairs = tree_order(MARKER_SETS[marker_set])
        missing = [m for m in marker_order(pairs) if m not in clip.markers]
        if missing:
            raise ValueError(f"the clip has no marker(s) {', '.join(missing)}")
        idx = [clip.markers.index(m) for m in marker_order(pairs)]
        world, full = world[:, idx], full[:, idx]
    skeleton = skeleton_with_lengths(pairs, segment_lengths(full, pairs).mean(axis=0))
    scene = observe(world, skeleton, v, fps=fps, sigma=sigma, rng=np.random.default_rng(seed))
    tables = body_limits(full, skeleton.markers, hinges=limits, trunk=limits, distances=distances)
    return replace(scene, view=f"{clip.name} {v.name}", limits=tuple(tables))


def pendulum_motion(
    length: float = 1.0,
    *,
    theta_range_deg: tuple[float, float] = (10.0, 26.0),
    n_frames: int = 150,
    fps: float = 30.0,
    g: float = GRAVITY,
) -> np.ndarray:
    """(F, 3) bob positions (m, Y-up world, anchor at the origin) of a spherical pendulum.

    The polar angle θ from the downward vertical oscillates between the two angles of
    ``theta_range_deg`` (starting at the larger), with the angular momentum about the vertical
    that makes them the turning points. Exact equations of motion in (θ, φ):
    θ'' = sin θ cos θ φ'² - (g / L) sin θ and φ'' = -2 θ' φ' cos θ / sin θ, integrated by
    scipy's solve_ivp (DOP853, rtol 1e-10) at the frame times.
    """
    lo, hi = np.radians(sorted(theta_range_deg))
    if not 0 < lo <= hi < np.pi / 2:
        raise ValueError("theta_range_deg must lie strictly between 0 and 90 degrees")
    w2 = g / length
    # energy ½θ'² + h²/(2 sin²θ) - w² cos θ is the same at both turning points (θ' = 0)
    if hi - lo < 1e-9:
        h2 = w2 * np.sin(hi) ** 4 / np.cos(hi)  # conical pendulum: φ'² = w² / cos θ
    else:
        h2 = 2 * w2 * (np.cos(lo) - np.cos(hi)) / (1 / np.sin(lo) ** 2 - 1 / np.sin(hi) ** 2)
    phi_dot0 = np.sqrt(h2) / np.sin(hi) ** 2

    def rhs(_t, y):  # y = (θ, φ, θ', φ')
        th, _ph, th_dot, ph_dot = y
        s, c = np.sin(th), np.cos(th)
        return [th_dot, ph_dot, s * c * ph_dot**2 - w2 * s, -2.0 * th_dot * ph_dot * c / s]

    t = np.arange(n_frames) / fps
    sol = solve_ivp(
        rhs,
        (0.0, t[-1] if n_frames > 1 else 0.0),
        [hi, 0.0, 0.0, phi_dot0],
        t_eval=t,
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
    )
    th, ph = sol.y[0], sol.y[1]
    return length * np.stack([np.sin(th) * np.cos(ph), -np.cos(th), np.sin(th) * np.sin(ph)], -1)


def pendulum_scene(
    length: float = 1.0,
    *,
    sigma: float = 0.0,
    n_frames: int = 150,
    fps: float = 30.0,
    height: float = 3.0,
    model: Model = "orthographic",
    focal: float = FOCAL_PX,
    seed: int = 0,
    theta_range_deg: tuple[float, float] = (10.0, 26.0),
) -> Scene:
    """A spherical pendulum (markers ``anchor`` root, ``bob``) filmed from ``height`` m above
    the anchor, looking straight down (orthographic scale ``focal / height`` px/m)."""
    bob = pendulum_motion(length, theta_range_deg=theta_range_deg, n_frames=n_frames, fps=fps)
    world = np.stack([np.zeros_like(bob), bob], axis=1)
    skeleton = skeleton_with_lengths((("anchor", "bob"),), [length])
    R, t = look_at(np.array([0.0, height, 0.0]), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    v = _view(R, t, model, focal, height, "pendulum from above")
    return observe(world, skeleton, v, fps=fps, sigma=sigma, rng=np.random.default_rng(seed))


ARM_PAIRS = (("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"))


def arm_motion(
    lengths: tuple[float, float] = (0.30, 0.25),
    *,
    n_frames: int = 150,
    fps: float = 30.0,
    period: float = 3.0,
    depth: float = 3.0,
) -> tuple[np.ndarray, Skeleton]:
    """A smooth arm movement already in camera axes (world = camera frame, the shoulder
    ``depth`` m in front of the camera), and its skeleton. Returns (F, 3, 3) m.

    The upper arm swings about the shoulder and the elbow flexes, both sinusoidally over
    ``period`` s; both segments pass through the image plane (depth sign changes), the elbow
    bending through 20-110 degrees so the arm never straightens.
    """
    t = np.arange(n_frames) / fps
    w = 2 * np.pi / period
    # upper arm: mostly down (+Y), swinging forward/back (Z) and a little sideways (X)
    swing = np.radians(50.0) * np.sin(w * t)
    abduct = np.radians(20.0) + np.radians(10.0) * np.sin(0.5 * w * t + 0.3)
    upper = np.stack(
        [np.sin(abduct), np.cos(abduct) * np.cos(swing), np.cos(abduct) * np.sin(swing)], -1
    )
    flex = np.radians(65.0) + np.radians(45.0) * np.sin(w * t + 1.0)
    # the forearm turns from the upper arm by ``flex`` in the upper arm's swing plane
    ahead = np.stack([np.zeros_like(t), -np.sin(swing), np.cos(swing)], -1)
    fore = np.cos(flex)[:, None] * upper + np.sin(flex)[:, None] * ahead
    fore /= np.linalg.norm(fore, axis=-1, keepdims=True)
    shoulder = np.broadcast_to(np.array([0.0, 0.0, depth]), (n_frames, 3))
    elbow = shoulder + lengths[0] * upper
    wrist = elbow + lengths[1] * fore
    skeleton = skeleton_with_lengths(ARM_PAIRS, list(lengths))
    return np.stack([shoulder, elbow, wrist], axis=1), skeleton


def camera_frame_view(model: Model = "orthographic", *, depth: float = 3.0) -> View:
    """The identity pose (points already in camera axes) with the standard intrinsics."""
    return _view(np.eye(3), np.zeros(3), model, FOCAL_PX, depth, "camera frame")


TRUNK_MARKERS = ("pelvis", "spine", "thorax", "neck")


def self_occlusion(
    scene: Scene,
    *,
    trunk: tuple[str, ...] = TRUNK_MARKERS,
    trunk_radius: float = 0.12,
    limb_radius: float = 0.05,
) -> np.ndarray:
    """(F, M) bool: markers the body itself hides from the camera in ``scene``, as a video
    would lose them (:func:`body_occlusion` at the scene's px per metre)."""
    return body_occlusion(
        scene.tracks.uv, scene.truth.xyz[..., 2], scene.skeleton, scene.true_scale,
        trunk=trunk, trunk_radius=trunk_radius, limb_radius=limb_radius,
    )  # fmt: skip


def body_occlusion(
    uv: np.ndarray,
    z: np.ndarray,
    skeleton: Skeleton,
    px_per_m: float | np.ndarray,
    *,
    trunk: tuple[str, ...] = TRUNK_MARKERS,
    trunk_radius: float = 0.12,
    limb_radius: float = 0.05,
) -> np.ndarray:
    """(F, M) bool: markers the body hides. ``uv`` (F, M, 2) px; ``z`` (F, M) m, depth along
    the optical axis (any origin); ``px_per_m``: scalar or (F,), the image scale at the body.

    A marker not on the ``trunk`` is hidden where, in the image, it lies within
    ``trunk_radius`` m (the torso's half-width) of a trunk segment or ``limb_radius`` m of
    another segment not its own, and is more than 3 cm farther from the camera than that
    segment at the point nearest it in the image. Seen side-on, the far hip and shoulder
    are then hidden most of the time, the far arm where it swings behind the torso, a leg
    where the other passes in front."""
    sk = skeleton
    scale = np.broadcast_to(np.asarray(px_per_m, dtype=float), z.shape[:1])
    hidden = np.zeros(z.shape, dtype=bool)
    on_trunk = np.array([m in trunk for m in sk.markers])
    for k in range(len(sk.segments)):
        a, b = int(sk.parents[k]), k + 1
        r = (trunk_radius if on_trunk[a] and on_trunk[b] else limb_radius) * scale
        ab = uv[:, b] - uv[:, a]  # (F, 2) px
        for m in np.flatnonzero(~on_trunk):
            if m in (a, b):
                continue
            t = np.sum((uv[:, m] - uv[:, a]) * ab, axis=-1) / np.maximum(np.sum(ab * ab, -1), 1e-9)
            t = np.clip(t, 0.0, 1.0)
            near = np.linalg.norm(uv[:, m] - (uv[:, a] + t[:, None] * ab), axis=-1) < r
            behind = z[:, m] > z[:, a] + t * (z[:, b] - z[:, a]) + 0.03
            hidden[:, m] |= near & behind
    return hidden


def without(scene: Scene, hidden: np.ndarray) -> Scene:
    """``scene`` with the observations ``hidden`` (F, M) bool removed from its tracks."""
    uv = np.where(hidden[..., None], np.nan, scene.tracks.uv)
    weight = np.where(hidden, 0.0, scene.tracks.weight)
    return replace(scene, tracks=replace(scene.tracks, uv=uv, weight=weight))
