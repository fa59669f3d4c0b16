"""The statement of the optimal hip-torque gait problem, its options and its result.

Nothing here knows how the problem is transcribed or solved
(:mod:`.multiple_shooting`) or checked (:mod:`~hipslip_casadi.optimal_control.verification`).

Problem
-------
Over stance the hip torque tau(t) is piecewise constant or piecewise linear
(continuous) on ``N`` intervals of equal length ``T_s / N``; the stance time
``T_s`` is free, and so is the touchdown velocity (vx, vy). Flight is
ballistic. Constraints:

* periodic gait: the next touchdown velocity equals (vx, vy);
* average speed: step length / stride time = target (m/s);
* liftoff at the end of stance by eq (11): F_y(T_s) = 0;
* the foot cannot pull and stance ends at the first zero of eq (11): F_y >= a
  margin (``vertical_force_margin`` body weights, default 1e-3; 0 at touchdown,
  falling linearly to 0 over the last interval) at every shooting node (both
  sides of a torque jump) and at ``check_points`` interior points per interval
  (CVODES output grid); between those points the re-simulation locates the first
  zero of F_y (:mod:`~hipslip_casadi.optimal_control.verification`);
* the leg sweeps forward, theta' >= 0 at the same points (this makes the
  slack formulation of the work objectives exact, see :mod:`.multiple_shooting`);
* the liftoff height is at least the touchdown height l0 sin(beta) (the swing
  leg at the landing angle clears the ground), flight time >= ``min_flight_time``
  (default 0), vy <= 0;
* |tau| <= torque bound, stance time within its bounds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..backends.cvodes import SolverOptions
from ..exceptions import ParameterError
from ..gait import GaitOptions, IntegratorSettings
from ..model import GaitModel, check_model, default_model, stored_model
from ..schema import VERIFIED, parameters_record
from ..parameters import Parameters, check_speed
from ..validation import check_choice, check_int, check_real

#: A flight shorter than this (s) is no flight phase: the optimum is a grounded gait, the body leaves the ground
#: only to land again at once (the positive-work optimum of the default problem is one; ask for a flight with
#: ``min_flight_time``).
NO_FLIGHT_TIME = 1e-6

#: Torque interpolations over stance.
PROFILES = ("piecewise-constant", "piecewise-linear")
#: Objectives: positive torque work, int tau^2 dt, absolute torque work, per stride.
OBJECTIVES = ("positive-work", "torque-squared", "absolute-work")
#: Transcriptions of the optimal control problem.
TRANSCRIPTIONS = ("multiple-shooting",)
_PARALLEL = ("serial", "thread")
#: How the NLP integrates the stance: fixed-step RK6 in CasADi SX (exact Hessians, default) or CVODES.
STANCES = ("rk6", "cvodes")
#: Valid range of :attr:`OptimalGaitProblem.vertical_force_margin` (body weights, both ends included).
VERTICAL_FORCE_MARGIN_RANGE = (0.0, 0.1)












def _finite_or_none(v):
    """``v``, or None (JSON null) if it is NaN."""
    return None if v != v else v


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
    vertical_force_margin : float
        F_y >= this many body weights m g at the check points inside stance, in
        :data:`VERTICAL_FORCE_MARGIN_RANGE`. Default 1e-3. At touchdown F_y >= 0; over the last
        interval the margin falls linearly to 0 at the liftoff (where F_y = 0), so a liftoff crossing
        zero at a finite rate stays feasible on any mesh. With 0 the optimum may let the force touch
        zero inside stance (and dip below between check points), which under eq (11) is a liftoff: the
        re-simulation, which ends stance at the first zero of F_y, rejects such an optimum
        (:class:`OptimumLiftoffError`).
    model : GaitModel
        The gait model; default the paper's (:func:`hipslip_casadi.model.default_model`). ``params`` is
        validated for it.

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
    vertical_force_margin: float = 1e-3
    model: GaitModel = dataclasses.field(default_factory=default_model)

    def __post_init__(self):
        if not isinstance(self.params, Parameters):
            raise ParameterError(f"params must be a hipslip_casadi.Parameters, got {type(self.params).__name__}")
        object.__setattr__(self, "model", check_model(self.model))
        self.model.check(self.params)
        object.__setattr__(self, "speed", check_speed(self.speed))
        object.__setattr__(self, "intervals", check_int("intervals", self.intervals, 2, 400))
        check_choice("profile", self.profile, PROFILES)
        check_choice("objective", self.objective, OBJECTIVES)
        object.__setattr__(self, "torque_bound",
                           check_real("torque_bound", self.torque_bound, "N m", low=0.0, high=1e5))
        try:
            lo, hi = self.stance_time_bounds
        except (TypeError, ValueError):
            raise ParameterError(
                f"stance_time_bounds must be a pair (lowest, highest) in s, got {self.stance_time_bounds!r}"
            ) from None
        lo = check_real("stance_time_bounds[0]", lo, "s", low=0.0, high=100.0)
        hi = check_real("stance_time_bounds[1]", hi, "s", low=lo, high=100.0)
        object.__setattr__(self, "stance_time_bounds", (lo, hi))
        object.__setattr__(self, "min_flight_time", check_real(
            "min_flight_time", self.min_flight_time, "s", low=0.0, high=10.0, low_open=False))
        lo, hi = VERTICAL_FORCE_MARGIN_RANGE
        object.__setattr__(self, "vertical_force_margin", check_real(
            "vertical_force_margin", self.vertical_force_margin, "body weights", low=lo, high=hi,
            low_open=False, high_open=False))

    @property
    def nodes(self):
        """Number of torque values: N (piecewise constant) or N + 1 (piecewise linear)."""
        return self.intervals + (1 if self.profile == "piecewise-linear" else 0)

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self):
        return {
            "parameters": self.params.to_dict(), "speed": self.speed, "intervals": self.intervals,
            "profile": self.profile, "objective": self.objective, "torque_bound": self.torque_bound,
            "stance_time_bounds": list(self.stance_time_bounds), "min_flight_time": self.min_flight_time,
            "vertical_force_margin": self.vertical_force_margin,
            **({} if stored_model(self.model) is None else {"model": stored_model(self.model)}),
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
    stance : {"rk6", "cvodes"}
        How the NLP integrates the stance on its intervals: ``"rk6"`` (default) by fixed
        steps of Butcher's 6th-order Runge-Kutta method in CasADi SX (the compiled
        backend's method; at least ``stance_steps`` steps over the stance, and at least one
        per check-point cell), so the NLP is expanded to SX and IPOPT gets exact Hessians
        cheaply; ``"cvodes"``: CVODES with ``integrator`` (exact Hessians through
        second-order sensitivities, much slower). Either way the optimum is verified by the
        independent event-located CVODES re-simulation.
    stance_steps : int
        Least number of RK6 steps over the stance (``stance="rk6"``), in [20, 10000]. Default
        120: the discretisation error is then below 1e-10 m/s in periodicity (measured on the
        nominal N = 40 optimum against the CVODES NLP: ``benchmarks/bench_optimal.py``).
    integrator : IntegratorSettings
        CVODES settings of the shooting intervals with ``stance="cvodes"`` (default 1e-10, Adams).
    verify_tolerance : float
        Re-simulated periodicity and speed errors (m/s), liftoff force (body weights) and flight time
        below ``min_flight_time`` (s) allowed. Default 1e-7.
    verify_reltol : float
        Tolerance of the independent re-simulation (BDF, error-controlled quadratures). Default 1e-12.
    verify_points : int
        Least number of fine-grid points over stance for the re-simulation checks.
    parallel : {"serial", "thread"}
        Evaluation of the N interval integrations (``"thread"`` uses 2 threads).
    constant_torque_options : SolverOptions or FastOptions
        Options of the constant-torque gait that starts the optimisation; their backend
        (:func:`hipslip_casadi.backend_for`) solves it and gives its stance as the NLP's start.
    """

    tolerance: float = 1e-9
    constraint_tolerance: float = 1e-10
    max_iter: int = 300
    check_points: int = 2
    stance: str = "rk6"
    stance_steps: int = 120
    integrator: IntegratorSettings = IntegratorSettings()
    verify_tolerance: float = 1e-7
    verify_reltol: float = 1e-12
    verify_points: int = 400
    parallel: str = "serial"
    constant_torque_options: SolverOptions = SolverOptions()

    def __post_init__(self):
        for name in ("tolerance", "constraint_tolerance", "verify_tolerance", "verify_reltol"):
            check_real(name, getattr(self, name), "", low=0.0, high=1.0)
        check_int("max_iter", self.max_iter, 1, 100000)
        check_int("check_points", self.check_points, 0, 10)
        check_int("verify_points", self.verify_points, 10, 100000)
        check_choice("parallel", self.parallel, _PARALLEL)
        check_choice("stance", self.stance, STANCES)
        check_int("stance_steps", self.stance_steps, 20, 10000)
        if not isinstance(self.integrator, IntegratorSettings):
            raise ParameterError("integrator must be an IntegratorSettings")
        if not isinstance(self.constant_torque_options, GaitOptions):  # a backend's: backend_for picks it
            raise ParameterError("constant_torque_options must be a SolverOptions or FastOptions")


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
        check_choice("interpolation", self.interpolation, PROFILES)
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
    stance_time : float
        The optimum's stance time (s), the profile's end; the re-simulated liftoff, located at the first
        zero of eq (11), precedes it by ``liftoff_time_error``.
    flight_time, stride_time : float
        s, re-simulated from the located liftoff.
    step_length : float
        m.
    liftoff_state : tuple of float
        (x - x_f, y, vx, vy) at the located liftoff, re-simulated (m, m/s).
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
    peak_vertical_force : float
        Largest F_y on the re-simulation grid (N).
    min_vertical_force : float
        Smallest local minimum of F_y strictly inside stance (N; located between grid points or at a
        torque jump), NaN if F_y has none (it rises from touchdown, then falls to liftoff): how close
        the force comes to an early liftoff.
    min_leg_angular_velocity : float
        Smallest theta' on the re-simulation grid (rad/s), > 0.
    periodicity_error, speed_error : float
        Max |next touchdown velocity - touchdown velocity| and |step / stride time - speed| (m/s), re-simulated.
    liftoff_force_error : float
        |F_y| at the located liftoff, re-simulated (body weights).
    liftoff_time_error : float
        Stance time less the re-simulated liftoff time (s), 0 <= it <= ``verify_tolerance``.
    status : str
        IPOPT's return status.
    iterations : int
        IPOPT iterations.
    ipopt_time : float
        IPOPT wall time (s).
    solve_time : float
        Wall time of warm start, NLP solve and verification (s).
    nlp_start : tuple
        The NLP optimum as (name, value) pairs (the start dict of
        :func:`~hipslip_casadi.optimal_control.multiple_shooting.solve_multiple_shooting`), the warm start of a
        nearby problem; not compared, not shown. Default ``()``.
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
    liftoff_time_error: float
    status: str
    iterations: int
    ipopt_time: float = field(compare=False)
    solve_time: float = field(compare=False)
    nlp_start: tuple = field(default=(), repr=False, compare=False)

    @property
    def parameters(self):
        return self.problem.params

    @property
    def speed(self):
        return self.problem.speed

    @property
    def has_flight_phase(self) -> bool:
        """Whether the optimum has a flight phase: flight time >= :data:`NO_FLIGHT_TIME`. An optimum without one
        is a grounded gait (liftoff and touchdown at once), not a running gait with an aerial phase."""
        return self.flight_time >= NO_FLIGHT_TIME

    def note(self) -> str:
        """What a reader should know about this optimum beyond its numbers ("" when nothing): a missing flight
        phase, with the problem's ``min_flight_time`` that allowed it."""
        if self.has_flight_phase:
            return ""
        return (f"the optimum has no flight phase (flight time {self.flight_time:.2g} s < {NO_FLIGHT_TIME:g} s): a "
                f"grounded gait, allowed by min_flight_time = {self.problem.min_flight_time:g} s")

    @property
    def work_saving(self):
        """1 - positive work / constant-torque positive work (fraction), or None."""
        if self.constant_torque_positive_work is None:
            return None
        return 1.0 - self.positive_work / self.constant_torque_positive_work

    def to_dict(self):
        """A JSON-able dict, schema ``"optimum"`` of :mod:`hipslip_casadi.schema` (``hipslip optimize --json``)."""
        prof = self.torque_profile
        problem = {**self.problem.to_dict(), "parameters": parameters_record(self.problem.params, self.problem.model.damping_model)}
        vx, vy = self.touchdown_velocity
        return {
            "problem": problem,
            "transcription": self.transcription,
            "torque_profile": {"node_times": list(prof.time), "node_torques": list(prof.torque),
                               "interpolation": prof.interpolation},
            "positive_work": self.positive_work,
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
            "work_saving": self.work_saving,
            "touchdown_vx": vx,
            "touchdown_vy": vy,
            "touchdown_angle_deg": math.degrees(math.atan2(vy, vx)),
            "stance_time": self.stance_time,
            "flight_time": self.flight_time,
            "flight_phase": self.has_flight_phase,
            "stride_time": self.stride_time,
            "step_length": self.step_length,
            **dict(zip(("liftoff_x", "liftoff_y", "liftoff_vx", "liftoff_vy"), self.liftoff_state)),
            "peak_vertical_force": self.peak_vertical_force,
            "min_vertical_force": _finite_or_none(self.min_vertical_force),
            "min_leg_angular_velocity": self.min_leg_angular_velocity,
            "periodicity_error": self.periodicity_error,
            "speed_error": self.speed_error,
            "liftoff_force_error": self.liftoff_force_error,
            "liftoff_time_error": self.liftoff_time_error,
            "status": VERIFIED,  # an OptimalGait is re-simulated and verified before it is made
            "solver_status": self.status,  # IPOPT's own word
            "iterations": self.iterations,
            "ipopt_wall_time": self.ipopt_time,
            "wall_time": self.solve_time,
        }
