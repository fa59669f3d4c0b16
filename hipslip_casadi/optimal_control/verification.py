"""Independent re-simulation of an optimum, with event-located liftoff, and its checks.

Every optimum is re-simulated independently of the NLP (:func:`simulate_stride`):
one sequential pass from touchdown with the optimal profile and touchdown
velocity, with a separate CVODES integrator (BDF/Newton instead of the NLP's
Adams, tolerance 1e-12, error-controlled quadratures, a fine output grid).
Under the model's own rules the stance ends at the FIRST zero of eq (11), not
where the profile ends, so the liftoff is located by event location on that
pass, by the gait layer's search for the first zero
(:func:`~hipslip_casadi.gait.liftoff.first_zero`) on each interval's grid:

* on every cell of the fine grid (at most 1/400 of stance; cells never straddle
  a node, where the torque may jump) a zero is bracketed by a sign change of
  ``F_y - eps m g``; a zero the grid does not see (``F_y`` dipping to zero and
  back inside one cell) is caught by a sign change of ``dF_y/dt`` from - to +,
  whose root (the cell's minimum of ``F_y``) is located and tested;
* the bracketed root is refined by Newton's method on the exact force (each
  evaluation a CVODES integration from the cell's start to the trial time,
  derivatives ``dF_y/dt`` and ``d^2F_y/dt^2`` from the equations of motion)
  safeguarded by bisection, to 1e-12 s;
* a node where the torque jumps and the force after the jump is <= eps is a
  liftoff at that node.

``eps`` is :data:`ZERO_FORCE` body weights, a bound on the re-simulation's
force error (a force within it cannot be told from zero). The assumption is
that no cell holds two extrema of ``F_y`` (a cell is <= 1/400 of stance,
the force varies on the time scale sqrt(m/k) of the leg).

The flight is then the model's own (:meth:`~hipslip_casadi.model.GaitModel.flight`)
from the LOCATED liftoff, and work, periodicity and speed are evaluated there
(the last two by the gait equations' residual,
:meth:`~hipslip_casadi.gait.GaitEquations.completion_function`: the model's
flight and speed measure). :func:`verify_optimum`
rejects an optimum whose located liftoff precedes its stance time by more
than ``verify_tolerance`` s (:class:`OptimumLiftoffError`, which quotes the
event-located stride); the located stride must be periodic and on speed
within ``verify_tolerance`` (1e-7 m/s), satisfy eq (11) at liftoff within
1e-7 body weights, keep theta' > 0 on the fine grid, clear the ground with a
flight time of at least the problem's ``min_flight_time`` (less
``verify_tolerance`` s), and its positive work must not exceed the NLP's (the
slack objective is an upper bound; for piecewise-constant torque it is exact
and must agree within 1e-6 relative); the profile must keep
|tau| <= torque bound (relative slack 1e-7). Otherwise an
:class:`OptimumVerificationError` is raised; nothing unverified is returned.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Tuple

import casadi as ca
import numpy as np

from ..exceptions import OptimumLiftoffError, OptimumVerificationError
from ..gait.equations import equations_for
from ..gait.integration import stance_integrator
from ..gait.liftoff import ZeroRefinement, first_zero
from ..model import check_model
from ..quiet import captured_stderr
from .stance import torque_at

if TYPE_CHECKING:
    from ..model import GaitModel
    from ..parameters import Parameters
    from .problem import OptimalGaitProblem, OptimizerOptions, TorqueProfile

__all__ = ["ZERO_FORCE", "simulate_stride", "verify_optimum"]

#: Relative slack of the |tau| <= torque bound check (IPOPT may relax variable bounds by ~1e-8).
_TORQUE_TOLERANCE = 1e-7
#: A vertical force at most this many body weights counts as zero (eq 11) in the liftoff search. The
#: re-simulation's force error (reltol 1e-12 against 1e-13) is 2.5e-11 body weights on the nominal
#: N = 12 optimum (tests/test_optimal_control.py::test_liftoff_force_resolution asserts < 1e-10) and
#: 4.7e-11 on the two grazing optima of teunissen2007-optimal without margin, so a force within
#: 1e-9 body weights of zero cannot be told from a touch.
ZERO_FORCE = 1e-9
#: Newton refinement of a located zero or minimum stops at this bracket width (s).
_TIME_RESOLUTION = 1e-12
#: The refinement of a zero or minimum of F_y: the bracket closed to ``_TIME_RESOLUTION`` from its midpoint, so a
#: located zero of ``F_y - eps`` has ``F_y <= eps``.
_REFINEMENT = ZeroRefinement(xtol=_TIME_RESOLUTION, max_iter=100, close_bracket=True, start="midpoint")
#: Relative agreement of the re-simulated and the NLP's positive work when the NLP's value is exact.
_WORK_TOLERANCE = 1e-6


@functools.lru_cache(maxsize=None)
def _flight_function(model):
    """The model's flight: (z_liftoff[4], p) -> (t_f, vx, vy, dx, clearance)."""
    z = ca.SX.sym("z", 4)
    p = model.symbolic_vector(ca.SX)
    fl = model.flight(z, model.symbols(p))
    return ca.Function("opt_flight", [z, p], [fl["flight_time"], fl["vx"], fl["vy"], fl["dx"], fl["clearance"]])


