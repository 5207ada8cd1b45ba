"""The casadi problem over a window of W frames, built once, solved by the banded Newton
method of :mod:`posefit.solvers.newton` (Ipopt with MUMPS as the retry).

Unknowns per frame: the root (orthographic: its image position, px, 2 values; pinhole: its
3D position in camera axes, m, 3 values) and two chart coordinates ``(a, b)`` per segment:
its unit direction is ``d = (d0 + a e1 + b e2) / sqrt(1 + a² + b²)``, with ``d0`` the
start's direction (the sign stage's branch) and ``e1``, ``e2`` completing it to an
orthonormal frame (parameters, :func:`chart_basis`). Every segment is exactly its length
and cos α > 1 cannot occur, by construction. This gnomonic chart reaches every direction in
the open hemisphere around ``d0``: the refinement moves a segment a little from its branch
(the sign stage chose the hemisphere), and the start is ``a = b = 0``.

Why the chart: the former form, one free unit 3-vector per segment held by ``|d|² = 1``
equality constraints, had 3K + R unknowns and K multipliers per frame (a 4K + R KKT block);
the chart has 2K + R unknowns, no constraint and no radial null direction (the trouble of
``v / |v|``, whose singular Hessian made windows 10x slower). Its exact Hessian was positive
definite at the start and at the optimum of the body17 windows checked (smallest
eigenvalue about 2 px² against a largest of 9e4); where it is not, mostly after the first
steps from a noisy start, the Newton method damps it. Measured on body17 windows of 40
frames at 1 px noise (2 cores shared with other jobs, same runs): Ipopt with the
constraints 13.5 ms per iteration, 10 iterations; Ipopt with the chart 9 ms, 12; with
MUMPS' quasi-AMD ordering instead of its automatic choice another 1.5x; the banded Newton
method on the chart about 3 ms per iteration (1.5 ms for casadi's gradient and Hessian,
0.9 ms for the banded Cholesky), 9 to 10 iterations, the same optimum as Ipopt to 1e-13.

Objective, in px²:

- data: ``Σ w ρ(|π(X) - uv|²)`` over the observed markers, ``ρ`` the identity or the
  pseudo-Huber ``2δ²(sqrt(1 + r²/δ²) - 1)`` (quadratic below δ px, linear above);
- smoothness: ``λ Σ ws (s L_k |d_k''|)²`` over every segment's unit direction ``d_k`` and
  ``λ Σ ws |r''|²`` over the root (second differences per frame², gaps handled by
  three-point weights; ``s L_k`` turns a direction into the pixels its child moves), which
  ties frames together so that pixel noise does not all go into depth. Penalising each
  segment's own acceleration rather than every marker's (a sum along the chain) keeps the
  Hessian block-sparse: one 2x2 block per segment and frame pair instead of a dense block
  per chain, which made body17 windows 50x slower;
- pinhole depth prior: ``Σ wp (s (Z_root - z_p))²`` (pins the root depth where it is known,
  and holds it weakly near the apparent-size curve elsewhere, :mod:`posefit.solvers.depth`);
- a prior toward the start ``Σ pw (x - x_ref)²`` with tiny weights (``x_ref``: the start's
  root and ``a = b = 0``), so that a frame or segment that nothing observes stays put
  instead of making the Hessian singular.

Every quantity that varies between calls (observations, weights, lengths, scale, camera,
weights of the terms, the start) is a parameter, so one problem per window length and
skeleton topology serves every window of every call (cached in :func:`get_problem`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .newton import BandedNewton, frame_order

log = logging.getLogger("posefit")

MAX_STEP = 0.3
PIVOT_ORDER = 6  # MUMPS ordering: 0 AMD, 2 AMF, 3 SCOTCH, 4 PORD, 5 METIS, 6 QAMD, 7 automatic


@dataclass(frozen=True)
class Layout:
    """Sizes of one window problem; ``R`` = 2 (orthographic) or 3 (pinhole) root values.
    ``chart`` False: the former form, a free 3-vector per segment held by ``|d|² = 1``
    constraints (Ipopt only), kept so that bench/baseline.py's per-frame loop, the
    comparison of record, gives the numbers it always gave."""

    W: int
    parents: tuple[int, ...]
    pinhole: bool
    robust: bool
    chart: bool = True
    pairs: tuple[tuple[int, int], ...] = ()  # markers held at a distance (distance limits)

    @property
    def per_segment(self) -> int:
        return 2 if self.chart else 3

    @property
    def K(self) -> int:  # noqa: N802
        return len(self.parents)

    @property
    def M(self) -> int:  # noqa: N802
        return self.K + 1

    @property
    def R(self) -> int:  # noqa: N802
        return 3 if self.pinhole else 2

    @property
    def nx(self) -> int:
        return self.W * (self.R + self.per_segment * self.K)

    @property
    def param_sizes(self) -> dict[str, int]:
        W, M, K = self.W, self.M, self.K
        n = max(W - 2, 0)
        return {
            "uv": 2 * M * W,
            "w": M * W,
            "L": K,
            "s": 1,
            "cam": 4,
            "lam": 1,
            "coef": 3 * n,
            "ws": n,
            "zp": W,
            "wp": W,
            "xref": self.nx,
            "pw": self.nx,
            "delta": 1,
            "d0": 3 * K * W,
            "e1": 3 * K * W,
            "e2": 3 * K * W,
            "dist": len(self.pairs),
            "dw": len(self.pairs),
        }


def chart_basis(d0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``e1``, ``e2`` (..., 3) completing the unit directions ``d0`` (..., 3)
    to a right-handed orthonormal frame: the axes of each segment's chart."""
    d0 = np.asarray(d0, dtype=float)
    # cross with the world axis least aligned with d0, so the product never degenerates
    helper = np.zeros_like(d0)
    helper[..., 0] = np.abs(d0[..., 0]) < 0.6
    helper[..., 1] = ~(np.abs(d0[..., 0]) < 0.6)
    e1 = np.cross(d0, helper)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    return e1, np.cross(d0, e1)


