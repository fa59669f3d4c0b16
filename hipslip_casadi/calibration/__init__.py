"""Calibration of the model's free parameters to measured data: weighted least squares with exact gradients.

A target (:class:`~hipslip_casadi.calibration.target.CalibrationTarget`) is a set of points, each one quantity
of one mass/gravity condition given as % of the reference condition (mass and gravity factors 1, "100/100"),
with its uncertainty (one standard error of that value). The model predicts point i as

    pred_i(theta) = 100 y_i(theta) / y_ref(theta),

with y the gait output of the point's quantity (:data:`~hipslip_casadi.calibration.target.QUANTITIES`; for
``"work"`` the positive work per stride, per second or per metre by the normalisation,
:data:`~hipslip_casadi.calibration.prediction.NORMALISATIONS`), solved at the parameters of its condition
(mass ``m0 * mass_factor``, gravity ``g0 * gravity_factor``) and at the free parameters theta shared by every
condition (:data:`~hipslip_casadi.calibration.free.FREE_PARAMETERS`): the relative stiffness Krel, so that
k = m g Krel / l0 in each condition (eq 6), or one leg stiffness k for all; the damping c; the landing angle
beta.

The measured targets (:data:`~hipslip_casadi.calibration.measured.TARGETS`, the names of
``hipslip calibrate --to``) are made from :mod:`hipslip_casadi.datasets`:
:func:`~hipslip_casadi.calibration.measured.metabolic_target` (Teunissen et al.'s metabolic cost),
:func:`~hipslip_casadi.calibration.measured.mechanics_target` (their unchanged contact and aerial times) and
:func:`~hipslip_casadi.calibration.measured.combined_target` (both).

The fit minimises chi^2 = sum_i ((pred_i - value_i) / sigma_i)^2 by Levenberg-Marquardt in u = ln(theta)
(beta: u = beta in rad). The Jacobian d pred / d theta comes from the implicit-function-theorem sensitivities
of every gait through its solve (:func:`hipslip_casadi.sensitivities.gait_sensitivities`: dy/dk, dy/dc,
dy/dbeta; Krel by the chain rule dk/dKrel = m g / l0), not from finite differences.

Uncertainty. The Gauss-Newton covariance C = (J^T W J)^-1, W = diag(1/sigma_i^2), is the covariance of the
fitted parameters that the target's stated uncertainty implies if the model were right; its label is the
target's (e.g. s.e.m.). The 95% intervals are theta +/- 1.96 sqrt(C_jj). Where the model misses the data by
more than that uncertainty (reduced chi^2 > 1) the intervals are too narrow for the misfit;
:attr:`~hipslip_casadi.calibration.result.CalibrationResult.scaled_covariance` multiplies C by the reduced
chi^2, and :func:`~hipslip_casadi.calibration.profiles.profile_likelihood` gives the interval where
chi^2 - chi^2_min <= 3.84 without the linearisation.

Verification. Every optimum is re-solved, condition by condition, by a continuation path of its own, and
every gait of it is a verified :class:`~hipslip_casadi.GaitResult`; the predictions of the re-solved gaits
must equal the fit's to :data:`~hipslip_casadi.calibration.fitting.VERIFY_TOLERANCE`.

No fake fit. If the best fit sits on the edge of the search box
(:attr:`~hipslip_casadi.calibration.free.FreeParameter.low`,
:attr:`~hipslip_casadi.calibration.free.FreeParameter.high`) or of the gait family (a step of any length
towards lower chi^2 leaves the gaits), the target is out of the model's reach:
:class:`~hipslip_casadi.exceptions.TargetOutOfReachError`, naming the parameter and where the fit stopped.

The modules, one job each (every public name is importable from this package):

* :mod:`~hipslip_casadi.calibration.free` -- the parameters a fit can free
  (:data:`~hipslip_casadi.calibration.free.FREE_PARAMETERS`), their search box and the checks of names and
  values;
* :mod:`~hipslip_casadi.calibration.target` -- what a target is (its points and conditions);
* :mod:`~hipslip_casadi.calibration.measured` -- the measured targets of the package's data;
* :mod:`~hipslip_casadi.calibration.prediction` -- the model's prediction of a target and its exact Jacobian;
* :mod:`~hipslip_casadi.calibration.least_squares` -- the Levenberg-Marquardt search;
* :mod:`~hipslip_casadi.calibration.fitting` -- :func:`~hipslip_casadi.calibration.fitting.calibrate`: the fit
  and its verification;
* :mod:`~hipslip_casadi.calibration.result` -- the fit's record, its uncertainty and JSON summary;
* :mod:`~hipslip_casadi.calibration.profiles` -- the profile likelihood of a fitted parameter;
* :mod:`~hipslip_casadi.calibration.chi_square` -- the chi-square quantile and tail the statistics use.
"""

from ..verdicts import Z95  # the normal quantile of a two-sided 95% interval (one definition, in verdicts)
from .chi_square import CHI2_95, chi_square_survival
from .fitting import IDENTIFIABILITY_LIMIT, MIN_P_VALUE, VERIFY_TOLERANCE, calibrate
from .free import FREE_PARAMETERS, STIFFNESS_LAWS, FreeParameter, StiffnessLaw
from .least_squares import LAMBDA_MAX, LAMBDA_START, MAX_STEP, STEP_IN_STANDARD_ERRORS
from .measured import MECHANICS_ASSUMED_SE, TARGETS, combined_target, mechanics_target, metabolic_target
from .prediction import NORMALISATIONS, Normalisation, Prediction, check_normalisation, predict
from .profiles import ProfileLikelihood, profile_likelihood
from .result import CalibrationResult
from .target import QUANTITIES, CalibrationTarget, TargetPoint

__all__ = [
    "FreeParameter",
    "FREE_PARAMETERS",
    "STIFFNESS_LAWS",
    "StiffnessLaw",
    "NORMALISATIONS",
    "Normalisation",
    "check_normalisation",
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
