"""Optimal hip-torque profiles: periodic-gait optimal control by direct multiple shooting and IPOPT.

The problem statement (:class:`OptimalGaitProblem`) is kept apart from its
transcription (:func:`solve_optimal_gait`), in the style of rockit.

Problem
-------
Over stance the hip torque tau(t) is piecewise constant or piecewise linear
(continuous) on ``N`` intervals of equal length ``T_s / N``; the stance time
``T_s`` is free, and so is the touchdown velocity (vx, vy). Flight is
ballistic. Constraints:

* periodic gait: the next touchdown velocity equals (vx, vy);
* average speed: step length / stride time = target (m/s);
* liftoff at the end of stance by eq (11): F_y(T_s) = 0;
* the foot cannot pull: F_y >= 0 at every shooting node (both sides of a torque
  jump) and at ``check_points`` interior points per interval (CVODES output grid);
* the leg sweeps forward, theta' >= 0 at the same points (this makes the
  slack formulation of the work objectives exact, see below);
* the liftoff height is at least the touchdown height l0 sin(beta) (the swing
  leg at the landing angle clears the ground), flight time >= ``min_flight_time``
  (default 0), vy <= 0;
* |tau| <= torque bound, stance time within its bounds.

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
stance ODE of :func:`hipslip_casadi.dynamics.stance_ode` with the time-varying
torque, time scaled to s in [0, 1]) is mapped over the N intervals. The node
states, the per-interval objective contributions (lifted, so the objective is
linear) and the flight time are NLP variables; the flight is the closed-form
ballistic arc written as a polynomial equation in the flight time (no square
root, so no NaN at infeasible trial points; the descending root is selected by
vy <= 0). The NLP is built once per (damping model, N, profile, objective,
options) and cached; (m, g, k, c, l0, beta, speed) are NLP parameters and the
torque and stance-time bounds are variable bounds, so many cases reuse it.
IPOPT (exact Hessian through CVODES sensitivities) solves it from the
constant-torque gait of :func:`hipslip_casadi.solve_gait`, which is feasible.

Verification
------------
Every optimum is re-simulated independently of the NLP (:func:`simulate_stride`):
one sequential pass from touchdown with the optimal profile and touchdown
velocity, with a separate CVODES integrator (BDF/Newton instead of the NLP's
Adams, tolerance 1e-12, error-controlled quadratures, a fine output grid), then
the flight of :func:`hipslip_casadi.dynamics.flight_to_touchdown`. The stride
must be periodic and on speed within ``verify_tolerance`` (1e-7 m/s), satisfy
eq (11) at the end of stance within 1e-7 body weights, keep F_y >= 0 and
theta' > 0 on the fine grid, clear the ground, and its positive work must not
exceed the NLP's (the slack objective is an upper bound). Otherwise an
:class:`OptimumVerificationError` is raised; nothing unverified is returned.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ._quiet import captured_stderr
from .dynamics import flight_to_touchdown, stance_ode, stance_quantities
from .exceptions import GaitNotFoundError, InvalidGaitError, NonConvergenceError, ParameterError
from .gait_solver import GaitResult, SolverOptions, solve_gait
from .parameters import Parameters, _check_real, check_speed
from .stride_map import IntegratorSettings, get_stride_map

__all__ = [
    "PROFILES",
    "OBJECTIVES",
    "TRANSCRIPTIONS",
    "OptimalGaitProblem",
    "OptimizerOptions",
    "TorqueProfile",
    "OptimalGait",
    "OptimizationError",
    "OptimizationInfeasibleError",
    "OptimizationNotConvergedError",
    "OptimumVerificationError",
    "solve_optimal_gait",
    "simulate_stride",
    "constant_torque_start",
]

#: Torque interpolations over stance.
PROFILES = ("piecewise-constant", "piecewise-linear")
#: Objectives: positive torque work, int tau^2 dt, absolute torque work, per stride.
OBJECTIVES = ("positive-work", "torque-squared", "absolute-work")
#: Transcriptions of the optimal control problem.
TRANSCRIPTIONS = ("multiple-shooting",)
_PARALLEL = ("serial", "thread")
_TORQUE_SCALE = 100.0  # N m per NLP torque unit
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed", "Error_In_Step_Computation")


class OptimizationError(GaitNotFoundError):
    """No verified optimal gait. ``status`` is IPOPT's return status (or ``"verification"``)."""

    def __init__(self, message, *, status="", iterations=None, **kwargs):
        self.status = status
        self.iterations = iterations
        super().__init__(message, **kwargs)


class OptimizationInfeasibleError(OptimizationError):
    """IPOPT found no point satisfying the constraints (e.g. torque bounds too tight for the speed)."""


