"""The share of a cost that goes to supporting body weight, extrapolated or from gaits solved at low body weight.

Ackerman & Seipel (2016, section 4.2), after Teunissen et al. (2007), read "the
share for supporting body weight" off a least-squares line of the % cost against %
body weight, extrapolated to 0 % body weight: what the line does not keep there.
:func:`body_weight_share` is that share for a least-squares polynomial of any
degree (1: the paper's line); :func:`solve_body_weight_curve` solves the model
itself down in body weight, each gait continued from the one above, for as long
as running gaits exist, and :func:`solved_body_weight_share` reads the share off
the solved curve instead of an extrapolation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from .backends.cvodes import SolverOptions, solve_gait
from .exceptions import GaitNotFoundError, ParameterError
from .gait import GaitResult
from .interrupts import check_interrupted
from .model import GaitModel, check_model
from .parameters import Parameters, check_speed
from .validation import check_count, check_instance, check_real

__all__ = ["body_weight_share", "body_weight_polynomial", "SolvedShare", "solved_body_weight_share", "BodyWeightCurve",
           "solve_body_weight_curve"]

#: The body weight (%) of the reference condition the shares are relative to.
REFERENCE_BODY_WEIGHT = 100.0


def _curve(body_weight_percent: Sequence[float], values: Sequence[float]) -> Tuple[np.ndarray, np.ndarray, float]:
    x = np.asarray(body_weight_percent, float)
    y = np.asarray(values, float)
    if x.ndim != 1 or x.shape != y.shape:
        raise ParameterError(f"body_weight_percent and values must be sequences of one length, got {x.size} and "
                             f"{y.size} values")
    if not np.all(np.isfinite(x)) or np.any(x < 0.0):
        raise ParameterError(f"body_weight_percent must hold finite body weights >= 0 %, got {x.tolist()}")
    at = np.flatnonzero(x == REFERENCE_BODY_WEIGHT)
    if at.size != 1:
        raise ParameterError(f"body_weight_percent must hold {REFERENCE_BODY_WEIGHT:g} (the reference) once, got "
                             f"{x.tolist()}")
    ref = float(y[at[0]])
    if ref == 0.0:
        raise ParameterError("the value at 100 % body weight (the reference) must not be 0")
    return x, y, ref


def body_weight_polynomial(body_weight_percent: Sequence[float], values: Sequence[float], degree: int = 1
                           ) -> np.ndarray:
    """The least-squares polynomial of :func:`body_weight_share`: its coefficients, highest power first (the
    last is its value at 0 % body weight); NaN coefficients if a value is not finite.

    Parameters
    ----------
    body_weight_percent, values, degree
        As in :func:`body_weight_share`.
    """
    x, y, _ = _curve(body_weight_percent, values)
    degree = check_count("degree", degree, 1, max(1, x.size - 1))
    if x.size <= degree:
        raise ParameterError(f"a polynomial of degree {degree} needs more than {degree} points, got {x.size}")
    if not np.all(np.isfinite(y)):
        return np.full(degree + 1, math.nan)
    return np.polyfit(x, y, degree)


def body_weight_share(body_weight_percent: Sequence[float], values: Sequence[float], degree: int = 1) -> float:
    """The share (%) of the value at 100 % body weight that a least-squares polynomial through the points does
    not keep at 0 % body weight: ``100 (1 - p(0) / value at 100 %)``.

    With ``degree=1`` this is the paper's section 4.2 (and
    ``hipslip_studies.teunissen2007.body_weight_share`` of its four reduced-weight
    conditions); for values in % of the 100 % condition it is 100 minus the
    polynomial at 0 %.

    Parameters
    ----------
    body_weight_percent : sequence of float
        Body weight of each point (% of normal), one of them 100.
    values : sequence of float
        The cost at each (any unit: J per stride, % of normal, ...).
    degree : int
        Degree of the least-squares polynomial (1 to the number of points - 1).

    Returns
    -------
    float
        The share in %; NaN if a value is not finite.
    """
    _, _, ref = _curve(body_weight_percent, values)
    at_zero = float(body_weight_polynomial(body_weight_percent, values, degree)[-1])
    return float(100.0 * (1.0 - at_zero / ref)) if math.isfinite(at_zero) else math.nan


@dataclass(frozen=True)
class SolvedShare:
    """The body-weight share read off a solved curve (:func:`solved_body_weight_share`).

    Attributes
    ----------
    lowest_body_weight : float
        The lowest body weight solved (%).
    at_lowest : float
        The value there.
    share : float
        ``100 (1 - at_lowest / value at 100 %)`` (%): what the curve has lost by its lowest point.
    share_extended : float
        The same with the curve extended to 0 % body weight by the line through its two lowest points (%).
    """

    lowest_body_weight: float
    at_lowest: float
    share: float
    share_extended: float


def solved_body_weight_share(body_weight_percent: Sequence[float], values: Sequence[float]) -> SolvedShare:
    """The body-weight share of a curve solved down in body weight, without a fit through the higher points.

    Parameters
    ----------
    body_weight_percent : sequence of float
        Body weight of each solved point (%), one of them 100 (the reference); the two lowest give the
        extension to 0 %.
    values : sequence of float
        The cost at each (e.g. % positive work of the 100 % condition).

    Returns
    -------
    SolvedShare
    """
    x, y, ref = _curve(body_weight_percent, values)
    if x.size < 2:
        raise ParameterError(f"a solved curve needs at least two points, got {x.size}")
    order = np.argsort(x, kind="stable")
    (x0, y0), (x1, y1) = [(float(x[i]), float(y[i])) for i in order[:2]]
    at_zero = y0 - x0 * (y1 - y0) / (x1 - x0)
    scale = 100.0 / ref  # exactly 1 for values already in % of the reference: the shares are then 100 - value
    return SolvedShare(x0, y0, 100.0 - y0 * scale, 100.0 - at_zero * scale)


@dataclass(frozen=True)
class BodyWeightCurve:
    """Gaits solved down in body weight (:func:`solve_body_weight_curve`).

    Attributes
    ----------
    body_weights : tuple of float
        The body weights solved (%), descending.
    gaits : tuple of GaitResult
        Their verified gaits.
    failure : GaitNotFoundError or None
        Why the next lower body weight has no gait (None when every one was solved).
    failed_body_weight : float or None
        That body weight (%).
    """

    body_weights: Tuple[float, ...]
    gaits: Tuple[GaitResult, ...]
    failure: Optional[GaitNotFoundError] = None
    failed_body_weight: Optional[float] = None

    @property
    def lowest(self) -> float:
        """The lowest body weight solved (%; NaN when none was)."""
        return min(self.body_weights) if self.body_weights else math.nan

    @property
    def reason(self) -> str:
        """Where and why the curve ends, in one line ("" when every body weight was solved)."""
        if self.failure is None:
            return ""
        err = self.failure
        return f"{self.failed_body_weight:g}% BW: {err.args[0] if err.args else err}"


def solve_body_weight_curve(parameters_at: Callable[[float], Parameters], body_weights: Sequence[float],
                            start: GaitResult, *, speed: Optional[float] = None,
                            options: Optional[SolverOptions] = None,
                            model: Optional[GaitModel] = None) -> BodyWeightCurve:
    """Solve the model at decreasing body weights, each gait continued from the one above, while gaits exist.

    The first (highest) body weight is continued from ``start``. The curve ends at
    the first body weight without a verified running gait (the end of the family,
    e.g. the flight phase vanishing); an interrupt (SIGINT, SIGTERM) is never
    taken for that end (:class:`~hipslip_casadi.interrupts.Interrupted` is raised).

    Parameters
    ----------
    parameters_at : callable
        ``parameters_at(body_weight_percent)`` -> :class:`~hipslip_casadi.Parameters` of that body weight
        (it says how mass, gravity and the leg stiffness follow it).
    body_weights : sequence of float
        Body weights to solve (% of normal, > 0), in any order (solved descending).
    start : GaitResult
        A verified gait near the highest of them (e.g. at the lowest body weight already known).
    speed : float, optional
        Target speed (m/s); default ``start``'s.
    options : SolverOptions, optional
        For every solve.
    model : GaitModel, optional
        The gait model of every solve; default ``start``'s (a start of another model is refused: the
        curve continues it).

    Returns
    -------
    BodyWeightCurve
    """
    check_instance("start", start, GaitResult)
    if not callable(parameters_at):
        raise ParameterError(f"parameters_at must be a function of the body weight, got {parameters_at!r}")
    levels = sorted((check_real("body_weights", b, "%", low=0.0, high=1e4) for b in body_weights), reverse=True)
    speed = start.speed if speed is None else check_speed(speed)
    model = start.model if model is None else check_model(model)
    if model != start.model:
        raise ParameterError(f"start is a gait of {start.model!r}, not of the curve's model {model!r}")
    solved: List[float] = []
    gaits: List[GaitResult] = []
    guess = start
    for bw in levels:
        params = check_instance(f"parameters_at({bw:g})", parameters_at(bw), Parameters)
        try:
            guess = solve_gait(params, speed, initial_guess=guess, options=options, model=model)
        except GaitNotFoundError as err:
            check_interrupted(str(err))  # an interrupt is not where the gaits end
            return BodyWeightCurve(tuple(solved), tuple(gaits), err, bw)
        solved.append(bw)
        gaits.append(guess)
    return BodyWeightCurve(tuple(solved), tuple(gaits))
