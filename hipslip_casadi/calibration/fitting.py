"""The fit: :func:`calibrate` checks its input, runs the least-squares search
(:class:`~hipslip_casadi.calibration.least_squares.LevenbergMarquardt`), and verifies the optimum.

Verification. Every optimum is re-solved, condition by condition, by a continuation path of its own (the
reference condition from the package's reference gait, each other condition from that reference gait), and
every gait of it is a verified :class:`~hipslip_casadi.GaitResult`; the predictions of the re-solved gaits must
equal the fit's to :data:`VERIFY_TOLERANCE`. A fit whose free parameters the target cannot tell apart
(:data:`IDENTIFIABILITY_LIMIT`) or whose chi^2 is improbable under the target's stated uncertainty
(:data:`MIN_P_VALUE`) is no fit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Dict, Optional

import numpy as np

from ..backends import BackendSpec
from ..backends.cvodes import SolverOptions
from ..exceptions import CalibrationError, GaitNotFoundError, ParameterError, TargetOutOfReachError
from ..gait import GaitOptions
from ..model import GaitModel
from ..parameters import Parameters, check_speed
from ..validation import check_instance, check_int, check_real
from .free import STIFFNESS_LAWS, check_free, check_values
from .least_squares import LevenbergMarquardt, Optimum
from .prediction import NORMALISATIONS, Normalisation, Predictor, check_normalisation
from .result import CalibrationResult
from .target import CalibrationTarget

__all__ = ["VERIFY_TOLERANCE", "MIN_P_VALUE", "IDENTIFIABILITY_LIMIT", "calibrate"]

#: The re-solved optimum's predictions must equal the fit's to this (percentage points).
VERIFY_TOLERANCE = 1e-6
#: A best fit whose chi^2 is this improbable under the target's stated uncertainty (chi^2 test with the fit's
#: degrees of freedom) misses the target: out of reach, not a fit (``calibrate(..., min_p_value=0)`` accepts it).
MIN_P_VALUE = 1e-3
#: Condition number of J^T W J (in u) above which the free parameters are not identifiable from the target.
IDENTIFIABILITY_LIMIT = 1e12


def _setup(target, free, start, base, speed, normalisation, options, backend=None, gait_model=None):
    check_instance("target", target, CalibrationTarget)
    free = check_free(free)
    start = check_values({} if start is None else start)
    base = Parameters() if base is None else check_instance("base", base, Parameters)
    speed = check_speed(speed)
    normalisation = check_normalisation(normalisation)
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
    values = check_values(values, "start")  # base's values must lie in the search box too
    predictor = Predictor(target, base, speed, normalisation, options, backend, gait_model)
    fixed = {n: v for n, v in values.items() if n not in free}
    return predictor, free, values, fixed


def calibrate(target: CalibrationTarget, free: Sequence[str] = ("relative_stiffness",), *,
              start: Optional[Mapping[str, float]] = None, base: Optional[Parameters] = None, speed: float = 3.0,
              normalisation: Normalisation = "per-stride", max_iterations: int = 100, step_tolerance: float = 1e-9,
              min_p_value: float = MIN_P_VALUE, options: Optional[SolverOptions] = None,
              backend: BackendSpec = None, model: Optional[GaitModel] = None) -> CalibrationResult:
    """Fit free parameters of the model to a target by weighted least squares, with exact gradients.

    Parameters
    ----------
    target : CalibrationTarget
    free : sequence of str or str
        Parameters to fit (a str: comma-separated names), from :data:`~hipslip_casadi.calibration.free.FREE_PARAMETERS` (at most one of
        relative_stiffness, stiffness). Default relative stiffness alone.
    start : mapping, optional
        Start values of the free parameters and values of the held ones (SI; the landing angle
        in rad). A parameter not given is ``base``'s; the stiffness law is the one named in
        ``free`` or ``start``, else the relative stiffness at ``base``'s value.
    base : Parameters, optional
        Nominal mass and gravity (the conditions multiply them), leg length and
        the defaults above. Default :class:`~hipslip_casadi.Parameters()` (Table 1, c = 20,000
        Ns/m^2, beta = 65 deg).
    speed : float
        Target speed (m/s), default 3.
    normalisation : str
        One of :data:`~hipslip_casadi.calibration.prediction.NORMALISATIONS`: how ``"work"`` points are
        compared (default per stride, the paper's).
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
        As in :func:`~hipslip_casadi.calibration.prediction.predict`.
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
    predictor, names, values, fixed = _setup(target, free, start, base, speed, normalisation, options, backend,
                                             model)
    max_iterations = check_int("max_iterations", max_iterations, 1, 10_000)
    step_tolerance = check_real("step_tolerance", step_tolerance, low=0.0, high=1.0)
    min_p_value = check_real("min_p_value", min_p_value, low=0.0, high=1.0, low_open=False)
    fit = LevenbergMarquardt(predictor, tuple(names), fixed)
    u0 = fit.u_of(values)
    optimum = fit.run(u0, max_iterations=max_iterations, step_tolerance=step_tolerance)
    result = _finish(fit, optimum, start={n: values[n] for n in names}, t0=t0)
    if result.degrees_of_freedom > 0 and result.p_value < min_p_value:
        rejected = TargetOutOfReachError(
            f"the best fit misses the target: chi-square {result.chi_square:.4g} on {result.degrees_of_freedom} "
            f"degrees of freedom (p = {result.p_value:.2g} < {min_p_value:g}); no parameters within reach give the "
            f"target within its stated uncertainty ({target.uncertainty_label})",
            tried=fit.tried(u0, optimum.iterations), best_chi_square=result.chi_square, best_values=result.values)
        rejected.fit = result  # the fit itself, for a reader that reports it as rejected
        raise rejected
    return result


def _finish(fit: LevenbergMarquardt, optimum: Optimum, *, start: Dict[str, float], t0: float) -> CalibrationResult:
    """Covariance, identifiability and the independent re-solve of the optimum."""
    u, pred, chi2, iterations = optimum.u, optimum.predictions, optimum.chi_square, optimum.iterations
    vals = fit.values(u)
    tried = fit.tried(fit.u_of(start), iterations)
    cov = _covariance(fit, optimum, tried, vals)
    predictor = fit.model
    try:
        check = predictor.solve(vals, None)  # the optimum by a path of its own: no gait of the fit is reused
    except GaitNotFoundError as err:
        raise CalibrationError(f"the optimum could not be re-solved (condition {err.condition or '?'}: "
                               f"{err.summary})", tried=tried, best_chi_square=chi2, best_values=vals) from None
    pred_check, J_check = predictor.predict(check, vals, fit.free, True)
    assert J_check is not None  # asked for above
    diff = float(np.max(np.abs(pred_check - pred)))
    if not diff <= VERIFY_TOLERANCE:
        raise CalibrationError(f"the re-solved optimum's predictions differ from the fit's by {diff:.3g} percentage "
                               f"points (> {VERIFY_TOLERANCE:g})", tried=tried, best_chi_square=chi2,
                               best_values=vals)
    r = (pred_check - predictor.target.values) / predictor.target.uncertainties
    return CalibrationResult(
        target=predictor.target, normalisation=next(k for k, v in NORMALISATIONS.items() if v == predictor.output),
        free=fit.free, values={n: vals[n] for n in fit.free}, fixed=dict(fit.fixed),
        stiffness_law=next(n for n in STIFFNESS_LAWS if n in vals), covariance=cov, chi_square=float(r @ r),
        degrees_of_freedom=len(pred) - len(fit.free), predictions=pred_check, jacobian=J_check, gaits=check,
        verification_difference=diff, start=dict(start), iterations=iterations, evaluations=fit.evaluations,
        history=optimum.history, compute_time=time.perf_counter() - t0, base=predictor.base, speed=predictor.speed)


def _covariance(fit: LevenbergMarquardt, optimum: Optimum, tried: str, vals: Dict[str, float]) -> np.ndarray:
    """The Gauss-Newton covariance of the fitted parameters (SI), CalibrationError if they are not identifiable."""
    H = optimum.jacobian_u.T @ optimum.jacobian_u
    cond = float(np.linalg.cond(H))
    if not math.isfinite(cond) or cond > IDENTIFIABILITY_LIMIT:
        w, V = np.linalg.eigh(H)
        worst = ", ".join(f"{a:+.3g} {n}" for a, n in zip(V[:, 0], fit.free))
        raise CalibrationError(f"the free parameters are not identifiable from this target (condition number of "
                               f"J^T W J {cond:.3g} > {IDENTIFIABILITY_LIMIT:g}; the direction {worst} in ln units "
                               "does not change the fit)", tried=tried, best_chi_square=optimum.chi_square,
                               best_values=vals)
    D = fit.dtheta_du(optimum.u)
    return np.linalg.inv(H) * D[:, None] * D[None, :]
