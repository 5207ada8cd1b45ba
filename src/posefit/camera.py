"""Projection models, pure numpy.

OpenCV axes throughout: X right, Y down, Z forward (away from the camera); pixels with the
origin at the top-left, x right, y down.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .model import Camera


def project_orthographic(
    xyz_rel: np.ndarray, root_uv: np.ndarray, scale: float | np.ndarray
) -> np.ndarray:
    """u = u_root + s X, v = v_root + s Y (Z is lost).

    ``xyz_rel``: (F, M, 3) m root-relative; ``root_uv``: (F, 2) px; ``scale``: px/m, a scalar
    or (F,). Returns (F, M, 2) px.
    """
    s = np.asarray(scale, dtype=float)
    if s.ndim == 1:
        s = s[:, None, None]
    return root_uv[:, None, :] + s * xyz_rel[..., :2]


def project_pinhole(xyz_cam: np.ndarray, camera: Camera) -> np.ndarray:
    """u = fx X/Z + cx, v = fy Y/Z + cy for points in camera coordinates.

    ``xyz_cam``: (..., 3) m with Z > 0. Returns (..., 2) px, NaN where Z <= 0.
    """
    z = xyz_cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.fx * xyz_cam[..., 0] / z + camera.cx
        v = camera.fy * xyz_cam[..., 1] / z + camera.cy
    out = np.stack([u, v], axis=-1)
    out[z <= 0] = np.nan
    return out


def backproject_pinhole(uv: np.ndarray, depth: np.ndarray, camera: Camera) -> np.ndarray:
    """The camera-frame point at ``depth`` (m) along each pixel's ray.

    ``uv``: (..., 2) px; ``depth``: broadcastable to uv[..., 0]. Returns (..., 3) m.
    """
    z = np.broadcast_to(np.asarray(depth, dtype=float), uv.shape[:-1])
    x = (uv[..., 0] - camera.cx) / camera.fx * z
    y = (uv[..., 1] - camera.cy) / camera.fy * z
    return np.stack([x, y, z], axis=-1)


def ray_distance(points: np.ndarray, uv: np.ndarray, camera: Camera) -> np.ndarray:
    """(...) m: the distance of each camera-frame point ``points`` (..., 3) m from the ray
    of its pixel ``uv`` (..., 2) px, undistorted (shapes broadcast): how far in the image
    plane a marker on that ray must be from the point, whatever its depth."""
    ray = backproject_pinhole(uv, 1.0, camera)
    ray = ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    along = np.sum(points * ray, axis=-1, keepdims=True)
    return np.linalg.norm(points - along * ray, axis=-1)


def square_pixels(camera: Camera) -> Camera:
    """The pinhole ``camera`` with square pixels: fx = fy = sqrt(fx fy), the same centre.
    Its pixels are :func:`to_square_pixels` of the camera's: the same rays, so the same 3D."""
    f = float(np.sqrt(camera.fx * camera.fy))
    return replace(camera, fx=f, fy=f)


def to_square_pixels(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """``uv`` (..., 2) px of a pinhole ``camera`` (undistorted) as the pixels of
    :func:`square_pixels` (``camera``): u' = cx + (u - cx) f / fx, v' = cy + (v - cy) f / fy."""
    sq = square_pixels(camera)
    gain = np.array([sq.fx / camera.fx, sq.fy / camera.fy])
    centre = np.array([camera.cx, camera.cy])
    return centre + (np.asarray(uv, dtype=float) - centre) * gain


def from_square_pixels(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """The inverse of :func:`to_square_pixels`: ``uv`` (..., 2) px of the square-pixel
    camera as pixels of ``camera``."""
    sq = square_pixels(camera)
    gain = np.array([camera.fx / sq.fx, camera.fy / sq.fy])
    centre = np.array([camera.cx, camera.cy])
    return centre + (np.asarray(uv, dtype=float) - centre) * gain


UNDISTORT_ITERATIONS = 100


def _finite_points(uv: np.ndarray, fn) -> np.ndarray:
    """``fn`` applied to the finite points of ``uv`` (..., 2) as an (N, 2) array; NaN kept."""
    flat = uv.reshape(-1, 2)
    ok = np.isfinite(flat).all(axis=1)
    out = np.full_like(flat, np.nan, dtype=float)
    if ok.any():
        out[ok] = fn(flat[ok])
    return out.reshape(uv.shape)


def undistort_points(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """Remove lens distortion with OpenCV, keeping pixel units (P = K).

    ``uv``: (..., 2) px, NaN allowed (kept NaN). A camera without distortion returns ``uv``.
    """
    if camera.model != "pinhole" or not any(camera.distortion):
        return uv
    import cv2

    K = camera.matrix
    dist = np.asarray(camera.distortion, dtype=float)
    # OpenCV's default stops after 5 iterations: 2.5 px off at the corners of a 1080p
    # image with k1 = -0.4, k2 = 0.2 (a phone's wide lens); 100 converge there
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, UNDISTORT_ITERATIONS, 1e-12)

    def undistort(pts: np.ndarray) -> np.ndarray:
        out = cv2.undistortPoints(
            pts.reshape(-1, 1, 2).astype(np.float64), K, dist, None, None, K, criteria
        )
        return out.reshape(-1, 2)

    return _finite_points(uv, undistort)


def distort_points(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """Apply the lens distortion to undistorted pixels (the inverse of
    :func:`undistort_points`), ``uv`` (..., 2) px, NaN kept. A camera without distortion
    returns ``uv``."""
    if camera.model != "pinhole" or not any(camera.distortion):
        return uv
    import cv2

    def distort(pts: np.ndarray) -> np.ndarray:
        rays = np.column_stack(
            [(pts[:, 0] - camera.cx) / camera.fx, (pts[:, 1] - camera.cy) / camera.fy]
        )
        rays = np.column_stack([rays, np.ones(len(rays))])
        out, _ = cv2.projectPoints(
            rays, np.zeros(3), np.zeros(3), camera.matrix, np.asarray(camera.distortion, float)
        )
        return out.reshape(-1, 2)

    return _finite_points(uv, distort)
