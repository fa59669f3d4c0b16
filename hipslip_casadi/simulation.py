"""Stride-by-stride simulation of the Hip-Actuated SLIP: the paper's method of finding gaits.

Ackerman & Seipel (2016, section 2.1) found their gaits by simulating and
"discretely adjusting the constant torque from stride to stride using a
numerical solver to maintain a constant 3 m/s average running speed during
each running cycle, defined here as one touchdown to the next touchdown".
:func:`simulate` does that:

* each stride starts at touchdown (eq 10) with a given velocity and a constant
  torque; the stance is integrated on a time grid until the vertical ground
  force (eq 11) first changes sign, and the liftoff time is then refined by a
  safeguarded Newton iteration on the stride map's ``liftoff_vertical_force``,
  so liftoff is the *first* zero of eq (11);
* the flight to the next touchdown is closed form (eqs 12-13);
* the torque is held (``regulator="none"``, open loop), re-solved before every
  stride so that the stride's average speed (step length / stride time,
  touchdown to touchdown) equals the target (``"solve"``, the paper's method),
  or corrected after every stride, ``tau_{n+1} = tau_n + gain (target - speed_n)``
  (``"proportional"``).

A body that falls (no liftoff within ``SimulationOptions.max_stance_time``, the
centre of mass reaching the ground, a flight that never comes back to
touchdown height) stops the simulation with a :class:`BodyFellError` naming
the stride.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Literal, Optional, Tuple, get_args

import numpy as np

from .backends import BackendSpec, backend_for
from .backends.cvodes import SolverOptions
from .exceptions import BodyFellError, InvalidGaitError, ParameterError, RegulatorError, SimulationError
from .frames import records_frame
from .gait import (
    STRIDE_AVERAGE,
    GaitEquations,
    GaitResult,
    IntegratorSettings,
    WalkingEquations,
    WalkingGait,
    clear_of_ground,
    reduced_stride_jacobian,
    walking_step,
)
from .gait.equations import equations_for
from .gait.liftoff import LiftoffSearch
from .io import Row
from .model import GaitModel, default_model, stored_model
from .parameters import Parameters, check_speed
from .quiet import captured_stderr
from .schema import parameters_record
from .validation import check_instance, check_int, check_real, range_text

__all__ = [
    "REGULATORS",
    "Regulator",
    "DEFAULT_GAIN",
    "SimulationOptions",
    "StrideRecord",
    "Simulation",
    "SimulationError",
    "BodyFellError",
    "RegulatorError",
    "simulate",
    "check_touchdown_velocity",
    "simulation_path",
    "proportional_multipliers",
    "stance_forces",
    "STRIDE_COLUMNS",
    "WalkingSimulation",
    "simulate_walking",
    "WALKING_STEP_COLUMNS",
]

#: A regulator of :func:`simulate`: none (the torque held), the torque solved each stride, or proportional.
Regulator = Literal["none", "solve", "proportional"]
#: Regulator names accepted by :func:`simulate`.
REGULATORS: Tuple[Regulator, ...] = get_args(Regulator)
#: Default gain of the proportional regulator, N m of torque per m/s of speed error.
#: Near the Table 2 gaits the linearised closed loop (:func:`proportional_multipliers`)
#: has its smallest max |multiplier| (0.75-0.95, bounded below by the open-loop
#: multipliers) for gains of about 20-50 N m/(m/s); it grows with the gain beyond.
DEFAULT_GAIN = 40.0

#: Relative torque step of the "solve" regulator's first secant point when its equations' speed measure is not
#: the stride's average speed (the residual Jacobian then does not give dS/dtau).
SLOPE_PROBE = 1e-3

#: Columns of :meth:`Simulation.rows` (and of the CLI's strides.csv), in order: schema ``"stride"``.
STRIDE_COLUMNS = (
    "stride", "torque", "touchdown_vx", "touchdown_vy", "stance_time", "flight_time", "stride_time",
    "step_length", "average_speed", "positive_work", "net_work", "damper_dissipation",
    "spring_energy_at_liftoff", "kinetic_energy_change", "apex_height", "liftoff_x", "liftoff_y", "liftoff_vx",
    "liftoff_vy", "next_touchdown_vx", "next_touchdown_vy",
)
#: The columns of STRIDE_COLUMNS that hold StrideRecord.liftoff_state, in its order.
_LIFTOFF_COLUMNS = ("liftoff_x", "liftoff_y", "liftoff_vx", "liftoff_vy")


@dataclass(frozen=True)
class SimulationOptions:
    """Numerical settings of :func:`simulate`.

    Parameters
    ----------
    integrator : IntegratorSettings
        CVODES tolerances of the stance (shared with the stride map).
    search_interval : float
        Spacing of the time grid on which the first sign change of the
        vertical ground force is searched (s), in (0, 0.05]. Default 2 ms.
    chunk_points : int
        Grid intervals integrated per call while searching (>= 5); the
        default 150 covers 0.3 s, a whole stance in one call.
    max_stance_time : float
        A stance without liftoff after this long is a fall (s), > 0. Default 2 s.
    liftoff_tolerance : float
        Newton refinement of the liftoff time stops when the step is below
        this (s), > 0. Default 1e-13 s.
    speed_tolerance : float
        The ``"solve"`` regulator stops when |average speed - target| is below
        this (m/s), > 0. Default 1e-10 m/s (the stride map's noise is ~1e-12 m/s;
        1e-10 m/s is ~6e-8 N m of torque).
    max_iter : int
        Iteration limit of the liftoff refinement and of the torque solve (>= 5).
    """

    integrator: IntegratorSettings = IntegratorSettings()
    search_interval: float = 0.002
    chunk_points: int = 150
    max_stance_time: float = 2.0
    liftoff_tolerance: float = 1e-13
    speed_tolerance: float = 1e-10
    max_iter: int = 50

    def __post_init__(self):
        check_instance("integrator", self.integrator, IntegratorSettings)
        check_real("search_interval", self.search_interval, "s", low=0.0, high=0.05, high_open=False)
        check_real("max_stance_time", self.max_stance_time, "s", low=0.0, high=1e3)
        check_real("liftoff_tolerance", self.liftoff_tolerance, "s", low=0.0, high=1e-3)
        check_real("speed_tolerance", self.speed_tolerance, "m/s", low=0.0, high=1.0)
        for name in ("chunk_points", "max_iter"):
            check_int(name, getattr(self, name), 5, 10**6)


@dataclass(frozen=True)
class StrideRecord:
    """One simulated stride, touchdown to touchdown (SI units).

    Attributes
    ----------
    stride : int
        Index from 0.
    torque : float
        Constant hip torque of this stride (N m).
    touchdown_vx, touchdown_vy : float
        Velocity at this stride's touchdown (m/s).
    stance_time, flight_time, stride_time : float
        Durations (s); liftoff is the first zero of eq (11).
    step_length : float
        Forward distance from this touchdown to the next (m).
    average_speed : float
        step_length / stride_time (m/s), the paper's per-stride speed.
    positive_work, net_work, damper_dissipation : float
        Positive and net torque work and damper dissipation in stance (J).
    spring_energy_at_liftoff : float
        Elastic energy left in the leg at liftoff, lost in flight (J).
    kinetic_energy_change : float
        Body kinetic energy at the next touchdown minus at this one (J); both
        touchdowns are at the same height, so it equals
        net_work - damper_dissipation - spring_energy_at_liftoff.
    apex_height : float
        Highest centre-of-mass height in flight (m).
    liftoff_state : tuple of float
        (x - x_f, y, vx, vy) at liftoff relative to the foot (m, m/s).
    next_touchdown_vx, next_touchdown_vy : float
        Velocity at the next touchdown (m/s).
    """

    stride: int
    torque: float
    touchdown_vx: float
    touchdown_vy: float
    stance_time: float
    flight_time: float
    stride_time: float
    step_length: float
    average_speed: float
    positive_work: float
    net_work: float
    damper_dissipation: float
    spring_energy_at_liftoff: float
    kinetic_energy_change: float
    apex_height: float
    liftoff_state: Tuple[float, ...]
    next_touchdown_vx: float
    next_touchdown_vy: float

    def unknowns(self) -> np.ndarray:
        """(tau, vx, vy, T_s) of this stride, the stride map's ``w``."""
        return np.array([self.torque, self.touchdown_vx, self.touchdown_vy, self.stance_time], float)


