"""Every gait either backend returns passes an event-located re-simulation that shares no code with the package.

Over 300 random parameter sets (fixed seed) in the realistic ranges below, both
``solve_gait`` (CVODES) and ``solve_gait_fast`` (compiled) must return a gait
that holds under the model's own rules, or raise GaitNotFoundError. The rules
are re-implemented here from the paper, with nothing imported from
hipslip_casadi but the solvers under test and their inputs:

* stance: eqs (1)-(4), (7)-(9) written out again below in numpy, integrated
  from touchdown (eq 10) by the classical 4th-order Runge-Kutta method in
  physical time, vectorised over all gaits, to 5% past the imposed liftoff;
* liftoff: the first zero of the vertical force (eq 11) after touchdown,
  searched on a cubic Hermite interpolant of the force between the steps
  (the force rate by a central difference along the flow), sampled 32 times
  per step, and refined by bisection on that interpolant;
* flight: ballistic to y = l0 sin(beta), descending (eqs 12-13).

Step halving (K and 2K steps) shows the integration has converged: the two
agree to far below the tolerance, which is the package's documented
MODEL_TOLERANCE (1e-7 m/s) plus that difference. A guard requires that most
sets in the core range have a gait, so the test cannot pass by always failing.
"""

import math

import numpy as np
import pytest

from hipslip_casadi import (
    NOMINAL_GRAVITY,
    CompilationError,
    GaitGuess,
    GaitNotFoundError,
    Parameters,
    solve_gait,
    solve_gait_fast,
)

N_SETS = 300
TOLERANCE = 1e-7  # m/s, hipslip_casadi.gait.verification.MODEL_TOLERANCE, written here on purpose
LIFTOFF_TOLERANCE = 1e-6  # s
K = 3000  # RK4 steps over 1.05 stance times


def random_sets(n, seed=20261215):
    rng = np.random.default_rng(seed)
    sets = []
    for _ in range(n):
        mass = rng.uniform(40.0, 120.0)
        gravity = rng.uniform(0.2, 1.5) * NOMINAL_GRAVITY
        leg = rng.uniform(0.85, 1.2)
        krel = rng.uniform(8.0, 35.0)
        sets.append(dict(
            mass=mass, gravity=gravity, leg_length=leg, stiffness=krel * mass * gravity / leg,
            damping=rng.uniform(0.0, 40_000.0), landing_angle=math.radians(rng.uniform(55.0, 75.0)),
            speed=rng.uniform(2.0, 4.5),
        ))
    return sets


def _leg(z, tau, k, c, l0):
    """The leg of eqs (1)-(4), (7): z = (X, y, vx, vy) rows, X = x - x_f; returns F_L, F_T, cos and sin theta."""
    X, y, vx, vy = z
    l = np.sqrt(X * X + y * y)
    ldot = (X * vx + y * vy) / l
    FL = k * (l0 - l) - c * ldot * (l0 - l)  # bilinear damping, eq (4)
    FT = tau / l  # eq (7)
    cos_t, sin_t = -X / l, y / l  # theta = atan2(y, x_f - x)
    return FL, FT, cos_t, sin_t


def stance_rhs(z, tau, m, g, k, c, l0):
    """Eqs (1)-(4), (7)-(9): z = (X, y, vx, vy) rows, X = x - x_f; returns dz/dt and F_y."""
    FL, FT, cos_t, sin_t = _leg(z, tau, k, c, l0)
    Fx = FT * sin_t - FL * cos_t
    Fy = FL * sin_t + FT * cos_t
    return np.array([z[2], z[3], Fx / m, Fy / m - g]), Fy


def vertical_force(z, tau, m, g, k, c, l0):
    """F_y of eq (9) alone: the same operations as :func:`stance_rhs`, without the rest of dz/dt."""
    FL, FT, cos_t, sin_t = _leg(z, tau, k, c, l0)
    return FL * sin_t + FT * cos_t


