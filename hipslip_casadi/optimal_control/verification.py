"""Independent re-simulation of an optimum and its checks.

Every optimum is re-simulated independently of the NLP (:func:`simulate_stride`):
one sequential pass from touchdown with the optimal profile and touchdown
velocity, with a separate CVODES integrator (BDF/Newton instead of the NLP's
Adams, tolerance 1e-12, error-controlled quadratures, a fine output grid), then
the flight of :func:`hipslip_casadi.dynamics.flight_to_touchdown`. The stride
must be periodic and on speed within ``verify_tolerance`` (1e-7 m/s), satisfy
eq (11) at the end of stance within 1e-7 body weights, keep F_y >= 0 and
theta' > 0 on the fine grid, clear the ground with a flight time of at least
the problem's ``min_flight_time`` (less ``verify_tolerance`` s), and its positive
work must not exceed the NLP's (the slack objective is an upper bound); the
profile must keep |tau| <= torque bound (relative slack 1e-7). Otherwise an
:class:`OptimumVerificationError` is raised; nothing unverified is returned.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from .._quiet import captured_stderr
from ..dynamics import flight_to_touchdown, stance_ode, stance_quantities
from ._stance import _point_function, _torque_at
from .problem import OptimumVerificationError

#: Relative slack of the |tau| <= torque bound check (IPOPT may relax variable bounds by ~1e-8).
_TORQUE_TOLERANCE = 1e-7


@functools.lru_cache(maxsize=None)
def _flight_function():
    """Closed-form flight of :func:`flight_to_touchdown`: (z_liftoff[4], g, y_td) -> (t_f, vx, vy, dx)."""
    z = ca.SX.sym("z", 4)
    g = ca.SX.sym("g")
    ytd = ca.SX.sym("ytd")
    fl = flight_to_touchdown(z, g, ytd)
    return ca.Function("opt_flight", [z, g, ytd], [fl["flight_time"], fl["vx"], fl["vy"], fl["dx"]])


@functools.lru_cache(maxsize=None)
def _verify_integrator(damping_model, points, reltol):
    """The independent re-simulation integrator of one interval (BDF/Newton, error-controlled quadratures).

    p = (a, b, h, m, g, k, c, l0, beta): tau(s) = a + (b - a) s. Output grid s = j / points, j = 1..points.
    Quadratures: int max(P, 0), int P, int |P|, int P_damper, int tau^2 dt.
    """
    z = ca.SX.sym("z", 4)
    s = ca.SX.sym("s")
    q = ca.SX.sym("q", 3)
    p = ca.SX.sym("p", 6)
    tau = _torque_at(q[0], q[1], s)
    h = q[2]
    pl = [p[i] for i in range(6)]
    rhs, _ = stance_ode(z, tau, pl, damping_model)
    sq = stance_quantities(z, tau, pl, damping_model)
    P = sq["P_tau"]
    quad = ca.vertcat(ca.fmax(P, 0), P, ca.fabs(P), sq["P_damper"], tau**2)
    dae = {"x": z, "t": s, "p": ca.vertcat(q, p), "ode": h * rhs, "quad": h * quad}
    opts = {
        "reltol": reltol, "abstol": reltol, "max_num_steps": 200000, "quad_err_con": True,
        "linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton",
        "disable_internal_warnings": True, "show_eval_warnings": False,
    }
    grid = [j / points for j in range(1, points + 1)]
    return ca.integrator("opt_verify", "cvodes", dae, 0.0, grid, opts)


def simulate_stride(params, torque_profile, touchdown_velocity, *, points=400, reltol=1e-12):
    """Simulate one stride with a time-varying torque, independently of any NLP.

    Stance is integrated interval by interval from touchdown (the CVODES
    integrator restarts at every node, where the torque may jump), for the
    profile's stance time; then the closed-form flight to the next touchdown.

    Parameters
    ----------
    params : Parameters
    torque_profile : TorqueProfile
        Its last boundary is the stance time (s).
    touchdown_velocity : (float, float)
        (vx, vy) at touchdown (m/s).
    points : int
        Least number of fine-grid points over stance.
    reltol : float
        CVODES tolerance (BDF, error-controlled quadratures).

    Returns
    -------
    dict
        ``t`` (s), ``z`` (4 x n: X, y, vx, vy), ``F_y`` (N), ``thetadot`` (rad/s), ``tau`` (N m, the value
        after any jump) on the fine grid; ``liftoff_state``, ``positive_work``, ``negative_work``,
        ``net_work``, ``absolute_work``, ``damper_dissipation`` (J), ``torque_squared`` (N^2 m^2 s),
        ``spring_energy_at_liftoff`` (J), ``flight_time``, ``stride_time`` (s), ``step_length`` (m),
        ``next_velocity`` (m/s). ``t`` holds each node twice (end of one interval, start of the next).

    Raises
    ------
    RuntimeError
        If CVODES fails.
    """
    N = torque_profile.intervals
    K = max(4, math.ceil(points / N))
    F = _verify_integrator(params.damping_model, K, float(reltol))
    pt = _point_function(params.damping_model)
    p = np.array(params.vector())
    a, b = torque_profile.interval_values()
    tt = np.asarray(torque_profile.time, float)
    vx, vy = touchdown_velocity
    l0, beta = params.leg_length, params.landing_angle
    z = np.array([-l0 * math.cos(beta), l0 * math.sin(beta), vx, vy], float)
    z_td = z.copy()
    ts, zs, taus = [], [], []
    quad = np.zeros(5)
    grid = np.arange(0, K + 1) / K
    for i in range(N):
        h = tt[i + 1] - tt[i]
        sol = F(x0=z, p=np.r_[a[i], b[i], h, p])
        xf = np.array(sol["xf"], float)
        qf = np.array(sol["qf"], float)[:, -1]
        ts.append(tt[i] + h * grid)
        zs.append(np.column_stack([z, xf]))
        taus.append(a[i] + (b[i] - a[i]) * grid)
        quad += qf
        z = xf[:, -1]
    t = np.concatenate(ts)
    Zg = np.hstack(zs)
    tau = np.concatenate(taus)
    Fy, thd = pt.map(Zg.shape[1])(Zg, tau[None, :], np.tile(p[:, None], (1, Zg.shape[1])))
    tf, vx_n, vy_n, dx = (float(v) for v in _flight_function()(z, params.gravity, params.touchdown_height))
    step = z[0] - z_td[0] + dx
    k = params.stiffness
    l_lo = math.hypot(z[0], z[1])
    return {
        "t": t, "z": Zg, "tau": tau,
        "F_y": np.array(Fy, float).ravel(), "thetadot": np.array(thd, float).ravel(),
        "liftoff_state": z,
        "positive_work": quad[0], "net_work": quad[1], "negative_work": quad[1] - quad[0],
        "absolute_work": quad[2], "damper_dissipation": quad[3], "torque_squared": quad[4],
        "spring_energy_at_liftoff": 0.5 * k * (l0 - l_lo) ** 2,
        "flight_time": tf, "stride_time": tt[-1] + tf, "step_length": step,
        "next_velocity": np.array([vx_n, vy_n]),
    }


def verify_optimum(problem, profile, v_td, nlp_pos, options, status, iters, *, torque_bound=None):
    """Re-simulate the optimum and check it; returns the re-simulation dict with the check figures.

    Parameters
    ----------
    problem : OptimalGaitProblem
        Its speed, ``min_flight_time`` (s) and ``torque_bound`` (N m) are checked.
    profile : TorqueProfile
    v_td : (float, float)
        Touchdown velocity (m/s).
    nlp_pos : float or None
        The NLP's positive work (J), an upper bound of the re-simulated one; None: not checked.
    options : OptimizerOptions
    status : str
        IPOPT's status (for the message).
    iters : int
        IPOPT's iterations (for the message).
    torque_bound : float, optional
        |tau| bound (N m) to check instead of ``problem.torque_bound``.

    Raises
    ------
    OptimumVerificationError
        A check fails; the message says which.
    """
    params = problem.params
    tol = options.verify_tolerance
    bound = problem.torque_bound if torque_bound is None else float(torque_bound)

    def fail(msg):
        raise OptimumVerificationError(
            f"IPOPT reported {status} after {iters} iterations but the re-simulated stride {msg}",
            status="verification", iterations=iters,
        )

    tau = np.asarray(profile.torque, float)
    peak = float(np.abs(tau).max()) if np.all(np.isfinite(tau)) else math.inf
    if not peak <= bound + _TORQUE_TOLERANCE * max(1.0, bound):
        raise OptimumVerificationError(
            f"IPOPT reported {status} after {iters} iterations but the torque profile exceeds the bound: "
            f"max |tau| = {peak:.9g} N m > {bound:g} N m",
            status="verification", iterations=iters,
        )
    try:
        with captured_stderr():
            sim = simulate_stride(params, profile, v_td, points=options.verify_points, reltol=options.verify_reltol)
    except RuntimeError:
        fail("could not be integrated (CVODES failed)")
    mg = params.mass * params.gravity
    scalars = [sim[k] for k in ("positive_work", "flight_time", "step_length")] + list(sim["next_velocity"])
    if not np.all(np.isfinite(scalars)) or not np.all(np.isfinite(sim["F_y"])):
        fail("is not finite (the flight never returns to touchdown height)")
    per = float(np.abs(sim["next_velocity"] - np.asarray(v_td)).max())
    spd = abs(sim["step_length"] / sim["stride_time"] - problem.speed)
    lof = abs(sim["F_y"][-1]) / mg
    if per > tol:
        fail(f"is not periodic: touchdown velocity changes by {per:.3g} m/s > {tol:g}")
    if spd > tol:
        fail(f"misses the speed by {spd:.3g} m/s > {tol:g}")
    if lof > tol:
        fail(f"does not satisfy eq (11) at the end of stance: F_y = {lof:.3g} body weights > {tol:g}")
    interior = sim["F_y"][1:-1]
    if interior.min() < -tol * mg:
        i = 1 + int(np.argmin(interior))
        fail(f"pulls on the ground: F_y = {interior.min():.3g} N at t = {sim['t'][i]:.4g} s")
    if sim["thetadot"].min() <= 0:
        fail(f"swings the leg backwards (theta' = {sim['thetadot'].min():.3g} rad/s)")
    if sim["liftoff_state"][1] < params.touchdown_height - tol or not (sim["flight_time"] >= 0):
        fail("does not clear the ground in flight")
    if sim["flight_time"] < problem.min_flight_time - tol:
        fail(f"has a flight time of {sim['flight_time']:.9g} s < the least flight time "
             f"{problem.min_flight_time:g} s (tolerance {tol:g} s)")
    if nlp_pos is not None and sim["positive_work"] > nlp_pos + 1e-6 * max(1.0, abs(nlp_pos)):
        fail(f"does more positive work ({sim['positive_work']:.9g} J) than the NLP's upper bound ({nlp_pos:.9g} J)")
    sim.update(
        periodicity_error=per, speed_error=float(spd), liftoff_force_error=float(lof),
        peak_vertical_force=float(sim["F_y"].max()), min_vertical_force=float(interior.min()),
        min_leg_angular_velocity=float(sim["thetadot"].min()),
    )
    for k in ("positive_work", "negative_work", "net_work", "absolute_work", "damper_dissipation",
              "torque_squared", "spring_energy_at_liftoff", "flight_time", "stride_time", "step_length"):
        sim[k] = float(sim[k])
    return sim
