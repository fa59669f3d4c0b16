"""The analyses of hipslip_casadi.mechanics (ground-reaction measures) and hipslip_casadi.body_weight
(the share for supporting body weight, gaits solved down in body weight).

Physics ties the impulses together (on a periodic gait no net horizontal impulse, vertical impulse m g T);
the braking impulse is also read off the integrated state (the decreases of the horizontal velocity), a
path that never touches the forces. The shares are checked on exact lines and quadratics.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hipslip_casadi import GaitNotFoundError, ParameterError, Parameters, get_stride_map, solve_gait
from hipslip_casadi import body_weight
from hipslip_casadi.body_weight import body_weight_share, solve_body_weight_curve, solved_body_weight_share
from hipslip_casadi.mechanics import MECHANICS_QUANTITIES, GaitMechanics, gait_mechanics, split_impulses

G0 = 9.81
#: Body weights of the four reduced-weight conditions of Teunissen et al. (2007), %.
X = [25.0, 50.0, 75.0, 100.0]


def _at(bw):
    """Krel = 20 at body mass m0 and ``bw`` % of normal gravity."""
    return Parameters.from_relative_stiffness(20, gravity=G0 * bw / 100.0)


@pytest.fixture(scope="module")
def gait():
    return solve_gait(_at(50.0), 3.0)


# ------------------------------------------------------------------ mechanics


def test_split_impulses_exact_on_piecewise_linear_forces():
    """F_x from -1 to 1 over [0, 1] (zero at 0.5), then 1; F_y = 2: every part by hand."""
    imp = split_impulses([0.0, 1.0, 2.0], [-1.0, 1.0, 1.0], [2.0, 2.0, 2.0])
    assert imp.braking == pytest.approx(0.25, abs=1e-15) and imp.propulsive == pytest.approx(1.25, abs=1e-15)
    assert imp.vertical_braking == pytest.approx(1.0, abs=1e-15)
    assert imp.vertical_propulsive == pytest.approx(3.0, abs=1e-15) and imp.vertical == pytest.approx(4.0)


def test_split_impulses_of_a_sine():
    """F_x = sin(2 pi t) on [0, 1]: 1/pi of propulsion then 1/pi of braking; F_y = 1 splits in halves."""
    t = np.linspace(0.0, 1.0, 4001)
    imp = split_impulses(t, np.sin(2 * np.pi * t), np.ones_like(t))
    assert imp.propulsive == pytest.approx(1 / np.pi, rel=1e-6) and imp.braking == pytest.approx(1 / np.pi, rel=1e-6)
    assert imp.vertical_braking == pytest.approx(0.5, abs=1e-12) and imp.vertical == pytest.approx(1.0)


def test_momentum_balance_of_a_periodic_gait(gait):
    """No net horizontal impulse, vertical impulse m g T (trapezoidal error ~h^2: ~1e-8 at 8000 intervals)."""
    m = gait_mechanics(gait, 8000)
    p = gait.parameters
    assert m.vertical_impulse == pytest.approx(p.mass * p.gravity * gait.stride_time, rel=5e-7)
    assert m.braking_impulse == pytest.approx(m.propulsive_impulse, rel=1e-6)
    assert m.braking_impulse > 0.01 * m.vertical_impulse  # a real braking phase, not two zeros
    coarse = gait_mechanics(gait)  # the default grid, within its stated ~1e-6
    assert coarse.braking_impulse == pytest.approx(m.braking_impulse, rel=3e-6)


def test_braking_impulse_from_the_integrated_velocity(gait):
    """Braking impulse = m x the sum of the decreases of v_x over stance (the state, not the forces)."""
    p = gait.parameters
    traj = get_stride_map(model=gait.model).stance_trajectory(gait.unknowns(), gait.model.vector(p), 8000)
    vx = traj["z"][2]
    from_state = p.mass * float(np.sum(np.maximum(-np.diff(vx), 0.0)))
    assert gait_mechanics(gait, 8000).braking_impulse == pytest.approx(from_state, rel=1e-5)


def test_timing_and_force_measures(gait):
    m = gait_mechanics(gait)
    p = gait.parameters
    assert m.step_frequency == 1.0 / gait.stride_time
    assert m.duty_factor == pytest.approx(gait.stance_time / (2 * (gait.stance_time + gait.flight_time)), rel=1e-9)
    assert m.contact_time + m.aerial_time == pytest.approx(gait.stride_time, rel=1e-9)
    assert m.peak_vertical_force_bw == pytest.approx(m.peak_vertical_force / (p.mass * p.gravity))
    # independent of the formulas above: a step of the periodic gait covers speed x stride time, and the peak of
    # the mechanics grid agrees with the verification's dense Hermite peak (another evaluation of the stance)
    assert m.step_frequency == pytest.approx(gait.speed / gait.step_length, rel=1e-9)
    assert m.peak_vertical_force == pytest.approx(gait.peak_vertical_force, rel=1e-6)
    # the angles are atan(horizontal / vertical impulse) of each part: between 0 and 45 deg when running
    assert 0.0 < m.braking_force_angle_deg < 45.0 and 0.0 < m.propulsive_force_angle_deg < 45.0
    d = m.to_dict()
    assert list(d)[:len(MECHANICS_QUANTITIES)] == list(MECHANICS_QUANTITIES)
    assert GaitMechanics(**d) == m


def test_mechanics_bad_input(gait):
    with pytest.raises(ParameterError, match="gait must be a GaitResult"):
        gait_mechanics("not a gait")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"n must be an integer in \[2, 1000000\]"):
        gait_mechanics(gait, 1)
    with pytest.raises(ParameterError, match="one length"):
        split_impulses([0.0, 1.0], [1.0], [1.0, 1.0])
    with pytest.raises(ParameterError, match="ascending"):
        split_impulses([1.0, 0.0], [1.0, 1.0], [1.0, 1.0])


# ------------------------------------------------------------------ body-weight share


def test_linear_share_of_an_exact_line_is_its_intercepts_complement():
    """In % of 100 % body weight the line c + (1 - c/100) x keeps c at 0 %: the share is 100 - c."""
    for c in (26.18, 0.0, 60.0):
        y = [c + (1 - c / 100) * x for x in X]
        assert body_weight_share(X, y) == pytest.approx(100.0 - c, abs=1e-9)
    # in any unit: J per stride on a line a + b x
    a, b = 40.0, 2.5
    assert body_weight_share(X, [a + b * x for x in X]) == pytest.approx(100 * (1 - a / (a + 100 * b)), rel=1e-12)


def test_quadratic_share_of_an_exact_quadratic():
    y = [20.0 + 0.3 * x + 0.005 * x * x for x in X]
    assert body_weight_share(X, y, degree=2) == pytest.approx(100 * (1 - 20.0 / y[-1]), rel=1e-9)
    assert abs(body_weight_share(X, y, degree=1) - body_weight_share(X, y, degree=2)) > 1.0  # the line misses it
    assert math.isnan(body_weight_share(X, [1.0, math.nan, 3.0, 4.0]))


def test_solved_share_of_a_curve():
    """Lowest point and the extension through the two lowest; the same in % and in J (unit-free)."""
    x = [100.0, 25.0, 5.0, 10.0]  # any order
    joules = [400.0, 190.0, 120.0, 150.0]
    s = solved_body_weight_share(x, joules)
    assert (s.lowest_body_weight, s.at_lowest) == (5.0, 120.0)
    assert s.share == pytest.approx(70.0) and s.share_extended == pytest.approx(100 * (1 - 90.0 / 400.0))
    pct = solved_body_weight_share(x, [100.0 * v / 400.0 for v in joules])
    assert pct.share == pytest.approx(s.share, rel=1e-12) and pct.share_extended == pytest.approx(s.share_extended)
    line = [30.0 + 0.7 * v for v in X]  # on a line the extension to 0 % is the linear share
    assert solved_body_weight_share(X, line).share_extended == pytest.approx(body_weight_share(X, line))


def test_share_bad_input():
    with pytest.raises(ParameterError, match="one length"):
        body_weight_share(X, [1.0, 2.0])
    with pytest.raises(ParameterError, match="100 .*once"):
        body_weight_share([25.0, 50.0, 75.0], [1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match=r"degree must be an integer in \[1, 3\]"):
        body_weight_share(X, [1.0, 2.0, 3.0, 4.0], degree=4)
    with pytest.raises(ParameterError, match="must not be 0"):
        body_weight_share(X, [1.0, 2.0, 3.0, 0.0])
    with pytest.raises(ParameterError, match="finite body weights"):
        solved_body_weight_share([-5.0, 100.0], [1.0, 2.0])
    with pytest.raises(ParameterError, match="at least two points"):
        solved_body_weight_share([100.0], [1.0])


# ------------------------------------------------------------------ solving down in body weight


def test_solve_body_weight_curve(gait):
    curve = solve_body_weight_curve(_at, [30.0, 40.0], gait)
    assert curve.body_weights == (40.0, 30.0) and curve.failure is None and curve.reason == ""
    assert curve.lowest == 30.0
    for bw, g in zip(curve.body_weights, curve.gaits):
        assert g.parameters.gravity == pytest.approx(G0 * bw / 100.0) and g.speed == pytest.approx(3.0)
        assert g.residual < 1e-8


def test_curve_ends_at_the_first_body_weight_without_a_gait(gait, monkeypatch):
    """The first failure ends the curve (nothing lower is tried) and is reported with its body weight."""
    tried = []
    real = body_weight.solve_gait

    def fake(params, speed, **kw):
        tried.append(params.gravity)
        if params.gravity < 0.35 * G0:
            raise GaitNotFoundError("no gait here")
        return real(params, speed, **kw)

    monkeypatch.setattr(body_weight, "solve_gait", fake)
    curve = solve_body_weight_curve(_at, [40.0, 30.0, 20.0], gait, speed=3.0)
    assert curve.body_weights == (40.0,) and curve.failed_body_weight == 30.0
    assert curve.reason == "30% BW: no gait here" and len(tried) == 2


def test_curve_bad_input(gait):
    with pytest.raises(ParameterError, match="start must be a GaitResult"):
        solve_body_weight_curve(_at, [10.0], None)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="parameters_at must be a function"):
        solve_body_weight_curve(5, [10.0], gait)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"body_weights must be in \(0, 10000\) %"):
        solve_body_weight_curve(_at, [10.0, -1.0], gait)
    with pytest.raises(ParameterError, match="must be a Parameters"):
        solve_body_weight_curve(lambda bw: bw, [10.0], gait)
