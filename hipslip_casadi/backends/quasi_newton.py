"""Newton's method with Broyden updates, for a residual whose Jacobian costs several residuals.

The CVODES backend's Jacobian comes from forward sensitivities (four extra
directions), so one Jacobian costs several residual evaluations. One exact
Jacobian at the start followed by Broyden's rank-one updates, with an exact
Jacobian again only where progress is poor, needs fewer evaluations than exact
Newton on warm-started gaits (``benchmarks/bench_scipy_vs_casadi.py`` measures
both). The neighbouring gait's Jacobian is not used as the first matrix: at
another parameter set it is a poor one, and the iterations it costs outweigh
the Jacobian it saves.

Every decision is taken on the residual re-evaluated at the iterate (never on
a step length or a solver's claim); NaN is tested on the sum of squares.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable, Dict, Optional, Tuple

import numpy as np

from ..exceptions import NonConvergenceError, Remedy, ResidualNaNError

__all__ = ["broyden_newton", "POOR_PROGRESS", "MIN_STEP", "NOISE_FACTOR"]

_log = logging.getLogger(__name__)

#: A residual (2-norm) that falls by less than this factor in one step calls for an exact Jacobian.
POOR_PROGRESS = 0.5
#: The line search halves the step down to this fraction (then an exact Jacobian, then failure).
MIN_STEP = 1e-3
#: A line search that fails with the best residual within this factor of ``residual_tolerance`` has met
#: the integrator's noise: the best iterate is returned for the caller's verification (and, on CVODES,
#: its polish with a tighter integrator) instead of a failure. For example, the direct solve from a compiled
#: gait at 41.27 kg, 1.466 g0, K_rel 15, c 35,566 Ns/m^2, 3.9 m/s stops at 2.8e-9 (tolerance 1e-9), a
#: last-bit-dependent case that failed the property test in some processes; polished it verifies.
NOISE_FACTOR = 10.0


def broyden_newton(evaluate: Callable[[np.ndarray, bool], Dict[str, Any]], w0: Any, *, tolerance: float,
                   residual_tolerance: float, max_iter: int, B0: Optional[np.ndarray] = None,
                   what: str = "Newton's method") -> Tuple[np.ndarray, Dict[str, Any], str, int]:
    """Solve ``evaluate(w, False)["residual"] = 0`` from ``w0``; returns ``(w, outputs at w, status, iterations)``.

    The outputs carry ``"broyden_matrix"``, the last Newton matrix (a first matrix for a nearby solve).

    Parameters
    ----------
    evaluate : callable
        ``(w, jacobian) -> dict`` with ``"residual"`` (and the exact ``"jacobian"`` dR/dw when
        asked); raises GaitNotFoundError or returns non-finite values where the residual does not exist.
    tolerance : float
        Converged when the max-norm of the residual is at most this.
    residual_tolerance : float
        When the residual stagnates (integrator noise) below this, the best iterate is returned
        (the verification re-checks it); also when the line search fails or the iterations end within
        :data:`NOISE_FACTOR` times it (status ``"stagnated at the integrator's noise"``: the verification will not pass it as it is).
    max_iter : int
        Steps (each one residual evaluation, besides the line search and the refreshes).
    B0 : ndarray, optional
        A first Newton matrix (the previous point's of a walk); None: the exact Jacobian at ``w0``.
    what : str
        The solver's name in the error messages; default ``"Newton's method"``.

    Raises
    ------
    ResidualNaNError
        The residual is not finite at the start.
    NonConvergenceError
        No convergence (the best residual is attached).
    """
    w = np.array(w0, float)
    out = evaluate(w, B0 is None)
    r = np.asarray(out["residual"], float)
    ss = float(r.dot(r))
    if not math.isfinite(ss):
        raise ResidualNaNError("the residual is NaN at the starting point (the trial stride never returns to "
                               "touchdown height)")
    B, fresh = (np.array(out["jacobian"], float), True) if B0 is None else (np.array(B0, float), False)
    rmax = float(np.abs(r).max())
    best = (rmax, w, out)
    for it in range(1, max_iter + 1):
        if rmax <= tolerance:
            return w, {**out, "broyden_matrix": B}, "converged", it - 1
        try:
            dw = np.linalg.solve(B, -r)
        except np.linalg.LinAlgError:
            dw = np.full(w.size, np.nan)
        finite = bool(np.all(np.isfinite(dw)))
        accepted = _line_search(evaluate, w, dw, ss) if finite else None
        if accepted is None:
            if not fresh:  # the updated matrix misled the step: an exact Jacobian here
                out = evaluate(w, True)
                B, fresh = np.array(out["jacobian"], float), True
                continue
            # no further decrease: at the integrator's noise level, or a failure
            stagnated = _stagnated(best, B, residual_tolerance, it - 1, noise=finite)
            if stagnated is not None:
                return stagnated
            if not finite:
                raise NonConvergenceError(f"{what}: the Jacobian of the gait equations is singular",
                                          best_residual=best[0])
            raise NonConvergenceError(f"{what}: the line search failed in iteration {it} (no decrease of the "
                                      "residual along the Newton direction)", best_residual=best[0])
        wt, ot, rt, sst = accepted
        s = wt - w
        B = B + np.outer(rt - r - B @ s, s) / float(s.dot(s))  # Broyden's rank-one update
        fresh = False
        progress = sst / ss
        w, out, r, ss = wt, ot, rt, sst
        rmax = float(np.abs(r).max())
        _log.debug("%s iteration %d: residual %.3g", what, it, rmax)
        if rmax < best[0]:
            best = (rmax, w, out)
        if rmax > tolerance and progress > POOR_PROGRESS ** 2:
            out = evaluate(w, True)
            B, fresh = np.array(out["jacobian"], float), True
    stagnated = _stagnated(best, B, residual_tolerance, max_iter, noise=True)
    if stagnated is not None:
        return stagnated
    raise NonConvergenceError(f"{what} did not converge in {max_iter} iterations", best_residual=best[0],
                              remedy=Remedy("raise_max_iter", "SolverOptions.max_iter", max_iter))


def _line_search(evaluate, w, dw, ss):
    """Backtracking along ``dw`` from ``w`` (sum of squares ``ss``) down to :data:`MIN_STEP`: the first trial
    with a sufficient decrease as (w, outputs, residual, sum of squares), or None."""
    lam = 1.0
    while lam >= MIN_STEP:
        wt = w + lam * dw
        if wt[3] > 0:
            try:
                ot = evaluate(wt, False)
            except (RuntimeError, ArithmeticError):  # GaitNotFoundError is a RuntimeError
                ot = None
            if ot is not None:
                rt = np.asarray(ot["residual"], float)
                sst = float(rt.dot(rt))
                if math.isfinite(sst) and sst <= (1.0 - 1e-4 * lam) ** 2 * ss:
                    return wt, ot, rt, sst
        lam *= 0.5
    return None


def _stagnated(best, B, residual_tolerance, iterations, *, noise):
    """The best iterate as a result, if its residual stagnated below ``residual_tolerance`` (or, with
    ``noise``, within :data:`NOISE_FACTOR` of it); None otherwise."""
    rmax, w, out = best
    if rmax <= residual_tolerance:
        return w, {**out, "broyden_matrix": B}, "stagnated below residual_tolerance", iterations
    if noise and rmax <= NOISE_FACTOR * residual_tolerance:
        return w, {**out, "broyden_matrix": B}, "stagnated at the integrator's noise", iterations
    return None