@dataclass(frozen=True)
class Simulation:
    """The result of :func:`simulate`.

    Attributes
    ----------
    parameters : Parameters
    regulator : str
        ``"none"``, ``"solve"`` or ``"proportional"``.
    speed : float
        Target average speed of the regulators (m/s).
    gain : float
        Gain of the proportional regulator (N m per m/s).
    strides : tuple of StrideRecord
    final_touchdown_velocity : tuple of float
        (vx, vy) at the touchdown after the last stride (m/s).
    next_torque : float
        The torque the regulator would apply in the next stride (N m); for
        ``"solve"`` the last solved torque.
    equations : GaitEquations
        The model and gait equations simulated (default the paper's).
    """

    parameters: Parameters
    regulator: Regulator
    speed: float
    gain: float
    strides: Tuple[StrideRecord, ...]
    final_touchdown_velocity: Tuple[float, float]
    next_torque: float
    equations: GaitEquations = field(default_factory=GaitEquations)

    @property
    def torques(self) -> np.ndarray:
        """Torque per stride (N m) as an array."""
        return np.array([s.torque for s in self.strides])

    @property
    def average_speeds(self) -> np.ndarray:
        """Average speed per stride (m/s) as an array."""
        return np.array([s.average_speed for s in self.strides])

    @property
    def touchdown_velocities(self) -> np.ndarray:
        """(n_strides + 1) x 2 array of touchdown velocities, the final one included (m/s)."""
        v = [(s.touchdown_vx, s.touchdown_vy) for s in self.strides]
        return np.array(v + [self.final_touchdown_velocity])

    def rows(self) -> List[Row]:
        """One dict per stride with the keys :data:`STRIDE_COLUMNS` (schema ``"stride"``)."""
        out: List[Row] = []
        for s in self.strides:
            row: Row = {k: getattr(s, k) for k in STRIDE_COLUMNS if k not in _LIFTOFF_COLUMNS}
            row.update(zip(_LIFTOFF_COLUMNS, s.liftoff_state))
            out.append({k: row[k] for k in STRIDE_COLUMNS})
        return out

    def to_pandas(self) -> Any:
        """The strides as a pandas DataFrame: a row per stride with the columns of :meth:`rows` (strides.csv of
        ``hipslip simulate``), typed, units in ``attrs["units"]``
        (:func:`hipslip_casadi.frames.records_frame`; needs pandas)."""
        return records_frame(self.rows(), "stride")

    def to_dict(self) -> Dict[str, object]:
        """A JSON-able dict, schema ``"simulation"`` (parameters nested, the strides as :meth:`rows`; the model
        only when it is not the paper's)."""
        d: Dict[str, object] = {"parameters": parameters_record(self.parameters, self.equations.model.damping_model)}
        if stored_model(self.equations.model) is not None:
            d["model"] = stored_model(self.equations.model)
        d.update(regulator=self.regulator, speed=self.speed, gain=self.gain, strides=self.rows(),
                 final_touchdown_vx=self.final_touchdown_velocity[0],
                 final_touchdown_vy=self.final_touchdown_velocity[1], next_torque=self.next_torque)
        return d


