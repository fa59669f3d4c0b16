"""The first-zero liftoff of a free stance (a touchdown state and a torque, not a gait): one search for every backend.

A backend's :meth:`~hipslip_casadi.gait.GaitBackend.locate_liftoff` supplies
its stance integration in chunks and its stride evaluation;
:func:`first_liftoff` scans the liftoff force for its first sign change from
touchdown and refines the zero by the verification's safeguarded Newton
iteration (:func:`~hipslip_casadi.gait.verification.safeguarded_newton`), so
liftoff is the *first* zero of the liftoff rule (eq 11 by default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Dict, Tuple

import numpy as np

from ..exceptions import BodyFellError
from .equations import GaitEquations
from .verification import safeguarded_newton

__all__ = ["LiftoffSearch", "first_liftoff"]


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


def first_liftoff(equations: GaitEquations, chunk: Callable[[Any, float, float, Any], Tuple[np.ndarray, np.ndarray]],
                  evaluate: Callable[[Any], Dict[str, Any]], force: Callable[[Any, float, Any], Tuple[float, float]],
                  tau: float, vx: float, vy: float, p: Any, search: LiftoffSearch) -> Tuple[float, Dict[str, Any]]:
    """Stance time of the first zero of the liftoff force after touchdown, and the stride's outputs there.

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
    m, g, l0 = P.mass, P.gravity, P.leg_length
    z = equations.model.touchdown_state_value(vx, vy, p)
    fy0 = force(z, tau, p)[0]
    if not fy0 > 0:
        raise BodyFellError(
            f"the vertical ground force at touchdown is {fy0:.4g} N, not positive: no stance (torque {tau:.6g} N m)",
            stride=stride)
    n = search.points
    t0, f_prev, t_prev = 0.0, fy0, 0.0
    bracket = None
    while bracket is None:
        if t0 >= search.max_time:
            raise BodyFellError(
                f"no liftoff within {search.max_time:g} s of touchdown (the vertical ground force "
                f"never reached zero; touchdown velocity ({vx:.4g}, {vy:.4g}) m/s, torque {tau:.6g} N m)",
                stride=stride)
        h = search.interval
        while True:  # the stance equations may break down past liftoff: retry on a shorter, finer grid
            try:
                Z, Fy = chunk(z, tau, h * n, p)
                if np.all(np.isfinite(Z)) and np.all(np.isfinite(Fy)):
                    break
            except RuntimeError:
                pass
            h /= 4.0
            if h * n < 1e-4:
                raise BodyFellError(
                    f"the stance integration failed {t0:.3g} s after touchdown (the leg collapsed)", stride=stride)
        times = t0 + h * np.arange(1, n + 1)
        low = Z[1] <= 0.05 * l0
        neg = Fy <= 0
        first = int(np.argmax(neg | low)) if np.any(neg | low) else None
        if first is not None and low[first] and not neg[first]:
            raise BodyFellError(f"the centre of mass reached the ground {times[first]:.3g} s after touchdown",
                                stride=stride)
        if first is not None:
            ta = t_prev if first == 0 else times[first - 1]
            fa = f_prev if first == 0 else Fy[first - 1]
            bracket = (ta, fa, times[first], Fy[first])
        else:
            t0, t_prev, f_prev, z = times[-1], times[-1], Fy[-1], Z[:, -1]
    ta, fa, tb, fb = bracket

    def phi(T):
        try:
            out = evaluate([tau, vx, vy, T])
        except RuntimeError:
            raise BodyFellError(f"the stance integration to the liftoff at {T:.4g} s failed", stride=stride) from None
        return (*force(out["liftoff_state"], tau, p), out)

    T0 = ta + fa * (tb - ta) / (fa - fb) if fa != fb else tb
    return safeguarded_newton(phi, T0, ta, tb, xtol=search.tolerance, ftol=1e-13 * m * g,
                              max_iter=search.max_iter)