def chart_directions(d0: np.ndarray, ab: np.ndarray) -> np.ndarray:
    """Unit directions (W, K, 3) at chart coordinates ``ab`` (W, K, 2) around ``d0``
    (W, K, 3, unit): ``(d0 + a e1 + b e2) / sqrt(1 + a² + b²)``, as in the problem."""
    e1, e2 = chart_basis(d0)
    v = d0 + ab[..., :1] * e1 + ab[..., 1:] * e2
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def pack_x(root: np.ndarray, ab: np.ndarray) -> np.ndarray:
    """Unknowns of a window, ``root`` (W, R), chart coordinates ``ab`` (W, K, 2) -> (nx,);
    row-major here is casadi's column-major (R, W) and (2, K W) matrices. The start of a
    window is ``ab = 0``: its chart is centred on the start directions."""
    return np.concatenate([root.ravel(), ab.ravel()])


def unpack_x(x: np.ndarray, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_x`: (nx,) -> root (W, R), ab (W, K, 2) (without the chart:
    the 3-vectors (W, K, 3))."""
    W, R, K = layout.W, layout.R, layout.K
    root = x[: R * W].reshape(W, R)
    ab = x[R * W :].reshape(W, K, layout.per_segment)
    return root, ab


def pack_p(layout: Layout, **values: np.ndarray) -> np.ndarray:
    """Parameters in the problem's order; arrays are flattened row-major except ``uv``
    (W, M, 2) and ``w`` (W, M), which are laid out like the unknowns (marker-major).
    ``d0``, ``e1``, ``e2`` (W, K, 3): each segment's chart (:func:`chart_basis`); ``dist``
    (pairs,) m and ``dw`` (pairs,) the distances of ``layout.pairs`` and their weights
    (omitted without pairs)."""
    parts = []
    for name, size in layout.param_sizes.items():
        if size == 0 and name not in values:
            continue
        a = np.asarray(values[name], dtype=float)
        if name == "uv":
            a = a.transpose(1, 2, 0)
        elif name == "w":
            a = a.T
        a = a.ravel()
        if a.size != size:
            raise ValueError(f"parameter {name}: expected {size} values, got {a.size}")
        parts.append(a)
    return np.concatenate(parts)


def _objective(layout: Layout):
    W, M, K, R = layout.W, layout.M, layout.K, layout.R
    x = ca.SX.sym("x", layout.nx)
    p = ca.SX.sym("p", sum(layout.param_sizes.values()))
    P = {}
    at = 0
    for name, size in layout.param_sizes.items():
        P[name] = p[at : at + size]
        at += size
    root = ca.reshape(x[: R * W], R, W)
    if layout.chart:
        A = ca.reshape(x[R * W :], 2, K * W)
        d0 = ca.reshape(P["d0"], 3, K * W)
        e1 = ca.reshape(P["e1"], 3, K * W)
        e2 = ca.reshape(P["e2"], 3, K * W)
        # gnomonic chart: |d0 + a e1 + b e2|² = 1 + a² + b² as (d0, e1, e2) is orthonormal
        V = (d0 + e1 * ca.repmat(A[0, :], 3, 1) + e2 * ca.repmat(A[1, :], 3, 1)) / ca.repmat(
            ca.sqrt(1 + ca.sum1(A**2)), 3, 1
        )
        g = ca.SX.zeros(0)
    else:
        V = ca.reshape(x[R * W :], 3, K * W)
        g = ca.vec(ca.sum1(V**2) - 1)
    uv = ca.reshape(P["uv"], W, 2 * M)  # column 2m is u of marker m, 2m+1 its v
    w = ca.reshape(P["w"], W, M)
    s = P["s"]
    fx, fy, cx, cy = P["cam"][0], P["cam"][1], P["cam"][2], P["cam"][3]
    delta = P["delta"]
    n = max(W - 2, 0)
    coef = ca.reshape(P["coef"], 3, n) if n else None
    ws = P["ws"].T if n else None

    pos = [ca.SX.zeros(3, W)]
    units = []
    for k in range(K):
        unit = V[:, k::K]  # (3, W): segment k in every frame, a unit vector by construction
        units.append(unit)
        pos.append(pos[layout.parents[k]] + P["L"][k] * unit)

    data = 0
    for m in range(M):
        if layout.pinhole:
            X = root + pos[m]
            pu = fx * X[0, :] / X[2, :] + cx
            pv = fy * X[1, :] / X[2, :] + cy
        else:
            pu = root[0, :] + s * pos[m][0, :]
            pv = root[1, :] + s * pos[m][1, :]
        r2 = (pu - uv[:, 2 * m].T) ** 2 + (pv - uv[:, 2 * m + 1].T) ** 2
        if layout.robust:
            r2 = 2 * delta**2 * (ca.sqrt(1 + r2 / delta**2) - 1)
        data += ca.dot(w[:, m], r2.T)

    # distance limits, weighed like one marker's pixel error at the smoothness scale: they
    # hold a marker never seen where nothing else does (the far hip seen side-on, always
    # behind the body), and barely move seen ones
    held = 0
    for i, (a, b) in enumerate(layout.pairs):
        gap = ca.sqrt(ca.sum1((pos[a] - pos[b]) ** 2) + 1e-12) - P["dist"][i]
        held += P["dw"][i] * s**2 * ca.sumsqr(gap)

    smooth = 0
    if n:

        def accel(A):
            return (
                A[:, 0 : W - 2] * ca.repmat(coef[0, :], A.shape[0], 1)
                + A[:, 1 : W - 1] * ca.repmat(coef[1, :], A.shape[0], 1)
                + A[:, 2:W] * ca.repmat(coef[2, :], A.shape[0], 1)
            )

        root_units = s**2 if layout.pinhole else 1
        smooth += root_units * ca.dot(ws, ca.sum1(accel(root) ** 2))
        for k in range(K):
            smooth += (s * P["L"][k]) ** 2 * ca.dot(ws, ca.sum1(accel(units[k]) ** 2))
        smooth *= P["lam"]

    prior = ca.dot(P["pw"], (x - P["xref"]) ** 2)
    if layout.pinhole:
        prior += s**2 * ca.dot(P["wp"], (root[2, :].T - P["zp"]) ** 2)
    f = data + smooth + held + prior
    return x, p, f, g, ca.vertcat(data, smooth, held)


class WindowProblem:
    """The problem for windows of ``layout.W`` frames and its solvers, each built on first
    need: the banded Newton method (the fit's first attempt), Ipopt with an adaptive barrier
    (``solver``, the per-frame baseline's) and Ipopt with a monotone one and more iterations
    (``retry_solver``, for windows the first attempt fails on)."""

    def __init__(self, layout: Layout, max_iter: int, tol: float):
        self.layout = layout
        x, p, f, g, terms = _objective(layout)
        self._nlp = {"x": x, "p": p, "f": f}
        if g.numel():
            self._nlp["g"] = g
        self.terms = ca.Function("terms", [x, p], [terms])
        self._max_iter = max_iter
        self._tol = tol
        self._solver: ca.Function | None = None
        self._newton: BandedNewton | None = None
        self._retry: dict[int, ca.Function] = {}

    @property
    def solver(self) -> ca.Function:
        if self._solver is None:
            self._solver = self._make(self._max_iter, self._tol, "adaptive")
        return self._solver

    def newton(
        self, x0: np.ndarray, p: np.ndarray, last_px2: float = 0.0, partial: bool = False
    ) -> tuple[np.ndarray | None, dict]:
        """One banded Newton solve (:mod:`posefit.solvers.newton`): (x or None, facts);
        ``last_px2``, ``partial``: its stopping gain, and the last iterate at the iteration
        limit (:meth:`BandedNewton.solve`)."""
        if not self.layout.chart:
            raise ValueError("the Newton method needs the chart (Layout.chart)")
        if self._newton is None:
            lay = self.layout
            order = frame_order(lay.W, lay.R, 2 * lay.K)
            capped = np.arange(lay.nx) >= lay.W * lay.R  # the chart coordinates
            self._newton = BandedNewton(
                self._nlp["x"], self._nlp["p"], self._nlp["f"], order, capped, MAX_STEP
            )
        return self._newton.solve(x0, p, self._max_iter, self._tol, last_px2, partial)

    def _make(self, max_iter: int, tol: float, mu: str) -> ca.Function:
        opts = {
            "print_time": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "max_iter": int(max_iter),
                "tol": tol,
                "acceptable_tol": max(tol * 100, 1e-6),
                "linear_solver": "mumps",
                "mu_strategy": mu,
                # the objective is in px² and already well scaled; Ipopt's gradient-based
                # scaling cost time and changed nothing (body17: 200 -> 286 frames/s)
                "nlp_scaling_method": "none",
                # MUMPS' automatic choice of ordering is slower on the chart than plain
                # quasi-AMD (the constrained form keeps its measured default)
                "mumps_pivot_order": PIVOT_ORDER if self.layout.chart else 7,
            },
        }
        return ca.nlpsol("fit", "ipopt", self._nlp, opts)

    def retry_solver(self, max_iter: int) -> ca.Function:
        if max_iter not in self._retry:
            self._retry[max_iter] = self._make(max_iter, self._tol, "monotone")
        return self._retry[max_iter]


def run(solver: ca.Function, x0: np.ndarray, p: np.ndarray) -> tuple[np.ndarray | None, dict]:
    """One Ipopt call; returns (x or None when it failed, facts). Never raises for a
    numerical failure: casadi's errors (e.g. NaN in an evaluation) become a failed status."""
    try:
        bounds = {"lbg": 0.0, "ubg": 0.0} if solver.size1_out("g") else {}
        sol = solver(x0=x0, p=p, **bounds)
    except RuntimeError as exc:  # casadi raises on evaluation errors
        status = f"error: {str(exc).splitlines()[0][:120]}"
        return None, {"solver": "ipopt", "status": status, "iterations": 0}
    stats = solver.stats()
    x = np.asarray(sol["x"]).ravel()
    status = str(stats.get("return_status", "unknown"))
    facts = {"solver": "ipopt", "status": status, "iterations": int(stats.get("iter_count", -1))}
    ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and np.isfinite(x).all()
    return (x if ok else None), facts


@lru_cache(maxsize=16)
def get_problem(layout: Layout, max_iter: int, tol: float) -> WindowProblem:
    """The problem for ``layout``, built once per process (building costs far more than a
    solve: casadi derives the sparse Hessian symbolically)."""
    log.debug("building the casadi problem for %s", layout)
    return WindowProblem(layout, max_iter, tol)