class _Engine:
    """What a simulation asks of its backend (:func:`hipslip_casadi.backend_for`): the first-zero liftoff, the
    stride at a liftoff time, the Jacobian of the gait equations, and the liftoff force at a state."""

    def __init__(self, backend, options):
        self.backend = backend
        self.equations = backend.equations
        self.search = LiftoffSearch(interval=options.search_interval, points=options.chunk_points,
                                    max_time=options.max_stance_time, tolerance=options.liftoff_tolerance,
                                    max_iter=options.max_iter)
        # the liftoff force (eq 11 by default) and its rate along the stance trajectory: point outputs 0 and 1
        self.point = backend.equations.point_function()

    def force(self, z, tau, p):
        """(liftoff force N, its rate N/s) at a stance state."""
        out = self.point(z, tau, p)
        return float(out[0]), float(out[1])

    def residual_jacobian(self, w, p):
        """(residual, Jacobian dR/dw) of the gait equations at unknowns ``w`` with target speed 0 (so that row 2 of
        the residual is the speed measure itself); :func:`~hipslip_casadi.gait.reduced_stride_jacobian` reduces
        the Jacobian."""
        out = self.backend.evaluate(np.asarray(w, float), p, 0.0, jacobian=True)
        return np.array(out["residual"], float).ravel(), np.array(out["jacobian"], float)


def _engine(backend, options, equations):
    """The engine of a backend spec (default CVODES with the options' integrator settings)."""
    spec = SolverOptions(integrator=options.integrator) if backend is None else backend
    return _Engine(backend_for(spec, equations=equations), options)


def _evaluate(engine, w, p):
    return engine.backend.evaluate(w, p, 0.0)


def _liftoff(engine, options, tau, vx, vy, p, stride):
    """Stance time of the first zero of the liftoff force (eq 11) after touchdown, and the stride's outputs there
    (the backend's :meth:`~hipslip_casadi.gait.GaitBackend.locate_liftoff`)."""
    try:
        return engine.backend.locate_liftoff(tau, vx, vy, p, engine.search)
    except BodyFellError as err:
        raise BodyFellError(err.reason, stride=stride) from None


