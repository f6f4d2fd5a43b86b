"""stdlib/correction.py on problems with known solutions (validation): a nonlinear system whose
root is known, the finite-difference Jacobian against the analytic one, bounds, non-convergence
as a reported result, and an optimum known in closed form (the nearest point of a circle)."""

import math

import numpy as np
import pytest

from mis.stdlib import correction


def _f(u):
    x, y = u
    return np.array([x * x + y * y, math.exp(x) - y])


def test_newton_finds_the_known_root():
    # x^2 + y^2 = 1 + e^(2 x0)... choose the root (0.3, e^0.3) and ask for its values
    root = np.array([0.3, math.exp(0.3)])
    want = _f(root)
    res = correction.differential_correction(_f, [1.0, 0.5], want, [1e-10, 1e-10], [1e-6, 1e-6])
    assert res.converged, res.reason
    assert res.u == pytest.approx(root, abs=1e-8)
    assert len(res.history) == res.iterations + 1
    assert res.history[-1].step is None and res.history[0].step is not None


@pytest.mark.parametrize("central", [True, False])
def test_finite_difference_jacobian_matches_the_analytic_one(central):
    u = np.array([0.4, -0.2])
    exact = np.array([[2 * u[0], 2 * u[1]], [math.exp(u[0]), -1.0]])
    h = np.array([1e-6, 1e-6])
    jac = correction.jacobian(_f, u, h, np.full(2, -np.inf), np.full(2, np.inf), central=central)
    assert jac == pytest.approx(exact, abs=1e-8 if central else 1e-5)


def test_bounds_hold_and_a_bound_that_excludes_the_root_is_a_reported_non_convergence():
    square = lambda u: np.array([u[0] ** 2])  # noqa: E731
    res = correction.differential_correction(square, [3.0], [4.0], [1e-9], [1e-6], lower=[2.5], upper=[10.0])
    assert not res.converged and res.reason
    assert res.u[0] == pytest.approx(2.5)  # held at the bound, the last residual reported
    assert res.history[-1].residuals[0] == pytest.approx(2.25)
    res = correction.differential_correction(square, [-3.0], [4.0], [1e-9], [1e-6], lower=[-10.0], upper=[-1.0])
    assert res.converged and res.u[0] == pytest.approx(-2.0)
    res = correction.differential_correction(lambda u: np.array([u[0] ** 2 + 1.0]), [3.0], [0.0], [1e-9], [1e-6])
    assert not res.converged and res.history[-1].residuals[0] >= 1.0


def test_a_flight_that_fails_at_the_guess_is_reported():
    def f(u):
        raise correction.EvaluationError("impact on Earth")

    res = correction.differential_correction(f, [1.0], [0.0], [1.0], [1e-3])
    assert not res.converged and "impact on Earth" in res.reason


@pytest.mark.parametrize("method", ["slsqp", "trust_constr"])
def test_optimize_finds_the_nearest_point_of_a_circle(method):
    # minimize (x - 3)^2 + y^2 with x^2 + y^2 == 1 and y >= 0.2: the optimum is (sqrt(1 - 0.04), 0.2)
    problem = correction.Problem(lambda u: ((u[0] - 3.0) ** 2 + u[1] ** 2, np.array([u[0] ** 2 + u[1] ** 2, u[1]])),
                                 np.array([1.0, 0.2]), ("==", ">="), np.array([1e-9, 1e-9]))
    res = correction.optimize(problem, [0.5, 0.5], [1e-6, 1e-6], method=method, max_iterations=200)
    assert res.converged, res.reason
    assert res.u == pytest.approx([math.sqrt(0.96), 0.2], abs=1e-5)
    assert res.cost == pytest.approx((math.sqrt(0.96) - 3) ** 2 + 0.04, abs=1e-6)
    assert res.history[0].cost is not None
