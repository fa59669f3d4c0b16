"""Direct multiple-shooting transcription of :class:`OptimalGaitProblem` and its IPOPT solve.

Objectives (all exact at the discretisation level, no smoothing)
----------------------------------------------------------------
The torque is written as tau = tau+ - tau- with both slack profiles >= 0,
interpolated like tau (piecewise constant or linear). Since theta' >= 0, the
powers p+ = tau+ theta' and p- = tau- theta' are >= 0 and tau theta' = p+ - p-
(eq 14). CVODES integrates int p+ dt and int p- dt on every interval as
smooth quadratures.

* ``"positive-work"`` minimises int p+ dt. This is >= int max(tau theta', 0) dt
  for any split, with equality when tau+ and tau- are not both positive
  anywhere. For piecewise-constant torque an optimum always satisfies this
  (lowering both slacks of an interval by their minimum keeps tau and lowers
  the objective by that minimum times the interval's sweep angle > 0), so the
  objective *is* the positive work of the discretised profile. For piecewise-
  linear torque the objective is an upper bound, exact unless the torque
  changes sign strictly inside an interval (the optimiser is penalised for
  that, so crossings move to nodes). Either way the reported ``positive_work``
  is the re-simulated int max(tau theta', 0) dt, and ``nlp_positive_work`` the
  NLP's value beside it.
* ``"absolute-work"`` minimises int (p+ + p-) dt = int |tau theta'| dt, by the
  same argument.
* ``"torque-squared"`` minimises int tau^2 dt, computed in closed form from the
  node values (tau is the single control; no slack).

Transcription
-------------
Direct multiple shooting: one CasADi CVODES integrator of one interval (the
gait layer's :func:`~hipslip_casadi.gait.integration.stance_integrator` of the
model's stance DAE with the time-varying torque, time scaled to s in [0, 1];
or fixed steps of :func:`~hipslip_casadi.gait.runge_kutta.rk6_step`) is mapped
over the N intervals. The node
states, the per-interval objective contributions (lifted, so the objective is
linear) and the flight time are NLP variables. The periodicity, speed and
liftoff constraints are the gait equations of the model
(:meth:`~hipslip_casadi.gait.GaitEquations.stride_outputs`, through its
``completion_function``) at the last node's state: the model's own flight,
speed measure and liftoff rule; the flight-time variable (bounded below by the
least flight time) equals the flight time of the model's flight. The NLP is built once per (model, its damping law included, N, profile, objective,
options) and cached; the model's parameters and the speed are NLP parameters, the
torque and stance-time bounds are variable bounds and the vertical-force
margin a constraint bound, so many cases reuse it.
IPOPT (exact Hessian through CVODES sensitivities) solves it from the
constant-torque gait of :func:`hipslip_casadi.solve_gait`, which is feasible.
If that start exceeds the torque bound, a first NLP minimises the peak torque
max |tau| of a gait of the discretisation (a local optimum, not known to be the
global one): below the requested bound its optimum is the start; above it the
request is reported infeasible, quoting that peak torque only once the gait has
passed the independent re-simulation of :func:`.verification.verify_optimum`.
"""

from __future__ import annotations

import functools
import math
import time

import casadi as ca
import numpy as np

from ..gait.runge_kutta import rk6_step
from ..backends import backend_for, solve_gait
from ..exceptions import (
    OptimizationInfeasibleError,
    OptimizationNotConvergedError,
    OptimumVerificationError,
    ParameterError,
)
from ..gait import GaitResult
from ..gait.equations import equations_for
from ..gait.integration import stance_integrator
from ..quiet import captured_stderr
from .problem import (
    OptimalGait,
    OptimizerOptions,
    TorqueProfile,
)
from .stance import point_function, torque_at
from .verification import verify_optimum

_TORQUE_SCALE = 100.0  # N m per NLP torque unit
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed", "Error_In_Step_Computation")