def _stride(engine, options, tau, v, p, params, stride):
    """Simulate one stride from touchdown velocity v with torque tau; returns a StrideRecord."""
    vx, vy = float(v[0]), float(v[1])
    T, out = _liftoff(engine, options, tau, vx, vy, p, stride)
    lo = out["liftoff_state"]
    if not clear_of_ground(out["clearance"]):
        raise BodyFellError(
            f"liftoff at height {lo[1]:.4g} m, {-out['clearance']:.3g} m below the touchdown height of the swing leg: "
            "the swing leg at the landing angle would be in the ground", stride=stride)
    tf = out["flight_time"]
    nv = out["next_velocity"]
    if not (math.isfinite(tf) and tf > 0 and math.isfinite(nv[1]) and nv[1] < 0):
        raise BodyFellError("the flight never comes back down to touchdown height", stride=stride)
    m = params.mass
    dke = 0.5 * m * (nv[0] ** 2 + nv[1] ** 2 - vx**2 - vy**2)
    return StrideRecord(
        stride=int(stride), torque=float(tau), touchdown_vx=vx, touchdown_vy=vy,
        stance_time=float(T), flight_time=float(tf), stride_time=float(out["stride_time"]),
        step_length=float(out["step_length"]), average_speed=float(out["step_length"] / out["stride_time"]),
        positive_work=float(out["positive_work"]), net_work=float(out["net_work"]),
        damper_dissipation=float(out["damper_dissipation"]), spring_energy_at_liftoff=float(out["spring_energy"]),
        kinetic_energy_change=float(dke), apex_height=float(out["apex_height"]),
        liftoff_state=tuple(float(x) for x in lo), next_touchdown_vx=float(nv[0]), next_touchdown_vy=float(nv[1]),
    )


def _quick_liftoff(engine, options, tau, vx, vy, p, T0):
    """Newton on the liftoff time from a nearby guess T0; (T, average speed) or None if it does not settle.

    Only a predictor inside the torque solve: the solved torque's stride is redone by :func:`_stride`,
    which finds the first zero of eq (11) from touchdown.
    """
    T = T0
    for _ in range(options.max_iter):
        try:
            with captured_stderr():
                out = _evaluate(engine, [tau, vx, vy, T], p)
        except RuntimeError:
            return None
        f, fdot = engine.force(out["liftoff_state"], tau, p)
        if not (math.isfinite(f) and math.isfinite(fdot) and fdot < 0):
            return None
        step = -f / fdot
        T += step
        if not 0 < T < options.max_stance_time:
            return None
        if abs(step) <= options.liftoff_tolerance:
            S = out["step_length"] / out["stride_time"]
            return (T, S) if math.isfinite(S) else None
    return None


def _solve_torque(engine, options, tau0, v, p, params, speed, stride, slope=None):
    """The torque whose stride from v has average speed ``speed``; returns (StrideRecord, dS/dtau).

    A secant iteration on the torque (the liftoff time re-solved by Newton at each trial); the solved
    torque's stride is then simulated from touchdown by :func:`_stride` (first zero of eq 11) and its
    average speed checked. If the stride at the starting torque fails (e.g. it lifts off below
    touchdown height), torques 5%, 10%, 20%, 40% above and below are tried first.
    """
    rec, first_err = None, None
    for f in (0.0, 0.05, -0.05, 0.1, -0.1, 0.2, -0.2, 0.4, -0.4):
        try:
            rec = _stride(engine, options, float(tau0) * (1.0 + f), v, p, params, stride)
            break
        except BodyFellError as err:
            first_err = first_err or err
    if rec is None:
        raise RegulatorError(f"no torque found: every stride with a trial torque within 40% of {tau0:.6g} N m "
                             f"failed ({first_err.reason})", stride=stride)
    if abs(rec.average_speed - speed) <= options.speed_tolerance:
        return rec, slope
    if slope is None or not (math.isfinite(slope) and slope != 0):
        slope = None
        if engine.equations.speed_measure == STRIDE_AVERAGE:  # then row 2 of the residual is the average speed
            _, J = engine.residual_jacobian(rec.unknowns(), p)
            s = float(reduced_stride_jacobian(J)[2, 0])  # total dS/dtau, liftoff time by the implicit function theorem
            slope = s if math.isfinite(s) and s != 0 else None
    ta, Sa, T = rec.torque, rec.average_speed, rec.stance_time
    best = abs(Sa - speed)
    # without a slope (another speed measure: its row is not the average speed's) a first secant point
    tb = ta - (Sa - speed) / slope if slope is not None else ta * (1.0 + SLOPE_PROBE)
    for _ in range(options.max_iter):
        q = _quick_liftoff(engine, options, tb, v[0], v[1], p, T)
        if q is None:
            try:
                r = _stride(engine, options, tb, v, p, params, stride)
                q = (r.stance_time, r.average_speed)
            except BodyFellError:
                tb = 0.5 * (ta + tb)  # back off towards the last good trial
                continue
        T, Sb = q
        best = min(best, abs(Sb - speed))
        if abs(Sb - speed) <= options.speed_tolerance or abs(tb - ta) <= 1e-11 * abs(tb):
            break
        if Sb != Sa:
            slope = (Sb - Sa) / (tb - ta)
        elif slope is None:
            raise RegulatorError(f"the average speed does not change with the torque near {ta:.6g} N m (the "
                                 "regulator cannot solve for it)", stride=stride, best_residual=best)
        ta, Sa, tb = tb, Sb, tb - (Sb - speed) / slope
    rec = _stride(engine, options, tb, v, p, params, stride)
    if not abs(rec.average_speed - speed) <= 100 * options.speed_tolerance:
        raise RegulatorError(
            f"no torque gives the target average speed {speed:g} m/s from touchdown velocity "
            f"({v[0]:.4g}, {v[1]:.4g}) m/s (closest {rec.average_speed:.6g} m/s at {rec.torque:.6g} N m)",
            stride=stride, best_residual=best)
    return rec, slope