@functools.lru_cache(maxsize=None)
def _force_function(model):
    """(z[4], tau, tau', p) -> (F_y, dF_y/dt, d^2F_y/dt^2, theta', E_spring) along the stance flow.

    ``F_y`` is the force of the model's liftoff rule (its gait equations'; the vertical force, eq 11, for
    every model's default). The torque is linear in time on an interval (tau'' = 0); the derivatives
    follow eqs (8)-(9).
    """
    z = ca.SX.sym("z", 4)
    tau = ca.SX.sym("tau")
    taud = ca.SX.sym("taud")
    p = model.symbolic_vector(ca.SX)
    P = model.symbols(p)
    rhs, _ = model.stance_ode(z, tau, P)
    q = model.stance_quantities(z, tau, P)
    F = equations_for(model).liftoff_rule.force(q)
    Fd = ca.jtimes(F, z, rhs) + ca.jacobian(F, tau) * taud
    Fdd = ca.jtimes(Fd, z, rhs) + ca.jacobian(Fd, tau) * taud
    return ca.Function("opt_force", [z, tau, taud, p], [F, Fd, Fdd, q["thetadot"], q["E_spring"]],
                       ["z", "tau", "taud", "p"], ["F_y", "dF_y", "ddF_y", "thetadot", "E_spring"])


@functools.lru_cache(maxsize=None)
def _verify_integrator(model, points, reltol):
    """The independent re-simulation integrator of one interval (BDF/Newton, error-controlled quadratures).

    :func:`~hipslip_casadi.gait.integration.stance_integrator` of the model's gait equations with a linear
    torque: p = (a, b, h, model parameters), tau(s) = a + (b - a) s over a time span h (s). Output grid
    s = j / points, j = 1..points. Quadratures: int max(P, 0), int P, int |P| (= 2 int max(P, 0) - int P),
    int P_damper and int tau^2 dt (in closed form). With points = 1 it integrates one arbitrary sub-span
    (the event refinement).
    """
    opts = {
        "reltol": reltol, "abstol": reltol, "max_num_steps": 200000, "quad_err_con": True,
        "linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton",
        "disable_internal_warnings": True, "show_eval_warnings": False,
    }
    grid = [j / points for j in range(1, points + 1)]
    F = stance_integrator(equations_for(model), opts, grid, quadratures=(0, 1, 2),
                          name="opt_verify", torque="linear")
    x0 = ca.MX.sym("x0", 4)
    p = ca.MX.sym("p", 3 + model.size)
    sol = F(x0=x0, p=p)
    q = sol["qf"]
    a, b, h = p[0], p[1], p[2]
    sg = ca.DM(grid).T
    tau2 = h * (a**2 * sg + a * (b - a) * sg**2 + (b - a) ** 2 * sg**3 / 3)  # int_0^s h tau(s)^2 ds
    qf = ca.vertcat(q[0, :], q[1, :], 2 * q[0, :] - q[1, :], q[2, :], tau2)
    return ca.Function("opt_verify", [x0, p], [sol["xf"], qf], ["x0", "p"], ["xf", "qf"])