def _interval_integrator(model, check_points, with_quad, settings):
    """CVODES over one interval in scaled time s in [0, 1]: the gait layer's
    :func:`~hipslip_casadi.gait.integration.stance_integrator` with a split linear torque.

    p = (a+, b+, a-, b-, h, model parameters): tau(s) = (a+ + (b+ - a+) s) - (a- + (b- - a-) s) N m,
    interval length h (s). Output grid s = j / (check_points + 1), j = 1..check_points + 1.
    Quadratures (if with_quad): int tau+ theta' dt, int tau- theta' dt (J).
    """
    equations = equations_for(model)
    n = equations.quadrature_count
    grid = [j / (check_points + 1) for j in range(1, check_points + 2)]
    return stance_integrator(equations, settings.options(), grid,
                             quadratures=(n, n + 1) if with_quad else (), name="opt_interval", torque="linear-split")


@functools.lru_cache(maxsize=None)
def _interval_rk6(model, check_points, with_quad, steps_per_cell):
    """The interval of :func:`_interval_integrator` by fixed RK6 steps, in CasADi SX (same inputs and outputs).

    ``steps_per_cell`` steps of :func:`~hipslip_casadi.gait.runge_kutta.rk6_step` on each of the
    ``check_points + 1`` cells of the output grid; the torque is evaluated at the stages' times.
    """
    n = model.size
    z = ca.SX.sym("z", 4)
    pq = ca.SX.sym("p", 5 + n)
    q, p = pq[:5], pq[5:]
    P = model.symbols(p)
    h = q[4]

    def f(y, s):
        tp, tm = torque_at(q[0], q[1], s), torque_at(q[2], q[3], s)
        rhs, _ = model.stance_ode(y[0:4], tp - tm, P)
        if not with_quad:
            return h * rhs
        thd = model.stance_quantities(y[0:4], tp - tm, P)["thetadot"]
        return h * ca.vertcat(rhs, tp * thd, tm * thd)

    cells = check_points + 1
    dt = 1.0 / (cells * steps_per_cell)
    y = ca.vertcat(z, ca.SX.zeros(2)) if with_quad else z
    xs, qs = [], []
    for c in range(cells):
        for k in range(steps_per_cell):
            y = rk6_step(f, y, (c * steps_per_cell + k) * dt, dt)
        xs.append(y[0:4])
        qs.append(y[4:6] if with_quad else ca.SX.zeros(2))
    return ca.Function("opt_interval_rk6", [z, pq], [ca.horzcat(*xs), ca.horzcat(*qs)], ["x0", "p"], ["xf", "qf"])


def _stride_residual(model, zl, tau_end, vx, vy, Ts, pp, speed):
    """(residual, clearance, flight time) of the stride from the last node's state ``zl``: the gait equations'
    completion (the model's flight, speed measure and liftoff rule); the residual reads no stance quadrature
    under a measure without a stance integrand."""
    equations = equations_for(model)
    if equations.speed_measure.stance_integrand is not None:  # pragma: no cover - no model's default has one
        raise ParameterError(f"optimal control does not integrate the speed measure {equations.speed_measure.name}")
    stride = equations.completion_function()
    residual, clearance, flight_time, _ = stride(zl, ca.MX.zeros(equations.quadrature_count),
                                                 ca.vertcat(tau_end, vx, vy, Ts), pp, speed)
    return residual, clearance, flight_time


def _ipopt_solver(V, P, f, gexpr, options):
    """IPOPT on the NLP (exact Hessian; the MX graph is not expanded: the RK6 intervals are SX functions
    already, and expanding the whole NLP is much slower to build for no faster iteration)."""
    ipopt = {
        "print_level": 0, "sb": "yes", "tol": options.tolerance, "constr_viol_tol": options.constraint_tolerance,
        "max_iter": options.max_iter, "mu_strategy": "adaptive", "acceptable_iter": 0,
    }
    return ca.nlpsol(
        "optimal_gait", "ipopt", {"x": V, "p": P, "f": f, "g": gexpr},
        {"ipopt": ipopt, "print_time": False, "error_on_fail": False, "expand": False},
    )


