"""Independent check of the stride map with a plain-numpy RK4 integrator.

Nothing here imports the package's dynamics, stride map or integrator: the
stance right-hand side below is written from the model equations
(Ackerman & Seipel 2016, eqs 1-11), integrated with a fixed-step classical
Runge-Kutta scheme, liftoff is located as the first sign change of the
vertical ground force (refined by bisection on the length of the last RK4
step) and the flight is closed form. Only ``solve_gait`` is used, to obtain
the periodic gait (tau, touchdown velocity, stance time, ...) that the
independent integration is then compared against.

Foot-relative stance state z = (X, y, vx, vy), X = x - x_f:

    l = sqrt(X^2 + y^2),  ldot = (X vx + y vy) / l
    cos(theta) = -X / l,  sin(theta) = y / l,  thetadot = (-X vy + y vx) / l^2
    F_L = k (l0 - l) - c ldot (l0 - l)     (bilinear)
    F_L = k (l0 - l) - c ldot              (linear)
    F_T = tau / l
    ax = (F_T sin - F_L cos) / m,  ay = (F_L sin + F_T cos) / m - g

The integrated state is augmented with the running positive torque work
int max(tau thetadot, 0) dt, the net torque work int tau thetadot dt and the
damper dissipation int c ldot^2 (l0 - l) dt (bilinear) / int c ldot^2 dt
(linear).

Convergence is shown by step halving: every quantity is computed with
h = 1e-4 s and h/2; for a 4th-order method the error of the h/2 result is
about |q_h - q_{h/2}| / 15, and the tests assert this estimate is far below
the tolerance of the comparison with the package, so the comparison tests the
package and not the reference integrator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.model import HipSlip

SPEED = 3.0
H = 1e-4  # base RK4 step (s); the stance lasts 0.12-0.21 s, i.e. 1200-2100 steps

CONDITIONS = {
    "nominal": Parameters(),
    "krel25_heavy": Parameters.from_relative_stiffness(25, mass=63.3 * 1.3, gravity=9.81),
    "quarter_g_k15000": Parameters(gravity=9.81 * 0.25, stiffness=15000.0),
    "linear_c1000": Parameters(damping=1000.0),
}
#: The conditions of the linear damping law (a model option, HipSlip(damping_model="linear")); the others bilinear.
LINEAR = {"linear_c1000", "issue18_linear"}


def _solver_model(name):
    """The solver's model of condition ``name`` (the only thing taken from the package besides solve_gait)."""
    return HipSlip(damping_model="linear" if name in LINEAR else "bilinear")


# --------------------------------------------------------------------------
# independent model: right-hand side, RK4, liftoff detection, flight
# --------------------------------------------------------------------------


