"""Pseudo-arclength continuation of gait families, with fold and bifurcation detection.

A gait family in one parameter ``lambda`` (speed, gravity, mass, stiffness,
relative stiffness, damping, landing angle or leg length) is the curve of
solutions of the four gait equations ``R(w, lambda) = 0``,
``w = (tau, vx, vy, T_s)`` (:mod:`hipslip_casadi.gait`). The curve is
followed in scaled coordinates

    x = (tau / |tau_0|, vx / |vx_0|, vy / |vy_0|, T_s / T_s0, s),

``s = ln(lambda)`` for the positive parameters and ``s = c / c_ref`` for the
damping (which may be zero), so every coordinate measures a relative change.

* tangent: the null vector of the 4 x 5 Jacobian ``[dR/dw dR/ds]`` (exact
  CVODES forward sensitivities of a CasADi function built once per damping
  model, integrator setting and parameter name), oriented by its dot product
  with the previous tangent;
* predictor: ``x + h t``; corrector: Newton on ``[R(x); t . (x - x_pred)] = 0``
  with the CasADi Jacobian, judged by the re-evaluated residual only;
* a step is rejected (and halved) when the corrector fails, the point fails
  :func:`~hipslip_casadi.verify_gait`, the tangent turns by more
  than ``max_tangent_angle`` or the new point is far from the prediction
  (no branch jumping); it grows after easy steps;
* every accepted point is a verified :class:`~hipslip_casadi.GaitResult`
  (with its Floquet multipliers);
* special points between consecutive points are detected by sign changes and
  located on the curve by a safeguarded secant (Illinois) iteration, every
  located point verified too: folds (the tangent's parameter component
  ``ds/dsigma`` changes sign), stability changes (the largest multiplier
  modulus crosses 1) and period doubling (a real multiplier through -1, i.e.
  ``det(M + I)`` changes sign), for the open-loop multipliers and, labelled
  ``regulated_...``, for the stride-to-stride regulated ones.

A walking step (:class:`~hipslip_casadi.gait.WalkingGait`, a model with its own phases) goes through the same
machinery: its equations' unknowns (five: ``vx, vy, d, T_ds, T_ss``), durations and target (the energy) replace
the stride's, every point is a verified WalkingGait, and its special points are the family's turning points and
where the largest eigenvalue modulus of its 2-D return map crosses 1, named after the eigenvalues at the located
gait: "neimark_sacker" (a complex pair), "branch_point" (a real +1, the family not turning: another family
crosses it), "fold" (a real +1 at a turning point) or "period_doubling" (a real -1). At a branch point the
Illinois iteration stalls on the integrator's noise; a damped Newton on ``[R; f]`` then locates it.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Dict, Generic, List, Literal, Optional, Tuple, TypeVar, get_args

import casadi as ca
import numpy as np

from .backends import BackendSpec, backend_for, verify_gait
from .backends.cvodes import SolverOptions
from .exceptions import (
    ContinuationError,
    GaitNotFoundError,
    InvalidGaitError,
    ParameterError,
)
from .frames import family_frame, records_frame
from .gait import GIVEN, GaitOptions, GaitResult, WalkingGait, walking_map_eigenvalues
from .gait.walking import WALKING_GAIT_COLUMNS, WALKING_GAIT_FIELDS, walking_gait_columns
from .io import Row
from .model import GaitModel, check_model, default_model
from .parameters import Parameters, stiffness_from_relative
from .quiet import captured_stderr
from .schema import Field, Schema, multiplier_record, register, use
from .validation import check_bool, check_instance, check_int, check_real
from .vocabulary import resolve_parameter, vocabulary

__all__ = [
    "PARAMETERS",
    "COMPILED_STEPS",
    "ContinuationOptions",
    "ContinuationPoint",
    "SpecialPoint",
    "SpecialType",
    "SPECIAL_TYPES",
    "ContinuationResult",
    "ContinuationError",
    "continue_gait",
    "parameter_value",
    "with_parameter",
    "continuation_parameters",
    "result_rows",
    "CSV_COLUMNS",
    "ENERGY_COLUMNS",
    "WALKING_COLUMNS",
    "walking_special_record",
    "GaitT",
]


def continuation_parameters(model: Optional[GaitModel] = None) -> Dict[str, Tuple[str, float, float, bool]]:
    """The parameters a family can be followed in: name -> (unit, low, high, low_open).

    The quantities of the model's :func:`~hipslip_casadi.vocabulary.vocabulary` in SI units (every parameter
    of the model, default the paper's, the relative stiffness Krel -- k = m g Krel / l0 at fixed m, g, l0 --
    and the target speed; not the landing angle in degrees), with their ranges.
    """
    return {name: spec.range for name, spec in vocabulary(check_model(model)).items() if spec.si_name == name}


#: Continuation parameters of the paper's model: name -> (unit, low, high, low_open).
PARAMETERS = continuation_parameters(default_model())
#: Stance steps for a family on the compiled backend (``FastOptions(steps=COMPILED_STEPS)``; the command
#: line's default): measured on the README's speed family (benchmarks/bench_continuation.py), the 40-step
#: discrete family of ``FastOptions()`` is 1e-7 m/s off the model's near its fold and fails the check there,
#: stopping at 2.0347 m/s before the family's end at 2.0334; with 80 it reaches the end.
COMPILED_STEPS = 80


def _linear(model: GaitModel, name: str) -> bool:
    """Scaled linearly where the parameter may be zero or negative (damping, a model's signed parameters)."""
    spec = vocabulary(model)[name]
    return not spec.low_open or spec.low < 0

#: Step in the scaled parameter of the central difference that gives dR/dlambda on the compiled backend
#: (truncation ~1e-10, round-off ~1e-11 relative).
LAMBDA_STEP = 1e-5

if TYPE_CHECKING:  # the default (PEP 696) for the type checker only: no runtime dependency on typing_extensions
    from typing_extensions import TypeVar as _DefaultTypeVar

    #: The gaits a family is made of: stance-flight gaits (:class:`GaitResult`, the default) or walking steps
    #: (:class:`~hipslip_casadi.gait.WalkingGait`, a model with its own phases), as its start is.
    GaitT = _DefaultTypeVar("GaitT", GaitResult, WalkingGait, default=GaitResult)
else:
    GaitT = TypeVar("GaitT", GaitResult, WalkingGait)

#: A special point's type. A walking family's (the eigenvalues of its 2-D map on the energy surface, where the
#: largest modulus crosses 1): "neimark_sacker" (a complex pair through the unit circle), "branch_point" (a real
#: eigenvalue through +1, the family not turning: another family crosses it; on Geyer's symmetric family the
#: asymmetric gaits, transcritically: tests/test_walking_continuation.py), "fold" (a real eigenvalue through +1
#: at a turning point) and "period_doubling" (a real one through -1).
SpecialType = Literal["fold", "stability_change", "period_doubling", "regulated_stability_change",
                      "regulated_period_doubling", "neimark_sacker", "branch_point"]
#: Special-point types, :data:`SpecialType`'s values.
SPECIAL_TYPES: Tuple[SpecialType, ...] = get_args(SpecialType)




def _check_parameter_name(name, model=None):
    """The canonical name of continuation parameter ``name`` (any spelling of the vocabulary)."""
    return resolve_parameter(name, check_model(model), among=continuation_parameters(model))


def parameter_value(params: Parameters, speed: float, name: str, model: Optional[GaitModel] = None) -> float:
    """The value of continuation parameter ``name`` at (params, speed), SI units (angle in rad).

    ``model`` (default the paper's) names the parameters a model adds to :data:`PARAMETERS`.
    """
    name = _check_parameter_name(name, model)
    if name in GIVEN:  # the target of the gait's equation 3 (the caller's equations fix this quantity)
        return float(speed)
    if name == "relative_stiffness":
        return float(params.relative_stiffness)
    return check_model(model).value(params, name)


def with_parameter(params: Parameters, speed: float, name: str, value: float,
                   model: Optional[GaitModel] = None) -> Tuple[Parameters, float]:
    """``(Parameters, speed)`` with parameter ``name`` set to ``value`` (validated).

    ``relative_stiffness`` sets k = m g Krel / l0 at the fixed m, g and l0 of ``params``; ``model``
    (default the paper's) names the parameters a model adds.
    """
    name = _check_parameter_name(name, model)
    unit, low, high, low_open = continuation_parameters(model)[name]
    value = check_real(name, value, unit, low=low, high=high, low_open=low_open)
    if name in GIVEN:
        return params, value
    if name == "relative_stiffness":
        k = stiffness_from_relative(value, params.mass, params.gravity, params.leg_length)
        return params.replace(stiffness=k), float(speed)
    return check_model(model).with_value(params, name, value), float(speed)


@dataclass(frozen=True)
class ContinuationOptions:
    """Step control, corrector and detection settings of :func:`continue_gait`.

    Lengths are in the scaled coordinates of the module docstring
    (relative changes; 0.01 is about 1%).

    Parameters
    ----------
    max_step : float
        Largest arclength step. Default 0.02.
    min_step : float
        The continuation stops ("the family ends") when the step falls below this. Default 1e-6.
    growth : float
        Step growth factor after an easy step (corrector in <= 2 iterations), > 1. Default 1.5.
    max_tangent_angle : float
        Largest angle between consecutive tangents (rad); larger turns are rejected. Default 0.2.
    max_corrector_distance : float
        Largest distance from the prediction to the corrected point, as a fraction
        of the step; farther points are rejected as possible branch jumps. Default 0.5.
    newton_tolerance : float
        The corrector stops when the max-norm of the re-evaluated gait residual
        (m/s and body weights) is below this. Default 1e-11.
    noise_tolerance : float
        When Newton stagnates on the integrator's noise, its best iterate is
        accepted if its residual is below this (then verified against
        ``solver.residual_tolerance`` like every point); must be below that. Default 2e-10.
    max_newton_iterations : int
        Corrector iteration limit. Default 8.
    locate : bool
        Locate special points on the curve (else report the bracketing point
        nearer the crossing). Default True.
    locate_tolerance : float
        Locating stops when the bracket (fraction of the step) is below this
        or the test function is within it of zero. Default 1e-9.
    regulated : bool
        Also detect stability changes and period doubling of the regulated map. Default True.
    solver : SolverOptions or FastOptions
        The backend the family is followed on, with its settings and the verification standard
        (residual tolerance) of every point: :class:`SolverOptions` (CVODES, default; ``dR/dlambda``
        by CVODES forward sensitivities) or :class:`~hipslip_casadi.backends.compiled.FastOptions`
        (the compiled fixed-step stance: ``dR/dw`` exact for the discrete map from the generated code,
        ``dR/dlambda`` by a central difference of the discrete map over
        :data:`LAMBDA_STEP` in the scaled parameter, which the corrector and the tangent need to a few
        digits only -- the points are exact solutions of the discrete equations, each verified by
        :func:`~hipslip_casadi.backends.compiled.verify_gait_fast`, and the tangents agree with the
        CVODES ones to ~1e-7, ``tests/test_speed.py``).
    """

    max_step: float = 0.02
    min_step: float = 1e-6
    growth: float = 1.5
    max_tangent_angle: float = 0.2
    max_corrector_distance: float = 0.5
    newton_tolerance: float = 1e-11
    noise_tolerance: float = 2e-10
    max_newton_iterations: int = 8
    locate: bool = True
    locate_tolerance: float = 1e-9
    regulated: bool = True
    solver: SolverOptions = SolverOptions()

    def __post_init__(self):
        check_instance("solver", self.solver, GaitOptions, "SolverOptions or FastOptions")
        for name in ("max_step", "min_step", "max_tangent_angle", "max_corrector_distance", "newton_tolerance",
                     "noise_tolerance", "locate_tolerance"):
            check_real(name, getattr(self, name), "", low=0.0)
        check_real("growth", self.growth, "", low=1.0, high=10.0)
        if self.min_step >= self.max_step:
            raise ParameterError(f"min_step must be < max_step = {self.max_step:g}, got {self.min_step!r}")
        if not self.newton_tolerance <= self.noise_tolerance < self.solver.residual_tolerance:
            raise ParameterError(
                f"noise_tolerance must be in [newton_tolerance, solver.residual_tolerance) = "
                f"[{self.newton_tolerance:g}, {self.solver.residual_tolerance:g}), got {self.noise_tolerance!r}")
        if self.max_tangent_angle >= math.pi / 2:
            raise ParameterError(f"max_tangent_angle must be in (0, pi/2) rad, got {self.max_tangent_angle!r}")
        check_int("max_newton_iterations", self.max_newton_iterations, 1, 100)
        for name in ("locate", "regulated"):
            check_bool(name, getattr(self, name))


@dataclass(frozen=True)
class ContinuationPoint(Generic[GaitT]):
    """One accepted point of a gait family.

    Attributes
    ----------
    gait : GaitResult or WalkingGait
        The verified gait (its parameters and target, speed or energy, carry the parameter value).
    parameter_value : float
        The continuation parameter here (SI units, angles in rad).
    arclength : float
        Cumulative chord length from the start in the scaled coordinates (dimensionless).
    tangent : tuple of float
        Unit tangent (d/dsigma of the scaled coordinates, last entry the parameter's).
    """

    gait: GaitT
    parameter_value: float
    arclength: float
    tangent: Tuple[float, ...]

    @property
    def torque(self) -> Optional[float]:
        """Hip torque tau (N m); None for a walking step (the walker has no hip torque)."""
        return getattr(self.gait, "torque", None)


@dataclass(frozen=True)
class SpecialPoint(Generic[GaitT]):
    """A fold, stability change or period doubling located on the family.

    Attributes
    ----------
    type : str
        One of :data:`SPECIAL_TYPES`.
    parameter_value : float
        Parameter at the special point (SI units, angles in rad).
    torque : float or None
        Hip torque there (N m); None on a walking family.
    arclength : float
        Arclength from the start (scaled coordinates), chord through the located point.
    gait : GaitResult or WalkingGait
        The verified gait at the located point (or at the nearer bracketing point when not located).
    interval : tuple of int
        Indices (i, i + 1) of the accepted points that bracket it.
    located : bool
        True when the point was located to ``locate_tolerance``.
    description : str
        What crosses: e.g. "stable -> unstable, real multiplier through +1".
    """

    type: SpecialType
    parameter_value: float
    torque: Optional[float]
    arclength: float
    gait: GaitT
    interval: Tuple[int, int]
    located: bool
    description: str


@dataclass(frozen=True)
class ContinuationResult(Generic[GaitT]):
    """A followed gait family.

    Attributes
    ----------
    parameter : str
        Name of the continuation parameter (see :data:`PARAMETERS`).
    unit : str
        Its unit.
    start_value, target : float
        Start and requested end value of the parameter.
    points : tuple of ContinuationPoint
        Accepted points in order along the family, the start first; every gait verified.
    special_points : tuple of SpecialPoint
        In order of arclength.
    reached_target : bool
        The family reached ``target`` (the last point is at it).
    stop_reason : str
        Why the continuation stopped (target reached, max_points, or where and why the family ended), the
        parameter named as it was given (degrees for ``landing_angle_deg``).
    rejected_steps : int
        Steps rejected by the step control.
    wall_time : float
        Seconds.
    stop_kind : str
        The same as data: ``"target"``, ``"max_points"``, ``"end"`` (beyond the last point the solutions are not
        physical gaits) or ``"stalled"`` (the step fell below ``min_step``); ``""`` when not recorded.
    stop_at : str
        The last point's parameter value as the stop reason gives it (``speed = 2.0333918 m/s``).
    """

    parameter: str
    unit: str
    start_value: float
    target: float
    points: Tuple[ContinuationPoint[GaitT], ...]
    special_points: Tuple[SpecialPoint[GaitT], ...]
    reached_target: bool
    stop_reason: str
    rejected_steps: int
    wall_time: float = field(compare=False)
    stop_kind: str = ""
    stop_at: str = ""

    @property
    def gaits(self) -> List[GaitT]:
        """The verified gaits of the points, in order."""
        return [p.gait for p in self.points]

    @property
    def parameter_values(self) -> np.ndarray:
        """Parameter values of the points (numpy array)."""
        return np.array([p.parameter_value for p in self.points])

    @property
    def folds(self) -> List[SpecialPoint[GaitT]]:
        """The special points of type "fold"."""
        return [s for s in self.special_points if s.type == "fold"]

    def rows(self, *, value_factor: float = 1.0) -> List[Row]:
        """:func:`result_rows` of this result, the parameter times ``value_factor`` (drawn by
        :func:`hipslip_casadi.presentation.bifurcation_figure`)."""
        return result_rows(self, value_factor=value_factor)

    def to_pandas(self) -> Any:
        """The family as a pandas DataFrame: a row per point and per special point, in order of arclength (the
        rows of :meth:`rows`; the column ``special_point`` tells them), the parameter's column named
        :attr:`parameter` in :attr:`unit` (SI), typed columns (``stable`` bool where every row has it), units in
        ``attrs["units"]`` (:func:`hipslip_casadi.frames.family_frame`; needs pandas)."""
        rows = [{self.parameter: r.pop("value"), **r} for r in self.rows()]
        if isinstance(self.points[0].gait, WalkingGait):  # schema "walking_family_point"
            frame = records_frame(rows, "walking_family_point", dynamic=(self.parameter,))
            frame.attrs["units"][self.parameter] = self.unit
            return frame
        return family_frame(rows, self.parameter, self.unit)

    def special(self, type_: SpecialType) -> List[SpecialPoint[GaitT]]:
        """The special points of type ``type_`` (one of :data:`SPECIAL_TYPES`)."""
        return [s for s in self.special_points if s.type == type_]


# --------------------------------------------------------------------------- CasADi functions


@functools.lru_cache(maxsize=None)
def _family_function(backend, residual, name):
    """CasADi ``(w[n], lam, base) -> (R[n], J[n x n+1])``; base = (model parameter vector, the target of the
    equations: the speed, or the energy), ``n`` the number of the equations' unknowns.

    ``J = [dR/dw, dR/dlam]`` by differentiating the backend's ``residual`` function (CVODES: forward
    sensitivities). Built once per backend and parameter name.
    """
    model = backend.equations.model
    n = model.size
    w = ca.MX.sym("w", len(backend.equations.unknowns))
    lam = ca.MX.sym("lam")
    base = ca.MX.sym("base", n + 1)
    entries = _set_parameter([base[i] for i in range(n + 1)], model, name, lam, model.symbols(base[:n]))
    p = ca.vertcat(*entries[:n])
    r = residual(w, p, entries[n])
    J = ca.jacobian(r, ca.vertcat(w, lam))
    return ca.Function(f"family_{name}", [w, lam, base], [r, J], ["w", "lam", "base"], ["R", "J"])


def _set_parameter(entries: Any, model: GaitModel, name: str, lam: Any, P: Any) -> Any:
    """``entries`` (the model's parameter vector, then the speed: numbers or CasADi scalars) with the family's
    parameter ``name`` set to ``lam``; ``relative_stiffness`` sets k = m g Krel / l0 (eq 6) from ``P``'s mass,
    gravity and leg length (a Parameters or the symbols of ``entries``)."""
    if name in GIVEN:
        entries[model.size] = lam
    elif name == "relative_stiffness":
        entries[model.index("stiffness")] = stiffness_from_relative(lam, P.mass, P.gravity, P.leg_length)
    else:
        entries[model.index(name)] = lam
    return entries


class _StepFailed(Exception):
    """A corrector or verification failure inside the continuation (a rejected step).

    ``invalid`` is True when the point solves the gait equations but is not a
    physical gait (InvalidGaitError): the family leaves the set of valid gaits.
    """

    def __init__(self, message, invalid=False):
        super().__init__(message)
        self.invalid = invalid


@dataclass(frozen=True)
class _Label:
    """How messages name a parameter value: in the spelling and unit the caller gave (``landing_angle_deg``
    in degrees), from the SI value the continuation works in."""

    name: str
    unit: str
    factor: float = 1.0

    def __call__(self, value: float, fmt: str = ".8g") -> str:
        return f"{self.name} = {value / self.factor:{fmt}} {self.unit}"


class _Curve:
    """The scaled problem for one start gait and parameter."""

    def __init__(self, start, name, target, options, backend, label):
        self.name = name
        self.label = label
        # (unit, low, high, low_open), checked every step
        self.range = continuation_parameters(start.equations.model)[name]
        self.options = options
        self.params0 = start.parameters
        self.speed0 = float(start.target)  # the target of equation 3: the speed, or the energy where it is given
        self.equations = start.equations
        self.model = start.equations.model
        self.backend = backend
        self.n = len(self.equations.unknowns)  # the unknowns; the scaled parameter is x[n]
        self.durations = tuple(self.equations.duration_indices)
        residual = backend.residual_function()
        # without a differentiable residual (the compiled discrete map) dR/dlambda is a central difference
        self.compiled = residual is None
        if not self.compiled:
            self.fun = _family_function(backend, residual, name)
        self.base = np.r_[self.model.vector(self.params0), self.speed0]
        w0 = start.unknowns()
        self.wscale = np.maximum(np.abs(w0), 1e-3)
        lam0 = parameter_value(self.params0, self.speed0, name, self.model)
        self.linear = _linear(self.model, name)
        self.cref = max(abs(lam0), abs(target)) if self.linear else 1.0
        self.evaluations = 0

    # scaled parameter <-> value
    def s_of(self, lam):
        return lam / self.cref if self.linear else math.log(lam)

    def lam_of(self, s):
        return s * self.cref if self.linear else math.exp(s)

    def x_of(self, w, lam):
        return np.r_[np.asarray(w, float) / self.wscale, self.s_of(lam)]

    def split(self, x):
        return x[:self.n] * self.wscale, self.lam_of(float(x[self.n]))

    def evaluate(self, x):
        """(R, J_scaled) at scaled x; raises _StepFailed."""
        w, lam = self.split(x)
        if not (np.all(np.isfinite(x)) and all(w[i] > 0 for i in self.durations)):
            raise _StepFailed("the corrector left the region of gaits (non-finite point or a phase's duration "
                              "<= 0)")
        _, low, high, low_open = self.range
        if not (lam > low if low_open else lam >= low) or not lam < high:
            raise _StepFailed(f"{self.label(lam, '.6g')} is outside its range")
        self.evaluations += 1
        if self.compiled:
            R, J = self._compiled_evaluate(w, x[self.n])
        else:
            try:
                with captured_stderr():
                    R, J = self.fun(w, lam, self.base)
            except RuntimeError:
                raise _StepFailed("the stance integration failed at a trial point") from None
            R = np.array(R, float).ravel()
            J = np.array(J, float)
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(J))):
            raise _StepFailed("the residual is NaN at a trial point (no touchdown after liftoff)")
        Js = J.copy()
        Js[:, :self.n] *= self.wscale
        if not self.compiled:  # the compiled column is d/ds already
            Js[:, self.n] *= self.cref if self.linear else lam
        return R, Js

    def inputs(self, lam):
        """The (model parameter vector, speed) of the family at parameter value ``lam`` (numbers)."""
        entries = _set_parameter(self.base.copy(), self.model, self.name, lam, self.params0)
        n = self.model.size
        return entries[:n], float(entries[n])

    def _compiled_evaluate(self, w, s):
        """(R, [dR/dw, dR/ds]) of the compiled discrete map at unknowns w and scaled parameter s."""
        p, v = self.inputs(self.lam_of(s))
        out = self.backend.evaluate(w, p, v)
        R, Jw = out["residual"], out["jacobian"]
        rates = []
        for ds in (LAMBDA_STEP, -LAMBDA_STEP):
            pd, vd = self.inputs(self.lam_of(s + ds))
            rates.append(self.backend.evaluate(w, pd, vd)["residual"])
        return R, np.column_stack([Jw, (rates[0] - rates[1]) / (2.0 * LAMBDA_STEP)])

    def correct(self, x_pred, normal, max_dist):
        """Newton on [R(x); normal . (x - x_pred)] = 0. Returns (x, Js, iterations).

        Converged when the re-evaluated residual is below ``newton_tolerance``.
        The stride map carries integrator noise (CVODES step-sequence changes
        move it by up to ~1e-8 in places), so when Newton stagnates the best
        iterate is returned if its residual is below ``noise_tolerance``; it is
        verified like every other point.
        """
        opts = self.options
        x = np.array(x_pred, float)
        best = None
        rn_prev = math.inf
        for it in range(opts.max_newton_iterations + 1):
            R, Js = self.evaluate(x)
            rn = float(np.abs(R).max())
            if rn <= opts.newton_tolerance:
                return x, Js, it
            if it >= 1 and (best is None or rn < best[0]):  # iterates from it = 1 satisfy the plane equation
                best = (rn, x, Js, it)
            stagnating = it >= 2 and rn > 0.25 * rn_prev
            if best is not None and best[0] <= opts.noise_tolerance and (stagnating or it == opts.max_newton_iterations):
                return best[1], best[2], best[3]
            if it == opts.max_newton_iterations:
                break
            rn_prev = rn
            A = np.vstack([Js, normal])
            b = np.r_[R, normal @ (x - x_pred)]
            try:
                dx = np.linalg.solve(A, -b)
            except np.linalg.LinAlgError:
                raise _StepFailed("singular corrector matrix") from None
            x = x + dx
            if np.linalg.norm(x - x_pred) > max_dist:
                raise _StepFailed("the corrector moved too far from the prediction (possible branch jump)")
        raise _StepFailed(f"the corrector did not converge in {opts.max_newton_iterations} iterations "
                          f"(residual {rn:.2g})")

    def gait_at(self, x):
        """Verified gait (GaitResult or WalkingGait) at scaled x; raises _StepFailed."""
        return self.gait_with_value(x, self.split(x)[1])

    def gait_with_value(self, x, lam):
        """Verified gait at the unknowns of x with the parameter exactly ``lam``."""
        w, _ = self.split(x)
        try:
            params, speed = with_parameter(self.params0, self.speed0, self.name, lam, self.model)
            return verify_gait(params, speed, w, status="continuation", backend=self.backend)
        except (GaitNotFoundError, ParameterError) as err:
            raise _StepFailed(f"the point failed verification: {err}",
                              invalid=isinstance(err, InvalidGaitError)) from None