def event_located_strides(P, W, speed, steps):
    """Re-simulate every candidate (rows of W = tau, vx, vy, T_s) with liftoff at the first zero of eq (11)."""
    m, g, k, c, l0, beta = P.T
    tau, vx, vy, Ts = W.T
    n = len(tau)
    dt = 1.05 * Ts / steps
    z = np.array([-l0 * np.cos(beta), l0 * np.sin(beta), vx, vy])
    X0 = z[0].copy()
    args = (tau, m, g, k, c, l0)
    eps = 1e-7

    def force_and_rate(z):
        """F_y, its rate along the flow, and dz/dt (the next step's first RK4 stage: computed once)."""
        f, F = stance_rhs(z, *args)
        Fp = vertical_force(z + eps * f, *args)
        Fm = vertical_force(z - eps * f, *args)
        return F, (Fp - Fm) / (2 * eps), f

    t_lo = np.full(n, np.nan)
    z_lo = np.full((4, n), np.nan)
    F0, dF0, f0 = force_and_rate(z)
    u = np.linspace(0.0, 1.0, 33)[1:]
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    for i in range(steps):
        k1 = f0
        k2 = stance_rhs(z + 0.5 * dt * k1, *args)[0]
        k3 = stance_rhs(z + 0.5 * dt * k2, *args)[0]
        k4 = stance_rhs(z + dt * k3, *args)[0]
        z1 = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        F1, dF1, f1 = force_and_rate(z1)
        # Hermite interpolant of the force on this step, sampled; the first sample <= 0 brackets the zero.
        # Sampled only where it can reach zero: h00 + h01 = 1 with both in [0, 1], and |h10|, |h11| <= 4/27 on
        # [0, 1], so the interpolant is at least min(F0, F1) - 4/27 dt (|dF0| + |dF1|); a column whose bound is
        # positive by far more than rounding has no sample <= 0 (the skipped columns are exactly those)
        slope = dt * (np.abs(dF0) + np.abs(dF1))
        near = np.isnan(t_lo) & (np.minimum(F0, F1) - 4 / 27 * slope <= 1e-9 * (np.abs(F0) + np.abs(F1) + slope))
        cols = np.flatnonzero(near)
        H = (h00[:, None] * F0[cols] + h10[:, None] * dt[cols] * dF0[cols] + h01[:, None] * F1[cols]
             + h11[:, None] * dt[cols] * dF1[cols])
        for col, j in enumerate(cols):
            if not (H[:, col] <= 0).any():
                continue
            a, b = 0.0, u[int(np.argmax(H[:, col] <= 0))]
            f = lambda s: (2*s**3 - 3*s**2 + 1) * F0[j] + (s**3 - 2*s**2 + s) * dt[j] * dF0[j] \
                + (-2*s**3 + 3*s**2) * F1[j] + (s**3 - s**2) * dt[j] * dF1[j]  # noqa: E731
            for _ in range(60):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if f(mid) > 0 else (a, mid)
            s = 0.5 * (a + b)
            t_lo[j] = (i + s) * dt[j]
            zj = z[:, j]
            hs = s * dt[j]
            aj = tuple(x[j] for x in args)
            q1 = stance_rhs(zj, *aj)[0]
            q2 = stance_rhs(zj + 0.5 * hs * q1, *aj)[0]
            q3 = stance_rhs(zj + 0.5 * hs * q2, *aj)[0]
            q4 = stance_rhs(zj + hs * q3, *aj)[0]
            z_lo[:, j] = zj + hs / 6 * (q1 + 2 * q2 + 2 * q3 + q4)
        z, F0, dF0, f0 = z1, F1, dF1, f1
    X, y, vxl, vyl = z_lo
    y_td = l0 * np.sin(beta)
    with np.errstate(invalid="ignore"):
        t_f = (vyl + np.sqrt(vyl**2 + 2 * g * (y - y_td))) / g
    vx_next, vy_next = vxl, vyl - g * t_f
    step = X - X0 + vxl * t_f
    return {
        "liftoff_time": t_lo,
        "flight_time": t_f,
        "residual": np.vstack([vx_next - vx, vy_next - vy, step / (t_lo + t_f) - speed]),
        "liftoff_height_margin": y - y_td,
    }


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    sets = random_sets(N_SETS)
    try:
        solve_gait_fast(Parameters())
    except CompilationError as err:  # pragma: no cover - no C compiler here
        pytest.skip(f"the fast path cannot be compiled here: {err}")
    gaits, failures = [], {"cvodes": 0, "compiled": 0}
    for d in sets:
        params = Parameters(**{k: v for k, v in d.items() if k != "speed"})
        fast = None
        try:
            fast = solve_gait_fast(params, d["speed"])
            gaits.append(("compiled", d, fast))
        except GaitNotFoundError as err:
            assert str(err)
            failures["compiled"] += 1
        try:
            # warm from the compiled gait where there is one (a direct CVODES solve), else from the reference
            guess = GaitGuess(fast.torque, *fast.touchdown_velocity, fast.stance_time) if fast else None
            gaits.append(("cvodes", d, solve_gait(params, d["speed"], initial_guess=guess)))
        except GaitNotFoundError as err:
            assert str(err)
            failures["cvodes"] += 1
    return sets, gaits, failures