class Model:
    """Plain-float/numpy stance model written from the equations in the module docstring."""

    def __init__(self, params: Parameters, torque: float, damping_model: str = "bilinear"):
        self.m = params.mass
        self.g = params.gravity
        self.k = params.stiffness
        self.c = params.damping
        self.l0 = params.leg_length
        self.beta = params.landing_angle
        self.bilinear = damping_model == "bilinear"
        if not self.bilinear:
            assert damping_model == "linear"
        self.tau = torque

    def forces(self, X, y, vx, vy):
        """(F_y, F_x, thetadot, ldot, l) at a stance state."""
        l = math.sqrt(X * X + y * y)
        ldot = (X * vx + y * vy) / l
        cos_t = -X / l
        sin_t = y / l
        thetadot = (-X * vy + y * vx) / (l * l)
        comp = self.l0 - l
        if self.bilinear:
            F_L = self.k * comp - self.c * ldot * comp
        else:
            F_L = self.k * comp - self.c * ldot
        F_T = self.tau / l
        F_x = F_T * sin_t - F_L * cos_t
        F_y = F_L * sin_t + F_T * cos_t
        return F_y, F_x, thetadot, ldot, l

    def vertical_force(self, s):
        return self.forces(s[0], s[1], s[2], s[3])[0]

    def rhs(self, s):
        """d/dt of the augmented state (X, y, vx, vy, W+, W_net, D)."""
        X, y, vx, vy = s[0], s[1], s[2], s[3]
        F_y, F_x, thetadot, ldot, l = self.forces(X, y, vx, vy)
        p_tau = self.tau * thetadot
        if self.bilinear:
            p_damp = self.c * ldot * ldot * (self.l0 - l)
        else:
            p_damp = self.c * ldot * ldot
        return np.array(
            [vx, vy, F_x / self.m, F_y / self.m - self.g, max(p_tau, 0.0), p_tau, p_damp]
        )

    def rk4(self, s, h):
        k1 = self.rhs(s)
        k2 = self.rhs(s + 0.5 * h * k1)
        k3 = self.rhs(s + 0.5 * h * k2)
        k4 = self.rhs(s + h * k3)
        return s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def angular_velocity(self, s):
        return self.forces(s[0], s[1], s[2], s[3])[2]

    def step(self, s, h):
        """One RK4 step of length h, split where the leg's angular velocity changes sign inside it.

        max(tau thetadot, 0) has a kink there: a step across it is only 2nd-order accurate. The crossing
        is located by bisection on the length of the first part (to 1e-15 s), so each part integrates a
        smooth integrand.
        """
        s_new = self.rk4(s, h)
        sign = self.angular_velocity(s) > 0
        if (self.angular_velocity(s_new) > 0) == sign:
            return s_new
        a, b = 0.0, h
        while b - a > 1e-15:
            mid = 0.5 * (a + b)
            if (self.angular_velocity(self.rk4(s, mid)) > 0) == sign:
                a = mid
            else:
                b = mid
        dt = 0.5 * (a + b)
        return self.rk4(self.rk4(s, dt), h - dt)

    def touchdown_state(self, vx, vy):
        return np.array(
            [-self.l0 * math.cos(self.beta), self.l0 * math.sin(self.beta), vx, vy, 0.0, 0.0, 0.0]
        )

    def spring_energy(self, s):
        l = math.hypot(s[0], s[1])
        return 0.5 * self.k * (self.l0 - l) ** 2


def integrate_stance(model: Model, vx, vy, h, t_max=2.0):
    """RK4 from touchdown to the first sign change of F_y.

    Returns (t_liftoff, liftoff augmented state, sample times, sampled F_y).
    The last step is shortened by bisection on its length until F_y changes
    sign within a 1e-15 s bracket (far below the RK4 truncation error).
    """
    s = model.touchdown_state(vx, vy)
    F0 = model.vertical_force(s)
    assert F0 > 0, f"vertical force at touchdown must be positive, got {F0}"
    t = 0.0
    ts, Fs = [0.0], [F0]
    while True:
        s_new = model.step(s, h)
        F_new = model.vertical_force(s_new)
        if F_new <= 0.0:
            break
        s, t = s_new, t + h
        ts.append(t)
        Fs.append(F_new)
        assert t < t_max, "no liftoff found"
    # bisection on the length of the last step: F_y(rk4(s, a)) > 0 >= F_y(rk4(s, b))
    a, b = 0.0, h
    while b - a > 1e-15:
        mid = 0.5 * (a + b)
        if model.vertical_force(model.step(s, mid)) > 0.0:
            a = mid
        else:
            b = mid
    dt = 0.5 * (a + b)
    s_lo = model.step(s, dt)
    ts.append(t + dt)
    Fs.append(model.vertical_force(s_lo))
    return t + dt, s_lo, np.array(ts), np.array(Fs)


def flight(model: Model, s_lo):
    """Closed-form ballistic flight to the descending crossing of y = l0 sin(beta)."""
    y, vx, vy = s_lo[1], s_lo[2], s_lo[3]
    y_td = model.l0 * math.sin(model.beta)
    disc = vy * vy + 2.0 * model.g * (y - y_td)
    assert disc >= 0.0, "the flight never reaches touchdown height"
    t_f = (vy + math.sqrt(disc)) / model.g  # the later (descending) root
    return t_f, vx, vy - model.g * t_f, vx * t_f


