"""Convex multi-impulse correction (mis.stdlib.convex): the SOCP is DPP and compiles once; its nonlinear
solution meets the targets when flown and is no worse than any single-impulse law at any candidate
epoch on the same targets; the linear Monte Carlo path reuses the compiled problem and never needs
more than the single-impulse minimum-norm correction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mis.stdlib.bplane import bplane
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.convex import (
    ConvexImpulses,
    ImpulseSequence,
    correct_multi_impulse,
)
from mis.stdlib.laws import FixedTimeOfArrival, FlybyContext, MinimumMidcourseFuel
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.targets import FlybyProblem

MU = 4902.800076
Z = np.array([0.0, 0.0, 1.0])
DAY = 86400.0
PROP = ConicPropagator("Moon", MU)
CTX = FlybyContext("Moon", max_duration=10 * DAY, mu=MU, pole=Z, equator_pole=Z)


def approach(r0: float) -> np.ndarray:
    a = -MU / 0.6
    e = 1.0 - 2838.0 / a
    nu = -math.acos((a * (1.0 - e * e) / r0 - 1.0) / e)
    return keplerian_to_cartesian(Elements(a, e, math.radians(121.0), 0.4, 0.7 + math.pi, nu), MU)


TRUTH = approach(200_000.0)
BP = bplane(TRUTH, MU, Z)
X = TRUTH + np.array([0.0, 0.0, 0.0, 0.002, -0.0015, 0.001])
TIMES = (0.0, 0.4 * DAY, 0.9 * DAY)


def final_residual(desired: dict):
    def final(t: float, x: np.ndarray) -> np.ndarray:
        return CTX.problem(PROP, t, x, desired).residual(np.zeros(3))

    return final


B_AIM = {"b_dot_t": BP.b_dot_t, "b_dot_r": BP.b_dot_r}
FTA_AIM = {**B_AIM, "t_ca": BP.t_periapsis + 900.0}


def single_impulse(law_of_time, t_k: float) -> float:
    x_k = PROP.propagate(0.0, X, t_k).x1 if t_k else X
    fix = law_of_time.correct(PROP, t_k, x_k, CTX)
    assert fix.converged, fix.reason
    return float(np.linalg.norm(fix.dv))


def test_the_socp_is_dpp_and_compiles_once():
    program = ConvexImpulses(3, 2)
    assert program.problem.is_dpp()
    rng = np.random.default_rng(0)
    first = program.solve(rng.normal(size=(2, 9)), rng.normal(size=2))
    compiled = program.problem._cache.param_prog
    second = program.solve(rng.normal(size=(2, 9)), rng.normal(size=2))
    assert first.ok and second.ok and program.problem._cache.param_prog is compiled
    assert not first.warnings and not second.warnings


def test_socp_solution_satisfies_the_linear_constraints_and_beats_each_single_impulse():
    rng = np.random.default_rng(1)
    jac, rhs = rng.normal(size=(3, 9)), rng.normal(size=3)
    sol = ConvexImpulses(3, 3).solve(jac, rhs)
    assert np.allclose(jac @ sol.dvs.ravel(), rhs, atol=1e-7)
    for k in range(3):  # the single impulse at epoch k: dv_k = J_k^-1 rhs
        single = np.linalg.solve(jac[:, 3 * k:3 * k + 3], rhs)
        assert sol.total <= np.linalg.norm(single) * (1.0 + 1e-6)


@pytest.mark.parametrize(("desired", "law"), [
    (B_AIM, MinimumMidcourseFuel(B_AIM)),
    (FTA_AIM, FixedTimeOfArrival(B_AIM, FTA_AIM["t_ca"])),
])
def test_convex_correction_meets_the_targets_and_is_no_worse_than_any_single_impulse_law(desired, law):
    sequence = ImpulseSequence(PROP, 0.0, X, TIMES, final_residual(desired))
    tol = CTX.tolerance(list(desired))
    res = correct_multi_impulse(sequence, tol)
    assert res.converged, res.reason
    assert not res.warnings
    # flown with all its impulses, the trajectory meets the targets
    assert np.all(np.abs(sequence.residual(res.dvs)) <= tol)
    singles = [single_impulse(law, t_k) for t_k in TIMES]
    assert res.total <= min(singles) * (1.0 + 1e-5), (res.total, singles)


def test_an_impulse_cap_splits_the_correction_over_the_candidate_epochs():
    desired = FTA_AIM
    sequence = ImpulseSequence(PROP, 0.0, X, TIMES, final_residual(desired))
    free = correct_multi_impulse(sequence, CTX.tolerance(list(desired)))
    cap = 0.6 * float(np.max(np.linalg.norm(free.dvs, axis=1)))
    capped = correct_multi_impulse(sequence, CTX.tolerance(list(desired)),
                                   program=ConvexImpulses(len(TIMES), 3, dv_max=cap))
    assert capped.converged, capped.reason
    norms = np.linalg.norm(capped.dvs, axis=1)
    assert norms.max() <= cap * (1.0 + 1e-6) and np.count_nonzero(norms > 1e-6) >= 2
    assert capped.total >= free.total * (1.0 - 1e-6)


def test_flown_sequence_reproduces_a_single_propagation():
    sequence = ImpulseSequence(PROP, 0.0, X, TIMES, final_residual(B_AIM))
    dvs = np.zeros((3, 3))
    dvs[1] = [0.001, 0.0, -0.002]
    x_end, _ = sequence.flown(dvs)
    x_mid = PROP.propagate(0.0, X, TIMES[1]).x1
    x_mid[3:] += dvs[1]
    assert np.allclose(x_end, PROP.propagate(TIMES[1], x_mid, TIMES[2]).x1, rtol=1e-12)
    problem = FlybyProblem(PROP, TIMES[2], x_end, "Moon", B_AIM, mu=MU, pole=Z, max_duration=10 * DAY)
    assert np.allclose(sequence.residual(dvs), problem.residual(np.zeros(3)))