class OptimizationNotConvergedError(OptimizationError, NonConvergenceError):
    """IPOPT stopped without converging (iteration limit, NaN, ...)."""


class OptimumVerificationError(OptimizationError, InvalidGaitError):
    """IPOPT reported an optimum but its independent re-simulation is not a valid periodic gait."""


def _check_choice(name, value, choices):
    if value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return value


def _check_int(name, value, low, high):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (low <= value <= high):
        raise ParameterError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


@dataclass(frozen=True)
class OptimalGaitProblem:
    """The optimal control problem of one periodic gait (the statement, not its transcription).

    Parameters
    ----------
    params : Parameters
        Model parameters (SI units).
    speed : float
        Target average forward speed (m/s), step length / stride time.
    intervals : int
        Number N of equal stance intervals of the torque profile, 2-400.
    profile : {"piecewise-constant", "piecewise-linear"}
        Interpolation of the torque on the intervals (linear: continuous, N + 1 node values).
    objective : {"positive-work", "torque-squared", "absolute-work"}
        Minimised per stride: int max(tau theta', 0) dt (J), int tau^2 dt (N^2 m^2 s)
        or int |tau theta'| dt (J).
    torque_bound : float
        |tau| <= torque_bound (N m), > 0. Default 1000 N m (about 5 times the
        constant torque of the nominal gait).
    stance_time_bounds : tuple of float
        (lowest, highest) stance time (s), 0 < lowest < highest.
    min_flight_time : float
        Least flight time (s), >= 0. Default 0: the constraints as stated (a
        periodic stance + ballistic flight); the positive-work optimum then
        tends to give up the flight phase (flight time at this bound). A
        positive value keeps a running gait with an aerial phase.

    Raises
    ------
    ParameterError
        A value outside its range; the message names it.
    """

    params: Parameters = Parameters()
    speed: float = 3.0
    intervals: int = 40
    profile: str = "piecewise-constant"
    objective: str = "positive-work"
    torque_bound: float = 1000.0
    stance_time_bounds: tuple = (0.02, 2.0)
    min_flight_time: float = 0.0

    def __post_init__(self):
        if not isinstance(self.params, Parameters):
            raise ParameterError(f"params must be a hipslip_casadi.Parameters, got {type(self.params).__name__}")
        object.__setattr__(self, "speed", check_speed(self.speed))
        object.__setattr__(self, "intervals", _check_int("intervals", self.intervals, 2, 400))
        _check_choice("profile", self.profile, PROFILES)
        _check_choice("objective", self.objective, OBJECTIVES)
        object.__setattr__(self, "torque_bound",
                           _check_real("torque_bound", self.torque_bound, "N m", low=0.0, high=1e5))
        try:
            lo, hi = self.stance_time_bounds
        except (TypeError, ValueError):
            raise ParameterError(
                f"stance_time_bounds must be a pair (lowest, highest) in s, got {self.stance_time_bounds!r}"
            ) from None
        lo = _check_real("stance_time_bounds[0]", lo, "s", low=0.0, high=100.0)
        hi = _check_real("stance_time_bounds[1]", hi, "s", low=lo, high=100.0)
        object.__setattr__(self, "stance_time_bounds", (lo, hi))
        object.__setattr__(self, "min_flight_time", _check_real(
            "min_flight_time", self.min_flight_time, "s", low=0.0, high=10.0, low_open=False))

    @property
    def nodes(self):
        """Number of torque values: N (piecewise constant) or N + 1 (piecewise linear)."""
        return self.intervals + (1 if self.profile == "piecewise-linear" else 0)

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        from dataclasses import replace

        return replace(self, **changes)

    def to_dict(self):
        return {
            "parameters": self.params.to_dict(), "speed": self.speed, "intervals": self.intervals,
            "profile": self.profile, "objective": self.objective, "torque_bound": self.torque_bound,
            "stance_time_bounds": list(self.stance_time_bounds), "min_flight_time": self.min_flight_time,
        }