class _Transcription:
    """The multiple-shooting NLP of one (model, its damping law included, N, profile, objective, options) and its IPOPT solver."""

    def __init__(self, model, N, profile, objective, options):
        self.N = N
        self.linear = profile == "piecewise-linear"
        self.nodes = N + 1 if self.linear else N
        self.work = objective in ("positive-work", "absolute-work")
        self.peak = objective == "peak-torque"  # internal: the smallest torque bound of a gait
        self.nu = 2 if self.work else 1
        M = options.check_points
        # ---- variables: [vx, vy, T_s, t_f, U (nu x nodes), Z (4 x N), W (N, work objectives)]
        self.i_U = 4
        self.i_Z = self.i_U + self.nu * self.nodes
        self.i_W = self.i_Z + 4 * N
        self.nv = self.i_W + (N if self.work else 0) + (1 if self.peak else 0)
        V = ca.MX.sym("V", self.nv)
        n = model.size
        P = ca.MX.sym("P", n + 1)
        pp, speed = P[:n], P[n]
        PP = model.symbols(pp)
        vx, vy, Ts, tf = V[0], V[1], V[2], V[3]
        U = ca.reshape(V[self.i_U:self.i_Z], self.nu, self.nodes) * _TORQUE_SCALE
        Z = ca.reshape(V[self.i_Z:self.i_Z + 4 * N], 4, N)
        Zs = ca.horzcat(model.touchdown_state(vx, vy, PP), Z[:, :N - 1])  # interval start states
        A, B = (U[:, :N], U[:, 1:]) if self.linear else (U, U)
        if self.work:
            ap, bp, am, bm = A[0, :], B[0, :], A[1, :], B[1, :]
        else:
            ap, bp = A[0, :], B[0, :]
            am = bm = ca.MX.zeros(1, N)
        torque = (ap, bp, am, bm)
        h = Ts / N
        F = self._interval_function(model, options)
        Fm = F.map(N, "serial") if options.parallel == "serial" else F.map(N, "thread", 2)
        sol = Fm(x0=Zs, p=ca.vertcat(ap, bp, am, bm, ca.repmat(h, 1, N), ca.repmat(pp, 1, N)))
        xf = sol["xf"]  # 4 x N (M + 1)
        ends = xf[:, M::M + 1]
        Fy, thd = self._path_points(model, Zs, xf, torque, pp, M)
        # the stride from the last node's state, by the gait equations (the model's flight, speed measure and
        # liftoff rule)
        residual, clearance, flight_time = _stride_residual(model, Z[:, N - 1], bp[N - 1] - bm[N - 1],
                                                            vx, vy, Ts, pp, speed)
        blocks = [("continuity", ca.vec(ends - Z), 0.0, 0.0)]
        f, positive, integrand = self._objective(objective, V, U, torque, Zs, ends, sol["qf"], h, PP, M, blocks)
        m, g, l0 = PP.mass, PP.gravity, PP.leg_length
        blocks += [
            ("periodicity", residual[0:2], 0.0, 0.0),
            ("speed", residual[2], 0.0, 0.0),
            ("liftoff", residual[3], 0.0, 0.0),
            ("flight time", (tf - flight_time) / ca.sqrt(l0 / g), 0.0, 0.0),
            ("vertical force", ca.vec(Fy) / (m * g), 0.0, np.inf),
            ("leg angular velocity", ca.vec(thd), 0.0, np.inf),
            ("liftoff height", clearance / l0, 0.0, np.inf),
        ]
        gexpr = self._stack(blocks)
        self.constraints = ca.Function("opt_constraints", [V, P], [gexpr, f], ["V", "P"], ["g", "f"])
        if self.work:  # the lifted objective contributions of a start point (see pack)
            self.integrands = ca.Function("opt_integrands", [V, P], [integrand])
        self.positive = ca.Function("opt_positive", [V, P], [positive])
        self.solver = _ipopt_solver(V, P, f, gexpr, options)

    def _interval_function(self, model, options):
        """The stance of one interval: CVODES or fixed RK6 steps (``options.stance``)."""
        M = options.check_points
        # piecewise-constant torque: int tau+ theta' dt = tau+ (theta_end - theta_start) exactly, no quadrature
        if options.stance == "rk6":
            return _interval_rk6(model, M, self.work and self.linear,
                                 max(1, math.ceil(options.stance_steps / (self.N * (M + 1)))))
        return _interval_integrator(model, M, self.work and self.linear, options.integrator)

    def _path_points(self, model, Zs, xf, torque, pp, M):
        """(F_y, theta') at the path points: interval starts (s = 0) and the output grid (s = j/(M+1)), not the
        liftoff point; sets :attr:`margin_weights` (0 at touchdown, 1 inside stance, 1 - s over the last
        interval: a ramp to the liftoff)."""
        ap, bp, am, bm = torque
        N = self.N
        grid = np.array([j / (M + 1) for j in range(1, M + 2)])
        states, taus, weights = [], [], []
        for i in range(N):
            states.append(Zs[:, i])
            taus.append(ap[i] - am[i])
            weights.append(0.0 if i == 0 else 1.0)
            for j, sj in enumerate(grid):
                if i == N - 1 and j == M:
                    continue
                states.append(xf[:, i * (M + 1) + j])
                taus.append(torque_at(ap[i], bp[i], sj) - torque_at(am[i], bm[i], sj))
                weights.append(1.0 if i < N - 1 else 1.0 - sj)
        self.margin_weights = np.array(weights)
        npts = len(states)
        pt = point_function(model)
        return pt.map(npts)(ca.horzcat(*states), ca.horzcat(*taus), ca.repmat(pp, 1, npts))

    def _objective(self, objective, V, U, torque, Zs, ends, qf_all, h, PP, M, blocks):
        """(objective f, the NLP's positive work, the lifted objective contributions or None); appends the
        objective's constraint block to ``blocks``."""
        ap, bp, am, bm = torque
        m, g, l0 = PP.mass, PP.gravity, PP.leg_length
        mg = m * g
        if self.work:
            if self.linear:
                qf = qf_all[:, M::M + 1]  # 2 x N: int p+ dt, int p- dt per interval (J)
            else:
                sweep = ca.atan2(ends[1, :], -ends[0, :]) - ca.atan2(Zs[1, :], -Zs[0, :])  # theta_end - theta_start
                qf = ca.vertcat(ap * sweep, am * sweep)
            integrand = qf[0, :] if objective == "positive-work" else qf[0, :] + qf[1, :]
            W = V[self.i_W:]
            blocks.append(("objective", ca.vec(integrand) / (mg * l0) - W, 0.0, 0.0))
            return ca.sum1(W), ca.sum2(qf[0, :]), ca.vec(integrand) / (mg * l0)
        if self.peak:
            bnd = V[self.nv - 1]
            tn = U[0, :] / _TORQUE_SCALE
            blocks.append(("peak torque", ca.vertcat(ca.vec(bnd - tn), ca.vec(bnd + tn)), 0.0, np.inf))
            return bnd, ca.DM(np.nan), None
        f = h * ca.sum2(ap**2 + ap * bp + bp**2) / 3.0 / (mg**2 * l0**2 * ca.sqrt(l0 / g))
        return f, ca.DM(np.nan), None

    def _stack(self, blocks):
        """The constraint vector of ``(name, expression, lower, upper)`` blocks; sets :attr:`lbg`, :attr:`ubg`
        and :attr:`slices` (each block's rows by name)."""
        gs, lbg, ubg, self.slices = [], [], [], {}
        k = 0
        for name, expr, lo, hi in blocks:
            n = expr.numel()
            gs.append(ca.vec(expr))
            lbg += [lo] * n
            ubg += [hi] * n
            self.slices[name] = slice(k, k + n)
            k += n
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        return ca.vertcat(*gs)

    def bounds(self, problem):
        lbx = np.full(self.nv, -np.inf)
        ubx = np.full(self.nv, np.inf)
        lbx[0:4] = [0.0, -50.0, problem.stance_time_bounds[0], problem.min_flight_time]
        ubx[0:4] = [50.0, 0.0, problem.stance_time_bounds[1], 10.0]
        b = problem.torque_bound / _TORQUE_SCALE
        if self.work:
            lbx[self.i_U:self.i_Z], ubx[self.i_U:self.i_Z] = 0.0, b
        elif self.peak:
            lbx[self.nv - 1] = 0.0
        else:
            lbx[self.i_U:self.i_Z], ubx[self.i_U:self.i_Z] = -b, b
        return lbx, ubx

    def constraint_bounds(self, problem):
        """(lbg, ubg) of ``problem``: F_y >= its ``vertical_force_margin`` body weights at the path points
        inside stance, F_y >= 0 at touchdown, and over the last interval a margin falling linearly to 0 at
        the liftoff (F_y = 0 there, not a path point), so a liftoff that crosses zero at a finite rate stays
        feasible however fine the mesh."""
        lbg = self.lbg.copy()
        lbg[self.slices["vertical force"]] = problem.vertical_force_margin * self.margin_weights
        return lbg, self.ubg

    def pack(self, vx, vy, Ts, tf, torque, Z, P):
        """An NLP point from a touchdown velocity, stance/flight times, node torques and node states."""
        V = np.zeros(self.nv)
        V[0:4] = [vx, vy, Ts, tf]
        tau = np.asarray(torque, float) / _TORQUE_SCALE
        if self.work:
            U = np.vstack([np.maximum(tau, 0.0), np.maximum(-tau, 0.0)])
        else:
            U = tau[None, :]
        V[self.i_U:self.i_Z] = U.T.ravel()
        V[self.i_Z:self.i_Z + 4 * self.N] = np.asarray(Z, float).T.ravel()
        if self.work:
            V[self.i_W:] = np.array(self.integrands(V, P), float).ravel()
        if self.peak:
            V[self.nv - 1] = np.abs(tau).max()
        return V

    def unpack(self, V):
        """The start dict (vx, vy, Ts, tf, torque in N m, Z) of an NLP point."""
        V = np.asarray(V, float).ravel()
        U = V[self.i_U:self.i_Z].reshape(self.nodes, self.nu).T * _TORQUE_SCALE
        torque = U[0] - U[1] if self.work else U[0]
        Z = V[self.i_Z:self.i_Z + 4 * self.N].reshape(self.N, 4).T
        return {"vx": V[0], "vy": V[1], "Ts": V[2], "tf": V[3], "torque": torque, "Z": Z}


