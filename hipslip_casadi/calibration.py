"""Calibration of the model's free parameters to measured data: weighted least squares with exact gradients.

A target (:class:`CalibrationTarget`) is a set of points, each one quantity of one
mass/gravity condition given as % of the reference condition (mass and gravity
factors 1, "100/100"), with its uncertainty (one standard error of that value).
The model predicts point i as

    pred_i(theta) = 100 y_i(theta) / y_ref(theta),

with y the gait output of the point's quantity (:data:`QUANTITIES`; for ``"work"``
the positive work per stride, per second or per metre by the normalisation,
:data:`NORMALISATIONS`), solved at the parameters of its condition (mass
``m0 * mass_factor``, gravity ``g0 * gravity_factor``) and at the free parameters
theta shared by every condition (:data:`FREE_PARAMETERS`): the relative stiffness
Krel, so that k = m g Krel / l0 in each condition (eq 6), or one leg stiffness k
for all; the damping c; the landing angle beta.

The measured targets (:data:`TARGETS`, the names of ``hipslip calibrate --to``) are
made from :mod:`hipslip_casadi.datasets`: :func:`metabolic_target` (Teunissen et
al.'s metabolic cost), :func:`mechanics_target` (their unchanged contact and aerial
times) and :func:`combined_target` (both).

The fit minimises chi^2 = sum_i ((pred_i - value_i) / sigma_i)^2 by
Levenberg-Marquardt in u = ln(theta) (beta: u = beta in rad). The Jacobian
d pred / d theta comes from the implicit-function-theorem sensitivities of every
gait through its solve (:func:`hipslip_casadi.sensitivities.gait_sensitivities`:
dy/dk, dy/dc, dy/dbeta; Krel by the chain rule dk/dKrel = m g / l0), not from
finite differences.

Uncertainty. The Gauss-Newton covariance C = (J^T W J)^-1, W = diag(1/sigma_i^2),
is the covariance of the fitted parameters that the target's stated uncertainty
implies if the model were right; its label is the target's
(:attr:`CalibrationTarget.uncertainty_label`, e.g. s.e.m.). The 95% intervals
are theta +/- 1.96 sqrt(C_jj). Where the model misses the data by more than that
uncertainty (reduced chi^2 > 1) the intervals are too narrow for the misfit;
:attr:`CalibrationResult.scaled_covariance` multiplies C by the reduced chi^2, and
:func:`profile_likelihood` gives the interval where chi^2 - chi^2_min <= 3.84
without the linearisation.

Verification. Every optimum is re-solved, condition by condition, by a
continuation path of its own (the reference condition from the package's
reference gait, each other condition from that reference gait), and every gait
of it is a verified :class:`~hipslip_casadi.GaitResult`; the predictions of the
re-solved gaits must equal the fit's to :data:`VERIFY_TOLERANCE`.

No fake fit. If the best fit sits on the edge of the search box
(:attr:`FreeParameter.low`, :attr:`FreeParameter.high`) or of the gait family
(a step of any length towards lower chi^2 leaves the gaits), the target is out of
the model's reach: :class:`~hipslip_casadi.exceptions.TargetOutOfReachError`,
naming the parameter and where the fit stopped.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from .backends import BackendSpec, solve_gait
from .backends.cvodes import SolverOptions
from .datasets import ADDED_MASS_CONDITIONS, METABOLIC_UNCERTAINTY, paper_table
from .exceptions import CalibrationError, GaitNotFoundError, ParameterError, TargetOutOfReachError
from .gait import GaitOptions, GaitResult
from .interrupts import check_interrupted
from .mechanics import duty_factor, step_frequency
from .model import GaitModel, check_model, default_model
from .parameters import Parameters, check_speed
from .verdicts import Z95  # the normal quantile of a two-sided 95% interval (one definition, in verdicts)
from .sensitivities import gait_sensitivities
from .validation import check_choice, check_instance, check_int, check_real

__all__ = [
    "FreeParameter",
    "FREE_PARAMETERS",
    "STIFFNESS_LAWS",
    "NORMALISATIONS",
    "QUANTITIES",
    "VERIFY_TOLERANCE",
    "MIN_P_VALUE",
    "CHI2_95",
    "Z95",
    "TargetPoint",
    "CalibrationTarget",
    "MECHANICS_ASSUMED_SE",
    "metabolic_target",
    "mechanics_target",
    "combined_target",
    "TARGETS",
    "Prediction",
    "CalibrationResult",
    "ProfileLikelihood",
    "predict",
    "calibrate",
    "profile_likelihood",
    "chi_square_survival",
]


@dataclass(frozen=True)
class FreeParameter:
    """A parameter the calibration can fit.

    Attributes
    ----------
    name : str
    unit : str
    log : bool
        The search runs in ln(value) (a positive parameter) rather than in the value.
    low, high : float
        The search box (SI units). A best fit on its edge is out of reach
        (:class:`~hipslip_casadi.exceptions.TargetOutOfReachError`).
    """

    name: str
    unit: str
    log: bool
    low: float
    high: float


#: The parameters a calibration can fit, with the box the search explores: Krel 2-200 (human running is
#: about 10-40; the paper uses 20-25), k 1-1000 kN/m, c 1,000-100,000 (1/20 to 5 times the paper's 20,000),
#: beta 50-80 deg (the paper's 65 +/- 15). A best fit on an edge is reported as out of reach, not as a fit.
FREE_PARAMETERS = {
    "relative_stiffness": FreeParameter("relative_stiffness", "(dimensionless)", True, 2.0, 200.0),
    "stiffness": FreeParameter("stiffness", "N/m", True, 1e3, 1e6),
    "damping": FreeParameter("damping", "Ns/m^2 (bilinear) or Ns/m (linear)", True, 1e3, 1e5),
    "landing_angle": FreeParameter("landing_angle", "rad", False, math.radians(50.0), math.radians(80.0)),
}
#: How the leg stiffness follows the condition: one relative stiffness (k = m g Krel / l0, eq 6) or one stiffness k.
STIFFNESS_LAWS = ("relative_stiffness", "stiffness")
#: Work normalisation -> the gait output that ``"work"`` points compare with.
NORMALISATIONS = {
    "per-stride": "positive_work",
    "per-second": "positive_work_per_second",
    "per-metre": "positive_work_per_metre",
}
#: Quantities a target point can give (each as % of the reference condition): the positive work (by the
#: normalisation), the contact (stance), aerial (flight) and stride times, the duty factor
#: (stance / (2 x stride time): one leg's contact share of its two-step stride) and the step frequency
#: (1 / stride time; a stride of the model is one step).
QUANTITIES = ("work", "stance_time", "flight_time", "stride_time", "duty_factor", "step_frequency")
#: The re-solved optimum's predictions must equal the fit's to this (percentage points).
VERIFY_TOLERANCE = 1e-6
#: chi^2 - chi^2_min of the 95% profile-likelihood interval of one parameter (the chi^2(1) quantile 3.8415).
CHI2_95 = 3.841458820694124
#: Levenberg-Marquardt: the largest step in u per iteration (ln units, rad), the damping's start and its limit.
MAX_STEP = 0.5
LAMBDA_START = 1e-3
LAMBDA_MAX = 1e10
#: A best fit whose chi^2 is this improbable under the target's stated uncertainty (chi^2 test with the fit's
#: degrees of freedom) misses the target: out of reach, not a fit (``calibrate(..., min_p_value=0)`` accepts it).
MIN_P_VALUE = 1e-3
#: Converged when a step is at most this many Gauss-Newton standard errors of every parameter.
STEP_IN_STANDARD_ERRORS = 1e-6
#: Condition number of J^T W J (in u) above which the free parameters are not identifiable from the target.
IDENTIFIABILITY_LIMIT = 1e12


# ------------------------------------------------------------------------------------------- the target


@dataclass(frozen=True)
class TargetPoint:
    """One measured value: a quantity of one condition, as % of the reference condition.

    Parameters
    ----------
    condition : str
        Its name (e.g. ``"100/50"``, % body mass / % body weight).
    mass_factor, gravity_factor : float
        m / m0 and g / g0 of the condition (> 0).
    value : float
        The measured value, % of the reference condition.
    uncertainty : float
        One standard error of ``value`` (percentage points), > 0.
    quantity : str
        One of :data:`QUANTITIES` (default ``"work"``).
    """

    condition: str
    mass_factor: float
    gravity_factor: float
    value: float
    uncertainty: float
    quantity: str = "work"

    def __post_init__(self):
        if not isinstance(self.condition, str) or not self.condition:
            raise ParameterError(f"condition must be a non-empty name, got {self.condition!r}")
        for name in ("mass_factor", "gravity_factor"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), low=0.0, high=100.0))
        object.__setattr__(self, "value", check_real(f"value of {self.condition}", self.value, "%"))
        object.__setattr__(self, "uncertainty", check_real(f"uncertainty of {self.condition}", self.uncertainty,
                                                           "percentage points", low=0.0))
        check_choice("quantity", self.quantity, QUANTITIES)

    @property
    def factors(self) -> Tuple[float, float]:
        return (self.mass_factor, self.gravity_factor)


@dataclass(frozen=True)
class CalibrationTarget:
    """Measured values to calibrate the model to.

    Parameters
    ----------
    name : str
    points : sequence of TargetPoint
        None at the reference condition (mass and gravity factors 1): it is 100% by definition.
    uncertainty_label : str
        What the uncertainties are (e.g. ``"s.e.m., n = 10 runners"``); the covariance and the
        intervals carry this label.
    reference : str
        The reference condition's name (default ``"100/100"``).
    source : str
        Where the values come from.
    """

    name: str
    points: Tuple[TargetPoint, ...]
    uncertainty_label: str
    reference: str = "100/100"
    source: str = ""

    def __post_init__(self):
        points = tuple(self.points)
        if not points:
            raise ParameterError("a calibration target needs at least one point")
        for p in points:
            check_instance("target point", p, TargetPoint)
        object.__setattr__(self, "points", points)
        seen: Dict[str, Tuple[float, float]] = {self.reference: (1.0, 1.0)}
        keys = set()
        for p in points:
            if seen.setdefault(p.condition, p.factors) != p.factors:
                raise ParameterError(f"condition {p.condition!r} is given with two sets of mass and gravity factors")
            if p.factors == (1.0, 1.0):
                raise ParameterError(f"point {p.condition!r} is at the reference condition (mass and gravity "
                                     "factors 1), which is 100% by definition: leave it out")
            if (p.condition, p.quantity) in keys:
                raise ParameterError(f"point {p.condition!r} {p.quantity} is given twice")
            keys.add((p.condition, p.quantity))

    @property
    def conditions(self) -> Dict[str, Tuple[float, float]]:
        """``{name: (mass factor, gravity factor)}``, the reference first."""
        out = {self.reference: (1.0, 1.0)}
        for p in self.points:
            out.setdefault(p.condition, p.factors)
        return out

    @property
    def values(self) -> np.ndarray:
        return np.array([p.value for p in self.points])

    @property
    def uncertainties(self) -> np.ndarray:
        return np.array([p.uncertainty for p in self.points])

    def with_values(self, values: Sequence[float], *, name: Optional[str] = None) -> "CalibrationTarget":
        """The same points with other values (e.g. a synthetic target made by the model).

        Parameters
        ----------
        values : sequence of float
            One value per point, in the points' order and quantity (% of the reference).
        name : str, optional
            The new target's name; None: this one's.
        """
        values = list(values)
        if len(values) != len(self.points):
            raise ParameterError(f"values must have {len(self.points)} entries, got {len(values)}")
        pts = tuple(TargetPoint(p.condition, p.mass_factor, p.gravity_factor, float(v), p.uncertainty, p.quantity)
                    for p, v in zip(self.points, values))
        return CalibrationTarget(name or self.name, pts, self.uncertainty_label, self.reference, self.source)


# ------------------------------------------------------------------------------------------- the measured targets

#: The mechanics finding of Teunissen et al. (2007): with added mass alone contact and aerial time did not
#: change significantly. No means or errors are published with it, so :func:`mechanics_target` gives 100% of
#: normal with this assumed standard error (%), stated in its uncertainty label.
MECHANICS_ASSUMED_SE = 2.5


def metabolic_target() -> CalibrationTarget:
    """The % metabolic cost of Teunissen et al. (2007) (Table 2 of the paper,
    :func:`hipslip_casadi.datasets.paper_table`), nine conditions, mean +/- s.e.m.

    Returns
    -------
    CalibrationTarget
        ``"teunissen2007"``: the positive work (``"work"`` points) of every condition but 100/100.
    """
    points = tuple(TargetPoint(c["condition"], c["mass_factor"], c["gravity_factor"], c["experimental_mean"],
                               c["experimental_sem"]) for c in paper_table() if c["condition"] != "100/100")
    return CalibrationTarget("teunissen2007", points, METABOLIC_UNCERTAINTY,
                             source="Teunissen et al. 2007 (J Exp Biol 210:4418), as in Table 2 of Ackerman & "
                                    "Seipel 2016")


def mechanics_target() -> CalibrationTarget:
    """Contact and aerial time unchanged with added mass alone (Teunissen et al. 2007): 100% of normal at
    110/100-130/100, with the assumed standard error :data:`MECHANICS_ASSUMED_SE`.

    Returns
    -------
    CalibrationTarget
        ``"teunissen2007-mechanics"``: ``"stance_time"`` and ``"flight_time"`` points of the three conditions.
    """
    added_mass = [c for c in paper_table() if c["condition"] in ADDED_MASS_CONDITIONS and c["condition"] != "100/100"]
    points = tuple(TargetPoint(c["condition"], c["mass_factor"], c["gravity_factor"], 100.0, MECHANICS_ASSUMED_SE, q)
                   for c in added_mass for q in ("stance_time", "flight_time"))
    return CalibrationTarget("teunissen2007-mechanics", points,
                             f"assumed standard error {MECHANICS_ASSUMED_SE:g}% (no values published with the "
                             "finding)", source="Teunissen et al. 2007: not significantly changed with added mass")


def combined_target() -> CalibrationTarget:
    """The metabolic target and the mechanics target together.

    Returns
    -------
    CalibrationTarget
        ``"teunissen2007-combined"``: the points of :func:`metabolic_target` and :func:`mechanics_target`.
    """
    m, k = metabolic_target(), mechanics_target()
    return CalibrationTarget("teunissen2007-combined", m.points + k.points,
                             f"{m.uncertainty_label} (metabolic); {k.uncertainty_label} (mechanics)",
                             source=f"{m.source}; {k.source}")


#: The measured targets by name (``hipslip calibrate --to NAME``): name -> the function that makes it.
TARGETS = {
    "teunissen2007": metabolic_target,
    "teunissen2007-mechanics": mechanics_target,
    "teunissen2007-combined": combined_target,
}


# ------------------------------------------------------------------------------------------- the model side


def _check_values(values: Mapping[str, float], what: str = "start") -> Dict[str, float]:
    if not isinstance(values, Mapping):
        raise ParameterError(f"{what} must be a mapping of parameter names to numbers, got {type(values).__name__}")
    out = {}
    for name, v in values.items():
        spec = FREE_PARAMETERS.get(name)
        if spec is None:
            raise ParameterError(f"{what}: parameter must be one of {', '.join(FREE_PARAMETERS)}, got {name!r}")
        out[name] = check_real(name, v, spec.unit, low=spec.low, high=spec.high, low_open=False, high_open=False)
    if all(law in out for law in STIFFNESS_LAWS):
        raise ParameterError(f"{what}: give relative_stiffness or stiffness, not both")
    return out


def _check_normalisation(normalisation: str) -> str:
    return check_choice("normalisation", normalisation, NORMALISATIONS)


class _Model:
    """The target's conditions at shared parameters: solve them, predict the points and their Jacobian."""

    def __init__(self, target: CalibrationTarget, base: Parameters, speed: float, normalisation: str,
                 options: Optional[SolverOptions], backend: BackendSpec = None, gait_model: Optional[GaitModel] = None):
        self.target = target
        self.gait_model = check_model(gait_model)
        self.gait_model.check(base)  # its own parameters (base.extra) known and in range, before any solve
        self.backend = backend
        self.base = base
        self.speed = speed
        self.output = NORMALISATIONS[normalisation]
        self.options = options
        self.conditions = target.conditions
        self.order = sorted(self.conditions.items(), key=lambda item: _distance(item[1], (1.0, 1.0)))

    def parameters(self, values: Mapping[str, float], factors: Tuple[float, float]) -> Parameters:
        mf, gf = factors
        common: Dict[str, Any] = dict(mass=self.base.mass * mf, gravity=self.base.gravity * gf, leg_length=self.base.leg_length,
                      damping=values.get("damping", self.base.damping),
                      landing_angle=values.get("landing_angle", self.base.landing_angle),
                      damping_model=self.base.damping_model, extra=self.base.extra)
        if "relative_stiffness" in values:
            return Parameters.from_relative_stiffness(values["relative_stiffness"], **common)
        return Parameters(stiffness=values.get("stiffness", self.base.stiffness), **common)

    def solve(self, values: Mapping[str, float], previous: Optional[Mapping[str, GaitResult]] = None
              ) -> Dict[str, GaitResult]:
        """Verified gaits of every condition, each continued from its gait in ``previous``.

        Without ``previous``: the reference condition from the package's reference gait, then the others
        in order of distance from it (in ln mass and ln gravity factor), each from the nearest one solved.
        """
        previous = previous or {}
        gaits: Dict[str, GaitResult] = {}
        for name, factors in self.order:
            guess = previous.get(name)
            if guess is None and gaits:
                guess = gaits[min(gaits, key=lambda n: _distance(self.conditions[n], factors))]
            try:
                gaits[name] = solve_gait(self.parameters(values, factors), self.speed, initial_guess=guess,
                                         options=self.options, backend=self.backend, model=self.gait_model)
            except GaitNotFoundError as err:
                check_interrupted(str(err))
                err.condition = name
                raise
        return gaits

    def _quantity(self, quantity: str, gait: GaitResult, sens, names: Sequence[str]):
        """(value, d value / d model parameters ``names``) of one quantity of a gait (derivative None without sens)."""
        def v(o):
            return float(getattr(gait, o))

        def d(o):
            return None if sens is None else np.array([sens.derivative(o, n) for n in names])

        if quantity == "work":
            return v(self.output), d(self.output)
        if quantity in ("stance_time", "flight_time", "stride_time"):
            return v(quantity), d(quantity)
        T, dT = v("stride_time"), d("stride_time")
        if quantity == "step_frequency":  # mechanics' definitions, differentiated by the chain rule
            return step_frequency(T), None if dT is None else -dT / T ** 2
        S, dS = v("stance_time"), d("stance_time")  # duty factor
        return duty_factor(S, T), None if dT is None else (dS * T - S * dT) / (2.0 * T ** 2)

    def predict(self, gaits: Mapping[str, GaitResult], values: Mapping[str, float], free: Sequence[str],
                jacobian: bool) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """The points' predictions (% of the reference) and d pred / d free (natural units)."""
        names = ["stiffness" if f in STIFFNESS_LAWS else f for f in free]
        sens = {}
        if jacobian:
            needed = {self.target.reference} | {p.condition for p in self.target.points}
            for name in needed:
                sens[name] = gait_sensitivities(gaits[name])

        def column_factor(name):
            # chain rule for Krel: k = m g Krel / l0 in every condition
            p = gaits[name].parameters
            return np.array([p.mass * p.gravity / p.leg_length if f == "relative_stiffness" else 1.0 for f in free])

        pred = np.empty(len(self.target.points))
        J = np.empty((len(self.target.points), len(free))) if jacobian else None
        ref_name = self.target.reference
        refs: Dict[str, Tuple[float, Any]] = {}  # quantity -> its value and derivative at the reference, once
        for i, pt in enumerate(self.target.points):
            y, dy = self._quantity(pt.quantity, gaits[pt.condition], sens.get(pt.condition), names)
            if pt.quantity not in refs:
                y0, dy0 = self._quantity(pt.quantity, gaits[ref_name], sens.get(ref_name), names)
                refs[pt.quantity] = (y0, None if J is None else dy0 * column_factor(ref_name))
            y0, dy0 = refs[pt.quantity]
            pred[i] = 100.0 * y / y0
            if J is not None:
                dy = dy * column_factor(pt.condition)
                J[i] = 100.0 * (dy / y0 - y * dy0 / y0 ** 2)
        if J is not None and not np.all(np.isfinite(J)):
            raise CalibrationError("the sensitivities of a gait are not finite", tried=_describe(values))
        return pred, J