def _check_inputs(params, n_strides, torque, regulator, speed, gain, options):
    if not isinstance(params, Parameters):
        raise ParameterError(f"params must be a hipslip_casadi.Parameters, got {type(params).__name__}")
    if isinstance(n_strides, bool) or not isinstance(n_strides, (int, np.integer)) or not 1 <= n_strides <= 100000:
        raise ParameterError(f"n_strides must be an integer in [1, 100000], got {n_strides!r}")
    if regulator not in REGULATORS:
        raise ParameterError(f"regulator must be one of {', '.join(REGULATORS)}, got {regulator!r}")
    # a held torque may be zero (the passive SLIP: the leg lands unloaded, its force rising from zero); a
    # regulator's first torque is positive
    tau = check_real("torque", torque, "N m", low=0.0, high=1e5, low_open=regulator != "none")
    speed = check_speed(speed)
    gain = DEFAULT_GAIN if gain is None else check_real("gain", gain, "N m per m/s", low=0.0, high=1e6)
    options = SimulationOptions() if options is None else options
    if not isinstance(options, SimulationOptions):
        raise ParameterError(f"options must be a SimulationOptions, got {type(options).__name__}")
    return int(n_strides), tau, speed, gain, options


def check_touchdown_velocity(params: Parameters, touchdown_velocity: Tuple[Any, Any], *,
                             model: Optional[GaitModel] = None, text: bool = False) -> Tuple[float, float]:
    """``(vx, vy)`` as floats if a stance can start from this touchdown; else ParameterError naming the range.

    Each component must be in (-100, 100) m/s, vy < 0 (descending), and the leg must start its stance
    compressing: eq (3) at the model's touchdown state, l' = (X vx + y vy) / l0 < 0 with the foot at
    (X, y) = (-l0 cos(beta), l0 sin(beta)), i.e. ``vx cos(beta) > vy sin(beta)``, ``vx > vy tan(beta)`` for a
    foot ahead of the body (beta the touchdown angle of the leg: the landing angle, for the paper's model). A leg lengthening at touchdown would need the foot to pull on
    the ground (the spring in tension past l0): no stance of the model starts there, so this is an invalid
    start rather than a stride that fails.

    Parameters
    ----------
    params : Parameters
        The model parameters (the leg length and landing angle set the touchdown geometry).
    touchdown_velocity : (float, float)
        (vx, vy) at touchdown (m/s).
    model : GaitModel, optional
        The model whose touchdown state is used; default the paper's.
    text : bool
        Accept numeric text (command-line values), as :func:`hipslip_casadi.validation.check_real`.

    Raises
    ------
    ParameterError
        Not a pair, a component out of range, or the leg not compressing at touchdown (the message names
        touchdown_vx, its valid range for this vy and the rule).
    """
    try:
        tv = tuple(touchdown_velocity)
    except TypeError:
        tv = ()
    if len(tv) != 2:
        raise ParameterError(f"touchdown_velocity must be a pair (vx, vy) in m/s, got {touchdown_velocity!r}")
    vx = check_real("touchdown_vx", tv[0], "m/s", low=-100.0, high=100.0, text=text)
    vy = check_real("touchdown_vy", tv[1], "m/s (descending at touchdown)", low=-100.0, high=0.0, text=text)
    model = default_model() if model is None else model
    X, y = model.touchdown_state_value(vx, vy, model.vector(params))[:2]
    if not X * vx + y * vy < 0:  # the numerator of eq (3): the leg is not compressing at touchdown
        beta = math.degrees(math.atan2(y, -X))
        rule = f"the leg must compress at touchdown, vx cos(beta) > vy sin(beta) at its touchdown angle beta = {beta:.4g} deg"
        if X == 0:  # a vertical leg: vx does not change its length
            raise ParameterError(f"no touchdown_vx compresses the leg with touchdown_vy {vy:g} m/s: {rule}")
        bound = -y * vy / X  # where X vx + y vy = 0: a lower bound with the foot ahead (X < 0), else upper
        rng = range_text(bound, 100.0, "m/s") if X < 0 else range_text(-100.0, bound, "m/s")
        raise ParameterError(f"touchdown_vx must be in {rng} with touchdown_vy {vy:g} m/s, got {vx:g}: {rule}")
    return vx, vy