def _null_vector(Js, orient):
    """Unit null vector of the n x (n + 1) Jacobian, with a non-negative dot product with ``orient``."""
    _, _, vt = np.linalg.svd(Js)
    t = vt[-1]
    if t @ orient < 0:
        t = -t
    return t


# --------------------------------------------------------------------------- test functions


def _char_values(mults):
    """(chi(+1), chi(-1)) of the 2x2 map from its multipliers: chi(z) = z^2 - tr z + det."""
    z1, z2 = (complex(*m) for m in mults)
    tr = (z1 + z2).real
    det = (z1 * z2).real
    return 1.0 - tr + det, 1.0 + tr + det


#: The test function of a walking family's stability boundary: the largest eigenvalue modulus minus 1 (its zero is
#: named after the eigenvalues there: :func:`_boundary_type`).
_BOUNDARY = "stability_boundary"


def _tests(gait, tangent, regulated):
    """Test functions whose sign changes mark special points (keyed by a :data:`SPECIAL_TYPES` name, or
    :data:`_BOUNDARY` for a walking family's)."""
    if isinstance(gait, WalkingGait):  # the 2-D map on the energy surface: no regulated map, no torque
        return {"fold": float(tangent[-1]), _BOUNDARY: gait.max_eigenvalue_modulus - 1.0}
    slope = gait.apex_map_slope
    if slope is not None:  # a conservative stride at fixed energy: the map on the energy surface (1-D)
        out = {"fold": float(tangent[-1]), "stability_change": abs(slope) - 1.0, "period_doubling": 1.0 + slope}
    else:
        out = {
            "fold": float(tangent[-1]),
            "stability_change": gait.max_multiplier - 1.0,
            "period_doubling": _char_values(gait.floquet_multipliers)[1],
        }
    if regulated:
        out["regulated_stability_change"] = gait.regulated_max_multiplier - 1.0
        out["regulated_period_doubling"] = _char_values(gait.regulated_multipliers)[1]
    return out