def _distance(a: Tuple[float, float], b: Tuple[float, float]) -> float:
    return math.hypot(math.log(a[0] / b[0]), math.log(a[1] / b[1]))


def _describe(values: Mapping[str, float]) -> str:
    return ", ".join(f"landing_angle = {math.degrees(v):.4g} deg" if k == "landing_angle" else f"{k} = {v:.6g}"
                     for k, v in values.items())


@dataclass(frozen=True)
class Prediction:
    """The model's prediction of a target's points at given parameters.

    Attributes
    ----------
    values : ndarray (n,)
        % of the reference condition, one per target point.
    jacobian : ndarray (n, p) or None
        d values / d parameter, for :attr:`parameter_names` (SI units per column), from the
        implicit-function-theorem sensitivities.
    parameter_names : tuple of str
    parameters : dict
        The parameter values (SI).
    gaits : dict
        ``{condition: GaitResult}``, every one verified.
    """

    values: np.ndarray
    jacobian: Optional[np.ndarray]
    parameter_names: Tuple[str, ...]
    parameters: Dict[str, float]
    gaits: Dict[str, GaitResult] = field(repr=False)


def predict(target: CalibrationTarget, parameters: Mapping[str, float], *, base: Optional[Parameters] = None,
            speed: float = 3.0, normalisation: str = "per-stride", jacobian: bool = False,
            gaits: Optional[Mapping[str, GaitResult]] = None, options: Optional[SolverOptions] = None,
            backend: BackendSpec = None, model: Optional[GaitModel] = None) -> Prediction:
    """The model's values of a target's points at ``parameters`` (and their exact Jacobian).

    Parameters
    ----------
    target : CalibrationTarget
    parameters : mapping
        Values of :data:`FREE_PARAMETERS` (one stiffness law at most; a parameter not named is
        ``base``'s, the stiffness law then ``base.stiffness`` in every condition).
    base : Parameters, optional
        Nominal mass and gravity (the conditions multiply them), leg length, damping model
        and the parameters not given. Default :class:`~hipslip_casadi.Parameters()`.
    speed : float
        Target speed (m/s), default 3.
    normalisation : str
        One of :data:`NORMALISATIONS`.
    jacobian : bool
        Also d values / d parameters (columns in the order of ``parameters``).
    gaits : mapping, optional
        ``{condition: GaitResult}`` to continue from (e.g. a previous prediction's).
    options : SolverOptions, optional
    backend : str, GaitBackend or callable, optional
        The backend of every gait solve (:func:`hipslip_casadi.backend_for`; default the one ``options``
        select, CVODES); the derivatives stay :func:`~hipslip_casadi.sensitivities.gait_sensitivities`'s.
    model : GaitModel, optional
        The gait model of every solve (default the paper's); its own parameters are ``base.extra`` (held).

    Returns
    -------
    Prediction

    Raises
    ------
    ParameterError
        Invalid input.
    GaitNotFoundError
        A condition has no verified gait at these parameters (``err.condition`` names it).
    """
    check_instance("target", target, CalibrationTarget)
    values = _check_values(parameters, "parameters")
    base = Parameters() if base is None else check_instance("base", base, Parameters)
    predictor = _Model(target, base, check_speed(speed), _check_normalisation(normalisation), options, backend,
                       gait_model=model)
    solved = predictor.solve(values, gaits)
    pred, J = predictor.predict(solved, values, tuple(values), jacobian)
    return Prediction(pred, J, tuple(values), values, solved)