def _scan_interval(i, T, Z, Q, Fy, Fd, at, eps):
    """Event location of eq (11) on interval ``i``'s grid.

    ``T``, ``Z``, ``Q``, ``Fy``, ``Fd``: grid times, states, cumulative quadratures, F_y and dF_y/dt of the
    interval (index 0 its start, after any torque jump). ``at(c, t)`` evaluates (F_y, dF_y/dt,
    d^2F_y/dt^2, (t, z, quadratures)) at time t of cell c. Returns (number of grid points before the
    liftoff, (t, z, quadratures) at the first zero or None, F_y at the minima located inside cells
    before it, N). Inside the interval the zero is the gait layer's first zero
    (:func:`~hipslip_casadi.gait.liftoff.first_zero`) of ``F_y - eps``, minima inside cells included.
    """
    if i == 0:  # touchdown: the stance never starts unless the force rises from >= 0
        if Fy[0] < -eps or (Fy[0] <= eps and Fd[0] <= 0):
            return 1, (T[0], Z[:, 0], Q[:, 0]), []
    elif Fy[0] <= eps:  # the torque jumps at the node and the foot leaves the ground there
        return 0, (T[0], Z[:, 0], Q[:, 0]), []
    found, minima = first_zero(T, Fy, at, _REFINEMENT, threshold=eps, rates=Fd)
    if found is None:
        return len(T), None, minima
    c, _, event = found
    return c + 1, event, minima


def _stride_after(z_lo, q, z_td, t_lo, flight, force, p):
    """Stride quantities of a stance ending at ``t_lo`` (s) in state ``z_lo`` with quadratures ``q``."""
    tf, vx_n, vy_n, dx, clearance = (float(v) for v in flight(z_lo, p))
    return {
        "liftoff_state": np.asarray(z_lo, float),
        "positive_work": float(q[0]), "net_work": float(q[1]), "negative_work": float(q[1] - q[0]),
        "absolute_work": float(q[2]), "damper_dissipation": float(q[3]), "torque_squared": float(q[4]),
        "spring_energy_at_liftoff": float(force(z_lo, 0.0, 0.0, p)[4]),
        "flight_time": tf, "stride_time": float(t_lo) + tf, "step_length": float(z_lo[0] - z_td[0] + dx),
        "next_velocity": np.array([vx_n, vy_n]), "clearance": clearance,
    }