def peak_force(ts, Fs):
    """Peak of the sampled F_y refined by a parabola through the three samples around the max.

    Also returns an upper bound of |d2F_y/dt2| near the peak (from second
    differences), 0 when the maximum is at touchdown.
    """
    i = int(np.argmax(Fs[:-1]))
    h = ts[1] - ts[0]
    if i == 0:
        # maximum at touchdown (e.g. the linear damper's impact force c |ldot|):
        # t = 0 is a sample of every grid, so there is no sampling error
        assert Fs[1] < Fs[0]
        return float(Fs[0]), 0.0
    assert i < len(Fs) - 2, "peak at liftoff?"
    f0, f1, f2 = Fs[i - 1], Fs[i], Fs[i + 1]
    curv = f0 - 2.0 * f1 + f2  # = F'' h^2
    peak = f1 - (f2 - f0) ** 2 / (8.0 * curv)
    lo, hi = max(i - 50, 1), min(i + 50, len(Fs) - 2)  # uniform samples only (not the last, partial step)
    second = np.abs(Fs[lo - 1 : hi - 1] - 2.0 * Fs[lo:hi] + Fs[lo + 1 : hi + 1]) / h**2
    return peak, float(second.max())


def independent_stride(params, gait, h):
    model = Model(params, gait.torque, gait.model.damping_model)
    vx, vy = gait.touchdown_velocity
    T_s, s_lo, ts, Fs = integrate_stance(model, vx, vy, h)
    t_f, vx_n, vy_n, dx_f = flight(model, s_lo)
    X_td = -params.leg_length * math.cos(params.landing_angle)
    step = s_lo[0] - X_td + dx_f
    peak, fpp = peak_force(ts, Fs)
    return {
        "stance_time": T_s,
        "flight_time": t_f,
        "next_vx": vx_n,
        "next_vy": vy_n,
        "step_length": step,
        "stride_time": T_s + t_f,
        "speed": step / (T_s + t_f),
        "positive_work": s_lo[4],
        "net_work": s_lo[5],
        "damper_dissipation": s_lo[6],
        "spring_energy": model.spring_energy(s_lo),
        "liftoff_state": s_lo[:4].copy(),
        "peak_vertical_force": peak,
        "Fyy_max": fpp,
        "min_interior_F_y": float(Fs[1:-1].min()),
    }


# --------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------


@pytest.fixture(scope="module", params=list(CONDITIONS), ids=list(CONDITIONS))
def case(request):
    params = CONDITIONS[request.param]
    gait = solve_gait(params, speed=SPEED, model=_solver_model(request.param))
    coarse = independent_stride(params, gait, H)
    fine = independent_stride(params, gait, H / 2)
    # Richardson error estimate of the fine (h/2) RK4 result: |q_h - q_{h/2}| / (2^4 - 1)
    err = {
        key: np.abs(np.asarray(coarse[key]) - np.asarray(fine[key])) / 15.0
        for key in (
            "stance_time",
            "next_vx",
            "next_vy",
            "speed",
            "positive_work",
            "net_work",
            "damper_dissipation",
            "step_length",
        )
    }
    return request.param, params, gait, coarse, fine, err


# Tolerances of the comparison with the package. The package integrates the
# stance with CVODES at reltol = abstol = 1e-10 and accepts a gait only when
# every residual is <= 1e-9 (m/s, body weights); the stance-time error implied
# by |F_y(T_s)| <= 1e-9 m g is 1e-9 m g / |dF_y/dt| ~ 1e-11 s (dF_y/dt at
# liftoff is ~1e4 N/s). The tolerances below are 1-3 orders of magnitude above
# these sources of error and 2+ orders below any physically meaningful
# discrepancy (e.g. a sign error or a missing factor in the damping term
# changes the stance time by > 1e-3 s).
TOL_TIME = 1e-7  # s
TOL_VEL = 1e-7  # m/s
TOL_SPEED = 1e-7  # m/s
TOL_WORK_REL = 1e-6  # relative


# --------------------------------------------------------------------------
# tests
# --------------------------------------------------------------------------


def test_reference_integrator_converged(case):
    """Step halving: the h/2 RK4 reference is converged far below the comparison tolerances."""
    name, params, gait, coarse, fine, err = case
    # 4th order: halving h must shrink the error ~16x; the estimated error of the
    # fine result must be at least 100x below the tolerance used against the package
    assert err["stance_time"] < TOL_TIME / 100, err
    assert err["next_vx"] < TOL_VEL / 100, err
    assert err["next_vy"] < TOL_VEL / 100, err
    assert err["speed"] < TOL_SPEED / 100, err
    for key in ("positive_work", "net_work", "damper_dissipation"):
        assert err[key] < TOL_WORK_REL / 100 * abs(fine[key]), (key, err)