# ------------------------------------------------------------------------------------------- the fit


@dataclass(frozen=True)
class CalibrationResult:
    """A verified weighted least-squares fit of free parameters to a target.

    Attributes
    ----------
    target : CalibrationTarget
    normalisation : str
    free : tuple of str
        The fitted parameters, in the order of the vectors and matrices below.
    values : dict
        The fitted values (SI; the landing angle in rad).
    fixed : dict
        The parameters held (the stiffness law's value if it is not free, damping, landing angle).
    stiffness_law : str
        ``"relative_stiffness"`` or ``"stiffness"`` (:data:`STIFFNESS_LAWS`).
    covariance : ndarray (p, p)
        Gauss-Newton covariance (J^T W J)^-1 with W from the target's uncertainties (SI units).
    chi_square : float
        sum ((pred - value) / uncertainty)^2 at the optimum.
    degrees_of_freedom : int
        Points minus free parameters.
    predictions : ndarray (n,)
        The re-solved optimum's value of every target point (% of the reference).
    jacobian : ndarray (n, p)
        d predictions / d free parameters (SI), exact.
    gaits : dict
        ``{condition: GaitResult}`` of the re-solved optimum, every one verified.
    verification_difference : float
        Largest |prediction of the re-solved gaits - prediction of the fit's gaits| (percentage points).
    start : dict
        Where the fit started.
    iterations, evaluations : int
        Levenberg-Marquardt iterations; solves of every condition (accepted or not).
    history : tuple of (int, float, dict)
        (iteration, chi_square, values) of every accepted point.
    compute_time : float
        Wall time (s).
    base : Parameters
        The fit's :func:`calibrate` ``base`` (nominal mass, gravity, leg length, damping model); default
        ``Parameters()``.
    speed : float
        The fit's target speed (m/s); default 3.
    """

    target: CalibrationTarget
    normalisation: str
    free: Tuple[str, ...]
    values: Dict[str, float]
    fixed: Dict[str, float]
    stiffness_law: str
    covariance: np.ndarray
    chi_square: float
    degrees_of_freedom: int
    predictions: np.ndarray
    jacobian: np.ndarray
    gaits: Dict[str, GaitResult] = field(repr=False)
    verification_difference: float = 0.0
    start: Dict[str, float] = field(default_factory=dict)
    iterations: int = 0
    evaluations: int = 0
    history: tuple = field(default=(), repr=False)
    compute_time: float = field(default=0.0, compare=False)
    base: Parameters = field(default_factory=Parameters, repr=False)
    speed: float = 3.0

    @property
    def standard_errors(self) -> Dict[str, float]:
        """sqrt of the covariance's diagonal (SI), labelled by the target's uncertainty."""
        return {n: float(math.sqrt(self.covariance[j, j])) for j, n in enumerate(self.free)}

    @property
    def confidence_intervals(self) -> Dict[str, Tuple[float, float]]:
        """Linearised 95% intervals theta +/- 1.96 standard errors (SI)."""
        se = self.standard_errors
        return {n: (self.values[n] - Z95 * se[n], self.values[n] + Z95 * se[n]) for n in self.free}

    @property
    def reduced_chi_square(self) -> float:
        """chi^2 / degrees of freedom (NaN without degrees of freedom)."""
        return self.chi_square / self.degrees_of_freedom if self.degrees_of_freedom > 0 else math.nan

    @property
    def p_value(self) -> float:
        """P(chi^2 >= the fit's) for chi^2 with the fit's degrees of freedom, if the model were right."""
        return chi_square_survival(self.chi_square, self.degrees_of_freedom) if self.degrees_of_freedom > 0 \
            else math.nan

    @property
    def scaled_covariance(self) -> np.ndarray:
        """The covariance times max(1, reduced chi^2): widened for a misfit larger than the uncertainty."""
        r = self.reduced_chi_square
        return self.covariance * (max(1.0, r) if math.isfinite(r) else 1.0)

    @property
    def residuals(self) -> np.ndarray:
        """(prediction - value) / uncertainty of every point."""
        return (self.predictions - self.target.values) / self.target.uncertainties

    @property
    def parameters(self) -> Dict[str, float]:
        """Every parameter of the calibrated model (fitted and held), SI."""
        return {**self.fixed, **self.values}

    def prediction_standard_errors(self, covariance: Optional[np.ndarray] = None) -> np.ndarray:
        """Linearised standard error of every prediction, sqrt(diag(J C J^T)) (default C the fit's covariance)."""
        C = self.covariance if covariance is None else np.asarray(covariance, float)
        return np.sqrt(np.einsum("ij,jk,ik->i", self.jacobian, C, self.jacobian))

    def rows(self) -> List[dict]:
        """One row per target point: condition, quantity, value, uncertainty, prediction, residual (in uncertainties)."""
        return [{"condition": p.condition, "quantity": p.quantity, "value_percent": p.value,
                 "uncertainty_percent": p.uncertainty, "prediction_percent": float(y),
                 "difference_percent": float(y - p.value), "normalised_residual": float(r)}
                for p, y, r in zip(self.target.points, self.predictions, self.residuals)]

    def to_dict(self) -> dict:
        """A JSON-able summary (SI units; the landing angle also in degrees)."""
        ci = self.confidence_intervals
        d = {
            "target": self.target.name,
            "uncertainty_label": self.target.uncertainty_label,
            "normalisation": self.normalisation,
            "stiffness_law": self.stiffness_law,
            "free": list(self.free),
            "units": {n: FREE_PARAMETERS[n].unit for n in (*self.free, *self.fixed)},
            "values": dict(self.values),
            "fixed": dict(self.fixed),
            "standard_errors": self.standard_errors,
            "confidence_intervals_95": {n: list(v) for n, v in ci.items()},
            "covariance": np.asarray(self.covariance).tolist(),
            "chi_square": self.chi_square,
            "degrees_of_freedom": self.degrees_of_freedom,
            "reduced_chi_square": _json_float(self.reduced_chi_square),
            "p_value": _json_float(self.p_value),
            "points": self.rows(),
            "start": dict(self.start),
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "verification_difference_percent": self.verification_difference,
            "max_gait_residual": max(g.residual for g in self.gaits.values()),
            "speed": self.speed,
            "compute_time": self.compute_time,
        }
        if "landing_angle" in self.parameters:
            d["landing_angle_deg"] = math.degrees(self.parameters["landing_angle"])
        if self.model != default_model():
            d["model"] = self.model.to_dict()
            d["model_parameters"] = {s.name: self.model.value(self.base, s.name) for s in self.model.extra_parameters}
        return d

    @property
    def model(self) -> GaitModel:
        """The gait model of the fit (its gaits')."""
        return next(iter(self.gaits.values())).model