class _Pass:
    """The sequential re-simulation of one profile: its CasADi functions, grid and torque (see
    :func:`simulate_stride`)."""

    def __init__(self, params, torque_profile, points, reltol, model):
        N = torque_profile.intervals
        self.K = K = max(4, math.ceil(points / N))
        self.Fgrid = _verify_integrator(model, K, float(reltol))
        self.Fspan = _verify_integrator(model, 1, float(reltol))
        self.force = _force_function(model)
        self.flight = _flight_function(model)
        self.p = model.vector(params)
        self.eps = ZERO_FORCE * params.mass * params.gravity
        self.a, self.b = torque_profile.interval_values()
        self.tt = np.asarray(torque_profile.time, float)
        self.grid = np.arange(0, K + 1) / K

    def interval(self, i, z, quad):
        """Interval ``i`` from state ``z`` with cumulative quadratures ``quad``, on its fine grid:
        (T, Z, Q, tau, F_y, dF_y/dt, theta') at the grid points, the interval's start included."""
        a, b, p, K = self.a, self.b, self.p, self.K
        h = self.tt[i + 1] - self.tt[i]
        taud = (b[i] - a[i]) / h
        sol = self.Fgrid(x0=z, p=np.r_[a[i], b[i], h, p])
        Z = np.column_stack([z, np.array(sol["xf"], float)])
        Q = quad[:, None] + np.column_stack([np.zeros(5), np.array(sol["qf"], float)])
        T = self.tt[i] + h * self.grid
        tau = a[i] + (b[i] - a[i]) * self.grid
        Fy, Fd, _, thd, _ = (np.array(v, float).ravel()
                             for v in self.force.map(K + 1)(Z, tau[None, :], taud, np.tile(p[:, None], (1, K + 1))))
        return T, Z, Q, tau, Fy, Fd, thd

    def torque(self, i, t):
        """The torque (N m) at time ``t`` of interval ``i`` and its rate (N m/s)."""
        h = self.tt[i + 1] - self.tt[i]
        return torque_at(self.a[i], self.b[i], (t - self.tt[i]) / h), (self.b[i] - self.a[i]) / h

    def exact(self, i, T, Z, Q, tau):
        """``at(c, t)`` of :func:`_scan_interval` on interval ``i``: integrated from the start ``T[c]`` of cell c."""
        def at(c, t):
            """(F_y, dF_y/dt, d^2F_y/dt^2, (t, z, quadratures)) at time t of cell c, integrated from T[c]."""
            tau_t, taud = self.torque(i, t)
            if t == T[c]:
                zt, qt = Z[:, c], Q[:, c]
            else:
                r = self.Fspan(x0=Z[:, c], p=np.r_[tau[c], tau_t, t - T[c], self.p])
                zt = np.array(r["xf"], float).ravel()
                qt = Q[:, c] + np.array(r["qf"], float).ravel()
            f, fd, fdd, _, _ = (float(v) for v in self.force(zt, tau_t, taud, self.p))
            return f, fd, fdd, (t, zt, qt)
        return at

    def at_event(self, i, te, ze):
        """(tau, F_y, theta') at the located liftoff ``(te, ze)`` in interval ``i``."""
        tau_e, taud = self.torque(i, te)
        fe, _, _, thde, _ = (float(v) for v in self.force(ze, tau_e, taud, self.p))
        return tau_e, fe, thde


def _node_minimum(F_left, dF_left, F_right, dF_right):
    """F_y at a minimum at a node where the torque jumps (the lower side's value), or None.

    ``F_left, dF_left``: F_y and dF_y/dt at the end of the previous interval; ``F_right, dF_right``: at the
    start of the next.
    """
    if F_right <= F_left and dF_right >= 0:
        return F_right
    if F_left < F_right and dF_left <= 0:
        return F_left
    return None