def test_liftoff_time_matches_stance_time(case):
    name, params, gait, coarse, fine, err = case
    # first sign change of F_y in the independent integration vs the package's T_s
    assert fine["stance_time"] == pytest.approx(gait.stance_time, abs=TOL_TIME)
    # the vertical force stays positive before liftoff (liftoff is the first zero)
    assert fine["min_interior_F_y"] > 0


def test_liftoff_state_matches(case):
    name, params, gait, coarse, fine, err = case
    # positions (m) and velocities (m/s) at liftoff; a 1e-7 s time error moves
    # them by at most |v| 1e-7 ~ 3e-7 m and |a| 1e-7 ~ 3e-6 m/s
    np.testing.assert_allclose(fine["liftoff_state"][:2], gait.liftoff_state[:2], rtol=0, atol=1e-7)
    np.testing.assert_allclose(fine["liftoff_state"][2:], gait.liftoff_state[2:], rtol=0, atol=1e-6)
    assert math.atan2(fine["liftoff_state"][1], -fine["liftoff_state"][0]) == pytest.approx(
        gait.liftoff_leg_angle, abs=1e-7
    )


def test_periodicity(case):
    name, params, gait, coarse, fine, err = case
    vx0, vy0 = gait.touchdown_velocity
    # next touchdown velocity from the independent stride equals the start velocity
    assert fine["next_vx"] == pytest.approx(vx0, abs=TOL_VEL)
    assert fine["next_vy"] == pytest.approx(vy0, abs=TOL_VEL)
    # the stance starts descending and the next touchdown is descending too
    assert vy0 < 0 and fine["next_vy"] < 0


def test_average_speed(case):
    name, params, gait, coarse, fine, err = case
    assert fine["speed"] == pytest.approx(SPEED, abs=TOL_SPEED)
    # flight and stride durations and step length agree with the package
    assert fine["flight_time"] == pytest.approx(gait.flight_time, abs=2 * TOL_TIME)
    assert fine["stride_time"] == pytest.approx(gait.stride_time, abs=2 * TOL_TIME)
    assert fine["step_length"] == pytest.approx(gait.step_length, abs=1e-6)


def test_positive_work(case):
    name, params, gait, coarse, fine, err = case
    assert fine["positive_work"] == pytest.approx(gait.positive_work, rel=TOL_WORK_REL)
    assert fine["net_work"] == pytest.approx(gait.net_work, rel=TOL_WORK_REL)


def test_energy_terms(case):
    name, params, gait, coarse, fine, err = case
    assert fine["damper_dissipation"] == pytest.approx(gait.damper_dissipation, rel=TOL_WORK_REL)
    # the spring energy at liftoff is a function of the liftoff leg length, which
    # agrees to ~1e-7 m; dE = k (l0 - l) dl ~ 1e4 * 0.05 * 1e-7 = 5e-5 J
    assert fine["spring_energy"] == pytest.approx(gait.spring_energy_at_liftoff, abs=1e-4)


def test_peak_vertical_force(case):
    """The package's peak force is the max over its 401-point verification grid.

    Sampling a smooth maximum with spacing dt misses it by at most
    |F''| (dt/2)^2 / 2 = |F''| dt^2 / 8 (the peak is at most dt/2 from a sample).
    The independent peak is parabola-refined on the h/2 grid (error ~ h^4-ish,
    negligible). So 0 <= peak_ref - peak_pkg <= |F''|max dt^2 / 8 (+ 1e-6 N slack
    for the integration error of both).
    """
    name, params, gait, coarse, fine, err = case
    dt_grid = gait.stance_time / 400  # SolverOptions().verify_points
    bound = fine["Fyy_max"] * dt_grid**2 / 8
    diff = fine["peak_vertical_force"] - gait.peak_vertical_force
    assert -1e-6 <= diff <= bound * 1.05 + 1e-6, (diff, bound)
    # the two independent refinements also agree with each other
    assert coarse["peak_vertical_force"] == pytest.approx(fine["peak_vertical_force"], rel=1e-8)