def _describe_boundary(type_, ga, gb):
    """What crosses at a walking family's stability boundary (:func:`_boundary_type`)."""
    how = "self-stable -> unstable" if ga.stable else "unstable -> self-stable"
    via = {"neimark_sacker": "a complex pair of the return map's eigenvalues through the unit circle "
                             "(Neimark-Sacker)",
           "period_doubling": "a real eigenvalue of the return map through -1",
           "branch_point": "a real eigenvalue of the return map through +1, the family not turning (a branch "
                           "point: another family of gaits crosses this one)",
           "fold": "a real eigenvalue of the return map through +1 at a turning point"}[type_]
    return f"{how}, {via}"


def _describe(type_, ga, gb, name):
    if type_ == _BOUNDARY:
        return ""  # named once located (_describe_boundary)
    if type_ == "fold":
        return f"turning point in {name}"
    if type_.endswith("stability_change"):
        reg = type_.startswith("regulated")
        sa = ga.regulated_stable if reg else ga.stable
        if not reg and ga.apex_map_slope is not None and gb.apex_map_slope is not None:
            how = "self-stable -> unstable" if abs(ga.apex_map_slope) < 1 else "unstable -> self-stable"
            via = "+1" if ga.apex_map_slope > 0 else "-1"
            return f"{how} at fixed energy, the apex map's slope through {via}"
        mults_a = ga.regulated_multipliers if reg else ga.floquet_multipliers
        mults_b = gb.regulated_multipliers if reg else gb.floquet_multipliers
        how = ("stable -> unstable" if sa else "unstable -> stable")
        pa, pb = _char_values(mults_a), _char_values(mults_b)
        if pa[0] * pb[0] < 0:
            via = "a real multiplier through +1"
        elif pa[1] * pb[1] < 0:
            via = "a real multiplier through -1"
        else:
            via = "a complex pair through the unit circle"
        return f"{'regulated map ' if reg else ''}{how}, {via}"
    reg = type_.startswith("regulated")
    return f"{'regulated map: ' if reg else ''}a real multiplier through -1"