@functools.lru_cache(maxsize=None)
def get_transcription(model, N, profile, objective, options):
    """The cached ``_Transcription`` (``objective`` may also be the internal ``"peak-torque"``)."""
    return _Transcription(model, N, profile, objective, options)


def nlp_parameters(problem):
    """The NLP parameter vector (model parameters, speed) of a problem."""
    return np.r_[problem.model.vector(problem.params), problem.speed]


def constant_torque_start(problem, gait=None, options=None):
    """The constant-torque gait of ``problem`` (solved if not given) and the NLP start it gives.

    Returns (GaitResult, dict of the NLP start: vx, vy, Ts, tf, torque, Z).

    Parameters
    ----------
    problem : OptimalGaitProblem
    gait : GaitResult, optional
        The constant-torque gait at the problem's parameters and speed; None: solved with
        ``options.constant_torque_options``.
    options : OptimizerOptions, optional
        The transcription, IPOPT and verification settings; None: ``OptimizerOptions()``.
    """
    options = OptimizerOptions() if options is None else options
    backend = backend_for(options.constant_torque_options,
                          model=problem.model)
    if gait is None:
        gait = solve_gait(problem.params, problem.speed, model=problem.model, backend=backend)
    traj = backend.stance_trajectory(gait.unknowns(), problem.model.vector(problem.params), problem.intervals)
    start = {
        "vx": gait.touchdown_velocity[0], "vy": gait.touchdown_velocity[1], "Ts": gait.stance_time,
        "tf": gait.flight_time, "torque": np.full(problem.nodes, gait.torque), "Z": traj["z"][:, 1:],
    }
    return gait, start