def simulate_stride(params: Parameters, torque_profile: TorqueProfile, touchdown_velocity: Tuple[float, float], *,
                    points: int = 400, reltol: float = 1e-12, model: Optional[GaitModel] = None) -> Dict[str, Any]:
    """Simulate one stride with a time-varying torque, independently of any NLP, liftoff by eq (11).

    Stance is integrated interval by interval from touchdown (the CVODES
    integrator restarts at every node, where the torque may jump) over the
    whole profile; the liftoff is the FIRST zero of the vertical force
    (eq 11), located by event location (see the module docstring), or the
    profile's end if the force stays positive until then. The flight is the
    model's own from that liftoff to the next touchdown.

    Parameters
    ----------
    params : Parameters
    torque_profile : TorqueProfile
        Its last boundary is the stance time (s) the profile was made for.
    touchdown_velocity : (float, float)
        (vx, vy) at touchdown (m/s).
    points : int
        Least number of fine-grid points over stance.
    reltol : float
        CVODES tolerance (BDF, error-controlled quadratures).
    model : GaitModel, optional
        Default the paper's.

    Returns
    -------
    dict
        The stride ending at the located liftoff: ``liftoff_time`` (s) and ``liftoff_located`` (True: a
        zero of eq (11) before or at the profile's end; False: the force stays above
        :data:`ZERO_FORCE` body weights and the stance runs to the profile's end); ``t`` (s), ``z``
        (4 x n: X, y, vx, vy), ``F_y`` (N), ``thetadot`` (rad/s), ``tau`` (N m, the value after any
        jump) on the fine grid from touchdown to that liftoff (its last point; ``t`` holds each node
        twice, end of one interval and start of the next); ``min_vertical_force`` (N): the smallest
        local minimum of F_y strictly inside that stance (located inside grid cells, or at a node where
        the torque jumps), NaN if F_y has none (it rises from touchdown, then falls to liftoff);
        ``liftoff_state``, ``positive_work``, ``negative_work``, ``net_work``, ``absolute_work``,
        ``damper_dissipation`` (J), ``torque_squared`` (N^2 m^2 s), ``spring_energy_at_liftoff`` (J),
        ``flight_time``, ``stride_time`` (s), ``step_length`` (m), ``next_velocity`` (m/s).
        ``profile_end``: the same stride quantities, and ``F_y`` (N), for a liftoff imposed at the
        profile's end (what an NLP sees).

    Raises
    ------
    RuntimeError
        If CVODES fails.
    """
    model = check_model(model)
    run = _Pass(params, torque_profile, points, reltol, model)
    z = model.touchdown_state_value(*touchdown_velocity, run.p)
    z_td = z.copy()
    quad = np.zeros(5)
    keep: Dict[str, List[Any]] = {"t": [], "z": [], "tau": [], "F_y": [], "thetadot": []}
    minima = []  # F_y at the local minima inside stance
    left: Optional[Tuple[float, float]] = None  # (F_y, dF_y/dt) at the end of the previous interval, before a torque jump
    event: Optional[Tuple[float, np.ndarray, np.ndarray]] = None  # (t, z, cumulative quadratures) at the located liftoff

    for i in range(torque_profile.intervals):
        T, Z, Q, tau, Fy, Fd, thd = run.interval(i, z, quad)
        quad, z = Q[:, -1], Z[:, -1]
        if event is not None:  # the rest of the profile only for profile_end
            continue
        if i > 0 and Fy[0] > run.eps:  # a minimum of F_y at the node, on the lower side of a torque jump
            assert left is not None  # set at the end of every interval
            node = _node_minimum(*left, Fy[0], Fd[0])
            if node is not None:
                minima.append(node)
        left = (Fy[-1], Fd[-1])
        n, event, found = _scan_interval(i, T, Z, Q, Fy, Fd, run.exact(i, T, Z, Q, tau), run.eps)
        minima += found
        for key, v in (("t", T), ("z", Z.T), ("tau", tau), ("F_y", Fy), ("thetadot", thd)):
            keep[key].extend(v[:n])
        if event is not None and (not keep["t"] or event[0] > keep["t"][-1]):
            te, ze, _ = event  # the located liftoff closes the stride's grid
            for key, v in zip(("t", "z", "tau", "F_y", "thetadot"), (te, ze, *run.at_event(i, te, ze))):
                keep[key].append(v)
    end = _stride_after(z, quad, z_td, run.tt[-1], run.flight, run.force, run.p)
    end["F_y"] = float(run.force(z, run.b[-1], 0.0, run.p)[0])
    t_lo, z_lo, q_lo = event if event is not None else (run.tt[-1], z, quad)
    out = {
        "liftoff_time": float(t_lo), "liftoff_located": event is not None,
        "t": np.asarray(keep["t"], float), "z": np.asarray(keep["z"], float).T,
        "tau": np.asarray(keep["tau"], float), "F_y": np.asarray(keep["F_y"], float),
        "thetadot": np.asarray(keep["thetadot"], float), "min_vertical_force": float(min(minima, default=math.nan)),
        "profile_end": end,
    }
    out.update(_stride_after(z_lo, q_lo, z_td, t_lo, run.flight, run.force, run.p))
    return out