# --------------------------------------------------------------------------- main routine


def continue_gait(start: GaitT, parameter: str, to: float, *, max_points: int = 200,
                  step: Optional[float] = None, options: Optional[ContinuationOptions] = None,
                  backend: BackendSpec = None) -> ContinuationResult[GaitT]:
    """Follow the gait family of ``start`` in one parameter by pseudo-arclength continuation.

    Parameters
    ----------
    start : GaitResult or WalkingGait
        A verified gait on the family (e.g. from :func:`solve_gait`); re-verified here. A walking step
        (``solve_gait(params, energy=..., model=SpringMassWalking())``) is followed at its energy (or in it, the
        parameter ``"energy"``), every point a verified :class:`~hipslip_casadi.gait.WalkingGait`; its special
        points come from the eigenvalues of its 2-D return map (the largest modulus through 1: "neimark_sacker",
        "branch_point", "fold" or "period_doubling") and from the family's turning points ("fold").
    parameter : str
        One of :func:`continuation_parameters` of the start's model, by its canonical name or any
        spelling :func:`~hipslip_casadi.vocabulary.resolve_parameter` reads (``krel``, ``relative-stiffness``):
        "speed" (m/s), "gravity" (m/s^2), "mass" (kg), "stiffness" (N/m), "relative_stiffness" (Krel;
        k = m g Krel / l0 at fixed m, g, l0), "damping" (Ns/m^2 bilinear, Ns/m linear), "landing_angle"
        (rad), "leg_length" (m; k fixed) or a parameter of the model's own; the result names it canonically.
        A view of one in another unit, "landing_angle_deg", follows "landing_angle" with ``to`` and every
        message in degrees (the result in rad).
    to : float
        Target value of the parameter (in the unit of the name given); must differ from the start's.
    max_points : int
        Largest number of points, the start included (>= 2). Default 200.
    step : float, optional
        First arclength step in the scaled coordinates (relative change, 0.01 ~ 1%).
        Default 0.01 (or ``options.max_step`` if smaller); a larger step than ``options.max_step`` is an
        error. The step then adapts between ``options.min_step`` and ``options.max_step``.
    options : ContinuationOptions, optional
    backend : str, GaitBackend or callable, optional
        The backend the family is followed and verified on (:func:`hipslip_casadi.backend_for`); default the
        one ``options.solver`` selects (its tolerances are the points' standard either way).

    Returns
    -------
    ContinuationResult
        Every point and special point verified. It stops at ``to``, at
        ``max_points``, or where the family ends (``stop_reason`` says where and why).

    Raises
    ------
    ParameterError
        Invalid input (unknown parameter, ``to`` out of range or equal to the start).
    ContinuationError
        Not a single step succeeded from the start.
    """
    t_start = time.perf_counter()
    options = ContinuationOptions() if options is None else options
    name, unit, label, to, lam0, h = _check_inputs(start, parameter, to, max_points, step, options)
    equations: Any = start.equations  # GaitEquations or a phased model's WalkingEquations: the same door
    curve = _Curve(start, name, to, options, backend_for(backend, options=options.solver, equations=equations), label)
    walk = _Walk(curve, start, lam0, to, h)
    stop = walk.run(max_points)
    if len(walk.points) == 1:
        raise ContinuationError(
            f"no continuation step succeeded from {label(lam0, 'g')}",
            tried=f"{walk.rejected} steps down to {options.min_step:g}; last failure: {walk.last_failure}",
        )
    walk.specials.sort(key=lambda sp: sp.arclength)
    return ContinuationResult(
        parameter=name,
        unit=unit,
        start_value=lam0,
        target=to,
        points=tuple(walk.points),
        special_points=tuple(walk.specials),
        reached_target=walk.reached,
        stop_reason=stop,
        rejected_steps=walk.rejected,
        wall_time=time.perf_counter() - t_start,
        stop_kind=walk.stop_kind,
        stop_at=walk.stop_at,
    )


