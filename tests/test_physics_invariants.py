"""Physical invariants of the Hip-Actuated SLIP stride map and its periodic gaits.

Each test compares quantities that the package computes along *different*
paths (separate CVODES quadratures, the integrated state, closed-form
expressions of the state) and that are tied together only by physics:
energy conservation, the work-energy theorem, the constant-torque work
identity and periodicity. A wrong force, power or quadrature expression
breaks the corresponding identity.

Tolerances: the package integrates with CVODES at reltol = abstol = 1e-10
over ~0.2 s, so identities between independently integrated quantities hold
to ~1e-9 relative; the tolerances below (1e-6 to 1e-8 relative) leave one to
three orders of margin while any modelling error (a missing factor, a sign)
shows up at the 1e-2 level or above.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hipslip_casadi import Parameters, get_stride_map, solve_gait
from hipslip_casadi.model import HipSlip

SPEED = 3.0
N_GRID = 400

GAIT_CONDITIONS = {
    "nominal": Parameters(),
    # Krel = 20 at 100 % body mass and 50 % gravity
    "krel20_half_g": Parameters.from_relative_stiffness(20, mass=63.3, gravity=0.5 * 9.81),
    "linear_c1000": (Parameters(damping=1000.0), HipSlip(damping_model="linear")),
}


@pytest.fixture(scope="module")
def gaits():
    return {name: solve_gait(p[0], speed=SPEED, model=p[1]) if isinstance(p, tuple) else solve_gait(p, speed=SPEED)
            for name, p in GAIT_CONDITIONS.items()}


@pytest.fixture(scope="module")
def trajectories(gaits):
    out = {}
    for name, gait in gaits.items():
        p = gait.parameters
        sm = get_stride_map(model=gait.model)
        out[name] = sm.stance_trajectory(gait.unknowns(), p.vector(), N_GRID)
    return out


def body_energy(traj, params):
    """Kinetic + gravitational energy of the body along a trajectory (J), from the state rows."""
    z = traj["z"]
    return 0.5 * params.mass * (z[2] ** 2 + z[3] ** 2) + params.mass * params.gravity * z[1]


def spring_energy(traj, params):
    """Elastic energy 0.5 k (l0 - l)^2 recomputed from the position rows of the state (J)."""
    z = traj["z"]
    l = np.hypot(z[0], z[1])
    return 0.5 * params.stiffness * (params.leg_length - l) ** 2


gait_names = pytest.mark.parametrize("name", list(GAIT_CONDITIONS))


# --------------------------------------------------------------------------
# energy balance of periodic gaits
# --------------------------------------------------------------------------


@gait_names
def test_periodic_energy_balance(gaits, name):
    """Over a periodic stride the body's energy returns, so W_net = D + E_spring(liftoff).

    Flight is conservative and the spring starts relaxed at touchdown (l = l0);
    the energy left in the spring at liftoff is lost when the massless leg resets.
    """
    g = gaits[name]
    lhs = g.net_work
    rhs = g.damper_dissipation + g.spring_energy_at_liftoff
    assert lhs > 0 and g.damper_dissipation > 0 and g.spring_energy_at_liftoff > 0
    assert lhs == pytest.approx(rhs, rel=1e-6)


@gait_names
def test_constant_torque_work_identity(gaits, trajectories, name):
    """With a constant torque and thetadot > 0 throughout stance, W+ = W_net = tau (theta_lo - beta)."""
    g = gaits[name]
    traj = trajectories[name]
    # the premise: the leg rotates forward through the whole stance
    assert np.all(traj["thetadot"] > 0), float(traj["thetadot"].min())
    beta = g.parameters.landing_angle
    expected = g.torque * (g.liftoff_leg_angle - beta)
    assert g.positive_work == pytest.approx(expected, rel=1e-8)
    assert g.net_work == pytest.approx(expected, rel=1e-8)
    # the same identity along the whole grid: running work vs theta(t) from the state
    theta = np.arctan2(traj["z"][1], -traj["z"][0])
    np.testing.assert_allclose(traj["quad"][0], g.torque * (theta - beta), rtol=0, atol=1e-8 * g.positive_work)
    # theta at touchdown is beta (eq 10)
    assert theta[0] == pytest.approx(beta, abs=1e-14)


# --------------------------------------------------------------------------
# energy conservation / dissipation along a stance without torque
# --------------------------------------------------------------------------

W_PASSIVE = (0.0, 3.0, -0.7, 0.2)  # tau = 0, touchdown velocity, 0.2 s of stance


@pytest.mark.parametrize("model", ["bilinear", "linear"])
def test_conservative_stance_energy_constant(model):
    """c = 0, tau = 0: 0.5 m v^2 + m g y + E_spring is constant along the stance."""
    params = Parameters(damping=0.0)
    sm = get_stride_map(model=HipSlip(damping_model=model))
    traj = sm.stance_trajectory(W_PASSIVE, params.vector(), N_GRID)
    E_spring = traj["E_spring"]
    np.testing.assert_allclose(E_spring, spring_energy(traj, params), rtol=1e-12, atol=1e-10)
    E = body_energy(traj, params) + E_spring
    # the energy really is exchanged between the body and the spring (not a trivial check)
    assert E_spring.max() > 50.0
    np.testing.assert_allclose(E, E[0], rtol=1e-7)
    # no torque, no damping: every quadrature stays zero
    np.testing.assert_array_equal(traj["quad"][:2], 0.0)
    np.testing.assert_allclose(traj["quad"][2], 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "params",
    [(Parameters(damping=20000.0), "bilinear"), (Parameters(damping=1000.0), "linear")],
    ids=["bilinear_c20000", "linear_c1000"],
)
def test_damped_stance_energy_plus_dissipation_constant(params):
    """c > 0, tau = 0: energy falls monotonically, by exactly the running damper dissipation."""
    params, law = params
    sm = get_stride_map(model=HipSlip(damping_model=law))
    traj = sm.stance_trajectory(W_PASSIVE, params.vector(), N_GRID)
    E = body_energy(traj, params) + spring_energy(traj, params)
    D = traj["quad"][2]
    assert D[-1] > 10.0  # the damper dissipates a non-trivial amount
    # the dissipated power is non-negative, so the mechanical energy never rises
    assert np.all(traj["P_damper"] >= -1e-9)
    assert np.all(np.diff(E) <= 1e-7 * E[0])
    assert np.all(np.diff(D) >= -1e-9)
    np.testing.assert_allclose(E + D, E[0], rtol=1e-7)


# --------------------------------------------------------------------------
# work-energy theorem over a stance
# --------------------------------------------------------------------------


@gait_names
def test_stance_work_energy_theorem(gaits, trajectories, name):
    """Delta E_body(stance) = net torque work - damper dissipation - E_spring(liftoff)."""
    g = gaits[name]
    p = g.parameters
    traj = trajectories[name]
    E_body = body_energy(traj, p)
    quad = traj["quad"]
    dE = E_body[-1] - E_body[0]
    expected = quad[1, -1] - quad[2, -1] - traj["E_spring"][-1]
    scale = E_body[0]
    assert dE == pytest.approx(expected, abs=1e-7 * scale)
    # the endpoints of the trajectory agree with the stride quantities of the gait
    assert quad[1, -1] == pytest.approx(g.net_work, rel=1e-9)
    assert quad[2, -1] == pytest.approx(g.damper_dissipation, rel=1e-9)
    assert traj["E_spring"][-1] == pytest.approx(g.spring_energy_at_liftoff, rel=1e-9)
    # and at every point of the grid (the spring is relaxed at touchdown)
    running = quad[1] - quad[2] - spring_energy(traj, p)
    np.testing.assert_allclose(E_body - E_body[0], running, rtol=0, atol=1e-7 * scale)


@pytest.mark.parametrize("model", ["bilinear", "linear"])
def test_work_energy_theorem_off_gait(model):
    """The theorem also holds for a non-periodic stance (arbitrary torque and duration)."""
    params = Parameters(damping=20000.0 if model == "bilinear" else 1000.0)
    sm = get_stride_map(model=HipSlip(damping_model=model))
    traj = sm.stance_trajectory((150.0, 3.3, -0.5, 0.17), params.vector(), N_GRID)
    E_body = body_energy(traj, params)
    running = traj["quad"][1] - traj["quad"][2] - spring_energy(traj, params)
    assert abs(traj["quad"][1, -1]) > 10 and traj["quad"][2, -1] > 10
    np.testing.assert_allclose(E_body - E_body[0], running, rtol=0, atol=1e-7 * E_body[0])


# --------------------------------------------------------------------------
# liftoff and residual
# --------------------------------------------------------------------------


@gait_names
def test_vertical_force_positive_then_zero_at_liftoff(gaits, trajectories, name):
    g = gaits[name]
    p = g.parameters
    traj = trajectories[name]
    Fy = traj["F_y"]
    weight = p.mass * p.gravity
    assert np.all(Fy[:-1] > 0), float(Fy[:-1].min())
    # liftoff: F_y = 0 to the residual tolerance (1e-9 body weights)
    assert abs(Fy[-1]) <= 1e-9 * weight
    # the force recomputed from the state rows (eq 9 numerator) agrees
    X, y, vx, vy = traj["z"]
    l = np.hypot(X, y)
    ldot = (X * vx + y * vy) / l
    comp = p.leg_length - l
    damper = p.damping * ldot * (comp if g.model.damping_model == "bilinear" else 1.0)
    F_L = p.stiffness * comp - damper
    Fy_state = F_L * y / l + (g.torque / l) * (-X / l)
    np.testing.assert_allclose(Fy, Fy_state, rtol=0, atol=1e-9 * weight)
    assert g.peak_vertical_force == pytest.approx(Fy.max(), rel=1e-3)
    assert g.peak_vertical_force > weight  # a running gait loads the leg above body weight
    assert g.residual <= 1e-9
    assert max(abs(r) for r in g.residual_vector) == g.residual
    # the leg is still compressed at liftoff and the body lifts off above touchdown height
    assert g.liftoff_leg_length < p.leg_length
    assert g.liftoff_state[1] >= p.touchdown_height


# --------------------------------------------------------------------------
# periodicity through the stride map
# --------------------------------------------------------------------------


def _liftoff_time(sm, gait, v_td):
    """The first zero of F_y for a given touchdown velocity, found by bisection on T_s.

    Uses only the stride map's liftoff force, not the gait solver's stance time:
    the bracket is grown from a fraction of the solved time.
    """
    p = gait.parameters.vector()

    def Fy(T):
        return sm.evaluate((gait.torque, v_td[0], v_td[1], T), p, SPEED)["liftoff_vertical_force"]

    a = 0.5 * gait.stance_time
    b = 1.5 * gait.stance_time
    assert Fy(a) > 0 and Fy(b) < 0
    for _ in range(60):
        mid = 0.5 * (a + b)
        if Fy(mid) > 0:
            a = mid
        else:
            b = mid
        if b - a < 1e-13:
            break
    return 0.5 * (a + b)


@gait_names
def test_stride_returns_to_touchdown_state(gaits, name):
    g = gaits[name]
    p = g.parameters
    sm = get_stride_map(model=g.model)
    v0 = np.array(g.touchdown_velocity)
    # liftoff re-located on the stride map, independently of the solver's T_s
    T_s = _liftoff_time(sm, g, v0)
    assert T_s == pytest.approx(g.stance_time, abs=1e-9)
    out = sm.evaluate((g.torque, v0[0], v0[1], T_s), p.vector(), SPEED)
    np.testing.assert_allclose(out["next_velocity"], v0, rtol=0, atol=1e-8)
    # the flight ends at the touchdown height, descending (ballistic, eqs 12-13)
    X_lo, y_lo, vx_lo, vy_lo = out["liftoff_state"]
    t_f = out["flight_time"]
    assert y_lo + vy_lo * t_f - 0.5 * p.gravity * t_f**2 == pytest.approx(p.touchdown_height, abs=1e-12)
    assert vy_lo - p.gravity * t_f == pytest.approx(v0[1], abs=1e-8)
    # average speed from the geometry of the stride
    step = X_lo + p.leg_length * math.cos(p.landing_angle) + vx_lo * t_f
    assert step / (T_s + t_f) == pytest.approx(SPEED, abs=1e-8)
    # a second stride from the returned touchdown velocity: still on the orbit
    v1 = np.array(out["next_velocity"])
    T_s1 = _liftoff_time(sm, g, v1)
    out1 = sm.evaluate((g.torque, v1[0], v1[1], T_s1), p.vector(), SPEED)
    np.testing.assert_allclose(out1["next_velocity"], v0, rtol=0, atol=1e-8)
    assert T_s1 == pytest.approx(g.stance_time, abs=1e-9)