@dataclass(frozen=True)
class OptimizerOptions:
    """How the optimal control problem is transcribed, solved and verified.

    Parameters
    ----------
    tolerance : float
        IPOPT ``tol`` (scaled NLP error). Default 1e-9.
    constraint_tolerance : float
        IPOPT ``constr_viol_tol`` on the constraints (m, m/s, body weights). Default 1e-10.
    max_iter : int
        IPOPT iteration limit.
    check_points : int
        Interior points per interval, besides the nodes, where F_y >= 0 and theta' >= 0 are imposed (0-10).
    integrator : IntegratorSettings
        CVODES settings of the shooting intervals (default 1e-10, Adams).
    verify_tolerance : float
        Re-simulated periodicity and speed errors (m/s) and liftoff force (body weights) allowed. Default 1e-7.
    verify_reltol : float
        Tolerance of the independent re-simulation (BDF, error-controlled quadratures). Default 1e-12.
    verify_points : int
        Least number of fine-grid points over stance for the re-simulation checks.
    parallel : {"serial", "thread"}
        Evaluation of the N interval integrations (``"thread"`` uses 2 threads).
    constant_torque_options : SolverOptions
        Options of the constant-torque gait that starts the optimisation.
    """

    tolerance: float = 1e-9
    constraint_tolerance: float = 1e-10
    max_iter: int = 300
    check_points: int = 2
    integrator: IntegratorSettings = IntegratorSettings()
    verify_tolerance: float = 1e-7
    verify_reltol: float = 1e-12
    verify_points: int = 400
    parallel: str = "serial"
    constant_torque_options: SolverOptions = SolverOptions()

    def __post_init__(self):
        for name in ("tolerance", "constraint_tolerance", "verify_tolerance", "verify_reltol"):
            _check_real(name, getattr(self, name), "", low=0.0, high=1.0)
        _check_int("max_iter", self.max_iter, 1, 100000)
        _check_int("check_points", self.check_points, 0, 10)
        _check_int("verify_points", self.verify_points, 10, 100000)
        _check_choice("parallel", self.parallel, _PARALLEL)
        if not isinstance(self.integrator, IntegratorSettings):
            raise ParameterError("integrator must be an IntegratorSettings")
        if not isinstance(self.constant_torque_options, SolverOptions):
            raise ParameterError("constant_torque_options must be a SolverOptions")


@dataclass(frozen=True)
class TorqueProfile:
    """Hip torque over stance.

    Attributes
    ----------
    time : tuple of float
        The N + 1 interval boundaries from touchdown (s), 0 to the stance time.
    torque : tuple of float
        N values (piecewise constant) or N + 1 node values (piecewise linear), N m.
    interpolation : {"piecewise-constant", "piecewise-linear"}
    """

    time: tuple
    torque: tuple
    interpolation: str

    def __post_init__(self):
        _check_choice("interpolation", self.interpolation, PROFILES)
        n = len(self.time) - 1
        want = n + (1 if self.interpolation == "piecewise-linear" else 0)
        if n < 1 or len(self.torque) != want:
            raise ParameterError(
                f"a {self.interpolation} profile on {n} intervals needs {want} torque values, got {len(self.torque)}"
            )

    @property
    def intervals(self):
        return len(self.time) - 1

    @property
    def stance_time(self):
        return self.time[-1]

    def interval_values(self):
        """(start, end) torque of every interval (N m), arrays of length N."""
        tau = np.asarray(self.torque, float)
        if self.interpolation == "piecewise-linear":
            return tau[:-1], tau[1:]
        return tau, tau

    def __call__(self, t):
        """Torque (N m) at times ``t`` (s) from touchdown; at a jump, the value after it."""
        t = np.asarray(t, float)
        tt = np.asarray(self.time, float)
        i = np.clip(np.searchsorted(tt, t, side="right") - 1, 0, self.intervals - 1)
        a, b = self.interval_values()
        s = (t - tt[i]) / (tt[i + 1] - tt[i])
        return a[i] + (b[i] - a[i]) * s

    def to_dict(self):
        return {"time": list(self.time), "torque": list(self.torque), "interpolation": self.interpolation}