def _check_inputs(start, parameter, to, max_points, step, options):
    """``(name, unit, label, to, start value, first step)`` of :func:`continue_gait`'s arguments, checked: the
    continuation parameter and its unit (SI), how messages name its values (the name and unit given), ``to`` in
    SI."""
    if not isinstance(options, ContinuationOptions):
        raise ParameterError(f"options must be a ContinuationOptions, got {type(options).__name__}")
    if not isinstance(start, (GaitResult, WalkingGait)):
        raise ParameterError(f"start must be a GaitResult or WalkingGait (e.g. from solve_gait), got "
                             f"{type(start).__name__}")
    model = start.equations.model
    vocab = vocabulary(model)
    family = continuation_parameters(model)
    given = resolve_parameter(parameter, model, among=[n for n, v in vocab.items() if v.si_name in family])
    spec = vocab[given]
    name = spec.si_name
    given_unit, low, high, low_open = spec.range
    to = check_real("to", to, given_unit, low=low, high=high, low_open=low_open) * spec.factor
    if name == "damping" and isinstance(start, WalkingGait):
        raise ParameterError(f"{model.name} has no leg damping (it must be 0): follow another parameter")
    unit = model.damping_unit if name == "damping" else vocab[name].unit  # damping: the start's law's
    label = _Label(given, unit if spec.factor == 1.0 else given_unit, spec.factor)
    if name in GIVEN and name != start.equations.given:
        raise ParameterError(f"the gait's equations fix its {start.equations.given}, not its {name} (which they "
                             f"measure): follow {start.equations.given} or another parameter")
    lam0 = parameter_value(start.parameters, start.target, name, model)
    if to == lam0:
        raise ParameterError(f"to must differ from the start value {label(lam0, 'g')}")
    if not (isinstance(max_points, int) and not isinstance(max_points, bool) and 2 <= max_points <= 100_000):
        raise ParameterError(f"max_points must be an integer in [2, 100000], got {max_points!r}")
    if step is None:  # the default first step, never above the largest step
        step = min(0.01, options.max_step)
    step = check_real("step", step, "(scaled arclength)", low=0.0, high=1.0)
    if step > options.max_step:
        raise ParameterError(f"step ({step:g}) must not exceed max_step ({options.max_step:g}); raise max_step "
                             "or lower step")
    return name, unit, label, to, lam0, max(step, options.min_step * 2)


