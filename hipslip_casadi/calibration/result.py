"""The record of a fit: :class:`CalibrationResult`, its uncertainty (covariance, intervals, p-value), its rows
and its JSON summary.

Uncertainty. The Gauss-Newton covariance C = (J^T W J)^-1, W = diag(1/sigma_i^2), is the covariance of the
fitted parameters that the target's stated uncertainty implies if the model were right; its label is the
target's (:attr:`~hipslip_casadi.calibration.target.CalibrationTarget.uncertainty_label`, e.g. s.e.m.). The 95%
intervals are theta +/- 1.96 sqrt(C_jj). Where the model misses the data by more than that uncertainty
(reduced chi^2 > 1) the intervals are too narrow for the misfit: :attr:`CalibrationResult.scaled_covariance`
multiplies C by the reduced chi^2, and :func:`~hipslip_casadi.calibration.profiles.profile_likelihood` gives
the interval without the linearisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..gait import GaitResult
from ..model import GaitModel, default_model
from ..parameters import Parameters
from ..schema import parameter_key
from ..verdicts import Z95  # the normal quantile of a two-sided 95% interval (one definition, in verdicts)
from .chi_square import chi_square_survival
from .free import FREE_PARAMETERS, StiffnessLaw
from .prediction import Normalisation
from .target import CalibrationTarget

__all__ = ["CalibrationResult"]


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
        ``"relative_stiffness"`` or ``"stiffness"`` (:data:`~hipslip_casadi.calibration.free.STIFFNESS_LAWS`).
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
        The fit's :func:`~hipslip_casadi.calibration.fitting.calibrate` ``base`` (nominal mass, gravity, leg
        length; the damping law is the model's); default ``Parameters()``.
    speed : float
        The fit's target speed (m/s); default 3.
    """

    target: CalibrationTarget
    normalisation: Normalisation
    free: Tuple[str, ...]
    values: Dict[str, float]
    fixed: Dict[str, float]
    stiffness_law: StiffnessLaw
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

    def to_dict(self) -> Dict[str, object]:
        """A JSON-able summary (schema ``"calibration"``): SI units, every parameter by its output key (the
        landing angle in rad as ``landing_angle_rad``, :func:`hipslip_casadi.schema.parameter_key`; also in
        degrees as ``landing_angle_deg``), the target points in ``rows``, the fit's ``wall_time``."""
        ci = self.confidence_intervals
        key = parameter_key
        d = {
            "target": self.target.name,
            "uncertainty_label": self.target.uncertainty_label,
            "normalisation": self.normalisation,
            "stiffness_law": self.stiffness_law,
            "free": [key(n) for n in self.free],
            "units": {key(n): FREE_PARAMETERS[n].unit for n in (*self.free, *self.fixed)},
            "values": {key(n): v for n, v in self.values.items()},
            "fixed": {key(n): v for n, v in self.fixed.items()},
            "standard_errors": {key(n): v for n, v in self.standard_errors.items()},
            "confidence_intervals_95": {key(n): list(v) for n, v in ci.items()},
            "covariance": np.asarray(self.covariance).tolist(),
            "chi_square": self.chi_square,
            "degrees_of_freedom": self.degrees_of_freedom,
            "reduced_chi_square": _json_float(self.reduced_chi_square),
            "p_value": _json_float(self.p_value),
            "rows": self.rows(),
            "start": {key(n): v for n, v in self.start.items()},
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "verification_difference_percent": self.verification_difference,
            "max_gait_residual": max(g.residual for g in self.gaits.values()),
            "speed": self.speed,
            "wall_time": self.compute_time,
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
