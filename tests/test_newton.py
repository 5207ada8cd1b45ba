"""The banded Newton method and the direction chart of the window problem."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from posefit.solvers import newton as newton_module
from posefit.solvers import nlp
from posefit.solvers.fit import solve_fit
from posefit.solvers.newton import BandedNewton, frame_order
from scenes import ARM, first_frame_hints, scene


def test_chart_basis_is_orthonormal_for_every_direction_including_the_axes():
    rng = np.random.default_rng(0)
    d0 = rng.normal(size=(50, 3))
    d0 = np.concatenate([d0, np.eye(3), -np.eye(3)])
    d0 /= np.linalg.norm(d0, axis=1, keepdims=True)
    e1, e2 = nlp.chart_basis(d0)
    frame = np.stack([d0, e1, e2], axis=-1)  # (n, 3, 3), columns d0, e1, e2
    assert np.allclose(np.einsum("nki,nkj->nij", frame, frame), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(frame), 1.0)


def test_chart_coordinates_are_the_tangent_of_the_angle_from_the_start():
    d0 = np.array([[[0.0, 0.6, 0.8]]])
    e1, _ = nlp.chart_basis(d0)
    d = nlp.chart_directions(d0, np.array([[[np.tan(0.3), 0.0]]]))
    assert np.isclose(np.linalg.norm(d), 1.0)
    assert np.isclose(np.arccos(np.sum(d * d0)), 0.3)
    assert np.isclose(np.arccos(np.sum(d * e1)), np.pi / 2 - 0.3)


def _window(W=12, noise=0.5):
    """The arm's first window problem: (problem, x0, p) as the fit builds them."""
    tracks, config, xyz, _ = scene(ARM, F=W, noise=noise)
    config = dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton))
    layout = nlp.Layout(W, tuple(int(p) for p in config.skeleton.parents), False, False)
    prob = nlp.get_problem(layout, 50, 1e-10)
    seen = {}
    original = prob.newton

    def spy(x0, p, *rest, **named):
        seen["x0"], seen["p"] = x0, p
        return original(x0, p, *rest, **named)

    prob.newton = spy
    try:
        solve_fit(tracks, config, tol=1e-10)
    finally:
        del prob.newton
    return prob, seen["x0"], seen["p"]


def test_newton_reaches_ipopts_optimum_of_a_window():
    prob, x0, p = _window()
    x, facts = prob.newton(x0, p)
    assert facts["solver"] == "newton" and facts["status"] == "Solve_Succeeded"
    assert 1 <= facts["iterations"] < 20
    x_ipopt, ipopt = nlp.run(prob.solver, x0, p)
    assert ipopt["status"] == "Solve_Succeeded"
    assert np.max(np.abs(x - x_ipopt)) < 1e-6


def _toy(expr_of, n=2):
    x = ca.SX.sym("x", n)
    p = ca.SX.sym("p", 1)
    return BandedNewton(x, p, expr_of(x, p), frame_order(1, 0, n))


def test_an_indefinite_hessian_is_damped_and_the_minimum_still_found():
    # f'' < 0 at the start (|x| < 1/sqrt(3)): an undamped Newton step would climb
    newton = _toy(lambda x, p: (x[0] ** 2 - 1) ** 2 + p[0] * x[1] ** 2)
    x, facts = newton.solve(np.array([0.1, 1.0]), np.array([2.0]), 50, 1e-10)
    assert facts["status"] == "Solve_Succeeded"
    assert np.allclose(x, [1.0, 0.0], atol=1e-8)
    assert facts["factorizations"] > facts["iterations"]  # some were refused and damped


def test_the_iteration_limit_and_invalid_numbers_are_failures_not_answers():
    newton = _toy(lambda x, p: (x[0] ** 2 - 1) ** 2 + p[0] * x[1] ** 2)
    x, facts = newton.solve(np.array([0.1, 1.0]), np.array([2.0]), 1, 1e-10)
    assert x is None and facts["status"] == "Maximum_Iterations_Exceeded"
    newton = _toy(lambda x, p: ca.sqrt(x[0]) + x[1] ** 2)
    x, facts = newton.solve(np.array([-1.0, 0.0]), np.array([0.0]), 10, 1e-10)
    assert x is None and facts["status"] == "Invalid_Number_Detected"


def test_a_partial_solve_gives_its_last_iterate_at_the_iteration_limit():
    # the sign repair's trials need an objective no lower than the optimum's, not a failure
    f = lambda x, p: (x[0] ** 2 - 1) ** 2 + p[0] * x[1] ** 2  # noqa: E731
    newton = _toy(f)
    start = np.array([0.1, 1.0])
    x, facts = newton.solve(start, np.array([2.0]), 2, 1e-10, partial=True)
    assert facts["status"] == "Maximum_Iterations_Exceeded" and x is not None
    value = float(f(ca.DM(x), ca.DM([2.0])))
    assert 0.0 < value < float(f(ca.DM(start), ca.DM([2.0])))  # lower, not yet the minimum


@pytest.mark.parametrize("R, per_frame", [(2, 4), (3, 32)])
def test_frame_order_is_a_permutation_grouping_each_frame(R, per_frame):
    W = 5
    order = frame_order(W, R, per_frame)
    assert sorted(order) == list(range(W * (R + per_frame)))
    frame_of = np.concatenate([np.repeat(np.arange(W), R), np.repeat(np.arange(W), per_frame)])
    block = R + per_frame
    assert (order // block == frame_of).all()


def test_a_step_predicted_to_gain_less_than_the_tolerance_is_the_last(monkeypatch):
    prob, x0, p = _window()
    x_tight, _ = prob.newton(x0, p)  # the problem was built with tol 1e-10
    loose = nlp.WindowProblem(prob.layout, 50, 1e-4)
    x_loose, facts = loose.newton(x0, p)
    monkeypatch.setattr(newton_module, "DECREMENT", 0.0)  # the gradient test alone
    _, gradient_only = nlp.WindowProblem(prob.layout, 50, 1e-4).newton(x0, p)
    assert facts["status"] == "Solve_Succeeded"
    assert facts["iterations"] < gradient_only["iterations"]
    # the last step was taken without the gradient test: still at the optimum
    assert np.max(np.abs(x_loose - x_tight)) < 1e-4


def test_a_gain_the_noise_hides_ends_the_solve():
    # the refinement passes LAST_CHI2 times the noise variance: a step predicted to gain less
    # than that is the last, far below what the noise could tell apart
    prob, x0, p = _window(W=40, noise=1.0)
    x_tight, tight = prob.newton(x0, p)
    x_noise, facts = prob.newton(x0, p, 0.1)
    assert facts["status"] == "Solve_Succeeded"
    assert facts["iterations"] < tight["iterations"]
    f_tight = float(prob.terms(x_tight, p).full().sum())
    f_noise = float(prob.terms(x_noise, p).full().sum())
    assert f_tight <= f_noise < f_tight + 0.1
