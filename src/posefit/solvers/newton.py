"""A damped Newton method for the unconstrained window problem of :mod:`posefit.solvers.nlp`,
with a banded Cholesky factorisation: the fit's first attempt on every window.

Why not Ipopt for this: with the chart the window problem has no constraint and no bound,
so an interior-point method only adds overhead to Newton's method. Per Newton step on a
body17 window (40 frames, 1,360 unknowns) casadi evaluates the gradient and the exact
Hessian in 1.5 ms and LAPACK's banded Cholesky (``pbtrf``) factors it in 0.9 ms, while
Ipopt's step with MUMPS took about 6 ms; the steps are the same (same start, same Hessian),
so the iteration count is the same (7 to 9). Ordered frame by frame, the Hessian is banded:
the data couple the unknowns of one frame, the second differences those of three
consecutive frames, so the half bandwidth is about two frames' unknowns (69 for body17).

Globalisation: an Armijo backtracking line search on the objective, and where the Hessian
is not positive definite (large residuals, far from the optimum) a multiple of the identity
added until it is (Levenberg's damping; its size is remembered between steps, as Ipopt
does). Stops when the largest gradient component is below ``tol`` (px² per unit of the
unknowns: Ipopt's unscaled dual infeasibility), or after an undamped step whose Newton
decrement (the objective's predicted decrease) is below ``DECREMENT * tol`` px². A failure
(iteration limit, no descent, a non-finite value) returns None, and the caller retries with
Ipopt.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np
import scipy.linalg as sla
from threadpoolctl import ThreadpoolController

ARMIJO = 1e-4  # sufficient decrease, as a fraction of the step's predicted decrease
ROUNDOFF = 1e-12  # relative rounding error allowed in the objective's decrease
DECREMENT = 10.0  # × tol, px²: a Newton step predicted to gain less is the last one
DAMP_MIN = 1.0  # first damping tried when the Hessian is not positive definite
DAMP_UP = 8.0  # factor raising the damping while the Hessian is not positive definite
DAMP_MAX = 1e12  # beyond this the step is steepest descent and hopeless: fail


class BandedNewton:
    """Newton's method for ``min_x f(x, p)``; ``order`` (nx,) gives each unknown's position
    in a banded ordering (frame by frame)."""

    def __init__(
        self,
        x: ca.SX,
        p: ca.SX,
        f: ca.SX,
        order: np.ndarray,
        capped: np.ndarray | None = None,
        max_step: float | None = None,
    ):
        H, g = ca.hessian(f, x)
        H = ca.tril(H)
        self.n = int(x.numel())
        self._fgh = ca.Function("fgh", [x, p], [f, g, H])
        sp = H.sparsity()
        pos = np.asarray(order)
        a, b = pos[np.asarray(sp.row())], pos[np.asarray(sp.get_col())]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        self.bw = int((hi - lo).max()) if lo.size else 0
        # LAPACK's upper banded storage: ab[bw + i - j, j] = A[i, j] for i <= j
        self._flat = (self.bw + lo - hi) * self.n + hi
        self._order = pos
        self._capped = np.asarray(capped if capped is not None else np.zeros(self.n, bool))
        self.max_step = max_step
        self._damp = 0.0  # the last damping that made a Hessian positive definite
        self.factorizations = 0
        self._buffers = {
            "x": np.zeros(self.n),
            "p": np.zeros(int(p.numel())),
            "f": np.zeros(1),
            "g": np.zeros(self.n),
            "h": np.zeros(sp.nnz()),
        }
        self._buf, self._eval = self._fgh.buffer()
        for i, k in enumerate(("x", "p")):
            self._buf.set_arg(i, memoryview(self._buffers[k]))
        for i, k in enumerate(("f", "g", "h")):
            self._buf.set_res(i, memoryview(self._buffers[k]))

    def _facts(self, status: str, iterations: int) -> dict:
        return {
            "solver": "newton",
            "status": status,
            "iterations": int(iterations),
            "factorizations": self.factorizations,
        }

    def _evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        b = self._buffers
        b["x"][:] = x
        self._eval()
        return float(b["f"][0]), b["g"].copy(), b["h"].copy()

    def _factor(self, h: np.ndarray) -> np.ndarray | None:
        """Cholesky factor of the banded Hessian, plus the smallest multiple of the identity
        tried (0 first) that makes it positive definite; None if even DAMP_MAX does not."""
        ab = np.zeros((self.bw + 1, self.n))
        ab.flat[self._flat] = h
        extra = 0.0
        while True:
            self.factorizations += 1
            try:
                if extra:
                    trial = ab.copy()
                    trial[self.bw] += extra
                else:
                    trial = ab
                chol = sla.cholesky_banded(trial, lower=False, check_finite=False)
                if extra:
                    self._damp = extra
                self._undamped = not extra
                return chol
            except np.linalg.LinAlgError:
                # Ipopt's rule: a third of the last damping that worked (else DAMP_MIN),
                # raised by DAMP_UP until the factor exists
                if extra == 0.0:
                    extra = self._damp / 3.0 if self._damp else DAMP_MIN
                else:
                    extra *= DAMP_UP
                if extra > DAMP_MAX:
                    return None

    def solve(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        max_iter: int,
        tol: float,
        last_px2: float = 0.0,
        partial: bool = False,
    ) -> tuple[np.ndarray | None, dict]:
        """Minimise from ``x0`` (nx,) with parameters ``p``; returns (x or None, facts) with
        facts ``status`` (Ipopt's words for the same outcomes), ``iterations`` and
        ``factorizations``. ``last_px2``: a Newton step predicted to gain less than this (or
        than ``DECREMENT * tol``, whichever is larger) is the last. ``partial``: at
        ``max_iter`` the last iterate instead of None (its objective no higher than any
        before it: an upper bound of the optimum's)."""
        # One BLAS thread: at a half bandwidth of 69 OpenBLAS' threads gain nothing, and on
        # a machine whose cores are busy with other work they spin-wait: body17 went from
        # about 700 frames/s to 15-85 (2 cores shared with two other benchmarks).
        with _blas().limit(limits=1, user_api="blas"):
            return self._solve(x0, p, max_iter, tol, max(DECREMENT * tol, last_px2), partial)

    def _solve(self, x0, p, max_iter, tol, last_px2, partial=False):
        self._buffers["p"][:] = p
        x = np.asarray(x0, dtype=float).copy()
        f, g, h = self._evaluate(x)
        self.factorizations = 0
        self._damp = 0.0  # per solve, so that a window's result does not depend on history
        for it in range(max_iter + 1):
            if not (np.isfinite(f) and np.isfinite(g).all() and np.isfinite(h).all()):
                return None, self._facts("Invalid_Number_Detected", it)
            if np.abs(g).max(initial=0.0) <= tol:
                return x, self._facts("Solve_Succeeded", it)
            if it == max_iter:
                break
            chol = self._factor(h)
            if chol is None:
                return None, self._facts("Error_In_Step_Computation", it)
            rhs = np.empty(self.n)
            rhs[self._order] = -g
            step = sla.cho_solve_banded((chol, False), rhs, check_finite=False)[self._order]
            newton = self._undamped
            if self.max_step is not None:
                big = np.abs(step[self._capped]).max(initial=0.0)
                if big > self.max_step:
                    step *= self.max_step / big
                    newton = False
            slope = float(g @ step)  # < 0: the damped Hessian is positive definite
            if newton and -0.5 * slope <= last_px2:
                # Newton's decrement: the full step would lower f by -slope / 2. So small a
                # step is taken unchecked (the quadratic model is exact enough there) and is
                # the last: the gradient test would have needed one or two more evaluations
                # and factorisations per body17 window, of about ten (the results move by
                # less than 0.15 mm; 1,000 frames: 288 -> 258 steps, refinement -12 %)
                return x + step, self._facts("Solve_Succeeded", it + 1)
            # near the optimum the predicted decrease is below f's rounding error: a step
            # that does not raise f beyond that is taken (its gradient decides convergence)
            noise = ROUNDOFF * (1.0 + abs(f))
            t = 1.0
            while True:
                fn, gn, hn = self._evaluate(x + t * step)
                if np.isfinite(fn) and fn <= f + ARMIJO * t * slope + noise:
                    break
                t *= 0.5
                if t < 1e-10:
                    return None, self._facts("Search_Direction_Becomes_Too_Small", it)
            x = x + t * step
            f, g, h = fn, gn, hn
        return x if partial else None, self._facts("Maximum_Iterations_Exceeded", max_iter)


@lru_cache(maxsize=1)
def _blas() -> ThreadpoolController:
    return ThreadpoolController()


def frame_order(W: int, R: int, per_frame: int) -> np.ndarray:
    """(W R + W per_frame,) positions, frame by frame, of unknowns laid out as ``W R`` root
    values (frame-major) then ``W per_frame`` pose values (frame-major)."""
    block = R + per_frame
    t = np.arange(W)
    root = (t[:, None] * block + np.arange(R)[None]).ravel()
    pose = (t[:, None] * block + R + np.arange(per_frame)[None]).ravel()
    return np.concatenate([root, pose])