class _Walk:
    """The accepted points of one continuation, its special points, the step length and the failures so far."""

    def __init__(self, curve, start, lam0, to, h):
        self.curve, self.options, self.to, self.h = curve, curve.options, to, h
        self.stop_kind = ""
        self.s_to = curve.s_of(to)
        x = curve.x_of(start.unknowns(), lam0)
        try:
            gait = curve.gait_with_value(x, lam0)
            _, Js = curve.evaluate(x)
        except _StepFailed as err:
            raise ContinuationError(f"the start gait does not verify with these options: {err}") from None
        direction = np.zeros(x.size)
        direction[-1] = 1.0 if self.s_to > x[-1] else -1.0
        t = _null_vector(Js, direction)
        if abs(t[-1]) < 1e-12:
            t = t + 1e-6 * direction
            t /= np.linalg.norm(t)
        self.points = [ContinuationPoint(gait, lam0, 0.0, tuple(float(v) for v in t))]
        self.xs = [x]
        self.tests = [_tests(gait, t, self.options.regulated)]
        self.specials = []
        self.rejected = 0
        self.last_failure = ""
        self.reached = False
        self.x, self.t = x, t

    def run(self, max_points):
        """Step until the target, the end of the family or ``max_points``; returns why it stopped."""
        while len(self.points) < max_points:
            stop = self._advance()
            if stop is not None:
                return stop
        self.stop_kind = "max_points"
        return f"max_points = {max_points} reached at {self.stop_at}"

    @property
    def stop_at(self) -> str:
        """The last point's parameter value as messages give it (``speed = 2.03 m/s``)."""
        return self.curve.label(self.points[-1].parameter_value)

    def _reject(self, err):
        """Count a failed step and halve the step; the stop reason once it is below ``min_step``, else None."""
        self.rejected += 1
        self.last_failure = str(err)
        self.h /= 2.0
        if self.h >= self.options.min_step:
            return None
        last = self.points[-1]
        here = self.stop_at if last.torque is None else f"{self.stop_at} (torque {last.torque:.6g} N m)"
        self.stop_kind = "end" if err.invalid else "stalled"
        if err.invalid:
            return (f"the family ends at {here}: beyond it the solutions are not physical gaits "
                    f"({self.last_failure.replace('the point failed verification: ', '')})")
        return (f"the family could not be continued past {here}: step below {self.options.min_step:g}; "
                f"last failure: {self.last_failure}")

    def _advance(self):
        """One predictor-corrector step; the stop reason when the family stops here, else None."""
        curve, options, x, t = self.curve, self.options, self.x, self.t
        x_pred = x + self.h * t
        try:
            x_new, Js_new, iters = curve.correct(x_pred, t, options.max_corrector_distance * self.h)
            t_new = _null_vector(Js_new, t)
            angle = math.acos(min(1.0, abs(float(t_new @ t))))
            if angle > options.max_tangent_angle:
                raise _StepFailed(f"the tangent turned by {math.degrees(angle):.1f} deg")
            gait_new = curve.gait_at(x_new)
        except _StepFailed as err:
            return self._reject(err)
        if (x_new[-1] - self.s_to) * (x[-1] - self.s_to) <= 0.0:  # target crossed: the last point exactly at `to`
            end = self._at_target(x, x_new)
            if end is None:
                return None
            x_new, gait_new, t_new = end
            self.reached = True
        sigma = self.points[-1].arclength + float(np.linalg.norm(x_new - x))
        lam_new = self.to if self.reached else curve.lam_of(float(x_new[-1]))
        self.points.append(ContinuationPoint(gait_new, lam_new, sigma, tuple(float(v) for v in t_new)))
        self.xs.append(x_new)
        self.tests.append(_tests(gait_new, t_new, options.regulated))
        self.specials.extend(_detect(curve, len(self.points) - 2, self.points, self.xs, self.tests, options))
        self.x, self.t = x_new, t_new
        if self.reached:
            self.stop_kind = "target"
            return f"reached {curve.label(self.to, 'g')}"
        if iters <= 2:
            self.h = min(self.h * options.growth, options.max_step)
        elif iters >= 5:
            self.h = max(self.h / options.growth, options.min_step)
        return None

    def _at_target(self, x, x_new):
        """``(x, gait, tangent)`` of the point exactly at the target between x and x_new, or None (the step
        rejected and halved)."""
        curve = self.curve
        theta = (self.s_to - x[-1]) / (x_new[-1] - x[-1])
        guess = x + theta * (x_new - x)
        guess[-1] = self.s_to
        e = np.zeros(x.size)
        e[-1] = 1.0
        try:
            x_end, Js_end, _ = curve.correct(guess, e, max(self.options.max_corrector_distance * self.h, 1e-3))
            x_end[-1] = self.s_to
            gait_end = curve.gait_with_value(x_end, self.to)
        except _StepFailed as err:  # pragma: no cover - the bracketing points are verified
            self.rejected += 1
            self.last_failure = str(err)
            self.h /= 2.0
            return None
        return x_end, gait_end, _null_vector(Js_end, self.t)