def _json_float(v):
    return v if math.isfinite(v) else None


class _Fit:
    """Levenberg-Marquardt in u for one set of free parameters, the rest held."""

    def __init__(self, model: _Model, free: Tuple[str, ...], fixed: Dict[str, float]):
        self.model = model
        self.free = free
        self.fixed = fixed
        self.specs = [FREE_PARAMETERS[n] for n in free]
        self.lo = np.array([self.to_u(s, s.low) for s in self.specs])
        self.hi = np.array([self.to_u(s, s.high) for s in self.specs])
        self.y = model.target.values
        self.sigma = model.target.uncertainties
        self.evaluations = 0

    @staticmethod
    def to_u(spec, v):
        return math.log(v) if spec.log else v

    def values(self, u) -> Dict[str, float]:
        out = dict(self.fixed)
        for s, x in zip(self.specs, u):
            out[s.name] = min(max(math.exp(x) if s.log else float(x), s.low), s.high)
        return out

    def dtheta_du(self, u):
        return np.array([math.exp(x) if s.log else 1.0 for s, x in zip(self.specs, u)])

    def point(self, u, previous, jacobian):
        """Solve every condition at u (from ``previous``): gaits, predictions, J, weighted residuals, J in u."""
        self.evaluations += 1
        return self.at(u, self.model.solve(self.values(u), previous), jacobian)

    def at(self, u, gaits, jacobian):
        """Predictions, J, weighted residuals and J in u of gaits solved at u."""
        pred, J = self.model.predict(gaits, self.values(u), self.free, jacobian)
        r = (pred - self.y) / self.sigma
        Ju = None if J is None else J * self.dtheta_du(u)[None, :] / self.sigma[:, None]
        return gaits, pred, J, r, Ju

    def tried(self, u0, iterations):
        return (f"free {', '.join(self.free)} from {_describe(self.values(u0))}"
                + (f", held {_describe(self.fixed)}" if self.fixed else "") + f", {iterations} iteration(s)")

    def out_of_reach(self, err, step, u_new, u0, it, chi2, u):
        return TargetOutOfReachError(
            f"the fit runs into the end of the gait family: condition {err.condition or '?'} has no "
            f"periodic gait a step of {step:.2g} further towards a lower chi-square (at "
            f"{_describe(self.values(u_new))}: {err.args[0] if err.args else err}); the best fit within reach is "
            "on that edge", tried=self.tried(u0, it), best_chi_square=chi2, best_values=self.values(u))

    def run(self, u0, *, gaits=None, max_iterations, step_tolerance):
        """Levenberg-Marquardt on f = chi^2 / 2 with the structured Hessian model J^T J + S.

        S, the second-order part sum r_i d^2 r_i, is built by the secant update of Dennis, Gay and
        Welsch (NL2SOL, ACM TOMS 7, 1981) from the exact gradients of successive points, sized at
        every step; without it Gauss-Newton converges only linearly on a fit whose residuals stay
        large (e.g. chi^2 = 119 on 9 points: 43 iterations to 1e-9 against 9 with S, measured).
        Converged when a step is at most ``step_tolerance`` in u or :data:`STEP_IN_STANDARD_ERRORS`
        of the parameter's Gauss-Newton standard error.
        """
        u = np.clip(np.asarray(u0, float), self.lo, self.hi)
        try:
            gaits, pred, J, r, Ju = self.point(u, gaits, True)
        except GaitNotFoundError as err:
            raise CalibrationError(f"no gait at the start (condition {err.condition or '?'}: "
                                   f"{err.args[0] if err.args else err})", tried=self.tried(u0, 0)) from None
        f = 0.5 * float(r @ r)
        g = Ju.T @ r
        S = np.zeros((len(u), len(u)))
        history = [(0, 2.0 * f, self.values(u))]
        lam, nu = LAMBDA_START, 2.0
        converged = False
        it = 0
        while it < max_iterations and not converged:
            it += 1
            A = Ju.T @ Ju
            H = A + S
            scale = np.diag(np.maximum(np.diag(A), 1e-12 * max(float(np.max(np.diag(A))), 1e-300)))
            try:
                se = np.sqrt(np.abs(np.diag(np.linalg.inv(A))))
            except np.linalg.LinAlgError:
                se = np.full(len(u), np.inf)
            while True:
                M = H + lam * scale
                try:
                    np.linalg.cholesky(M)
                except np.linalg.LinAlgError:  # the model is not convex here: damp more
                    lam, nu = max(lam * nu, 1e-8), 2.0 * nu
                    continue
                # a parameter on an edge of the box whose descent points out of it is held there (active set)
                held = ((u <= self.lo + 1e-12) & (g > 0)) | ((u >= self.hi - 1e-12) & (g < 0))
                delta = np.zeros_like(u)
                moving = ~held
                if np.any(moving):
                    delta[moving] = np.linalg.solve(M[np.ix_(moving, moving)], -g[moving])
                delta /= max(1.0, float(np.max(np.abs(delta))) / MAX_STEP)
                u_new = np.clip(u + delta, self.lo, self.hi)
                step_vec = u_new - u
                step = float(np.max(np.abs(step_vec)))
                if step <= step_tolerance or float(np.max(np.abs(step_vec) / se)) <= STEP_IN_STANDARD_ERRORS:
                    converged = True
                    break
                predicted = -(float(g @ step_vec) + 0.5 * float(step_vec @ H @ step_vec))
                try:
                    new = self.point(u_new, gaits, False)
                except GaitNotFoundError as err:
                    lam, nu = lam * nu, 2.0 * nu
                    if lam > LAMBDA_MAX:
                        raise self.out_of_reach(err, step, u_new, u0, it, 2.0 * f, u) from None
                    continue
                f_new = 0.5 * float(new[3] @ new[3])
                if f_new < f:
                    gaits, pred, J, r, Ju_new = self.at(u_new, new[0], True)
                    g_new = Ju_new.T @ r
                    S = _secant_update(S, step_vec, g_new - g, (Ju_new - Ju).T @ r)
                    rho = (f - f_new) / predicted if predicted > 0 else 0.0
                    lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-12)
                    nu = 2.0
                    u, f, g, Ju = u_new, f_new, g_new, Ju_new
                    history.append((it, 2.0 * f, self.values(u)))
                    break
                lam, nu = lam * nu, 2.0 * nu
                if lam > LAMBDA_MAX:  # no step lowers chi^2: the optimum, to the precision of the gaits
                    converged = True
                    break
        chi2 = 2.0 * f
        if not converged:
            raise CalibrationError(f"the fit did not converge in {max_iterations} iterations",
                                   tried=self.tried(u0, it), best_chi_square=chi2, best_values=self.values(u))
        for spec, x, lo, hi in zip(self.specs, u, self.lo, self.hi):
            if x <= lo + 1e-12 or x >= hi - 1e-12:
                edge, bound = ("lower", spec.low) if x <= lo + 1e-12 else ("upper", spec.high)
                shown = (f"{math.degrees(bound):g} deg" if spec.name == "landing_angle" else
                         f"{bound:g}" + ("" if spec.unit.startswith("(") else f" {spec.unit.split(' ')[0]}"))
                raise TargetOutOfReachError(
                    f"the best fit sits on the {edge} edge of the search box, {spec.name} = {shown}: the target "
                    "asks for parameters beyond what the model is searched over",
                    tried=self.tried(u0, it), best_chi_square=chi2, best_values=self.values(u))
        return u, gaits, pred, J, r, Ju, chi2, it, tuple(history)