def verify_optimum(problem: OptimalGaitProblem, profile: TorqueProfile, v_td: Tuple[float, float],
                   nlp_pos: Optional[float], options: OptimizerOptions, status: str, iters: int, *,
                   torque_bound: Optional[float] = None) -> Dict[str, Any]:
    """Re-simulate the optimum with event-located liftoff and check it; returns the re-simulation dict.

    Parameters
    ----------
    problem : OptimalGaitProblem
        Its speed, ``min_flight_time`` (s) and ``torque_bound`` (N m) are checked.
    profile : TorqueProfile
    v_td : (float, float)
        Touchdown velocity (m/s).
    nlp_pos : float or None
        The NLP's positive work (J), an upper bound of the re-simulated one (exact for piecewise-constant
        torque); None: not checked.
    options : OptimizerOptions
    status : str
        IPOPT's status (for the message).
    iters : int
        IPOPT's iterations (for the message).
    torque_bound : float, optional
        |tau| bound (N m) to check instead of ``problem.torque_bound``.

    Returns
    -------
    dict
        :func:`simulate_stride`'s dict of the event-located stride, with ``periodicity_error``,
        ``speed_error`` (m/s), ``liftoff_force_error`` (body weights), ``liftoff_time_error`` (s, the
        profile's stance time less the located liftoff), ``peak_vertical_force``, ``min_vertical_force``
        (N) and ``min_leg_angular_velocity`` (rad/s).

    Raises
    ------
    OptimumLiftoffError
        Under eq (11) the stance ends (first zero of F_y) more than ``verify_tolerance`` s before the
        profile's end; the message quotes the event-located stride.
    OptimumVerificationError
        Another check fails; the message says which.
    """
    tol = options.verify_tolerance
    bound = problem.torque_bound if torque_bound is None else float(torque_bound)
    head = f"IPOPT reported {status} after {iters} iterations but"
    tried = (f"IPOPT on {problem.objective}, {problem.intervals} {problem.profile} intervals, "
             f"|tau| <= {bound:g} N m, F_y >= {problem.vertical_force_margin:g} body weights at the check "
             f"points; re-simulated by CVODES (BDF, {options.verify_reltol:g}) with liftoff located at the first "
             "zero of eq (11)")

    def fail(msg, residual=math.nan, cls=OptimumVerificationError, **kw):
        raise cls(f"{head} {msg}", status="verification", iterations=iters, tried=tried, best_residual=residual,
                  **kw)

    tau = np.asarray(profile.torque, float)
    peak = float(np.abs(tau).max()) if np.all(np.isfinite(tau)) else math.inf
    if not peak <= bound + _TORQUE_TOLERANCE * max(1.0, bound):
        fail(f"the torque profile exceeds the bound: max |tau| = {peak:.9g} N m > {bound:g} N m")
    try:
        with captured_stderr():
            sim = simulate_stride(problem.params, profile, v_td, points=options.verify_points,
                                  reltol=options.verify_reltol, model=problem.model)
    except RuntimeError:
        fail("the re-simulated stride could not be integrated (CVODES failed)")
    per, spd = _located_residual(problem, sim, v_td, fail)
    residual = max(per, spd)  # NaN stays NaN
    early = profile.stance_time - sim["liftoff_time"]
    if early > tol:
        _fail_early_liftoff(sim, profile, early, per, spd, residual, tol, fail)
    lof = _check_located_stride(problem, profile, sim, per, spd, residual, nlp_pos, tol, fail)
    sim.update(
        periodicity_error=per, speed_error=spd, liftoff_force_error=float(lof), liftoff_time_error=float(early),
        peak_vertical_force=float(sim["F_y"].max()), min_leg_angular_velocity=float(sim["thetadot"].min()),
    )
    return sim


def _located_residual(problem, sim, v_td, fail):
    """(periodicity error, speed error) of the located stride by the gait equations (the model's flight and
    speed measure), m/s; NaN if its flight never returns to touchdown height."""
    params = problem.params
    equations = equations_for(problem.model)
    q_lo = [sim["positive_work"], sim["net_work"], sim["damper_dissipation"]]
    if equations.quadrature_count != len(q_lo):  # pragma: no cover - no model's default measure integrates
        fail(f"the speed measure {equations.speed_measure.name} needs a stance quadrature the re-simulation lacks")
    tau_lo = float(sim["tau"][-1]) if len(sim["tau"]) else 0.0  # the torque at the located liftoff
    res = np.array(equations.completion_function()(
        sim["liftoff_state"], q_lo, [tau_lo, v_td[0], v_td[1], sim["liftoff_time"]], problem.model.vector(params),
        problem.speed)[0], float).ravel()
    return float(np.abs(res[:2]).max()), float(abs(res[2]))