def _changes(ta, tb, key):
    """Whether test function ``key`` changes sign from ``ta`` to ``tb`` (both tests' dicts)."""
    if key not in ta or key not in tb:
        return False
    fa, fb = ta[key], tb[key]
    return fa * fb < 0.0 or (fb == 0.0 and fa != 0.0)


def _detect(curve, i, points, xs, tests, options):
    """Special points between accepted points i and i + 1."""
    ta, tb = tests[i], tests[i + 1]
    found = []
    for key in (*SPECIAL_TYPES, _BOUNDARY):
        if not _changes(ta, tb, key):
            continue
        sp = _locate(curve, key, i, points, xs, ta[key], tb[key], options)
        if key == _BOUNDARY and sp.type == "fold" and _changes(ta, tb, "fold"):
            continue  # the real eigenvalue through +1 of the turning point: the fold found by its own test
        found.append(sp)
    return found


def _boundary_type(gait, fold_between):
    """What a walking family's stability boundary is, from the eigenvalues at it (the largest modulus 1): a complex
    pair -> "neimark_sacker"; a real eigenvalue -1 -> "period_doubling"; +1 -> "fold" where the family turns
    there (``fold_between``), else "branch_point" (the family passes on: another crosses it there)."""
    re, im = gait.eigenvalues[0]
    if im != 0.0:
        return "neimark_sacker"
    if re < 0.0:
        return "period_doubling"
    return "fold" if fold_between else "branch_point"


def _test_value(type_, gait, tangent):
    return _tests(gait, tangent, True)[type_]


#: Step of the central differences of a walking family's boundary test in the scaled coordinates.
_BOUNDARY_STEP = 1e-5
#: Damping of the boundary's Newton steps: singular values below this fraction of the largest are filtered (a
#: Levenberg-Marquardt step), so the direction in which neither the equations nor the test change (the branch
#: point's) is left alone instead of amplifying the integrator's noise (measured at Geyer's set-up: undamped, the
#: steps bounce by 5e-5 with |R| ~ 1e-9 and f ~ 1e-8; damped, f ~ 1e-12 in two steps at |R| ~ 4e-10).
_BOUNDARY_DAMPING = 1e-5


def _boundary_value(curve, x):
    """A walking family's boundary test (the largest eigenvalue modulus minus 1) at scaled ``x``, from the backend's
    Jacobians as the verification computes it (:func:`~hipslip_casadi.gait.walking_map_eigenvalues`); raises
    _StepFailed."""
    w, lam = curve.split(x)
    p, target = curve.inputs(lam)
    try:
        with captured_stderr():
            out = curve.backend.evaluate(w, p, target, jacobian=True)
    except RuntimeError:
        raise _StepFailed("the step's integration failed at a trial point") from None
    eig = walking_map_eigenvalues(out["jacobian"], out["map_jacobian"])
    value = max(math.hypot(*e) for e in eig) - 1.0
    if not math.isfinite(value):
        raise _StepFailed("the return map's eigenvalues are not finite at a trial point")
    return value


def _refine_boundary(curve, best, length, options):
    """``(x, gait, f)`` of a walking family's stability boundary from ``best`` (its Illinois iterate): damped Newton
    on ``[R(x); f(x)] = 0`` (``f`` the boundary test, its gradient by central differences), or ``best`` if that
    does not reach ``locate_tolerance`` with a verified gait.

    Where another family crosses this one (a branch point: a real eigenvalue +1, the family not turning) the point
    on the family is determined only to the integrator's noise along the other family, in which ``f`` changes at
    first order: the Illinois iteration on the chord stalls at ``f`` ~ 1e-4 there (measured), whereas a point with
    ``f = 0`` and ``R`` within the solver's ``residual_tolerance`` lies within that noise of the branch point."""
    x = np.array(best[0], float)
    n = x.size
    for _ in range(8):
        try:
            R, Js = curve.evaluate(x)
            f = _boundary_value(curve, x)
            if float(np.abs(R).max()) <= options.solver.residual_tolerance and abs(f) <= options.locate_tolerance:
                gait = curve.gait_at(x)
                return x, gait, _test_value(_BOUNDARY, gait, np.zeros(n))
            grad = np.array([(_boundary_value(curve, x + _BOUNDARY_STEP * e)
                              - _boundary_value(curve, x - _BOUNDARY_STEP * e)) / (2.0 * _BOUNDARY_STEP)
                             for e in np.eye(n)])
            U, S, Vt = np.linalg.svd(np.vstack([Js, grad]))
        except (_StepFailed, np.linalg.LinAlgError):
            return best
        dx = -Vt.T @ (S / (S ** 2 + (_BOUNDARY_DAMPING * S[0]) ** 2) * (U.T @ np.r_[R, f]))
        if not np.isfinite(dx).all() or np.linalg.norm(x + dx - best[0]) > 0.5 * length:
            return best
        x = x + dx
    return best


def _hermite(xa, xb, ta, tb, theta):
    """The cubic Hermite curve from xa (tangent ta) to xb (tb) at chord fraction ``theta``: the corrector's guess
    when locating, O(h^4) from the family (a linear one, O(h^2), may land on another family crossing this one at
    a branch point)."""
    length = float(np.linalg.norm(xb - xa))
    t2, t3 = theta * theta, theta ** 3
    return ((2 * t3 - 3 * t2 + 1) * xa + (t3 - 2 * t2 + theta) * length * ta + (3 * t2 - 2 * t3) * xb
            + (t3 - t2) * length * tb)


def _locate(curve, type_, i, points, xs, fa, fb, options):
    """Locate the zero of one test function between points i and i + 1 (Illinois iteration)."""
    xa, xb = xs[i], xs[i + 1]
    pa, pb = points[i], points[i + 1]
    chord = xb - xa
    length = float(np.linalg.norm(chord))
    d = chord / length
    ta, tb = np.asarray(pa.tangent), np.asarray(pb.tangent)
    description = _describe(type_, pa.gait, pb.gait, curve.name)
    # Illinois iteration on theta in [0, 1] (fraction of the chord): (a, fa_) and (b, fb_) bracket the zero
    a, b, fa_, fb_ = 0.0, 1.0, fa, fb
    best = None
    located = False
    if options.locate:
        for _ in range(60):
            theta = b - fb_ * (b - a) / (fb_ - fa_)
            if not (min(a, b) < theta < max(a, b)):
                theta = 0.5 * (a + b)
            try:
                x, Js, _ = curve.correct(_hermite(xa, xb, ta, tb, theta), d, max(0.5 * length, 1e-6))
                gait = curve.gait_at(x)
            except _StepFailed:
                break
            f = _test_value(type_, gait, _null_vector(Js, d))
            best = (x, gait, f)
            if abs(f) <= options.locate_tolerance:
                located = True
                break
            if f * fb_ < 0:
                a, fa_ = b, fb_
            else:
                fa_ *= 0.5
            b, fb_ = theta, f
            if abs(b - a) <= options.locate_tolerance:
                located = True
                break
    if type_ == _BOUNDARY and best is not None and not abs(best[2]) <= options.locate_tolerance:
        best = _refine_boundary(curve, best, length, options)
        located = abs(best[2]) <= options.locate_tolerance
    if best is None:
        near_a = abs(fa) <= abs(fb)
        gait = pa.gait if near_a else pb.gait
        x = xa if near_a else xb
        located = False
    else:
        x, gait, _ = best
    lam = curve.lam_of(float(x[-1]))
    if type_ == _BOUNDARY:
        type_ = _boundary_type(gait, pa.tangent[-1] * pb.tangent[-1] < 0.0)
        description = _describe_boundary(type_, pa.gait, pb.gait)
    return SpecialPoint(
        type=type_,
        parameter_value=lam,
        torque=getattr(gait, "torque", None),
        arclength=pa.arclength + float(np.linalg.norm(x - xa)),
        gait=gait,
        interval=(i, i + 1),
        located=located,
        description=description,
    )