def _secant_update(S, s, y, y_sharp):
    """The Dennis-Gay-Welsch update of the second-order part S of the Hessian of chi^2 / 2.

    ``s`` is the step, ``y`` the change of the gradient J^T r and ``y_sharp = (J_new - J_old)^T r_new``,
    what S s should equal. S is first sized by min(1, |s.y_sharp| / |s.S.s|); the update is skipped
    when y.s <= 0 (no curvature information along s).
    """
    ys = float(y @ s)
    if ys <= 1e-300:
        return S
    sSs = float(s @ S @ s)
    if sSs != 0.0:
        S = S * min(1.0, abs(float(s @ y_sharp)) / abs(sSs))
    v = y_sharp - S @ s
    return S + (np.outer(v, y) + np.outer(y, v)) / ys - float(v @ s) * np.outer(y, y) / ys ** 2


def _check_free(free) -> Tuple[str, ...]:
    if isinstance(free, str):
        free = tuple(f.strip() for f in free.split(",") if f.strip())
    try:
        free = tuple(free)
    except TypeError:
        raise ParameterError(f"free must be a sequence of parameter names, got {free!r}") from None
    if not free:
        raise ParameterError(f"free must name at least one of {', '.join(FREE_PARAMETERS)}")
    for f in free:
        if f not in FREE_PARAMETERS:
            raise ParameterError(f"free parameter must be one of {', '.join(FREE_PARAMETERS)}, got {f!r}")
    if len(set(free)) != len(free):
        raise ParameterError(f"free names a parameter twice: {', '.join(free)}")
    if all(law in free for law in STIFFNESS_LAWS):
        raise ParameterError("free: fit relative_stiffness or stiffness, not both")
    return free