def _check(gaits, steps):
    P = np.array([g.parameters.vector() for _, _, g in gaits])
    W = np.array([g.unknowns() for _, _, g in gaits])
    speed = np.array([g.speed for _, _, g in gaits])
    return event_located_strides(P, W, speed, steps)


def test_every_returned_gait_holds_under_an_independent_event_located_simulation(solved):
    _, gaits, failures = solved
    assert len(gaits) >= N_SETS  # about half the sets have a gait, counted once per backend
    coarse = _check(gaits, K)
    fine = _check(gaits, 2 * K)
    # step halving: the integration has converged far below the tolerance
    converged = np.abs(fine["residual"] - coarse["residual"]).max(axis=0)
    assert np.nanmax(converged) < 1e-9
    wrong = []
    for i, (backend, d, g) in enumerate(gaits):
        r = np.abs(fine["residual"][:, i]).max()
        shift = fine["liftoff_time"][i] - g.stance_time
        ok = (np.isfinite(r) and r <= TOLERANCE + converged[i] and abs(shift) <= LIFTOFF_TOLERANCE
              and fine["flight_time"][i] > 0 and fine["liftoff_height_margin"][i] >= 0)
        if not ok:
            wrong.append((backend, d, g.torque, r, shift))
    assert not wrong, f"{len(wrong)} wrong gaits, e.g. {wrong[:3]}"


def test_both_backends_agree_on_the_sets_where_both_found_a_gait(solved):
    _, gaits, _ = solved
    by_set = {}
    for backend, d, g in gaits:
        by_set.setdefault(id(d), {})[backend] = g
    pairs = [v for v in by_set.values() if len(v) == 2]
    assert len(pairs) >= N_SETS // 3
    rel = [abs(v["compiled"].torque - v["cvodes"].torque) / abs(v["cvodes"].torque) for v in pairs]
    assert max(rel) < 1e-6  # both verified against the same rules: the same fixed point


def test_the_random_sets_are_not_all_failures(solved):
    """The guard: in the core of the ranges most sets have a gait on both backends."""
    sets, gaits, _ = solved
    core = {id(d) for d in sets if d["damping"] > 10_000 and d["stiffness"] * d["leg_length"] / (
        d["mass"] * d["gravity"]) > 15 and 2.5 < d["speed"] < 4.0}
    found = {(backend, id(d)) for backend, d, _ in gaits if id(d) in core}
    for backend in ("cvodes", "compiled"):
        assert sum(1 for b, i in found if b == backend) >= 0.7 * len(core), backend
