"""The profile likelihood of one fitted parameter: chi^2 with it held at each of a set of values, the other free
parameters re-fitted, and the interval where chi^2 - chi^2_min <= 3.84 (95%, one parameter) without the
linearisation of the Gauss-Newton covariance."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..backends.cvodes import SolverOptions
from ..exceptions import CalibrationError, GaitNotFoundError, ParameterError
from ..gait import GaitResult
from ..interrupts import check_interrupted
from ..validation import check_choice, check_instance, check_int, check_real
from .chi_square import CHI2_95
from .free import FREE_PARAMETERS
from .least_squares import LevenbergMarquardt
from .prediction import Predictor
from .result import CalibrationResult

__all__ = ["ProfileLikelihood", "profile_likelihood"]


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
        The interval's chi^2 - chi^2_min (default :data:`~hipslip_casadi.calibration.chi_square.CHI2_95`).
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
        chi^2 - chi^2_min of the interval, > 0; default :data:`~hipslip_casadi.calibration.chi_square.CHI2_95`
        (95%, one parameter).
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
    refit = _Refit(result, parameter, options, max_iterations)
    opt = result.values[parameter]
    chi, fitted, starts = _scan(refit, result, held, opt)
    xs = np.array(held)
    cs = np.array([chi[v] for v in held])
    interval = _crossings(xs, cs, opt, result.chi_square, level)
    if edge_tolerance is not None:
        interval = tuple(_refine_edge(refit, starts, bracket, result.chi_square, level, edge_tolerance)
                         if bracket is not None else math.nan
                         for bracket in _brackets(xs, cs, opt, result.chi_square, level))
    return ProfileLikelihood(parameter, xs, cs, tuple(fitted[v] for v in held), opt, result.chi_square, level,
                             (interval[0], interval[1]))


#: {held value: (the values to start a re-fit from, the gaits to continue from)}: the points already fitted.
_Starts = Dict[float, Tuple[Dict[str, float], Dict[str, GaitResult]]]


class _Refit:
    """The re-fit of the other free parameters of a result with one parameter held at a value."""

    def __init__(self, result: CalibrationResult, parameter: str, options: Optional[SolverOptions],
                 max_iterations: int):
        self.result = result
        self.parameter = parameter
        self.others = tuple(n for n in result.free if n != parameter)
        self.max_iterations = max_iterations
        self.predictor = Predictor(result.target, result.base, result.speed, result.normalisation, options,
                                   gait_model=result.model)

    def __call__(self, v: float, start: Dict[str, float], gaits: Dict[str, GaitResult]
                 ) -> Tuple[float, Dict[str, float], Dict[str, GaitResult]]:
        """(chi^2, re-fitted others, gaits) with the parameter held at v, continued from (start, gaits)."""
        fixed = {**self.result.fixed, **{self.parameter: v}}
        model = self.predictor
        if self.others:
            fit = LevenbergMarquardt(model, self.others, fixed)
            optimum = fit.run(fit.u_of(start), gaits=gaits, max_iterations=self.max_iterations, step_tolerance=1e-8)
            return float(optimum.chi_square), {n: fit.values(optimum.u)[n] for n in self.others}, optimum.gaits
        gaits = model.solve(fixed, gaits)
        pred, _ = model.predict(gaits, fixed, (), False)
        return float(np.sum(((pred - model.target.values) / model.target.uncertainties) ** 2)), {}, gaits


def _scan(refit: _Refit, result: CalibrationResult, held: List[float], opt: float
          ) -> Tuple[Dict[float, float], Dict[float, Dict[str, float]], _Starts]:
    """chi^2 and the re-fitted others at every held value, each side of the optimum visited outwards from it and
    continued from its neighbour (NaN from the first failure on), and the points fitted (for the edges)."""
    chi: Dict[float, float] = {}
    fitted: Dict[float, Dict[str, float]] = {}
    starts: _Starts = {opt: (dict(result.values), dict(result.gaits))}  # continuation points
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
    return chi, fitted, starts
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