def _setup(target, free, start, base, speed, normalisation, options, backend=None, gait_model=None):
    check_instance("target", target, CalibrationTarget)
    free = _check_free(free)
    start = _check_values({} if start is None else start)
    base = Parameters() if base is None else check_instance("base", base, Parameters)
    speed = check_speed(speed)
    normalisation = _check_normalisation(normalisation)
    if options is not None:
        check_instance("options", options, GaitOptions, "SolverOptions or FastOptions")  # backend_for picks
    if len(target.points) < len(free):
        raise ParameterError(f"the target has {len(target.points)} point(s), fewer than the {len(free)} free "
                             "parameters")
    law = next((n for n in STIFFNESS_LAWS if n in free or n in start), "relative_stiffness")
    other = next(n for n in STIFFNESS_LAWS if n != law)
    if other in start:
        raise ParameterError(f"start gives {other} but the fit's stiffness law is {law}: give one of them")
    defaults = {"relative_stiffness": base.relative_stiffness, "stiffness": base.stiffness,
                "damping": base.damping, "landing_angle": base.landing_angle}
    values = {n: start.get(n, defaults[n]) for n in (law, "damping", "landing_angle")}
    values = _check_values(values, "start")  # base's values must lie in the search box too
    model = _Model(target, base, speed, normalisation, options, backend, gait_model)
    fixed = {n: v for n, v in values.items() if n not in free}
    return model, free, values, fixed


def calibrate(target: CalibrationTarget, free: Sequence[str] = ("relative_stiffness",), *,
              start: Optional[Mapping[str, float]] = None, base: Optional[Parameters] = None, speed: float = 3.0,
              normalisation: str = "per-stride", max_iterations: int = 100, step_tolerance: float = 1e-9,
              min_p_value: float = MIN_P_VALUE, options: Optional[SolverOptions] = None,
              backend: BackendSpec = None, model: Optional[GaitModel] = None) -> CalibrationResult:
    """Fit free parameters of the model to a target by weighted least squares, with exact gradients.

    Parameters
    ----------
    target : CalibrationTarget
    free : sequence of str, or a comma-separated str
        Parameters to fit, from :data:`FREE_PARAMETERS` (at most one of relative_stiffness,
        stiffness). Default relative stiffness alone.
    start : mapping, optional
        Start values of the free parameters and values of the held ones (SI; the landing angle
        in rad). A parameter not given is ``base``'s; the stiffness law is the one named in
        ``free`` or ``start``, else the relative stiffness at ``base``'s value.
    base : Parameters, optional
        Nominal mass and gravity (the conditions multiply them), leg length, damping model and
        the defaults above. Default :class:`~hipslip_casadi.Parameters()` (Table 1, c = 20,000
        Ns/m^2, beta = 65 deg).
    speed : float
        Target speed (m/s), default 3.
    normalisation : str
        One of :data:`NORMALISATIONS`: how ``"work"`` points are compared (default per stride, the paper's).
    max_iterations : int
        Levenberg-Marquardt iterations at most, 1 to 10,000.
    step_tolerance : float
        Converged when a step in u (ln units; rad for the angle) is at most this.
    min_p_value : float
        A best fit with P(chi^2 >= its chi^2) below this (:data:`MIN_P_VALUE`), if the model were right and
        the uncertainties the target's, misses the target: TargetOutOfReachError. 0 accepts any fit.
    options : SolverOptions, optional
        For every gait solve.
    backend : str, GaitBackend or callable, optional
        As in :func:`predict`.
    model : GaitModel, optional
        The gait model of every solve (default the paper's); its own parameters are held at ``base.extra``
        (their defaults when not given).

    Returns
    -------
    CalibrationResult
        The optimum, re-solved and verified.

    Raises
    ------
    ParameterError
        Invalid input (names the parameter and its range).
    TargetOutOfReachError
        The best fit is on the edge of the search box or of the gait family, or misses the target by far
        more than its uncertainty (p < ``min_p_value``): no fit is reported; the error carries the best
        values and chi^2.
    CalibrationError
        No gait at the start, no convergence, a parameter not identifiable (J^T W J singular),
        or the re-solved optimum disagrees with the fit.

    Examples
    --------
    >>> from hipslip_casadi.calibration import metabolic_target        # doctest: +SKIP
    >>> fit = calibrate(metabolic_target(), ["relative_stiffness", "damping"])  # doctest: +SKIP
    >>> fit.values, fit.confidence_intervals                            # doctest: +SKIP
    """
    t0 = time.perf_counter()
    predictor, free, values, fixed = _setup(target, free, start, base, speed, normalisation, options, backend, model)
    max_iterations = check_int("max_iterations", max_iterations, 1, 10_000)
    step_tolerance = check_real("step_tolerance", step_tolerance, low=0.0, high=1.0)
    min_p_value = check_real("min_p_value", min_p_value, low=0.0, high=1.0, low_open=False)
    fit = _Fit(predictor, tuple(free), fixed)
    u0 = np.array([_Fit.to_u(FREE_PARAMETERS[n], values[n]) for n in free])
    u, gaits, pred, J, r, Ju, chi2, it, history = fit.run(u0, max_iterations=max_iterations,
                                                          step_tolerance=step_tolerance)
    result = _finish(fit, u, pred, J, Ju, chi2, it, history, start={n: values[n] for n in free}, t0=t0)
    if result.degrees_of_freedom > 0 and result.p_value < min_p_value:
        raise TargetOutOfReachError(
            f"the best fit misses the target: chi-square {result.chi_square:.4g} on {result.degrees_of_freedom} "
            f"degrees of freedom (p = {result.p_value:.2g} < {min_p_value:g}); no parameters within reach give the "
            f"target within its stated uncertainty ({target.uncertainty_label})",
            tried=fit.tried(u0, it), best_chi_square=result.chi_square, best_values=result.values)
    return result


