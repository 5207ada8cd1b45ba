"""Synthetic footage with known truth: round markers and boards through a pinhole camera.

The camera is a :class:`posefit.model.Camera` (``model = "pinhole"``) with OpenCV distortion;
points are in camera coordinates, metres (OpenCV axes: X right, Y down, Z forward). A marker is
drawn as a disc of radius ``fx * radius / Z`` px centred on the distorted projection of its 3D
centre (the perspective elongation of a sphere's outline is neglected: under 0.1 px for the
sizes used here), with an anti-aliased rim, so the true centre is known to well under 0.1 px.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..io.atomic import atomic_path
from ..model import Camera
from .boards import Charuco


@dataclass(frozen=True)
class Occluder:
    """A rectangle (x0, y0)-(x1, y1) px painted ``value`` (grey level) over frames
    ``start``..``stop``-1, hiding the markers behind it (e.g. an arm in front of the body)."""

    x0: float
    y0: float
    x1: float
    y1: float
    start: int = 0
    stop: int = 10**9
    value: float = 235.0

    def covers(self, uv: np.ndarray, frame: int, r: np.ndarray | float = 0.0) -> np.ndarray:
        """(...,) bool: which discs (centres ``uv`` (..., 2) px, radii ``r`` px) it hides, even
        in part, at ``frame``."""
        if not self.start <= frame < self.stop:
            return np.zeros(uv.shape[:-1], bool)
        x, y = uv[..., 0], uv[..., 1]
        return (x + r >= self.x0) & (x - r <= self.x1) & (y + r >= self.y0) & (y - r <= self.y1)


def project(points: np.ndarray, camera: Camera) -> np.ndarray:
    """Distorted pixel positions of camera-frame points. ``points``: (..., 3) m, Z > 0.
    Returns (..., 2) px (NaN where Z <= 0), via ``cv2.projectPoints`` with R = I, t = 0."""
    flat = points.reshape(-1, 3).astype(np.float64)
    out = np.full((flat.shape[0], 2), np.nan)
    ok = np.isfinite(flat).all(axis=1) & (flat[:, 2] > 1e-9)
    if ok.any():
        uv, _ = cv2.projectPoints(
            flat[ok].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.matrix, _dist(camera)
        )
        out[ok] = uv.reshape(-1, 2)
    return out.reshape(*points.shape[:-1], 2)


def _dist(camera: Camera) -> np.ndarray:
    return np.asarray(camera.distortion or (0.0, 0.0, 0.0, 0.0), dtype=np.float64)


def marker_truth(
    points: np.ndarray,
    camera: Camera,
    size: tuple[int, int],
    radius: float = 0.02,
    hidden: np.ndarray | None = None,
    occluders: Sequence[Occluder] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """What the rendered video shows. ``points``: (F, M, 3) m; ``size``: (width, height) px;
    ``radius``: marker radius, m; ``hidden``: (F, M) bool markers not drawn.

    Returns ``uv`` (F, M, 2) px, the true centres, and ``visible`` (F, M) bool: in front of
    the camera, wholly inside the image, not hidden, not touched by an occluder, and not more
    than a third covered by a nearer marker's disc.
    """
    F, M, _ = points.shape
    W, H = size
    uv = project(points, camera)
    r = _radius_px(points, camera, radius)
    vis = np.isfinite(uv).all(axis=-1)
    with np.errstate(invalid="ignore"):
        vis &= (uv[..., 0] - r >= 0) & (uv[..., 0] + r <= W - 1)
        vis &= (uv[..., 1] - r >= 0) & (uv[..., 1] + r <= H - 1)
    if hidden is not None:
        vis &= ~hidden
    for f in range(F):
        for occ in occluders:
            vis[f] &= ~occ.covers(uv[f], f, r[f] + 1.0)
        for m in range(M):
            if not vis[f, m]:
                continue
            nearer = points[f, :, 2] < points[f, m, 2]
            dist = np.linalg.norm(uv[f] - uv[f, m], axis=-1)
            # Discs overlap by more than a third of the smaller radius: centroid unreliable.
            overlap = nearer & (dist < r[f] + r[f, m] - np.minimum(r[f], r[f, m]) / 3)
            if hidden is not None:
                overlap &= ~hidden[f]
            if overlap.any():
                vis[f, m] = False
    return uv, vis


def _radius_px(points: np.ndarray, camera: Camera, radius: float) -> np.ndarray:
    f = 0.5 * (camera.fx + camera.fy)
    with np.errstate(divide="ignore", invalid="ignore"):
        return f * radius / points[..., 2]


def render_markers(
    points: np.ndarray,
    camera: Camera,
    size: tuple[int, int],
    radius: float = 0.02,
    background: float = 200.0,
    ink: float = 30.0,
    blur: float = 0.0,
    noise: float = 0.0,
    hidden: np.ndarray | None = None,
    occluders: Sequence[Occluder] = (),
    seed: int = 0,
    colors: np.ndarray | None = None,
) -> Iterator[np.ndarray]:
    """Yield F frames (H, W) uint8: discs of grey level ``ink`` on ``background``.

    ``points``: (F, M, 3) m in camera coordinates; ``radius``: m; ``blur``: Gaussian sigma, px
    (defocus); ``noise``: Gaussian sigma, grey levels, per pixel and frame; ``hidden``: (F, M)
    bool, markers left out (dropouts); ``occluders`` are painted over the markers;
    ``colors``: (M, 3) BGR 0..255 per marker (rows of -1: ``ink``), then the frames are
    (H, W, 3) BGR on a grey ``background``.
    """
    if camera.model != "pinhole":
        raise InputError("rendering needs a pinhole camera (fx, fy, cx, cy)")
    W, H = size
    uv = project(points, camera)
    r = _radius_px(points, camera, radius)
    rng = np.random.default_rng(seed)
    paint = None
    if colors is not None:
        paint = np.where(np.asarray(colors)[:, :1] >= 0, colors, ink).astype(np.float32)
    for f in range(points.shape[0]):
        img = np.full((H, W) if paint is None else (H, W, 3), background, np.float32)
        for m in np.argsort(-points[f, :, 2]):  # far first: nearer markers paint over
            if hidden is not None and hidden[f, m]:
                continue
            if not np.isfinite(uv[f, m]).all() or not r[f, m] > 0:
                continue
            _disc(img, uv[f, m], r[f, m], ink if paint is None else paint[m])
        for occ in occluders:
            if occ.start <= f < occ.stop:
                xa, ya = max(int(np.floor(occ.x0)), 0), max(int(np.floor(occ.y0)), 0)
                img[ya : int(np.ceil(occ.y1)) + 1, xa : int(np.ceil(occ.x1)) + 1] = occ.value
        if blur > 0:
            img = cv2.GaussianBlur(img, (0, 0), blur)
        if noise > 0:
            img += rng.normal(0.0, noise, img.shape).astype(np.float32)
        yield np.clip(img + 0.5, 0, 255).astype(np.uint8)


def _disc(img: np.ndarray, centre: np.ndarray, r: float, value: float | np.ndarray) -> None:
    """Blend a disc into ``img`` (H, W) or (H, W, 3), of grey ``value`` or colour (3,):
    coverage ramps linearly over the one pixel across the rim, a radially symmetric
    profile, so the blob's weighted centroid is the centre."""
    H, W = img.shape[:2]
    x, y = float(centre[0]), float(centre[1])
    x0, x1 = max(int(x - r - 2), 0), min(int(x + r + 3), W)
    y0, y1 = max(int(y - r - 2), 0), min(int(y + r + 3), H)
    if x0 >= x1 or y0 >= y1:
        return
    ys, xs = np.mgrid[y0:y1, x0:x1]
    d = np.hypot(xs - x, ys - y)
    a = np.clip(r - d + 0.5, 0.0, 1.0).astype(np.float32)
    roi = img[y0:y1, x0:x1]
    roi += (a if img.ndim == 2 else a[..., None]) * (value - roi)


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float) -> int:
    """Write 8-bit frames (H, W) or (H, W, 3) to ``path`` atomically; returns the count.

    ``.avi``/``.mkv``: FFV1, lossless (for accuracy tests); ``.mp4``: MPEG-4 part 2 (lossy,
    like a phone's footage). Both decode with this machine's OpenCV.
    """
    path = Path(path)
    codecs = {".avi": "FFV1", ".mkv": "FFV1", ".mp4": "mp4v"}
    if path.suffix.lower() not in codecs:
        raise InputError("video must end in .avi, .mkv (lossless) or .mp4", path=path)
    fourcc = cv2.VideoWriter_fourcc(*codecs[path.suffix.lower()])
    n = 0
    with atomic_path(path) as tmp:
        # OpenCV picks the container from the name: keep the suffix on the temporary file.
        tmp_named = tmp.with_name(tmp.name + path.suffix)
        writer = None
        try:
            for frame in frames:
                if writer is None:
                    h, w = frame.shape[:2]
                    writer = cv2.VideoWriter(str(tmp_named), fourcc, fps, (w, h), True)
                    if not writer.isOpened():
                        raise InputError(f"OpenCV cannot write {codecs[path.suffix]}", path=path)
                writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame)
                n += 1
        finally:
            if writer is not None:
                writer.release()
        if n == 0:
            raise InputError("no frames to write", path=path)
        tmp_named.replace(tmp)
    return n