@dataclass(frozen=True)
class OptimalGait:
    """A verified optimal periodic gait (SI units).

    Attributes
    ----------
    problem : OptimalGaitProblem
    transcription : str
    torque_profile : TorqueProfile
    touchdown_velocity : tuple of float
        (vx, vy) at touchdown (m/s).
    stance_time, flight_time, stride_time : float
        s (re-simulated flight).
    step_length : float
        m.
    liftoff_state : tuple of float
        (x - x_f, y, vx, vy) at liftoff, re-simulated (m, m/s).
    positive_work : float
        Re-simulated int max(tau theta', 0) dt over stance (J per stride).
    nlp_positive_work : float or None
        The NLP's int p+ dt (J; None for the torque-squared objective, which has no slacks).
    negative_work, net_work, absolute_work : float
        Re-simulated int min(P, 0), int P and int |P| dt of the torque power P = tau theta' (J).
    torque_squared : float
        int tau^2 dt over stance (N^2 m^2 s).
    damper_dissipation, spring_energy_at_liftoff : float
        J, re-simulated.
    objective_value : float
        The NLP's optimal objective (J, or N^2 m^2 s for torque-squared).
    constant_torque_positive_work : float or None
        Positive work of the constant-torque gait the optimisation started from (J), if it started from one.
    constant_torque : float or None
        Its torque (N m).
    peak_vertical_force, min_vertical_force : float
        Largest F_y and smallest interior F_y (N) on the re-simulation grid.
    min_leg_angular_velocity : float
        Smallest theta' on the re-simulation grid (rad/s), > 0.
    periodicity_error, speed_error : float
        Max |next touchdown velocity - touchdown velocity| and |step / stride time - speed| (m/s), re-simulated.
    liftoff_force_error : float
        |F_y| at the end of stance, re-simulated (body weights).
    status : str
        IPOPT's return status.
    iterations : int
        IPOPT iterations.
    ipopt_time : float
        IPOPT wall time (s).
    solve_time : float
        Wall time of warm start, NLP solve and verification (s).
    """

    problem: OptimalGaitProblem
    transcription: str
    torque_profile: TorqueProfile
    touchdown_velocity: tuple
    stance_time: float
    flight_time: float
    stride_time: float
    step_length: float
    liftoff_state: tuple
    positive_work: float
    nlp_positive_work: object
    negative_work: float
    net_work: float
    absolute_work: float
    torque_squared: float
    damper_dissipation: float
    spring_energy_at_liftoff: float
    objective_value: float
    constant_torque_positive_work: object
    constant_torque: object
    peak_vertical_force: float
    min_vertical_force: float
    min_leg_angular_velocity: float
    periodicity_error: float
    speed_error: float
    liftoff_force_error: float
    status: str
    iterations: int
    ipopt_time: float = field(compare=False)
    solve_time: float = field(compare=False)
    _start: tuple = field(default=(), repr=False, compare=False)

    @property
    def parameters(self):
        return self.problem.params

    @property
    def speed(self):
        return self.problem.speed

    @property
    def work_saving(self):
        """1 - positive work / constant-torque positive work (fraction), or None."""
        if self.constant_torque_positive_work is None:
            return None
        return 1.0 - self.positive_work / self.constant_torque_positive_work

    def to_dict(self):
        """JSON-able dict: the issue's fields first, then the rest."""
        d = {
            "positive_work": self.positive_work,
            "stance_time": self.stance_time,
            "flight_time": self.flight_time,
            "touchdown_velocity": list(self.touchdown_velocity),
            "torque_profile": self.torque_profile.to_dict(),
            "problem": self.problem.to_dict(),
            "transcription": self.transcription,
            "stride_time": self.stride_time,
            "step_length": self.step_length,
            "liftoff_state": list(self.liftoff_state),
            "nlp_positive_work": self.nlp_positive_work,
            "negative_work": self.negative_work,
            "net_work": self.net_work,
            "absolute_work": self.absolute_work,
            "torque_squared": self.torque_squared,
            "damper_dissipation": self.damper_dissipation,
            "spring_energy_at_liftoff": self.spring_energy_at_liftoff,
            "objective_value": self.objective_value,
            "constant_torque": self.constant_torque,
            "constant_torque_positive_work": self.constant_torque_positive_work,
            "peak_vertical_force": self.peak_vertical_force,
            "min_vertical_force": self.min_vertical_force,
            "min_leg_angular_velocity": self.min_leg_angular_velocity,
            "status": self.status,
            "iterations": self.iterations,
            "ipopt_time": self.ipopt_time,
            "solve_time": self.solve_time,
            "verification": {
                "periodicity_error": self.periodicity_error,
                "speed_error": self.speed_error,
                "liftoff_force_error": self.liftoff_force_error,
                "min_vertical_force": self.min_vertical_force,
                "min_leg_angular_velocity": self.min_leg_angular_velocity,
                "positive_work_resimulated": self.positive_work,
                "positive_work_nlp": self.nlp_positive_work,
            },
        }
        return d


# ---------------------------------------------------------------------------------------------
# CasADi functions (built once, cached)


def _torque_at(a, b, s):
    return a + (b - a) * s


@functools.lru_cache(maxsize=None)
def _point_function(damping_model):
    """(z[4], tau, p[6]) -> (F_y, thetadot, ...) at one stance point."""
    z = ca.SX.sym("z", 4)
    tau = ca.SX.sym("tau")
    p = ca.SX.sym("p", 6)
    q = stance_quantities(z, tau, [p[i] for i in range(6)], damping_model)
    return ca.Function("opt_point", [z, tau, p], [q["F_y"], q["thetadot"]], ["z", "tau", "p"], ["F_y", "thetadot"])