def simulate(params: Parameters, n_strides: int, touchdown_velocity: Tuple[float, float], torque: float, *,
             regulator: Regulator = "none", speed: float = 3.0, gain: Optional[float] = None,
             options: Optional[SimulationOptions] = None, model: Optional[GaitModel] = None,
             equations: Optional[GaitEquations] = None, backend: BackendSpec = None) -> Simulation:
    """Simulate ``n_strides`` strides of the Hip-Actuated SLIP from a touchdown.

    Parameters
    ----------
    params : Parameters
        Model parameters.
    n_strides : int
        Number of strides, in [1, 100000].
    touchdown_velocity : (float, float)
        (vx, vy) at the first touchdown (m/s); vy < 0 and the leg compressing, vx > vy tan(beta)
        (:func:`check_touchdown_velocity`).
    torque : float
        Torque of the first stride (N m), > 0 (>= 0 held: zero for the passive SLIP): held for ``"none"``, the
        starting guess of the first solve for ``"solve"``, the first torque
        for ``"proportional"``.
    regulator : {"none", "solve", "proportional"}
        ``"none"``: torque held (open loop). ``"solve"``: before each stride
        the torque (with its liftoff time) is solved so that this stride's
        average speed, step length / stride time from touchdown to touchdown,
        equals ``speed`` (the paper's method). ``"proportional"``:
        ``tau_{n+1} = tau_n + gain (speed - average speed of stride n)``.
    speed : float
        Target average speed (m/s), in (0, 100). Default 3.
    gain : float, optional
        Proportional gain (N m per m/s), in (0, 1e6); default :data:`DEFAULT_GAIN`.
    options : SimulationOptions, optional
    model : GaitModel, optional
        The model (default the paper's); ``equations`` its gait equations with
        another speed measure or liftoff rule (the regulators use them).
    backend : str, GaitBackend or callable, optional
        Whose first-zero liftoff (:meth:`~hipslip_casadi.gait.GaitBackend.locate_liftoff`) and stride the
        simulation uses (:func:`hipslip_casadi.backend_for`); default CVODES with ``options.integrator``.

    Returns
    -------
    Simulation

    Raises
    ------
    ParameterError
        Invalid input (the message names the parameter and its range).
    BodyFellError
        A stride could not be completed (the message names the stride).
    RegulatorError
        The ``"solve"`` regulator found no torque for a stride.
    """
    n, tau, speed, gain, options = _check_inputs(params, n_strides, torque, regulator, speed, gain, options)
    equations = equations_for(model, equations)
    equations.model.check(params)
    v = check_touchdown_velocity(params, touchdown_velocity, model=equations.model)
    engine = _engine(backend, options, equations)
    p = equations.model.vector(params)
    strides, slope = [], None
    for i in range(n):
        if regulator == "solve":
            rec, slope = _solve_torque(engine, options, tau, v, p, params, speed, i, slope)
        else:
            rec = _stride(engine, options, tau, v, p, params, i)
        strides.append(rec)
        v = (rec.next_touchdown_vx, rec.next_touchdown_vy)
        if regulator == "proportional":
            tau = rec.torque + gain * (speed - rec.average_speed)
            if not tau > 0:
                raise RegulatorError(f"the proportional regulator drove the torque to {tau:.4g} N m (not positive); "
                                     "lower the gain", stride=i)
        else:
            tau = rec.torque
    return Simulation(parameters=params, regulator=regulator, speed=speed, gain=gain, strides=tuple(strides),
                      final_touchdown_velocity=(float(v[0]), float(v[1])), next_torque=float(tau),
                      equations=equations)