def _fail_early_liftoff(sim, profile, early, per, spd, residual, tol, fail):
    """Raise OptimumLiftoffError: the located liftoff is ``early`` s before the profile's end; the message
    quotes the event-located stride."""
    end = sim["profile_end"]
    work = (f"{sim['positive_work']:.6g} J of positive work against {end['positive_work']:.6g} J to the "
            f"profile's end ({100 * (1 - sim['positive_work'] / end['positive_work']):.3g}% less)"
            if end["positive_work"] > 0 else f"{sim['positive_work']:.6g} J of positive work")
    stride = (f"is {per:.3g} m/s from periodic, misses the speed by {spd:.3g} m/s and does {work}"
              if math.isfinite(residual) else f"never returns to touchdown height in flight and does {work}")
    fail(f"under eq (11) the re-simulated stance ends at the first zero of the vertical force, "
         f"t = {sim['liftoff_time']:.9g} s, {early:.3g} s ({100 * early / profile.stance_time:.3g}%) before the "
         f"optimum's liftoff at {profile.stance_time:.9g} s (tolerance {tol:g} s); that event-located stride "
         f"{stride}", residual, OptimumLiftoffError, liftoff_time=sim["liftoff_time"],
         stance_time=profile.stance_time)


def _check_located_stride(problem, profile, sim, per, spd, residual, nlp_pos, tol, fail):
    """The checks of the event-located stride (periodic, on speed, eq (11) at liftoff, theta' > 0, flight,
    positive work against the NLP's); returns |F_y| at liftoff in body weights."""
    scalars = [sim[k] for k in ("positive_work", "flight_time", "step_length")] + list(sim["next_velocity"])
    if not np.all(np.isfinite(scalars)) or not np.all(np.isfinite(sim["F_y"])):
        fail("the re-simulated stride is not finite (the flight never returns to touchdown height)")
    lof = abs(sim["F_y"][-1]) / (problem.params.mass * problem.params.gravity)
    if per > tol:
        fail(f"the re-simulated stride is not periodic: touchdown velocity changes by {per:.3g} m/s > {tol:g}",
             residual)
    if spd > tol:
        fail(f"the re-simulated stride misses the speed by {spd:.3g} m/s > {tol:g}", residual)
    if lof > tol:
        fail(f"the re-simulated stride does not satisfy eq (11) at the end of stance: F_y = {lof:.3g} body "
             f"weights > {tol:g}", residual)
    if sim["thetadot"].min() <= 0:
        fail(f"the re-simulated stride swings the leg backwards (theta' = {sim['thetadot'].min():.3g} rad/s)",
             residual)
    if sim["clearance"] < -tol or not (sim["flight_time"] >= 0):
        fail("the re-simulated stride does not clear the ground in flight", residual)
    if sim["flight_time"] < problem.min_flight_time - tol:
        fail(f"the re-simulated stride has a flight time of {sim['flight_time']:.9g} s < the least flight time "
             f"{problem.min_flight_time:g} s (tolerance {tol:g} s)", residual)
    if nlp_pos is not None:
        _check_work(sim, profile, nlp_pos, residual, fail)
    return lof


def _check_work(sim, profile, nlp_pos, residual, fail):
    """The re-simulated positive work is at most the NLP's upper bound, and equals it where it is exact."""
    slack = _WORK_TOLERANCE * max(1.0, abs(nlp_pos))
    if sim["positive_work"] > nlp_pos + slack:
        fail(f"the re-simulated stride does more positive work ({sim['positive_work']:.9g} J) than the NLP's "
             f"upper bound ({nlp_pos:.9g} J)", residual)
    if profile.interpolation == "piecewise-constant" and sim["positive_work"] < nlp_pos - slack:
        fail(f"the re-simulated stride does less positive work ({sim['positive_work']:.9g} J) than the NLP's "
             f"exact value ({nlp_pos:.9g} J) beyond {_WORK_TOLERANCE:g} relative", residual)