# --------------------------------------------------------------------------
# issue 18: where the leg's angular velocity changes sign in stance
# --------------------------------------------------------------------------

#: Gaits whose leg rotates backwards after touchdown (thetadot < 0, then > 0): the hip power tau thetadot
#: changes sign, and max(P, 0) has a kink. The first is the issue's set (high torque).
SIGN_CHANGE_CONDITIONS = {
    "issue18_high_torque": (Parameters(mass=95.36, gravity=12.73, stiffness=28649.0, damping=1199.0,
                                       landing_angle=math.radians(56.25)), 2.159),
    "issue18_linear": (Parameters(mass=95.36, gravity=12.73, stiffness=28649.0, damping=300.0,
                                  landing_angle=math.radians(56.25)), 2.159),
    "steep_k20000": (Parameters(stiffness=20000.0, damping=2000.0, landing_angle=math.radians(55)), 2.0),
}
#: The must-show of issue 18: the published positive work agrees with the independent integration to this.
TOL_SIGN_CHANGE_WORK_REL = 1e-7


def _fast_solver():
    from hipslip_casadi import CompilationError, solve_gait_fast
    from hipslip_casadi.backends.compiled import compiled_backend

    try:
        compiled_backend()
    except CompilationError as err:
        pytest.skip(f"no working C compiler for the compiled backend: {err}")
    return solve_gait_fast


@pytest.fixture(scope="module", params=list(SIGN_CHANGE_CONDITIONS), ids=list(SIGN_CHANGE_CONDITIONS))
def sign_change(request):
    params, speed = SIGN_CHANGE_CONDITIONS[request.param]
    gait = solve_gait(params, speed=speed, model=_solver_model(request.param))
    model = Model(params, gait.torque, gait.model.damping_model)
    vx, vy = gait.touchdown_velocity
    s0 = model.touchdown_state(vx, vy)
    td = model.angular_velocity(s0)
    coarse = independent_stride(params, gait, H)
    fine = independent_stride(params, gait, H / 2)
    return params, speed, gait, coarse, fine, td


def test_sign_change_sets_have_a_sign_change(sign_change):
    """The sets do what they are for: the leg rotates backwards at touchdown and forwards at liftoff."""
    params, speed, gait, coarse, fine, td = sign_change
    model = Model(params, gait.torque, gait.model.damping_model)
    assert td < 0 < model.angular_velocity(fine["liftoff_state"])
    # step halving: the split RK4 reference is converged far below the comparison
    for key in ("positive_work", "net_work", "damper_dissipation"):
        assert abs(coarse[key] - fine[key]) / 15 < TOL_SIGN_CHANGE_WORK_REL / 100 * abs(fine[key]), key


#: Both backends on every set but the linear damping's for the compiled one (a library of its own to compile).
SIGN_CHANGE_RUNS = [(name, backend) for name in SIGN_CHANGE_CONDITIONS for backend in ("cvodes", "compiled")
                    if backend == "cvodes" or name not in LINEAR]


@pytest.mark.parametrize("sign_change, backend", SIGN_CHANGE_RUNS, indirect=["sign_change"],
                         ids=[f"{n}-{b}" for n, b in SIGN_CHANGE_RUNS])
def test_positive_work_where_the_leg_angular_velocity_changes_sign(sign_change, backend):
    """Issue 18: the published positive work (and net work, dissipation) is the independent integration's."""
    params, speed, gait, coarse, fine, td = sign_change
    if backend == "compiled":
        gait = _fast_solver()(params, speed, initial_guess=gait)
        # the compiled gait is its own (40-step) solution: the reference re-integrates it
        fine = independent_stride(params, gait, H / 2)
    for key in ("positive_work", "net_work", "damper_dissipation"):
        assert getattr(gait, key) == pytest.approx(fine[key], rel=TOL_SIGN_CHANGE_WORK_REL), key
    assert gait.verification.positive_work == pytest.approx(fine["positive_work"], rel=TOL_SIGN_CHANGE_WORK_REL)
    assert gait.positive_work_per_second == gait.positive_work / gait.stride_time