def proportional_multipliers(gait: GaitResult, gain: Optional[float] = None, *,
                             options: Optional[SimulationOptions] = None, backend: BackendSpec = None
                             ) -> Tuple[Tuple[float, float], ...]:
    """Multipliers of the linearised stride-to-stride map with the proportional regulator.

    The state is (vx, vy, tau) at touchdown; the map is the stride (liftoff
    time from eq 11 by the implicit function theorem) followed by
    ``tau' = tau + gain (target - S)``. At ``gain = 0`` they are the open-loop
    multipliers and 1 (the torque is neutral). From exact CVODES sensitivities.

    Parameters
    ----------
    gait : GaitResult
        A periodic gait (the fixed point of the closed loop).
    gain : float, optional
        N m per m/s; default :data:`DEFAULT_GAIN`.
    options : SimulationOptions, optional
        The integrator settings of the stride map (default ``SimulationOptions()``).
    backend : str, GaitBackend or callable, optional
        As in :func:`simulate`.

    Returns
    -------
    tuple of (float, float)
        The three multipliers as (re, im), largest modulus first.
    """
    check_instance("gait", gait, GaitResult)
    gain = DEFAULT_GAIN if gain is None else check_real("gain", gain, "N m per m/s", low=0.0, high=1e6,
                                                         low_open=False)
    options = SimulationOptions() if options is None else options
    engine = _engine(backend, options, gait.equations)
    _, J = engine.residual_jacobian(gait.unknowns(), gait.model.vector(gait.parameters))
    A = reduced_stride_jacobian(J)  # rows: next vx, vy, S; columns tau, vx, vy
    M = np.zeros((3, 3))
    M[:2, :2] = A[:2, 1:3]
    M[:2, 2] = A[:2, 0]
    M[2, :2] = -gain * A[2, 1:3]
    M[2, 2] = 1.0 - gain * A[2, 0]
    ev = sorted(np.linalg.eigvals(M), key=lambda z: (-abs(z), -z.imag))
    return tuple((float(z.real), float(z.imag)) for z in ev)


def stance_forces(params: Parameters, record: Any, n: int = 200, *,
                  model: Optional[GaitModel] = None, backend: BackendSpec = None) -> Dict[str, np.ndarray]:
    """Ground forces over the stance of one simulated stride (or of a gait).

    Parameters
    ----------
    params : Parameters
    record : StrideRecord or GaitResult
        Anything with ``unknowns()`` returning (tau, vx, vy, T_s).
    n : int
        Number of intervals of the time grid.
    model : GaitModel, optional
        The model (default the record's, with the record's gait equations if it has them, else the paper's).
    backend : str, GaitBackend or callable, optional
        Whose :meth:`~hipslip_casadi.gait.GaitBackend.stance_trajectory` is sampled; default CVODES.

    Returns
    -------
    dict
        ``t`` (s from touchdown), ``F_x`` and ``F_y`` horizontal and vertical
        ground force (N), sampled at ``n + 1`` uniform times.
    """
    equations = getattr(record, "equations", None) if model is None else None
    model = getattr(record, "model", None) if model is None else model
    b = backend_for(backend, model=model, equations=equations)
    tr = b.stance_trajectory(record.unknowns(), b.equations.model.vector(params), n)
    return {"t": tr["t"], "F_x": tr["F_x"], "F_y": tr["F_y"]}


def simulation_path(sim: Simulation, *, stance_points: int = 60, flight_points: int = 30,
                    backend: BackendSpec = None) -> List[Dict[str, Any]]:
    """Centre-of-mass path over all strides of a simulation.

    Parameters
    ----------
    sim : Simulation
        The simulation.
    stance_points, flight_points : int
        Samples per stance and per flight.
    backend : str, GaitBackend or callable, optional
        Whose :meth:`~hipslip_casadi.gait.GaitBackend.stance_trajectory` is sampled; default CVODES.

    Returns
    -------
    list of dict
        Per stride: ``stance`` and ``flight`` dicts with ``x``, ``y`` (m) and
        ``t`` (s from the first touchdown), and ``foot`` (x of the foot, m).
        The first touchdown is at x = 0.
    """
    params = sim.parameters
    b = backend_for(backend, equations=sim.equations)
    p = b.equations.model.vector(params)
    g = params.gravity
    x_td, t_td, out = 0.0, 0.0, []
    for rec in sim.strides:
        tr = b.stance_trajectory(rec.unknowns(), p, stance_points)
        foot = x_td - tr["z"][0, 0]  # the touchdown state is X = x - x_f
        xs, ys = foot + tr["z"][0], tr["z"][1]
        lo = rec.liftoff_state
        tf = np.linspace(0.0, rec.flight_time, flight_points + 1)
        xf = foot + lo[0] + lo[2] * tf
        yf = lo[1] + lo[3] * tf - 0.5 * g * tf**2
        out.append({
            "foot": foot,
            "stance": {"t": t_td + tr["t"], "x": xs, "y": ys},
            "flight": {"t": t_td + rec.stance_time + tf, "x": xf, "y": yf},
        })
        x_td += rec.step_length
        t_td += rec.stride_time
    return out