@functools.lru_cache(maxsize=None)
def _flight_function():
    """Closed-form flight of :func:`flight_to_touchdown`: (z_liftoff[4], g, y_td) -> (t_f, vx, vy, dx)."""
    z = ca.SX.sym("z", 4)
    g = ca.SX.sym("g")
    ytd = ca.SX.sym("ytd")
    fl = flight_to_touchdown(z, g, ytd)
    return ca.Function("opt_flight", [z, g, ytd], [fl["flight_time"], fl["vx"], fl["vy"], fl["dx"]])


@functools.lru_cache(maxsize=None)
def _interval_integrator(damping_model, check_points, with_quad, settings):
    """CVODES over one interval in scaled time s in [0, 1].

    p = (a+, b+, a-, b-, h, m, g, k, c, l0, beta): tau(s) = (a+ + (b+ - a+) s) - (a- + (b- - a-) s) N m,
    interval length h (s). Output grid s = j / (check_points + 1), j = 1..check_points + 1.
    Quadratures (if with_quad): int tau+ theta' dt, int tau- theta' dt (J).
    """
    z = ca.SX.sym("z", 4)
    s = ca.SX.sym("s")
    q = ca.SX.sym("q", 5)
    p = ca.SX.sym("p", 6)
    tp, tm = _torque_at(q[0], q[1], s), _torque_at(q[2], q[3], s)
    h = q[4]
    pl = [p[i] for i in range(6)]
    rhs, _ = stance_ode(z, tp - tm, pl, damping_model)
    dae = {"x": z, "t": s, "p": ca.vertcat(q, p), "ode": h * rhs}
    if with_quad:
        thd = stance_quantities(z, tp - tm, pl, damping_model)["thetadot"]
        dae["quad"] = h * ca.vertcat(tp * thd, tm * thd)
    grid = [j / (check_points + 1) for j in range(1, check_points + 2)]
    return ca.integrator("opt_interval", "cvodes", dae, 0.0, grid, settings.options())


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