def _finish(fit: _Fit, u, pred, J, Ju, chi2, iterations, history, *, start, t0) -> CalibrationResult:
    """Covariance, identifiability and the independent re-solve of the optimum."""
    model = fit.model
    H = Ju.T @ Ju
    cond = float(np.linalg.cond(H))
    vals = fit.values(u)
    tried = fit.tried(np.array([_Fit.to_u(FREE_PARAMETERS[n], start[n]) for n in fit.free]), iterations)
    if not math.isfinite(cond) or cond > IDENTIFIABILITY_LIMIT:
        w, V = np.linalg.eigh(H)
        worst = ", ".join(f"{a:+.3g} {n}" for a, n in zip(V[:, 0], fit.free))
        raise CalibrationError(f"the free parameters are not identifiable from this target (condition number of "
                               f"J^T W J {cond:.3g} > {IDENTIFIABILITY_LIMIT:g}; the direction {worst} in ln units "
                               "does not change the fit)", tried=tried, best_chi_square=chi2, best_values=vals)
    D = fit.dtheta_du(u)
    cov = np.linalg.inv(H) * D[:, None] * D[None, :]
    try:
        check = model.solve(vals, None)  # the optimum by a path of its own: no gait of the fit is reused
    except GaitNotFoundError as err:
        raise CalibrationError(f"the optimum could not be re-solved (condition {err.condition or '?'}: "
                               f"{err.args[0] if err.args else err})", tried=tried, best_chi_square=chi2,
                               best_values=vals) from None
    pred_check, J_check = model.predict(check, vals, fit.free, True)
    assert J_check is not None  # asked for above
    diff = float(np.max(np.abs(pred_check - pred)))
    if not diff <= VERIFY_TOLERANCE:
        raise CalibrationError(f"the re-solved optimum's predictions differ from the fit's by {diff:.3g} percentage "
                               f"points (> {VERIFY_TOLERANCE:g})", tried=tried, best_chi_square=chi2,
                               best_values=vals)
    r = (pred_check - model.target.values) / model.target.uncertainties
    return CalibrationResult(
        target=model.target, normalisation=next(k for k, v in NORMALISATIONS.items() if v == model.output),
        free=fit.free, values={n: vals[n] for n in fit.free}, fixed=dict(fit.fixed),
        stiffness_law=next(n for n in STIFFNESS_LAWS if n in vals), covariance=cov, chi_square=float(r @ r),
        degrees_of_freedom=len(pred) - len(fit.free), predictions=pred_check, jacobian=J_check, gaits=check,
        verification_difference=diff, start=dict(start), iterations=iterations, evaluations=fit.evaluations,
        history=history, compute_time=time.perf_counter() - t0, base=model.base, speed=model.speed)


# ------------------------------------------------------------------------------------------- profile likelihood


@dataclass(frozen=True)
class ProfileLikelihood:
    """chi^2 of a fit with one parameter held at each of a set of values, the others re-fitted.

    Attributes
    ----------
    parameter : str
    values : ndarray
        The held values (SI), ascending.
    chi_square : ndarray
        The re-fitted chi^2 at each (NaN where no gait or no fit).
    others : tuple of dict
        The re-fitted other free parameters at each value.
    optimum : float
        The fit's value of the parameter; ``chi_square_min`` its chi^2.
    chi_square_min : float
    level : float
        The interval's chi^2 - chi^2_min (default :data:`CHI2_95`).
    interval : (float, float)
        Where chi^2 - chi^2_min crosses ``level``: by root-finding on the profile between the held values
        that bracket it (:func:`profile_likelihood`'s ``edge_tolerance``), or by linear interpolation
        between them; NaN on a side where the scan never crosses it.
    """

    parameter: str
    values: np.ndarray
    chi_square: np.ndarray
    others: tuple
    optimum: float
    chi_square_min: float
    level: float
    interval: Tuple[float, float]

    def rows(self) -> List[dict]:
        return [{"parameter": self.parameter, "value": float(v), "chi_square": float(c),
                 "delta_chi_square": float(c - self.chi_square_min), **{f"fitted_{k}": x for k, x in o.items()}}
                for v, c, o in zip(self.values, self.chi_square, self.others)]


