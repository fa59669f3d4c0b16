"""Tests of the independent spring-mass references themselves (tests/springmass_reference.py, issue 23).

The references are what the package's passive-SLIP and walking gaits will be checked against, so they are checked
here first, with nothing from the package: the integrator on a known solution and the first-zero rule, energy
conservation over a stride, convergence when the tolerance is lowered, the fixed points' defining properties
(periodicity, the slope's convergence, the time-reversal symmetry of the symmetric walking gait), and the values
published by a public reimplementation (the HybridDynamics SLIP presets) to their own precision.

Numbers stored below (fixed points, window ends) are this reference's, computed once with rtol = 1e-12 and given
to the lead; each is also checked by a property that does not depend on the stored digits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from springmass_reference import (
    MapUndefined,
    Slip,
    Walker,
    apex_map,
    dense,
    dp_step,
    integrate,
    slip_fixed_point_near,
    slip_gait_of_speed_and_frequency,
    slip_map_slope,
    slip_stride,
    walking_jacobian,
    walking_step,
    walking_symmetric_fixed_point,
)

#: Seyfarth et al. 2002 / Seyfarth, Geyer & Herr 2003 (J Exp Biol 206:2547, Fig. 6 caption): m 80 kg, l0 1 m,
#: k 20 kN/m, the system energy of vx = 5 m/s at apex height 1 m, alpha0 = 68 deg (the Slip defaults).
SEYFARTH = Slip()
#: Geyer, Seyfarth & Blickhan 2006 (Proc R Soc B 273:2861), Fig. 3A as the issue states it: k 14 kN/m, alpha0 69 deg,
#: E 816 J (the Walker defaults).
GEYER = Walker()


def test_integrator_first_zeros_on_a_known_solution():
    """y'' = -y from (1, 0) is (cos t, -sin t): events at their known first zeros, dense output = the step."""
    def rhs(y):
        return np.array([y[1], -y[0]])

    # non-terminal: cos t crossing + -> <= 0 (pi/2 only: 3 pi/2 is a crossing the other way);
    # terminal: -sin t - 0.5, negative at the start, armed after 7 pi/6, first zero at 11 pi/6
    seg = integrate(rhs, [1.0, 0.0], [lambda y: y[0], lambda y: y[1] - 0.5], terminal=[False, True], rtol=1e-12)
    assert seg.end.index == 1
    assert seg.end.t == pytest.approx(11 * math.pi / 6, abs=1e-11)
    np.testing.assert_allclose(seg.end.y, [math.cos(11 * math.pi / 6), 0.5], atol=1e-11)
    assert [c.index for c in seg.recorded] == [0]
    assert seg.recorded[0].t == pytest.approx(math.pi / 2, abs=1e-11)
    # the continuous extension meets the step at both ends
    y0 = np.array([1.0, 0.0])
    y1, _, K = dp_step(rhs, y0, rhs(y0), 0.3)
    np.testing.assert_allclose(dense(y0, 0.3, K, 1.0), y1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dense(y0, 0.3, K, 0.0), y0, rtol=0, atol=0)


def test_slip_stride_conserves_energy():
    stride = slip_stride(SEYFARTH, 1.0)
    E = SEYFARTH.energy
    # along the stance (touchdown, force extrema, liftoff) and at the next apex (closed-form flight)
    assert stride.max_energy_error < 1e-9 * E
    next_apex = SEYFARTH.mass * (SEYFARTH.gravity * stride.next_apex_height + 0.5 * stride.next_apex_speed**2)
    assert next_apex == pytest.approx(E, rel=1e-9)
    # the leg is at rest length at liftoff and the body moves up and forward
    assert math.hypot(*stride.liftoff_state[:2]) == pytest.approx(SEYFARTH.leg_length, abs=1e-14)
    assert stride.liftoff_state[3] > 0 and stride.liftoff_state[2] > 0


def test_slip_stride_converges_when_the_tolerance_is_lowered():
    """rtol 1e-10 vs 1e-12 agree to < 1e-9: the 1e-12 results (used everywhere) are far closer than that."""
    coarse, fine = slip_stride(SEYFARTH, 1.0, rtol=1e-10), slip_stride(SEYFARTH, 1.0, rtol=1e-12)
    for key in ("stance_time", "next_apex_height", "next_apex_speed"):
        assert abs(getattr(coarse, key) - getattr(fine, key)) < 1e-9, key
    np.testing.assert_allclose(coarse.liftoff_state, fine.liftoff_state, rtol=0, atol=1e-9)
    assert coarse.peak_vertical_force == pytest.approx(fine.peak_vertical_force, rel=1e-9)
    assert fine.steps > coarse.steps


def test_slip_map_is_undefined_below_touchdown_height():
    with pytest.raises(MapUndefined, match="touchdown height"):
        apex_map(SEYFARTH, 0.9 * SEYFARTH.touchdown_height)


def test_seyfarth_fixed_points_at_68_deg():
    """Two fixed points at 68 deg: the lower self-stable (-1 < slope < 0), the upper unstable (slope > 1).

    Seyfarth, Geyer & Herr 2003, Fig. 6 (red line, alpha0 = 68 deg) shows the return map crossing the diagonal
    with a stable fixed point; the paper gives no digits, so the stored values are this reference's.
    """
    lower = slip_fixed_point_near(SEYFARTH, 0.93, 1.0)
    upper = slip_fixed_point_near(SEYFARTH, 1.2, 1.5)
    for y in (lower, upper):
        assert apex_map(SEYFARTH, y) == pytest.approx(y, abs=1e-11)
    slope_lower, err_lower = slip_map_slope(SEYFARTH, lower, h=2e-5)
    slope_upper, err_upper = slip_map_slope(SEYFARTH, upper, h=1e-4)
    assert err_lower < 1e-6 and err_upper < 1e-6  # the central differences converged
    assert -1 < slope_lower < 0 and slope_upper > 1
    # a fixed point's stance is time-reversal symmetric: liftoff mirrors touchdown (not imposed by the root)
    stride = slip_stride(SEYFARTH, lower)
    td, lo = stride.touchdown_state, stride.liftoff_state
    np.testing.assert_allclose(lo, [-td[0], td[1], td[2], -td[3]], rtol=0, atol=1e-9)
    assert lower == pytest.approx(0.9402671444, abs=1e-9)
    assert upper == pytest.approx(1.3376863814, abs=1e-9)
    assert slope_lower == pytest.approx(-0.16130763, abs=1e-6)
    assert slope_upper == pytest.approx(1.68696762, abs=1e-6)


#: The window of self-stable angles of attack of the Seyfarth set-up (springmass_reference.slip_stability_window,
#: brackets 66-66.5 deg and 68.5-69 deg, angles to 1e-8 rad): (angle rad, apex height m) at each end.
FOLD = (1.1572492039679596, 1.048958976026546)  # 66.3055 deg: the fixed points merge (slope +1)
FLIP = (1.2017220007023859, 0.9373088593431953)  # 68.8536 deg: the lower fixed point's slope reaches -1


def test_seyfarth_window_ends_are_what_they_are_said_to_be():
    """At the stored ends: the fold's point is a fixed point with slope +1, the flip's one with slope -1."""
    fold = Slip(angle_of_attack=FOLD[0])
    assert apex_map(fold, FOLD[1]) == pytest.approx(FOLD[1], abs=1e-10)
    assert slip_map_slope(fold, FOLD[1], h=1e-4)[0] == pytest.approx(1.0, abs=1e-6)
    flip = Slip(angle_of_attack=FLIP[0])
    assert apex_map(flip, FLIP[1]) == pytest.approx(FLIP[1], abs=1e-12)
    assert slip_map_slope(flip, FLIP[1], h=2e-5)[0] == pytest.approx(-1.0, abs=1e-6)


#: HybridDynamics (github.com/MADaley/HybridDynamics, models/slip/slip_presets.csv at commit 48b6b13c1b91): SLIP
#: presets of an 80 kg runner, l0 1 m, g 9.81, mean speed 4 m/s, 3 steps/s, solved with a fixed leg angle
#: (tools/slip_computePresets.m; the retraction added afterwards does not change the periodic gait).
#: k (N/m): (touchdownAngleDeg, apexHeight m, apexSpeed m/s, contactTime s, peakVerticalForceBW)
HYBRID_DYNAMICS_PRESETS = {
    8000: (58.5208436352711, 0.858785695685612, 4.14631964421355, 0.26364342472531, 2.04535148801347),
    12000: (64.0065624878927, 0.914065973548051, 4.09997094485603, 0.221918656974245, 2.40073180091957),
    20000: (69.5537489824534, 0.966940033581004, 4.0617934584961, 0.177078156037725, 2.9813542020067),
}


@pytest.mark.parametrize("stiffness", sorted(HYBRID_DYNAMICS_PRESETS))
def test_hybrid_dynamics_presets_are_periodic_gaits_of_the_reference(stiffness):
    """Each published preset is a fixed point of this apex map with the published speed, frequency and timing.

    Tolerances: the CSV has 15 digits and its solver converged to ~1e-13 in speed; the agreement seen is 1e-11
    (apex), 4e-13 s (contact time), so 1e-9 leaves two orders of margin. Its peak force is the maximum of samples
    every 1e-4 s, at most |F''| (1e-4 s)^2 / 8 ~ 1e-6 BW below the located maximum.
    """
    angle, y, vx, contact, peak_bw = HYBRID_DYNAMICS_PRESETS[stiffness]
    model = Slip(stiffness=stiffness, angle_of_attack=math.radians(angle),
                 energy=80.0 * (9.81 * y + 0.5 * vx**2))
    stride = slip_stride(model, y)
    assert stride.next_apex_height == pytest.approx(y, abs=1e-9)
    assert stride.next_apex_speed == pytest.approx(vx, abs=1e-9)
    assert stride.mean_speed == pytest.approx(4.0, abs=1e-9)
    assert 1 / stride.period == pytest.approx(3.0, abs=1e-9)
    assert stride.stance_time == pytest.approx(contact, abs=1e-10)
    assert 0 <= stride.peak_vertical_force / (80.0 * 9.81) - peak_bw < 2e-6


def test_hybrid_dynamics_baseline_preset_solved_from_its_guess():
    """The reference's own solve (angle, apex state from speed 4 m/s and 3 steps/s) from the preset script's
    rounded guess (64.0 deg, 0.914 m, 4.10 m/s) lands on the published preset."""
    angle, y, vx, contact, _ = HYBRID_DYNAMICS_PRESETS[12000]
    model, stride = slip_gait_of_speed_and_frequency(Slip(stiffness=12000.0), 4.0, 3.0,
                                                     (math.radians(64.0), 0.914, 4.10))
    assert math.degrees(model.angle_of_attack) == pytest.approx(angle, abs=1e-7)
    assert stride.apex_height == pytest.approx(y, abs=1e-9)
    assert stride.apex_speed == pytest.approx(vx, abs=1e-9)
    assert stride.stance_time == pytest.approx(contact, abs=1e-10)


def test_hybrid_dynamics_fixed_angle_eigenvalue():
    """The apex map's slope at the baseline preset with the leg angle fixed (no retraction) is the published one.

    HybridDynamics interactive/data/reference.json (same commit), case "human, fixed leg angle": lambda =
    0.39437091790717194, the non-unit eigenvalue of its (y, vx) apex map, by central differences with h = 1e-6
    on ode45 at relTol 1e-10 (hde.returnMapJacobian, hde.solverDefaults), i.e. integration noise of up to
    ~1e-10 / 1e-6 = 1e-4 (its own consistency threshold); this reference's slope converges to 4e-8.
    """
    angle, y, vx, _, _ = HYBRID_DYNAMICS_PRESETS[12000]
    model = Slip(stiffness=12000.0, angle_of_attack=math.radians(angle), energy=80.0 * (9.81 * y + 0.5 * vx**2))
    slope, err = slip_map_slope(model, y, h=2e-5)
    assert err < 1e-7
    assert slope == pytest.approx(0.39437091790717194, abs=1e-4)


@pytest.fixture(scope="module")
def geyer_fixed_point():
    y = walking_symmetric_fixed_point(GEYER, 0.9695, 0.972)
    return y, walking_step(GEYER, 0.0, y)


def test_geyer_symmetric_fixed_point(geyer_fixed_point):
    """The symmetric walking gait: periodic, time-reversal symmetric, energy conserved (none of it imposed by the
    root finding, which zeroes only the next x over the foot)."""
    y, step = geyer_fixed_point
    assert step.end[0] == pytest.approx(0.0, abs=1e-11)
    assert step.end[1] == pytest.approx(y, abs=1e-10)
    assert step.end[2] == pytest.approx(step.start[2], abs=1e-10)
    # time reversal: the trailing leg lifts off in the mirror image of the leading leg's touchdown
    td, lo = step.touchdown_state, step.liftoff_state
    assert lo[0] - step.next_foot == pytest.approx(-td[0], abs=1e-9)
    assert lo[1] == pytest.approx(td[1], abs=1e-12)  # both at l0 sin(alpha0)
    assert lo[2] == pytest.approx(td[2], abs=1e-9) and lo[3] == pytest.approx(-td[3], abs=1e-9)
    assert step.max_energy_error < 1e-9 * GEYER.energy
    # this reference's values (given to the lead): y*, mean speed, step and double-support times
    assert y == pytest.approx(0.9708346674, abs=1e-9)
    assert step.mean_speed == pytest.approx(1.1568015378, abs=1e-9)
    assert step.step_time == pytest.approx(0.4445327030, abs=1e-9)
    assert step.double_support_time == pytest.approx(0.1665629900, abs=1e-9)


def test_geyer_walking_step_converges_when_the_tolerance_is_lowered(geyer_fixed_point):
    y, fine = geyer_fixed_point
    coarse = walking_step(GEYER, 0.0, y, rtol=1e-10)
    np.testing.assert_allclose(coarse.end, fine.end, rtol=0, atol=1e-9)
    assert coarse.step_time == pytest.approx(fine.step_time, abs=1e-9)
    assert coarse.double_support_time == pytest.approx(fine.double_support_time, abs=1e-9)


def test_geyer_fixed_point_is_asymptotically_stable(geyer_fixed_point):
    """The 2-D section map's eigenvalues: a complex pair inside the unit circle (|lambda| = 0.978).

    The foot placement depends on the touchdown state, so the map is not area preserving (det J = |lambda|^2 < 1)
    although the energy is conserved: the self-stability of spring-mass walking (Geyer et al. 2006).
    """
    y, _ = geyer_fixed_point
    J, err = walking_jacobian(GEYER, [0.0, y], h=1e-5)
    assert err < 1e-6
    eig = np.linalg.eigvals(J)
    assert abs(eig[0].imag) > 0.1 and eig[0] == pytest.approx(np.conj(eig[1]), abs=1e-12)
    assert np.abs(eig) == pytest.approx([0.978001, 0.978001], abs=1e-5)
    assert np.linalg.det(J) == pytest.approx(np.abs(eig[0]) ** 2, rel=1e-9)