class _Transcription:
    """The multiple-shooting NLP of one (damping model, N, profile, objective, options) and its IPOPT solver."""

    def __init__(self, damping_model, N, profile, objective, options):
        self.N = N
        self.linear = profile == "piecewise-linear"
        self.nodes = N + 1 if self.linear else N
        self.work = objective in ("positive-work", "absolute-work")
        self.peak = objective == "peak-torque"  # internal: the smallest torque bound of a gait
        self.nu = 2 if self.work else 1
        self.objective = objective
        M = options.check_points
        # piecewise-constant torque: int tau+ theta' dt = tau+ (theta_end - theta_start) exactly, no quadrature
        F = _interval_integrator(damping_model, M, self.work and self.linear, options.integrator)
        pt = _point_function(damping_model)
        # ---- variables: [vx, vy, T_s, t_f, U (nu x nodes), Z (4 x N), W (N, work objectives)]
        self.i_U = 4
        self.i_Z = self.i_U + self.nu * self.nodes
        self.i_W = self.i_Z + 4 * N
        self.nv = self.i_W + (N if self.work else 0) + (1 if self.peak else 0)
        V = ca.MX.sym("V", self.nv)
        P = ca.MX.sym("P", 7)
        pp, speed = P[:6], P[6]
        m, g, l0, beta = pp[0], pp[1], pp[4], pp[5]
        mg = m * g
        vx, vy, Ts, tf = V[0], V[1], V[2], V[3]
        U = ca.reshape(V[self.i_U:self.i_Z], self.nu, self.nodes) * _TORQUE_SCALE
        Z = ca.reshape(V[self.i_Z:self.i_Z + 4 * N], 4, N)
        z0 = ca.vertcat(-l0 * ca.cos(beta), l0 * ca.sin(beta), vx, vy)
        Zs = ca.horzcat(z0, Z[:, :N - 1])  # interval start states
        A, B = (U[:, :N], U[:, 1:]) if self.linear else (U, U)
        if self.work:
            ap, bp, am, bm = A[0, :], B[0, :], A[1, :], B[1, :]
        else:
            ap, bp = A[0, :], B[0, :]
            am = bm = ca.MX.zeros(1, N)
        h = Ts / N
        Q = ca.vertcat(ap, bp, am, bm, ca.repmat(h, 1, N), ca.repmat(pp, 1, N))
        Fm = F.map(N, "serial") if options.parallel == "serial" else F.map(N, "thread", 2)
        sol = Fm(x0=Zs, p=Q)
        xf = sol["xf"]  # 4 x N (M + 1)
        ends = xf[:, M::M + 1]
        # ---- path points: interval starts (s = 0) and the output grid (s = j/(M+1)), not the liftoff point
        grid = np.array([j / (M + 1) for j in range(1, M + 2)])
        states, taus = [], []
        for i in range(N):
            states.append(Zs[:, i])
            taus.append(ap[i] - am[i])
            for j, sj in enumerate(grid):
                if i == N - 1 and j == M:
                    continue
                states.append(xf[:, i * (M + 1) + j])
                taus.append(_torque_at(ap[i], bp[i], sj) - _torque_at(am[i], bm[i], sj))
        npts = len(states)
        Fy, thd = pt.map(npts)(ca.horzcat(*states), ca.horzcat(*taus), ca.repmat(pp, 1, npts))
        zl = Z[:, N - 1]
        tau_end = bp[N - 1] - bm[N - 1]
        Fy_lo, _ = pt(zl, tau_end, pp)
        ytd = l0 * ca.sin(beta)
        vy_next = zl[3] - g * tf
        step = zl[0] - z0[0] + zl[2] * tf
        blocks = [
            ("continuity", ca.vec(ends - Z), 0.0, 0.0),
        ]
        if self.work:
            if self.linear:
                qf = sol["qf"][:, M::M + 1]  # 2 x N: int p+ dt, int p- dt per interval (J)
            else:
                sweep = ca.atan2(ends[1, :], -ends[0, :]) - ca.atan2(Zs[1, :], -Zs[0, :])  # theta_end - theta_start
                qf = ca.vertcat(ap * sweep, am * sweep)
            integrand = qf[0, :] if objective == "positive-work" else qf[0, :] + qf[1, :]
            W = V[self.i_W:]
            blocks.append(("objective", ca.vec(integrand) / (mg * l0) - W, 0.0, 0.0))
            f = ca.sum1(W)
            positive = ca.sum2(qf[0, :])
        elif self.peak:
            bnd = V[self.nv - 1]
            tn = U[0, :] / _TORQUE_SCALE
            blocks.append(("peak torque", ca.vertcat(ca.vec(bnd - tn), ca.vec(bnd + tn)), 0.0, np.inf))
            f = bnd
            positive = ca.DM(np.nan)
        else:
            f = h * ca.sum2(ap**2 + ap * bp + bp**2) / 3.0 / (mg**2 * l0**2 * ca.sqrt(l0 / g))
            positive = ca.DM(np.nan)
        blocks += [
            ("periodicity", ca.vertcat(zl[2] - vx, vy_next - vy), 0.0, 0.0),
            ("speed", step / (Ts + tf) - speed, 0.0, 0.0),
            ("liftoff", Fy_lo / mg, 0.0, 0.0),
            ("touchdown height", (zl[1] + zl[3] * tf - 0.5 * g * tf**2 - ytd) / l0, 0.0, 0.0),
            ("vertical force", ca.vec(Fy) / mg, 0.0, np.inf),
            ("leg angular velocity", ca.vec(thd), 0.0, np.inf),
            ("liftoff height", (zl[1] - ytd) / l0, 0.0, np.inf),
        ]
        gs, lbg, ubg, self.slices = [], [], [], {}
        k = 0
        for name, expr, lo, hi in blocks:
            n = expr.numel()
            gs.append(ca.vec(expr))
            lbg += [lo] * n
            ubg += [hi] * n
            self.slices[name] = slice(k, k + n)
            k += n
        gexpr = ca.vertcat(*gs)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.constraints = ca.Function("opt_constraints", [V, P], [gexpr, f], ["V", "P"], ["g", "f"])
        self.integrands = ca.Function("opt_integrands", [V, P], [V[self.i_W:] if not self.work else
                                                                 ca.vec(integrand) / (mg * l0)])
        self.positive = ca.Function("opt_positive", [V, P], [positive])
        ipopt = {
            "print_level": 0, "sb": "yes", "tol": options.tolerance, "constr_viol_tol": options.constraint_tolerance,
            "max_iter": options.max_iter, "mu_strategy": "adaptive", "acceptable_iter": 0,
        }
        self.solver = ca.nlpsol(
            "optimal_gait", "ipopt", {"x": V, "p": P, "f": f, "g": gexpr},
            {"ipopt": ipopt, "print_time": False, "error_on_fail": False},
        )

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
        V = np.asarray(V, float).ravel()
        U = V[self.i_U:self.i_Z].reshape(self.nodes, self.nu).T * _TORQUE_SCALE
        torque = U[0] - U[1] if self.work else U[0]
        Z = V[self.i_Z:self.i_Z + 4 * self.N].reshape(self.N, 4).T
        return {"vx": V[0], "vy": V[1], "Ts": V[2], "tf": V[3], "torque": torque, "Z": Z, "U": U}


