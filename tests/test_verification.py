"""The check under the model's own rules (hipslip_casadi.gait.verification) and its use by both backends."""

import math

import numpy as np
import pytest

from hipslip_casadi import (
    CompilationError,
    GaitNotFoundError,
    GaitResult,
    InvalidGaitError,
    Parameters,
    ResidualToleranceError,
    solve_gait,
    solve_gait_fast,
)
from hipslip_casadi.gait import MODEL_TOLERANCE, check_model_rules, dense_force_check, hermite_extrema

# hipslip solve --backend compiled returned this as verified (torque 812.4 N m, residual 2e-15) although the
# vertical force reaches zero at 0.2833 s, before the imposed liftoff at 0.284 s (issue 8, item 1)
GRAZING = dict(mass=55.71878414859092, gravity=5.873300413276624, stiffness=13818.020721793919,
               damping=7111.59076400259, leg_length=1.1796796580649, landing_angle=math.radians(52.36176601285997))
GRAZING_SPEED = 3.084942882181128


@pytest.fixture(scope="module")
def nominal():
    return solve_gait(Parameters(), 3.0)


def test_hermite_extrema_are_exact_for_a_cubic():
    # f(s) = (s - 0.3)(s - 0.55)(s - 2) has a local minimum inside [0, 1]; the interpolant of its nodes is f itself
    f = lambda s: (s - 0.3) * (s - 0.55) * (s - 2.0)  # noqa: E731
    df = lambda s: (s - 0.55) * (s - 2.0) + (s - 0.3) * (s - 2.0) + (s - 0.3) * (s - 0.55)  # noqa: E731
    s = np.array([0.0, 1.0])
    lo, lo_at, hi, hi_at = hermite_extrema(f(s), df(s), 1.0)
    ss = np.linspace(0, 1, 200001)
    assert lo[0] == pytest.approx(f(ss).min(), abs=1e-10) and hi[0] == pytest.approx(f(ss).max(), abs=1e-10)
    assert lo_at[0] == pytest.approx(ss[np.argmin(f(ss))], abs=1e-4)


def test_dense_check_finds_a_dip_between_positive_nodes():
    n = 40
    h = 1.0 / n
    s = np.linspace(0, 1, n + 1)
    s0 = 20.5 * h  # the middle of interval 20
    f, d = (s - s0) ** 2 - 1e-4, 2 * (s - s0)  # every node is positive (>= h^2/4 - 1e-4), the minimum is -1e-4
    assert np.all(f > 0)
    check = dense_force_check(f, d)
    assert list(check.suspects) == [20] and check.lo[20] == pytest.approx(-1e-4, abs=1e-15)
    assert check.lo_at[20] == pytest.approx(0.5)
    clean = dense_force_check(f + 2e-4, d)
    assert clean.suspects.size == 0 and clean.min_interior == pytest.approx(1e-4)


def test_touchdown_is_not_a_liftoff():
    # no torque, bilinear damping: the force starts at zero and rises
    s = np.linspace(0, 1, 101)
    f, d = np.sin(np.pi * s), np.pi * np.cos(np.pi * s)
    check = dense_force_check(f, d)
    assert check.suspects.size == 0
    # but a force that starts falling from zero is
    assert dense_force_check(-f, -d).suspects.size > 0


def test_solved_gaits_pass_with_a_stated_margin(nominal):
    c = nominal.verification
    assert c.model_residual <= MODEL_TOLERANCE / 10  # measured: 1.8e-9 (CVODES at 1e-10 against BDF at 1e-12)
    assert abs(c.liftoff_shift) < 1e-9 and c.liftoff_time == pytest.approx(nominal.stance_time, abs=1e-9)
    assert c.min_interior_force > 0 and c.error_bound < 1e-6
    assert c.positive_work == pytest.approx(nominal.positive_work, rel=1e-8)
    assert c.peak_vertical_force == nominal.peak_vertical_force > nominal.parameters.mass * nominal.parameters.gravity


def test_perturbed_candidates_are_rejected(nominal):
    p, w = nominal.parameters, nominal.unknowns()
    # 3e-6 m/s off, as the compiled path's worst gaits were: the re-simulated stride is not periodic
    with pytest.raises(ResidualToleranceError, match=r"re-simulated with liftoff at the first zero of the vertical force \(eq 11\)"):
        check_model_rules(p, 3.0, w + [0, 3e-6, 0, 0])
    # a stance time 1e-4 too long: the force crossed zero before it
    with pytest.raises(InvalidGaitError, match="from the imposed"):
        check_model_rules(p, 3.0, w * [1, 1, 1, 1 + 1e-4])
    # a stance time 10% too long: the first zero is far before it
    with pytest.raises(InvalidGaitError, match=r"first zero of the vertical force \(eq 11\), before the imposed"):
        check_model_rules(p, 3.0, w * [1, 1, 1, 1.1])
    # ends before the force reaches zero: it is still positive and falling, liftoff comes later
    with pytest.raises(InvalidGaitError, match="from the imposed"):
        check_model_rules(p, 3.0, w * [1, 1, 1, 1 - 1e-3])