# ---------------------------------------------------------------------------------------------------- walking

#: Columns of :meth:`WalkingSimulation.rows`, in order.
WALKING_STEP_COLUMNS = ("step", "touchdown_vx", "touchdown_vy", "foot_spacing", "double_support_time",
                        "single_support_time", "apex_height", "apex_offset", "distance", "energy_drift")


@dataclass(frozen=True)
class WalkingSimulation:
    """Walking steps from a perturbed fixed point (:func:`simulate_walking`).

    Attributes
    ----------
    gait : WalkingGait
        The fixed point perturbed.
    perturb_deg : float
        The rotation of its touchdown velocity at the start (deg; the energy unchanged).
    steps : tuple of dict
        A row a step (:data:`WALKING_STEP_COLUMNS`): its section state at touchdown, the phases' located
        durations (s), the single support's highest point (m), ``distance`` (the section state's distance from
        the fixed point's, vx and vy in m/s and d in m, Euclidean) and the energy's drift over the step (J).
    """

    gait: WalkingGait
    perturb_deg: float
    steps: Tuple[Dict[str, float], ...]

    def rows(self) -> List[Dict[str, float]]:
        """The steps as rows of :data:`WALKING_STEP_COLUMNS`."""
        return [dict(r) for r in self.steps]


def simulate_walking(gait: WalkingGait, n_steps: int, *, perturb_deg: float = 1.0,
                     points: int = 400) -> WalkingSimulation:
    """Walk ``n_steps`` free steps from a walking gait whose touchdown velocity is turned by ``perturb_deg``.

    The rotation keeps the speed, so the system energy is the gait's: the steps stay on its energy surface, and
    near the fixed point their distance from it shrinks by the eigenvalues' modulus a step where the gait is
    stable (:attr:`WalkingGait.eigenvalues`). Each step is the model's own: every phase ended at the first zero of
    its value, located (:func:`hipslip_casadi.gait.walking_step`).

    Parameters
    ----------
    gait : WalkingGait
        A verified walking gait (``solve_gait(params, energy=..., model=SpringMassWalking())``).
    n_steps : int
        Steps to walk, in [1, 10000].
    perturb_deg : float
        The rotation of the touchdown velocity (deg), in [-30, 30]; 0 walks the fixed point itself.
    points : int
        Grid intervals of each phase's event search, in [10, 100000].

    Raises
    ------
    InvalidGaitError
        A step is not a walking step (a leg unloads, the body falls, no touchdown): the walker fell, with the
        step named.
    """
    check_instance("gait", gait, WalkingGait, "WalkingGait (a walking model's solve_gait)")
    n = check_int("n_steps", n_steps, 1, 10000)
    delta = math.radians(check_real("perturb_deg", perturb_deg, "deg", low=-30.0, high=30.0, low_open=False,
                                    high_open=False))
    equations = gait.equations
    assert isinstance(equations, WalkingEquations)
    vx, vy = gait.touchdown_velocity
    c, s_ = math.cos(delta), math.sin(delta)
    section = np.array([c * vx - s_ * vy, s_ * vx + c * vy, gait.foot_spacing])
    fixed = gait.unknowns()[:3]
    rows = []
    for i in range(n):
        try:
            step = walking_step(gait.parameters, section, equations=equations, points=points)
        except InvalidGaitError as err:
            raise InvalidGaitError(f"step {i}: {err}", best_residual=float(np.linalg.norm(section - fixed))) from None
        rows.append({"step": i, "touchdown_vx": float(section[0]), "touchdown_vy": float(section[1]),
                     "foot_spacing": float(section[2]), "double_support_time": step["double_support_time"],
                     "single_support_time": step["single_support_time"], "apex_height": float(step["apex"][1]),
                     "apex_offset": float(step["apex"][0]), "distance": float(np.linalg.norm(section - fixed)),
                     "energy_drift": step["energy_drift"]})
        section = step["next_section"]
    return WalkingSimulation(gait, float(perturb_deg), tuple(rows))