@functools.lru_cache(maxsize=None)
def _get_transcription(damping_model, N, profile, objective, options):
    return _Transcription(damping_model, N, profile, objective, options)


def _nlp_parameters(problem):
    return np.r_[problem.params.vector(), problem.speed]


# ---------------------------------------------------------------------------------------------
# independent re-simulation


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
    k, l0 = params.stiffness, params.leg_length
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


# ---------------------------------------------------------------------------------------------
# solve


def constant_torque_start(problem, gait=None, options=None):
    """The constant-torque gait of ``problem`` (solved if not given) and its positive work.

    Returns (GaitResult, dict of the NLP start: vx, vy, Ts, tf, torque, Z).
    """
    options = OptimizerOptions() if options is None else options
    if gait is None:
        gait = solve_gait(problem.params, problem.speed, options=options.constant_torque_options)
    sm = get_stride_map(problem.params.damping_model, options.constant_torque_options.integrator)
    with captured_stderr():
        traj = sm.stance_trajectory(gait.unknowns(), problem.params.vector(), problem.intervals)
    start = {
        "vx": gait.touchdown_velocity[0], "vy": gait.touchdown_velocity[1], "Ts": gait.stance_time,
        "tf": gait.flight_time, "torque": np.full(problem.nodes, gait.torque), "Z": traj["z"][:, 1:],
    }
    return gait, start


