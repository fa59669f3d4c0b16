"""The model's prediction of a target: every condition's gait solved at shared parameters, each point's value
as % of the reference condition and its exact Jacobian.

The model predicts point i as

    pred_i(theta) = 100 y_i(theta) / y_ref(theta),

with y the gait output of the point's quantity (:data:`~hipslip_casadi.calibration.target.QUANTITIES`; for
``"work"`` the positive work per stride, per second or per metre by the normalisation, :data:`NORMALISATIONS`),
solved at the parameters of its condition (mass ``m0 * mass_factor``, gravity ``g0 * gravity_factor``) and at
the free parameters theta shared by every condition. The Jacobian d pred / d theta comes from the
implicit-function-theorem sensitivities of every gait through its solve
(:func:`hipslip_casadi.sensitivities.gait_sensitivities`), Krel by the chain rule dk/dKrel = m g / l0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Dict, Literal, Optional, Tuple, cast

import numpy as np

from ..backends import BackendSpec, solve_gait
from ..backends.cvodes import SolverOptions
from ..exceptions import CalibrationError, GaitNotFoundError
from ..gait import GaitResult
from ..interrupts import check_interrupted
from ..mechanics import duty_factor, step_frequency
from ..model import GaitModel, check_model
from ..parameters import Parameters, check_speed
from ..sensitivities import gait_sensitivities
from ..validation import check_choice, check_instance
from .free import STIFFNESS_LAWS, check_values, describe_values
from .target import CalibrationTarget

__all__ = ["Normalisation", "NORMALISATIONS", "check_normalisation", "Predictor", "Prediction", "predict"]

#: How ``"work"`` points are compared: the positive work per stride, per second or per metre.
Normalisation = Literal["per-stride", "per-second", "per-metre"]
#: Work normalisation -> the gait output that ``"work"`` points compare with.
NORMALISATIONS: Dict[Normalisation, str] = {
    "per-stride": "positive_work",
    "per-second": "positive_work_per_second",
    "per-metre": "positive_work_per_metre",
}


def check_normalisation(normalisation: str) -> Normalisation:
    """``normalisation`` if it is one of :data:`NORMALISATIONS` (ParameterError naming the choices otherwise).

    Parameters
    ----------
    normalisation : str
        How ``"work"`` points are compared: per stride, per second or per metre.
    """
    return cast(Normalisation, check_choice("normalisation", normalisation, NORMALISATIONS))


class Predictor:
    """The target's conditions at shared parameters: solve them, predict the points and their Jacobian.

    The fit (:mod:`~hipslip_casadi.calibration.fitting`) and the profile likelihood
    (:mod:`~hipslip_casadi.calibration.profiles`) solve every condition through one of these.

    Parameters
    ----------
    target : CalibrationTarget
    base : Parameters
        Nominal mass and gravity (the conditions multiply them), leg length and the
        parameters not given; checked against ``gait_model`` (its own parameters in ``base.extra``).
    speed : float
        Target speed (m/s), already checked.
    normalisation : str
        One of :data:`NORMALISATIONS`, already checked.
    options : SolverOptions or None
        For every gait solve.
    backend : str, GaitBackend or callable, optional
        The backend of every gait solve (:func:`hipslip_casadi.backend_for`).
    gait_model : GaitModel, optional
        The gait model of every solve (default the paper's).
    """

    def __init__(self, target: CalibrationTarget, base: Parameters, speed: float, normalisation: Normalisation,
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
        """The parameters of one condition at free-parameter ``values`` (the others ``base``'s).

        Parameters
        ----------
        values : mapping
            Free-parameter values (SI), one stiffness law at most.
        factors : (float, float)
            The condition's mass and gravity factors.
        """
        mf, gf = factors
        common: Dict[str, Any] = dict(mass=self.base.mass * mf, gravity=self.base.gravity * gf, leg_length=self.base.leg_length,
                      damping=values.get("damping", self.base.damping),
                      landing_angle=values.get("landing_angle", self.base.landing_angle),
                      extra=self.base.extra)
        if "relative_stiffness" in values:
            return Parameters.from_relative_stiffness(values["relative_stiffness"], **common)
        return Parameters(stiffness=values.get("stiffness", self.base.stiffness), **common)

    def solve(self, values: Mapping[str, float], previous: Optional[Mapping[str, GaitResult]] = None
              ) -> Dict[str, GaitResult]:
        """Verified gaits of every condition, each continued from its gait in ``previous``.

        Without ``previous``: the reference condition from the package's reference gait, then the others
        in order of distance from it (in ln mass and ln gravity factor), each from the nearest one solved.

        Parameters
        ----------
        values : mapping
            Free-parameter values (SI), one stiffness law at most.
        previous : mapping, optional
            ``{condition: GaitResult}`` to continue from.

        Raises
        ------
        GaitNotFoundError
            A condition has no verified gait (``err.condition`` names it).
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
        """The points' predictions (% of the reference) and d pred / d free (natural units).

        Parameters
        ----------
        gaits : mapping
            ``{condition: GaitResult}`` of every condition, solved at ``values``.
        values : mapping
            The free-parameter values the gaits were solved at (SI).
        free : sequence of str
            The columns of the Jacobian, in order.
        jacobian : bool
            Also the Jacobian (None otherwise), from each gait's sensitivities.

        Raises
        ------
        CalibrationError
            The sensitivities of a gait are not finite.
        """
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
            raise CalibrationError("the sensitivities of a gait are not finite", tried=describe_values(values))
        return pred, J


def _distance(a: Tuple[float, float], b: Tuple[float, float]) -> float:
    return math.hypot(math.log(a[0] / b[0]), math.log(a[1] / b[1]))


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
            speed: float = 3.0, normalisation: Normalisation = "per-stride", jacobian: bool = False,
            gaits: Optional[Mapping[str, GaitResult]] = None, options: Optional[SolverOptions] = None,
            backend: BackendSpec = None, model: Optional[GaitModel] = None) -> Prediction:
    """The model's values of a target's points at ``parameters`` (and their exact Jacobian).

    Parameters
    ----------
    target : CalibrationTarget
    parameters : mapping
        Values of :data:`~hipslip_casadi.calibration.free.FREE_PARAMETERS` (one stiffness law at most; a
        parameter not named is ``base``'s, the stiffness law then ``base.stiffness`` in every condition).
    base : Parameters, optional
        Nominal mass and gravity (the conditions multiply them), leg length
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
    values = check_values(parameters, "parameters")
    base = Parameters() if base is None else check_instance("base", base, Parameters)
    predictor = Predictor(target, base, check_speed(speed), check_normalisation(normalisation), options, backend,
                          gait_model=model)
    solved = predictor.solve(values, gaits)
    pred, J = predictor.predict(solved, values, tuple(values), jacobian)
    return Prediction(pred, J, tuple(values), values, solved)