# --- boards ------------------------------------------------------------------------------


def pixel_rays(camera: Camera, size: tuple[int, int], supersample: int = 3) -> np.ndarray:
    """Undistorted normalised coordinates (x/z, y/z) of sub-pixel samples of every pixel:
    (H, W, s*s, 2). Iterated to convergence (OpenCV's default stops after 5 iterations)."""
    W, H = size
    s = supersample
    off = (np.arange(s) + 0.5) / s - 0.5
    oy, ox = np.meshgrid(off, off, indexing="ij")
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    px = np.stack(
        [xs[..., None] + ox.ravel(), ys[..., None] + oy.ravel()], axis=-1
    )  # (H, W, s*s, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    und = cv2.undistortPoints(px.reshape(-1, 1, 2), camera.matrix, _dist(camera), criteria=criteria)
    return und.reshape(H, W, s * s, 2)


def _board_plane(
    camera: Camera,
    size: tuple[int, int],
    rvec: np.ndarray,
    tvec: np.ndarray,
    rays: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each pixel sample's ray meets the board plane (z = 0 in the board's frame, posed
    by ``rvec``, ``tvec``): ``bx``, ``by`` (H, W, s*s) m, and ``front`` (H, W, s*s) bool, the
    plane is in front of the camera along that ray."""
    if rays is None:
        rays = pixel_rays(camera, size)
    R, _ = cv2.Rodrigues(np.asarray(rvec, np.float64))
    Hm = np.column_stack([R[:, 0], R[:, 1], np.asarray(tvec, np.float64).ravel()])
    G = np.linalg.inv(Hm)
    x, y = rays[..., 0], rays[..., 1]
    # Row by row rather than one (..., 3) @ (3, 3) product: several times faster in numpy.
    qx, qy, qz = (G[i, 0] * x + G[i, 1] * y + G[i, 2] for i in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        return qx / qz, qy / qz, qz > 0


def render_chessboard(
    camera: Camera,
    size: tuple[int, int],
    board: tuple[int, int],
    square: float,
    rvec: np.ndarray,
    tvec: np.ndarray,
    rays: np.ndarray | None = None,
    background: float = 128.0,
) -> np.ndarray:
    """A (H, W) uint8 image of a chessboard with ``board`` = (cols, rows) inner corners and
    squares ``square`` m, posed by ``rvec``, ``tvec`` (board → camera, OpenCV convention),
    seen through ``camera`` with distortion; a white margin of one square surrounds it.
    Each pixel averages the samples of ``rays`` (from :func:`pixel_rays`, reused across
    boards because it depends only on the camera)."""
    bx, by, front = _board_plane(camera, size, rvec, tvec, rays)
    with np.errstate(invalid="ignore"):
        a, b = np.floor(bx / square), np.floor(by / square)
    cols, rows = board
    inside = front & (a >= -1) & (a <= cols - 1) & (b >= -1) & (b <= rows - 1)
    margin = front & (a >= -2) & (a <= cols) & (b >= -2) & (b <= rows)
    value = np.full(a.shape, background)
    value[margin] = 245.0
    black = inside & ((a + b) % 2 == 0)
    value[black] = 15.0
    return np.clip(value.mean(axis=-1) + 0.5, 0, 255).astype(np.uint8)


def render_charuco(
    camera: Camera,
    size: tuple[int, int],
    board: Charuco,
    rvec: np.ndarray,
    tvec: np.ndarray,
    rays: np.ndarray | None = None,
    background: float = 128.0,
    texels: int = 96,
) -> np.ndarray:
    """A (H, W) uint8 image of the ChArUco ``board`` (its frame: OpenCV's, origin at the
    outer top-left corner) posed by ``rvec``, ``tvec`` and seen through ``camera`` with
    distortion, with a white margin of one square, as :func:`render_chessboard` draws.

    The board's face is OpenCV's own drawing (``generateImage``, ``texels`` px per square)
    looked up at each pixel sample; square edges fall on texel edges, so the corners are
    exact whatever ``texels`` is (it only sets how finely the markers' bits are drawn)."""
    cols, rows = board.squares
    face = board.cv_board.generateImage(
        ((cols + 2) * texels, (rows + 2) * texels), marginSize=texels, borderBits=1
    )
    face = np.where(face > 127, 245.0, 15.0)
    bx, by, front = _board_plane(camera, size, rvec, tvec, rays)
    scale = texels / board.square
    with np.errstate(invalid="ignore"):
        u, v = np.floor(bx * scale) + texels, np.floor(by * scale) + texels
    on = front & (u >= 0) & (u < face.shape[1]) & (v >= 0) & (v < face.shape[0])
    value = np.full(u.shape, background)
    value[on] = face[v[on].astype(np.intp), u[on].astype(np.intp)]
    return np.clip(value.mean(axis=-1) + 0.5, 0, 255).astype(np.uint8)


def board_poses(
    n: int,
    camera: Camera,
    size: tuple[int, int],
    board: tuple[int, int],
    square: float,
    seed: int = 0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` varied board poses (rvec, tvec) whose corners all project inside the image with
    a margin: tilted up to 40° about x and y, turned up to 20° about z, placed over the whole
    field of view (corners too, where distortion is strongest)."""
    rng = np.random.default_rng(seed)
    W, H = size
    cols, rows = board
    centre = np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0.0])
    extent = (cols + 3) * square
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(200 * n):
        if len(poses) == n:
            break
        ang = np.radians([rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-20, 20)])
        R = (
            cv2.Rodrigues(np.array([ang[0], 0, 0]))[0]
            @ cv2.Rodrigues(np.array([0, ang[1], 0]))[0]
            @ cv2.Rodrigues(np.array([0, 0, ang[2]]))[0]
        )
        depth = camera.fx * extent / (W * rng.uniform(0.4, 0.75))
        target = np.array(
            [rng.uniform(-0.3, 0.3) * W / camera.fx, rng.uniform(-0.3, 0.3) * H / camera.fy, 1]
        )
        t = depth * target - R @ centre
        # The outer corners of the white margin must be in view, not only the inner corners.
        lo, hi_x, hi_y = -2 * square, (cols + 1) * square, (rows + 1) * square
        corners = np.array([[lo, lo, 0], [hi_x, lo, 0], [lo, hi_y, 0], [hi_x, hi_y, 0]])
        uv = project(corners @ R.T + t, camera)
        margin = 0.03 * W
        if np.isfinite(uv).all() and (
            (uv[:, 0] > margin).all()
            and (uv[:, 0] < W - margin).all()
            and (uv[:, 1] > margin).all()
            and (uv[:, 1] < H - margin).all()
        ):
            poses.append((cv2.Rodrigues(R)[0].ravel(), t))
    if len(poses) < n:
        raise InputError(f"could not place {n} boards in view: make the board smaller")
    return poses


def charuco_poses(
    n: int,
    camera: Camera,
    size: tuple[int, int],
    board: Charuco,
    seed: int = 0,
    partial: int = 0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` poses (rvec, tvec) of a ChArUco board in its own frame (origin one square before
    the first inner corner), as :func:`board_poses` places them; then ``partial`` more, slid
    sideways until only 30-70 % of the inner corners (with both their markers) are in the
    image: a board held near an edge or a corner of the frame, which only ChArUco can use."""
    cols, rows = board.squares
    offset = np.array([board.square, board.square, 0.0])
    poses = board_poses(n + partial, camera, size, (cols - 1, rows - 1), board.square, seed)
    poses = [(rv, tv - cv2.Rodrigues(rv)[0] @ offset) for rv, tv in poses]
    rng = np.random.default_rng(seed + 1)
    corners = board.cv_board.getChessboardCorners().astype(np.float64)
    # A corner counts as seen when both markers beside it are: its diagonal neighbours at one
    # square are in the image.
    d = board.square * np.array([[1, 1, 0], [-1, -1, 0], [1, -1, 0], [-1, 1, 0]])
    around = (corners[:, None] + d).reshape(-1, 3)
    W, H = size
    for k in range(n, n + partial):
        rv, tv = poses[k]
        R = cv2.Rodrigues(rv)[0]
        for _ in range(500):
            # Slide in the image plane by (du, dv) px at the board's depth.
            du, dv = rng.uniform(-0.7, 0.7) * W, rng.uniform(-0.7, 0.7) * H
            t = tv + tv[2] * np.array([du / camera.fx, dv / camera.fy, 0.0])
            uv = project(around @ R.T + t, camera).reshape(len(corners), 4, 2)
            seen = ((uv >= 0) & (uv < (W, H))).all(axis=(1, 2)).mean()
            if 0.3 <= seen <= 0.7:
                poses[k] = (rv, t)
                break
        else:
            raise InputError("could not place a partial board view: make the board larger")
    return poses