def profile_likelihood(result: CalibrationResult, parameter: str, values: Sequence[float], *,
                       level: float = CHI2_95, max_iterations: int = 60, edge_tolerance: Optional[float] = 1e-3,
                       options: Optional[SolverOptions] = None) -> ProfileLikelihood:
    """The profile likelihood of one fitted parameter: chi^2 with it held, the other free ones re-fitted.

    With one free parameter this is a scan of chi^2. The held values are visited outwards from
    the optimum, each continued from its neighbour. A held value where a condition has no gait,
    or the re-fit fails, gets NaN (and the scan stops on that side).

    Parameters
    ----------
    result : CalibrationResult
    parameter : str
        One of ``result.free``.
    values : sequence of float
        The values to hold it at (SI), inside the search box.
    level : float
        chi^2 - chi^2_min of the interval, > 0; default :data:`CHI2_95` (95%, one parameter).
    max_iterations : int
        Levenberg-Marquardt iterations at most per re-fit of the other free parameters, 1 to 10,000; default 60.
    edge_tolerance : float or None
        Each edge of the interval is found by root-finding on the profile between the two held values that
        bracket it (regula falsi, Illinois), to this width of the bracket in the parameter (SI, > 0; default
        1e-3). None: linear interpolation between the held values (the edge then carries the grid's error).
    options : SolverOptions, optional
        For every gait solve (default ``SolverOptions()``).

    Returns
    -------
    ProfileLikelihood
    """
    check_instance("result", result, CalibrationResult)
    check_choice("parameter", parameter, result.free)
    spec = FREE_PARAMETERS[parameter]
    held = sorted(check_real(parameter, v, spec.unit, low=spec.low, high=spec.high, low_open=False,
                             high_open=False) for v in values)
    if not held:
        raise ParameterError("values must hold at least one value")
    level = check_real("level", level, low=0.0)
    max_iterations = check_int("max_iterations", max_iterations, 1, 10_000)
    if edge_tolerance is not None:
        edge_tolerance = check_real("edge_tolerance", edge_tolerance, spec.unit, low=0.0)
    others = tuple(n for n in result.free if n != parameter)
    model = _Model(result.target, result.base, result.speed, result.normalisation, options,
                   gait_model=result.model)
    opt = result.values[parameter]

    def refit(v, start, gaits):
        """(chi^2, re-fitted others, gaits) with the parameter held at v, continued from (start, gaits)."""
        fixed = {**result.fixed, **{parameter: v}}
        if others:
            fit = _Fit(model, others, fixed)
            u0 = np.array([_Fit.to_u(FREE_PARAMETERS[n], start[n]) for n in others])
            u, gaits, _, _, _, _, c2, _, _ = fit.run(u0, gaits=gaits, max_iterations=max_iterations,
                                                     step_tolerance=1e-8)
            return float(c2), {n: fit.values(u)[n] for n in others}, gaits
        gaits = model.solve(fixed, gaits)
        pred, _ = model.predict(gaits, fixed, (), False)
        return float(np.sum(((pred - model.target.values) / model.target.uncertainties) ** 2)), {}, gaits

    chi: Dict[float, float] = {}
    fitted: Dict[float, Dict[str, float]] = {}
    starts: Dict[float, tuple] = {opt: (dict(result.values), dict(result.gaits))}  # continuation points
    for side in (sorted([v for v in held if v >= opt]), sorted([v for v in held if v < opt], reverse=True)):
        gaits, start = dict(result.gaits), dict(result.values)
        for v in side:
            try:
                c2, got, gaits = refit(v, start, gaits)
            except (GaitNotFoundError, CalibrationError) as err:
                check_interrupted(str(err))
                for rest in side[side.index(v):]:
                    chi[rest], fitted[rest] = math.nan, {}
                break
            chi[v], fitted[v] = c2, got
            start = {**start, **got}
            starts[v] = (dict(start), dict(gaits))
    xs = np.array(held)
    cs = np.array([chi[v] for v in held])
    interval = _crossings(xs, cs, opt, result.chi_square, level)
    if edge_tolerance is not None:
        interval = tuple(_refine_edge(refit, starts, bracket, result.chi_square, level, edge_tolerance)
                         if bracket is not None else math.nan
                         for bracket in _brackets(xs, cs, opt, result.chi_square, level))
    return ProfileLikelihood(parameter, xs, cs, tuple(fitted[v] for v in held), opt, result.chi_square, level,
                             (interval[0], interval[1]))


def _brackets(xs, cs, opt, cmin, level):
    """Per side of the optimum (lower, upper): the held values ((x_in, c_in), (x_out, c_out)) between which
    chi^2 - cmin first rises through ``level``, or None where the scan never crosses it."""
    out = []
    for side in (-1, 1):
        pts = [(opt, cmin)] + sorted([(x, c) for x, c in zip(xs, cs) if (x - opt) * side > 0],
                                     key=lambda p: abs(p[0] - opt))
        found = None
        for (x0, c0), (x1, c1) in zip(pts, pts[1:]):
            if not math.isfinite(c1):
                break
            if c1 - cmin >= level:
                found = ((float(x0), float(c0)), (float(x1), float(c1)))
                break
        out.append(found)
    return out


def _crossings(xs, cs, opt, cmin, level):
    """Where chi^2 - cmin rises through ``level`` on each side of the optimum, by linear interpolation
    between the held values (NaN on a side that never crosses it)."""
    out = []
    for b in _brackets(xs, cs, opt, cmin, level):
        if b is None:
            out.append(math.nan)
            continue
        (x0, c0), (x1, c1) = b
        out.append(x0 + (x1 - x0) * (level - (c0 - cmin)) / (c1 - c0))
    return (out[0], out[1])


def _refine_edge(refit, starts, bracket, cmin, level, tolerance):
    """The root of chi^2(v) - cmin - level inside ``bracket`` (see :func:`_brackets`) to ``tolerance`` in v:
    regula falsi with the Illinois modification, falling back to bisection when it stalls, every new point
    re-fitted from the nearest point already fitted (``starts``: {v: (values, gaits)})."""
    (xa, ca), (xb, cb) = bracket
    fa, fb = ca - cmin - level, cb - cmin - level  # fa < 0 <= fb
    side = 0
    for _ in range(60):
        if abs(xb - xa) <= tolerance:
            break
        x = xb - fb * (xb - xa) / (fb - fa) if fb != fa else 0.5 * (xa + xb)
        # keep the step off the ends (slow convergence of a one-sided regula falsi): bisect if too close
        width = abs(xb - xa)
        if not (min(xa, xb) + 0.01 * width < x < max(xa, xb) - 0.01 * width):
            x = 0.5 * (xa + xb)
        near = min(starts, key=lambda v: abs(v - x))
        start, gaits = starts[near]
        try:
            c, got, gaits = refit(x, start, gaits)
        except (GaitNotFoundError, CalibrationError) as err:
            check_interrupted(str(err))
            break  # keep the bracket found so far
        starts[x] = ({**start, **got}, dict(gaits))
        f = c - cmin - level
        if f >= 0:
            xb, fb = x, f
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            xa, fa = x, f
            if side == -1:
                fb *= 0.5
            side = -1
    # the final bracket is within tolerance: its linear interpolation
    return xa + (xb - xa) * (-fa) / (fb - fa) if fb != fa else 0.5 * (xa + xb)


# ------------------------------------------------------------------------------------------- chi-square tail


def chi_square_survival(x: float, k: int) -> float:
    """P(X >= x) for X ~ chi^2 with k degrees of freedom: the regularised upper incomplete gamma Q(k/2, x/2).

    Series for x < a + 1, continued fraction (modified Lentz) otherwise, to 1e-14 relative.
    """
    x = check_real("x", x, low=0.0, low_open=False)
    k = check_int("k", k, 1, 10 ** 6)
    a, z = 0.5 * k, 0.5 * x
    if z == 0.0:
        return 1.0
    log_front = a * math.log(z) - z - math.lgamma(a)
    if z < a + 1.0:
        term = total = 1.0 / a
        n = a
        while abs(term) > 1e-16 * abs(total):
            n += 1.0
            term *= z / n
            total += term
        return max(0.0, 1.0 - total * math.exp(log_front))
    tiny = 1e-300
    b = z + 1.0 - a
    c, d = 1.0 / tiny, 1.0 / b
    h = d
    for i in range(1, 10_000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h * math.exp(log_front)
