"""The first zero of the liftoff force: one search, for a free stance on every backend and for optimal control.

:func:`first_zero` is the search on a grid of cells: the first cell at whose
end the force is at or below a threshold (or, given its rates, whose minimum
inside is), refined on exact evaluations by the verification's safeguarded
Newton iteration (:func:`~hipslip_casadi.gait.verification.safeguarded_newton`).
Its users:

* :func:`first_liftoff`, the first-zero liftoff of a free stance (a touchdown
  state and a torque, not a gait): a backend's
  :meth:`~hipslip_casadi.gait.GaitBackend.locate_liftoff` supplies its stance
  integration in chunks and its stride evaluation, and the search runs chunk by
  chunk from touchdown, so liftoff is the *first* zero of the liftoff rule (eq 11
  by default);
* the re-simulation of an optimal gait
  (:func:`hipslip_casadi.optimal_control.simulate_stride`), interval by interval of
  its torque profile, with the force's rates so a zero between grid points is seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..exceptions import BodyFellError
from .equations import GaitEquations
from .verification import rises_from_zero, safeguarded_newton

__all__ = ["LiftoffSearch", "ZeroRefinement", "first_zero", "first_liftoff"]

#: ``exact(c, t) -> (force, rate, second derivative or None, data)``: the force at time ``t`` of cell ``c``.
Exact = Callable[[int, float], Tuple[float, float, Optional[float], Any]]


@dataclass(frozen=True)
class LiftoffSearch:
    """How :func:`first_liftoff` looks for the first zero (validated by its caller, e.g.
    :class:`~hipslip_casadi.simulation.SimulationOptions`).

    Parameters
    ----------
    interval : float
        Spacing of the time grid on which the first sign change is searched (s).
    points : int
        Grid intervals integrated per chunk.
    max_time : float
        A stance without liftoff after this long is a fall (s).
    tolerance : float
        The Newton refinement stops when its step is below this (s).
    max_iter : int
        Iteration limit of the refinement.
    """

    interval: float
    points: int
    max_time: float
    tolerance: float
    max_iter: int


@dataclass(frozen=True)
class ZeroRefinement:
    """How :func:`first_zero` refines a bracketed zero (or minimum) by
    :func:`~hipslip_casadi.gait.verification.safeguarded_newton`.

    Parameters
    ----------
    xtol : float
        Stop when a step (or, with ``close_bracket``, the bracket) is at most this (s).
    ftol : float
        Stop when the force less the threshold is at most this in magnitude (N); 0: steps only. Not used
        with ``close_bracket``.
    max_iter : int
        Most evaluations of the exact force.
    close_bracket : bool
        Close the bracket to ``xtol`` and return its far side (the force at or below the threshold).
    start : str
        ``"secant"`` (the zero of the line through the bracket's ends) or ``"midpoint"``.
    """

    xtol: float
    ftol: float = 0.0
    max_iter: int = 30
    close_bracket: bool = False
    start: str = "secant"


def _refine(phi: Callable[[float], Tuple[float, float, Any]], lo: float, hi: float, v_lo: float, v_hi: float,
            refinement: ZeroRefinement) -> Tuple[float, Any]:
    """A zero of ``phi`` in [lo, hi] (``v_lo`` > 0 its value at ``lo``, ``v_hi`` <= 0 at ``hi``): (t, data)."""
    if refinement.start == "midpoint":
        t0 = 0.5 * (lo + hi)
    else:
        t0 = lo + v_lo * (hi - lo) / (v_lo - v_hi) if v_lo != v_hi else hi
    return safeguarded_newton(phi, t0, lo, hi, xtol=refinement.xtol, ftol=refinement.ftol,
                              max_iter=refinement.max_iter, close_bracket=refinement.close_bracket)


def _cell_minimum(exact: Exact, c: int, times: Sequence[float], rates: Sequence[float],
                  refinement: ZeroRefinement) -> Tuple[float, float]:
    """(time, force) of the minimum of the force inside cell ``c``, where its rate rises through zero."""
    def phi(t):  # the rate, negated so it falls through zero
        r = exact(c, t)
        return -r[1], -r[2], r

    tm, r = _refine(phi, times[c], times[c + 1], -rates[c], -rates[c + 1], refinement)
    return tm, r[0]


def first_zero(times: Sequence[float], values: Sequence[float], exact: Exact, refinement: ZeroRefinement, *,
               threshold: float = 0.0, rates: Optional[Sequence[float]] = None
               ) -> Tuple[Optional[Tuple[int, float, Any]], List[float]]:
    """The first zero of a force (less ``threshold``) along a grid of cells, refined on exact evaluations.

    The cell ``[times[c], times[c + 1]]`` holds the first zero if the force at its end is at or below
    ``threshold``; or, given ``rates``, if the force falls into the cell and rises out of it
    (``rates[c] < 0 <= rates[c + 1]``) and its minimum inside, located on the exact rate, is at or below
    ``threshold`` (a zero the grid does not see: the force dipping to zero and back inside one cell).
    The zero is then refined between the cell's start and that end; a cell that starts at or below
    ``threshold`` (a force rising from zero that falls back within it) gives its start.

    Parameters
    ----------
    times : sequence of float
        The grid (s), increasing; ``values[0] > threshold`` unless the force starts at zero.
    values : sequence of float
        The force at the grid times (N).
    exact : callable
        ``exact(c, t) -> (force N, rate N/s, second derivative N/s^2 or None, data)``: the exact force at
        time ``t`` of cell ``c``; the second derivative is needed only with ``rates``.
    refinement : ZeroRefinement
        How the zero (and a minimum) is refined.
    threshold : float
        A force at or below this is a zero (N); default 0.
    rates : sequence of float, optional
        The force's rate at the grid times (N/s); None: only sign changes at the grid times are seen.

    Returns
    -------
    tuple
        ``(c, t, data)`` of the first zero (its cell, time and the data of its last exact evaluation), or
        None; and the forces (N) at the minima located inside cells before it (above ``threshold``).
    """
    minima: List[float] = []
    for c in range(len(times) - 1):
        hi = None
        if values[c + 1] <= threshold:
            hi = times[c + 1]
        elif rates is not None and rates[c] < 0 <= rates[c + 1]:  # a minimum inside the cell: locate it, test it
            tm, fm = _cell_minimum(exact, c, times, rates, refinement)
            if fm <= threshold:
                hi = tm
            else:
                minima.append(fm)
        if hi is None:
            continue
        if values[c] <= threshold:
            return (c, times[c], exact(c, times[c])[3]), minima

        def phi(t, c=c):
            r = exact(c, t)
            return r[0] - threshold, r[1], r[3]

        v_hi = values[c + 1] - threshold if hi == times[c + 1] else 0.0
        t, data = _refine(phi, times[c], hi, values[c] - threshold, v_hi, refinement)
        return (c, t, data), minima
    return None, minima


def _stance_chunk(chunk: Callable[[Any, float, float, Any], Tuple[np.ndarray, np.ndarray]], z: Any, tau: float,
                  p: Any, t0: float, search: LiftoffSearch) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The next chunk of the stance from state ``z`` at ``t0`` (s): (times, states, liftoff forces).

    The stance equations may break down past liftoff: a failed or non-finite chunk is retried on a shorter,
    finer grid, down to 1e-4 s (then BodyFellError).
    """
    n = search.points
    h = search.interval
    while True:
        try:
            Z, Fy = chunk(z, tau, h * n, p)
            if np.all(np.isfinite(Z)) and np.all(np.isfinite(Fy)):
                return t0 + h * np.arange(1, n + 1), Z, Fy
        except RuntimeError:
            pass
        h /= 4.0
        if h * n < 1e-4:
            raise BodyFellError(f"the stance integration failed {t0:.3g} s after touchdown (the leg collapsed)",
                                stride=0)


def first_liftoff(equations: GaitEquations, chunk: Callable[[Any, float, float, Any], Tuple[np.ndarray, np.ndarray]],
                  evaluate: Callable[[Any], Dict[str, Any]], force: Callable[[Any, float, Any], Tuple[float, float]],
                  tau: float, vx: float, vy: float, p: Any, search: LiftoffSearch) -> Tuple[float, Dict[str, Any]]:
    """Stance time of the first zero of the liftoff force after touchdown, and the stride's outputs there.

    The stance is integrated chunk by chunk from touchdown and searched by :func:`first_zero` on each chunk's
    grid (the zero refined from the secant point, on the stride evaluated from touchdown).
    Raises BodyFellError (stride 0) when there is no stance, no liftoff within ``search.max_time``, the
    centre of mass reaches the ground or the stance integration fails.

    Parameters
    ----------
    equations : GaitEquations
        The gait equations (their model's touchdown state and parameters).
    chunk : callable
        ``(z, tau, duration, p) -> (Z, F)``: the stance from state ``z`` over ``duration`` at
        ``search.points`` uniform times after it (states as columns, and the liftoff force there);
        raises RuntimeError if the integration fails.
    evaluate : callable
        ``(w) -> dict``: the stride quantities at unknowns ``w`` (its ``liftoff_state``); raises RuntimeError.
    force : callable
        ``(z, tau, p) -> (liftoff force N, its rate N/s)`` at a stance state.
    tau, vx, vy : float
        The torque (N m) and the touchdown velocity (m/s).
    p : array_like
        The model's parameter vector (SI units).
    search : LiftoffSearch
        The grid and the refinement's tolerances.
    """
    stride = 0
    P = equations.model.symbols(p)  # the numeric vector read by name
    z = equations.model.touchdown_state_value(vx, vy, p)
    f_prev, rate = force(z, tau, p)
    if rises_from_zero(f_prev / (P.mass * P.gravity), rate):  # lands unloaded (the passive SLIP): F(0) = 0, rising
        f_prev = math.ulp(0.0)  # positive: the search looks for the force's return to zero, not its start
    if not f_prev > 0:
        raise BodyFellError(
            f"the vertical ground force at touchdown is {f_prev:.4g} N, not positive: no stance (torque {tau:.6g} N m)",
            stride=stride)
    refinement = ZeroRefinement(xtol=search.tolerance, ftol=1e-13 * P.mass * P.gravity, max_iter=search.max_iter)

    def exact(c, T):  # from touchdown, whichever the cell
        try:
            out = evaluate([tau, vx, vy, T])
        except RuntimeError:
            raise BodyFellError(f"the stance integration to the liftoff at {T:.4g} s failed", stride=stride) from None
        return (*force(out["liftoff_state"], tau, p), None, out)

    t0 = 0.0
    while True:
        if t0 >= search.max_time:
            raise BodyFellError(
                f"no liftoff within {search.max_time:g} s of touchdown (the vertical ground force "
                f"never reached zero; touchdown velocity ({vx:.4g}, {vy:.4g}) m/s, torque {tau:.6g} N m)",
                stride=stride)
        times, Z, Fy = _stance_chunk(chunk, z, tau, p, t0, search)
        low = Z[1] <= 0.05 * P.leg_length
        end = int(np.argmax(low)) + 1 if np.any(low) else len(times)  # the grid up to the first fall point
        found, _ = first_zero(np.r_[t0, times[:end]], np.r_[f_prev, Fy[:end]], exact, refinement)
        if found is not None:
            return found[1], found[2]
        if np.any(low):
            raise BodyFellError(f"the centre of mass reached the ground {times[end - 1]:.3g} s after touchdown",
                                stride=stride)
        t0, f_prev, z = times[-1], Fy[-1], Z[:, -1]