# --------------------------------------------------------------------------- table and figure

#: Columns of :func:`result_rows` (schema ``"family_point"``; the parameter's own column comes first, named after
#: it on the command line).
CSV_COLUMNS = (
    "point", "special_point", "arclength", "torque", "touchdown_vx", "touchdown_vy", "stance_time", "flight_time",
    "stride_time", "step_length", "positive_work", "max_multiplier", "multiplier_1_re", "multiplier_1_im",
    "multiplier_2_re", "multiplier_2_im", "stable", "regulated_max_multiplier", "regulated_multiplier_1_re",
    "regulated_multiplier_1_im", "regulated_multiplier_2_re", "regulated_multiplier_2_im", "regulated_stable",
    "residual",
)


#: Columns of :func:`result_rows` of a walking family (schema ``"walking_family_point"``; the parameter's own column
#: first): the step's unknowns, its mean speed, step time and length, its return map's eigenvalues, the apex offset
#: (0: a symmetric gait) and the residual.
WALKING_COLUMNS = ("point", "special_point", "arclength", *WALKING_GAIT_COLUMNS)
register(Schema(
    "walking_family_point", "continuation.csv of hipslip continue --model spring-mass-walking, family.rows",
    "One walking step of a family, or a located special point. The first column is the continued parameter, "
    "named as on the command line (landing_angle_deg, stiffness, energy, ...).",
    use("{parameter}", "point", "special_point", "arclength", *WALKING_GAIT_FIELDS), table=True))


register(Schema(
    "walking_special_point", "family.special_points of a walking family",
    "A stability boundary (Neimark-Sacker, branch point, period doubling) or fold located on a walking family.",
    use("type", "parameter_value", "arclength", "located", "max_eigenvalue_modulus", "eigenvalue_{i}_re",
        "eigenvalue_{i}_im", "apex_offset", "between_points", "description")))
register(Schema(
    "walking_family", "hipslip continue --json (with rows) and summary.json of a walking model's family",
    "A walking family followed in one parameter; its points are in continuation.csv (and in rows with --json).",
    use("kind", "parameter", "unit", "start_value", "target", "reached_target", "stop_reason", "points",
        "rejected_steps", "backend", "max_residual", "all_points_verified", "start_parameters", "start_speed",
        "start_energy",
        Field("special_points", "", "objects", "The special points located on the family.",
              schema="walking_special_point"),
        "wall_time", "files", "rows", "provenance", optional=("files", "rows"))))


def _eigenvalue_record(gait):
    """``eigenvalue_{i}_re``, ``eigenvalue_{i}_im`` of a walking gait (as its ``to_dict``)."""
    return {f"eigenvalue_{i}_{part}": v for i, pair in enumerate(gait.eigenvalues, 1)
            for part, v in zip(("re", "im"), pair)}


def walking_special_record(point: "SpecialPoint[WalkingGait]", *, value_factor: float = 1.0) -> Dict[str, Any]:
    """A walking family's special point as a dict of schema ``"walking_special_point"`` (the parameter times
    ``value_factor``).

    Parameters
    ----------
    point : SpecialPoint
        Of a walking family (its gait a :class:`~hipslip_casadi.gait.WalkingGait`).
    value_factor : float
        Multiplies the parameter value (e.g. 180/pi for degrees).
    """
    g = point.gait
    return {"type": point.type, "parameter_value": point.parameter_value * value_factor,
            "arclength": point.arclength, "located": point.located,
            "max_eigenvalue_modulus": g.max_eigenvalue_modulus,
            **_eigenvalue_record(g),
            "apex_offset": g.apex_offset, "between_points": list(point.interval), "description": point.description}


def _walking_row(gait, value, arclength, point, label):
    return {"point": point, "special_point": label, "value": value, "arclength": arclength,
            **walking_gait_columns(gait)}


def _row(gait, value, arclength, point, label):
    if isinstance(gait, WalkingGait):
        return _walking_row(gait, value, arclength, point, label)
    return {
        "point": point, "special_point": label, "value": value, "arclength": arclength,
        "torque": gait.torque, "touchdown_vx": gait.touchdown_velocity[0], "touchdown_vy": gait.touchdown_velocity[1],
        "stance_time": gait.stance_time, "flight_time": gait.flight_time, "stride_time": gait.stride_time,
        "step_length": gait.step_length, "positive_work": gait.positive_work,
        **multiplier_record("", gait.floquet_multipliers), "stable": gait.stable,
        **multiplier_record("regulated_", gait.regulated_multipliers), "regulated_stable": gait.regulated_stable,
        "residual": gait.residual,
        # a family of given energy: its measured speed and the slope of its map at fixed energy (ENERGY_COLUMNS)
        **({} if gait.apex_map_slope is None else {"speed": gait.speed, "apex_map_slope": gait.apex_map_slope}),
    }


#: The columns a family of conservative gaits of given energy adds after :data:`CSV_COLUMNS`.
ENERGY_COLUMNS = ("speed", "apex_map_slope")


def result_rows(result: "ContinuationResult[Any]", *, value_factor: float = 1.0) -> List[Row]:
    """Rows of a ContinuationResult ``result`` (dicts of schema ``"family_point"``, ``"walking_family_point"`` for a
    walking family (:data:`WALKING_COLUMNS`), key ``"value"`` for the
    parameter times ``value_factor``) of every point and located special point, in order of arclength; special points have an empty ``point`` and a
    ``special_point`` label."""
    rows = [(p.arclength, 0, _row(p.gait, p.parameter_value * value_factor, p.arclength, i, ""))
            for i, p in enumerate(result.points)]
    rows += [(s.arclength, 1, _row(s.gait, s.parameter_value * value_factor, s.arclength, None,
                                   s.type if s.located else s.type + " (bracketed)"))
             for s in result.special_points]
    rows.sort(key=lambda r: (r[0], r[1]))
    return [r[2] for r in rows]