def _run_ipopt(tr, problem, start, P, what):
    """One IPOPT solve of a transcription from a start dict; returns (V, status, iterations, wall time)."""
    lbx, ubx = tr.bounds(problem)
    lbg, ubg = tr.constraint_bounds(problem)
    with captured_stderr():
        V0 = np.clip(tr.pack(start["vx"], start["vy"], start["Ts"], start["tf"], start["torque"], start["Z"], P),
                     lbx, ubx)
        t0 = time.perf_counter()
        sol = tr.solver(x0=V0, p=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        dt = time.perf_counter() - t0
    stats = tr.solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iters = int(stats.get("iter_count", -1))
    V = np.array(sol["x"], float).ravel()
    if status in _INFEASIBLE:
        raise OptimizationInfeasibleError(
            f"the optimal gait problem is infeasible ({what}): IPOPT status {status} after {iters} iterations; "
            "no periodic gait satisfies the constraints (loosen the torque bound or the stance time bounds)",
            status=status, iterations=iters,
        )
    if status not in _SUCCESS or not np.all(np.isfinite(V)):
        raise OptimizationNotConvergedError(
            f"IPOPT did not converge ({what}): status {status} after {iters} iterations",
            status=status, iterations=iters,
        )
    return V, status, iters, dt


def warm_start_point(problem, warm_start, options):
    """The NLP start of ``problem`` from a ``warm_start`` of :func:`solve_optimal_gait`.

    Returns (the constant-torque GaitResult started from, or None for an OptimalGait start; start dict).

    Parameters
    ----------
    problem : OptimalGaitProblem
    warm_start : None, GaitResult or OptimalGait
        None: the constant-torque gait, solved; a GaitResult of the problem's parameters, speed and model;
        an OptimalGait of the same intervals and profile (its optimum). Anything else: ParameterError.
    options : OptimizerOptions
        The transcription, IPOPT and verification settings.
    """
    if warm_start is None or isinstance(warm_start, GaitResult):
        if isinstance(warm_start, GaitResult) and (warm_start.parameters != problem.params or
                                                   warm_start.speed != problem.speed or
                                                   warm_start.model != problem.model):
            raise ParameterError("warm_start GaitResult must have the problem's parameters, speed and model")
        return constant_torque_start(problem, warm_start, options)
    if isinstance(warm_start, OptimalGait):
        wp = warm_start.problem
        if wp.intervals != problem.intervals or wp.profile != problem.profile:
            raise ParameterError(
                f"warm_start OptimalGait has {wp.intervals} {wp.profile} intervals, the problem "
                f"{problem.intervals} {problem.profile}; start from a constant-torque gait instead"
            )
        return None, dict(warm_start.nlp_start)
    raise ParameterError(
        f"warm_start must be None, a GaitResult or an OptimalGait, got {type(warm_start).__name__}"
    )


def solve_multiple_shooting(problem, start, options):
    """Solve the multiple-shooting NLP of ``problem`` from a start dict (vx, vy, Ts, tf, torque, Z).

    A start beyond the torque bound first goes through the minimum-bound phase (see the module
    docstring). Returns a dict: ``x`` (the optimum as a start dict, also the next warm start),
    ``status``, ``iterations`` (of both phases), ``ipopt_time`` (s), ``objective_value`` (J, or
    N^2 m^2 s for torque-squared) and ``nlp_positive_work`` (J, None for torque-squared).

    Raises OptimizationInfeasibleError or OptimizationNotConvergedError.

    Parameters
    ----------
    problem : OptimalGaitProblem
    start : dict
        ``vx``, ``vy`` (m/s), ``Ts``, ``tf`` (s), ``torque`` (N m, one per node), ``Z`` (4 x N stance states
        at the interval ends), as :func:`warm_start_point` returns.
    options : OptimizerOptions
        The transcription, IPOPT and verification settings.
    """
    params = problem.params
    tr = get_transcription(problem.model, problem.intervals, problem.profile, problem.objective,
                           options)
    P = nlp_parameters(problem)
    what = (f"{problem.objective}, {problem.intervals} {problem.profile} intervals, "
            f"|tau| <= {problem.torque_bound:g} N m, {problem.speed:g} m/s")
    t_ipopt, pre_iters = 0.0, 0
    if np.abs(start["torque"]).max() > problem.torque_bound:
        start, pre_iters, t_ipopt = _minimum_bound_start(problem, start, P, what, options)
    V, status, iters, dt = _run_ipopt(tr, problem, start, P, what)
    scale = params.mass * params.gravity * params.leg_length
    with captured_stderr():  # the constraints integrate the stance (CVODES): an interrupt is raised, not printed
        f = float(tr.constraints(V, P)[1])
    if tr.work:
        objective_value = f * scale
        with captured_stderr():
            nlp_pos = float(tr.positive(V, P))
    else:
        objective_value = f * scale**2 * math.sqrt(params.leg_length / params.gravity)
        nlp_pos = None
    return {
        "x": tr.unpack(V), "status": status, "iterations": iters + pre_iters, "ipopt_time": t_ipopt + dt,
        "objective_value": objective_value, "nlp_positive_work": nlp_pos,
    }


def _minimum_bound_start(problem, start, P, what, options):
    """The start violates the torque bound: first minimise the peak torque max |tau| of a gait of
    this discretisation (IPOPT from the feasible constant-torque gait; a local optimum).
    Below the requested bound, that gait is a feasible start. Above it, the request is infeasible
    (as far as IPOPT can tell); the peak torque is quoted only if that gait passes the independent
    re-simulation (:func:`.verification.verify_optimum`).

    Returns (start dict within the bound, IPOPT iterations, IPOPT wall time).
    """
    trp = get_transcription(problem.model, problem.intervals, problem.profile,
                            "peak-torque",
                             options)
    Vp, status, iters, dt = _run_ipopt(trp, problem, start, P, f"smallest torque bound for {what}")
    need = float(Vp[-1]) * _TORQUE_SCALE
    start = trp.unpack(Vp)
    if need > problem.torque_bound * (1.0 + 1e-6):
        head = (f"no periodic gait within |tau| <= {problem.torque_bound:g} N m at {problem.speed:g} m/s "
                f"({problem.intervals} {problem.profile} intervals)")
        profile = TorqueProfile(
            time=tuple(float(v) for v in np.linspace(0.0, start["Ts"], problem.intervals + 1)),
            torque=tuple(float(v) for v in start["torque"]),
            interpolation=problem.profile,
        )
        try:
            verify_optimum(problem, profile, (start["vx"], start["vy"]), None, options, status, iters,
                           torque_bound=need)
        except OptimumVerificationError as err:
            raise OptimizationInfeasibleError(
                f"{head}: no feasible gait was found within the bound (the minimum-peak-torque optimum of "
                f"IPOPT failed its independent re-simulation: {err.reason})",
                status="verification", iterations=iters, tried=err.tried, best_residual=err.best_residual,
            ) from None
        peak = float(np.abs(profile.torque).max())
        raise OptimizationInfeasibleError(
            f"{head}: the smallest bound found (a local optimum, re-simulated) is {peak:.4g} N m "
            f"(IPOPT {status}, {iters} iterations, minimising the peak torque)",
            status="Infeasible_Problem_Detected", iterations=iters,
        )
    start["torque"] = np.clip(start["torque"], -problem.torque_bound, problem.torque_bound)
    return start, iters, dt