def solve_optimal_gait(problem, *, warm_start=None, transcription="multiple-shooting", options=None):
    """Solve and verify the optimal periodic gait of an :class:`OptimalGaitProblem`.

    Parameters
    ----------
    problem : OptimalGaitProblem
    warm_start : None, GaitResult or OptimalGait
        None: start from the constant-torque gait of the problem's parameters
        (:func:`solve_gait`, continued from the reference gait); a
        :class:`GaitResult`: that constant-torque gait (it must have the
        problem's parameters and speed); an :class:`OptimalGait` with the same
        intervals and profile: its optimum (e.g. a neighbouring case).
    transcription : {"multiple-shooting"}
    options : OptimizerOptions, optional

    Returns
    -------
    OptimalGait
        Verified by an independent re-simulation.

    Raises
    ------
    ParameterError
        Invalid input.
    OptimizationInfeasibleError
        IPOPT found the constraints infeasible (for example a torque bound too
        small to reach the speed); the message has IPOPT's status.
    OptimizationNotConvergedError
        IPOPT stopped without converging.
    OptimumVerificationError
        The re-simulated optimum is not a valid periodic gait at the tolerance.
    GaitNotFoundError
        The constant-torque start gait was not found.
    """
    t_start = time.perf_counter()
    if not isinstance(problem, OptimalGaitProblem):
        raise ParameterError(f"problem must be an OptimalGaitProblem, got {type(problem).__name__}")
    _check_choice("transcription", transcription, TRANSCRIPTIONS)
    options = OptimizerOptions() if options is None else options
    if not isinstance(options, OptimizerOptions):
        raise ParameterError(f"options must be an OptimizerOptions, got {type(options).__name__}")
    params = problem.params
    tr = _get_transcription(params.damping_model, problem.intervals, problem.profile, problem.objective, options)
    P = _nlp_parameters(problem)
    const_gait = None
    if warm_start is None or isinstance(warm_start, GaitResult):
        if isinstance(warm_start, GaitResult) and (warm_start.parameters != params or
                                                   warm_start.speed != problem.speed):
            raise ParameterError("warm_start GaitResult must have the problem's parameters and speed")
        const_gait, start = constant_torque_start(problem, warm_start, options)
    elif isinstance(warm_start, OptimalGait):
        wp = warm_start.problem
        if wp.intervals != problem.intervals or wp.profile != problem.profile:
            raise ParameterError(
                f"warm_start OptimalGait has {wp.intervals} {wp.profile} intervals, the problem "
                f"{problem.intervals} {problem.profile}; start from a constant-torque gait instead"
            )
        start = dict(warm_start._start)
    else:
        raise ParameterError(
            f"warm_start must be None, a GaitResult or an OptimalGait, got {type(warm_start).__name__}"
        )
    what = (f"{problem.objective}, {problem.intervals} {problem.profile} intervals, "
            f"|tau| <= {problem.torque_bound:g} N m, {problem.speed:g} m/s")
    t_ipopt, pre_iters = 0.0, 0
    if np.abs(start["torque"]).max() > problem.torque_bound:
        # The start violates the torque bound: first find the smallest bound any gait of this
        # discretisation needs (min max|tau|, started from the feasible constant-torque gait).
        # Above the requested bound, the request is infeasible; otherwise that gait is a feasible start.
        trp = _get_transcription(params.damping_model, problem.intervals, problem.profile, "peak-torque", options)
        Vp, status, iters, dt = _run_ipopt(trp, problem, start, P, f"smallest torque bound for {what}")
        t_ipopt += dt
        pre_iters = iters
        need = float(Vp[-1]) * _TORQUE_SCALE
        if need > problem.torque_bound * (1.0 + 1e-6):
            raise OptimizationInfeasibleError(
                f"no periodic gait within |tau| <= {problem.torque_bound:g} N m at {problem.speed:g} m/s "
                f"({problem.intervals} {problem.profile} intervals): the smallest torque bound that reaches it is "
                f"{need:.4g} N m (IPOPT {status}, {iters} iterations, minimising the peak torque)",
                status="Infeasible_Problem_Detected", iterations=iters,
            )
        xp = trp.unpack(Vp)
        start = {k: xp[k] for k in ("vx", "vy", "Ts", "tf", "torque", "Z")}
        start["torque"] = np.clip(start["torque"], -problem.torque_bound, problem.torque_bound)
    V, status, iters, dt = _run_ipopt(tr, problem, start, P, what)
    t_ipopt += dt
    iters += pre_iters
    sol_f = float(tr.constraints(V, P)[1])
    x = tr.unpack(V)
    N = problem.intervals
    profile = TorqueProfile(
        time=tuple(float(v) for v in np.linspace(0.0, x["Ts"], N + 1)),
        torque=tuple(float(v) for v in x["torque"]),
        interpolation=problem.profile,
    )
    scale = params.mass * params.gravity * params.leg_length
    f_val = sol_f
    if tr.work:
        objective_value = f_val * scale
        with captured_stderr():
            nlp_pos = float(tr.positive(V, P))
    else:
        objective_value = f_val * scale**2 * math.sqrt(params.leg_length / params.gravity)
        nlp_pos = None
    start_next = {"vx": x["vx"], "vy": x["vy"], "Ts": x["Ts"], "tf": x["tf"], "torque": x["torque"], "Z": x["Z"]}
    sim = _verify(problem, profile, (x["vx"], x["vy"]), nlp_pos, options, status, iters)
    return OptimalGait(
        problem=problem,
        transcription=transcription,
        torque_profile=profile,
        touchdown_velocity=(float(x["vx"]), float(x["vy"])),
        stance_time=float(x["Ts"]),
        flight_time=sim["flight_time"],
        stride_time=sim["stride_time"],
        step_length=sim["step_length"],
        liftoff_state=tuple(float(v) for v in sim["liftoff_state"]),
        positive_work=sim["positive_work"],
        nlp_positive_work=nlp_pos,
        negative_work=sim["negative_work"],
        net_work=sim["net_work"],
        absolute_work=sim["absolute_work"],
        torque_squared=sim["torque_squared"],
        damper_dissipation=sim["damper_dissipation"],
        spring_energy_at_liftoff=sim["spring_energy_at_liftoff"],
        objective_value=objective_value,
        constant_torque_positive_work=None if const_gait is None else const_gait.positive_work,
        constant_torque=None if const_gait is None else const_gait.torque,
        peak_vertical_force=sim["peak_vertical_force"],
        min_vertical_force=sim["min_vertical_force"],
        min_leg_angular_velocity=sim["min_leg_angular_velocity"],
        periodicity_error=sim["periodicity_error"],
        speed_error=sim["speed_error"],
        liftoff_force_error=sim["liftoff_force_error"],
        status=status,
        iterations=iters,
        ipopt_time=t_ipopt,
        solve_time=time.perf_counter() - t_start,
        _start=tuple(start_next.items()),
    )


def _run_ipopt(tr, problem, start, P, what):
    """One IPOPT solve of a transcription from a start dict; returns (V, status, iterations, wall time)."""
    lbx, ubx = tr.bounds(problem)
    with captured_stderr():
        V0 = np.clip(tr.pack(start["vx"], start["vy"], start["Ts"], start["tf"], start["torque"], start["Z"], P),
                     lbx, ubx)
        t0 = time.perf_counter()
        sol = tr.solver(x0=V0, p=P, lbx=lbx, ubx=ubx, lbg=tr.lbg, ubg=tr.ubg)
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


def _verify(problem, profile, v_td, nlp_pos, options, status, iters):
    """Re-simulate the optimum and check it; returns the re-simulation dict with the check figures."""
    params = problem.params
    tol = options.verify_tolerance

    def fail(msg):
        raise OptimumVerificationError(
            f"IPOPT reported {status} after {iters} iterations but the re-simulated stride {msg}",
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