def test_the_issue_example_is_rejected_by_both_backends():
    params = Parameters(**GRAZING)
    with pytest.raises(GaitNotFoundError):
        solve_gait(params, GRAZING_SPEED)
    try:
        with pytest.raises(InvalidGaitError, match=r"first zero of the vertical force \(eq 11\)"):
            solve_gait_fast(params, GRAZING_SPEED)
    except CompilationError as err:  # pragma: no cover - no C compiler
        pytest.skip(str(err))


def test_verification_round_trips_through_json(nominal):
    d = nominal.to_dict()
    assert d["verification"]["method"].startswith("CVODES Adams 1e-12")
    back = GaitResult.from_dict(d)
    assert back == nominal and back.verification == nominal.verification


def test_safeguarded_newton_returns_a_point_with_its_own_data():
    """A root to xtol inside its bracket; when max_iter ends the search, the point returned is the one the
    data were evaluated at (never a new iterate with the previous point's data)."""
    from hipslip_casadi.gait.verification import safeguarded_newton

    def phi(x):  # a falling zero at 0.3 (positive below it), with the point itself as the data
        return 0.3 - x ** 3 / 0.09, -3 * x ** 2 / 0.09, x

    x, data = safeguarded_newton(phi, 0.9, 0.0, 1.0, xtol=1e-14)
    assert x == pytest.approx(0.3, abs=1e-13) and data == x
    for n in (1, 2, 3):
        x, data = safeguarded_newton(phi, 0.9, 0.0, 1.0, xtol=1e-14, max_iter=n)
        assert data == x and abs(x - 0.3) > 1e-6  # stopped early, point and data still together


def test_node_quadrature_is_exact_for_a_cubic():
    # the corrected trapezoidal rule integrates the cubic Hermite interpolant: exact for a cubic
    from hipslip_casadi.gait.verification import node_quadrature

    t = np.linspace(0.0, 0.3, 7)
    f, df = 2 * t**3 - t**2 + 5, 6 * t**2 - 2 * t
    assert node_quadrature(f, df, 0.3) == pytest.approx(0.5 * 0.3**4 - 0.3**3 / 3 + 5 * 0.3, rel=1e-14)


def test_solver_work_that_disagrees_with_the_check_is_a_failure(nominal):
    """Issue 18: a work quadrature of the solve beyond WORK_TOLERANCE of the check's is never published."""
    from hipslip_casadi.gait import WORK_TOLERANCE

    p, v, w = nominal.parameters, nominal.speed, nominal.unknowns()
    stride = {"positive_work": nominal.positive_work, "net_work": nominal.net_work,
              "damper_dissipation": nominal.damper_dissipation}
    check_model_rules(p, v, w, stride=stride)  # the solve's own values pass
    scale = p.mass * p.gravity * p.leg_length
    for name in stride:
        wrong = dict(stride, **{name: stride[name] + 3 * WORK_TOLERANCE * max(abs(stride[name]), scale)})
        with pytest.raises(ResidualToleranceError, match=name.replace("_", " ")):
            check_model_rules(p, v, w, stride=wrong)


def test_table2_like_gait_publishes_the_solvers_checked_work(nominal):
    """Without a sign change of the hip power the published work is the solver's own (checked), bit for bit,
    and within WORK_TOLERANCE of the check's error-controlled value."""
    from hipslip_casadi.backends.cvodes import cvodes_backend

    backend = cvodes_backend()
    out = backend.evaluate(nominal.unknowns(), nominal.parameters.vector(), nominal.speed, jacobian=True)
    assert nominal.positive_work == out["positive_work"] and nominal.net_work == out["net_work"]
    assert "split" not in nominal.verification.method
    assert nominal.positive_work == pytest.approx(nominal.verification.positive_work, rel=1e-8)


def test_a_dip_of_the_power_between_nodes_of_one_sign_is_two_crossings():
    """Nodes of one sign whose interpolant dips to the other: the exact power at the dip decides, and both
    crossings are located (on a stand-in stance whose state is the time and whose power is a parabola)."""
    from hipslip_casadi.gait.verification import _power_crossings

    def power(t):
        return (t - 0.301) * (t - 0.309), 2 * t - 0.61

    class Stance:
        def state_at(self, z, tau, T, p):
            return np.array([z[0] + T]), None

        def power_at(self, z, tau, p):
            return power(float(z[0]))

    t = np.linspace(0.0, 1.0, 11)
    P, dP = power(t)
    assert (P > 0).all()
    found = _power_crossings(Stance(), t[None, :], P, dP, 1.0, 1.0, None, 1.0)
    assert [s for s, _, _ in found] == [pytest.approx(0.301, abs=1e-12), pytest.approx(0.309, abs=1e-12)]
    assert [sign for _, _, sign in found] == [1.0, -1.0]
    assert _power_crossings(Stance(), t[None, :], P + 1e-4, dP, 1.0, 1.0, None, 1.0) == []  # no dip: none
