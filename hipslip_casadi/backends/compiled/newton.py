"""Newton's method of the compiled backend, on one compiled call per iteration.

CasADi 3.8's ``newton`` rootfinder cannot be code-generated, hence this loop in
Python; it costs about as much as the compiled calls it makes (through
CasADi's low-overhead buffer interface).

A trial point is first evaluated by the residual alone (the stance without
sensitivities, several times cheaper than the residual, Jacobian and step):
the Jacobian is computed only where the trial is accepted and not yet
converged. The converged iterate and the rejected trials of the line search
need no Jacobian (``benchmarks/bench_gait.py`` and ``bench_sweep.py`` print the
calls a point makes). The iterates, and so the solution, are the same as with a
Jacobian at every trial: the residual alone is the same values bit for bit
(``tests/test_fast_path.py``).
"""

from __future__ import annotations

import logging
import math
from typing import Any, Tuple

import numpy as np

from ...exceptions import NonConvergenceError, Remedy, ResidualNaNError
from .options import FastOptions

__all__ = ["newton", "sum_of_squares"]

_log = logging.getLogger(__name__)


def newton(funcs: Any, w0: Any, p: Any, speed: float, options: FastOptions) -> Tuple[np.ndarray, np.ndarray, str, int]:
    """Newton's method with backtracking on the residual 2-norm.

    Returns (w, r, status, iterations); raises NonConvergenceError or ResidualNaNError.
    NaN is tested on the sum of squares (NaN and inf propagate through it). A line search that
    halves below 1e-3 of the Newton step returns ``"stagnated below residual_tolerance"`` if the
    residual is already at most ``options.residual_tolerance`` (the verification re-checks it).

    Parameters
    ----------
    funcs : CompiledGaitFunctions
        The loaded functions; :meth:`~.build.CompiledGaitFunctions.newton_step` and
        :meth:`~.build.CompiledGaitFunctions.residual` are called.
    w0 : array_like of 4 floats
        The start (tau N m, vx m/s, vy m/s, T_s s); trial points with T_s <= 0 are not evaluated.
    p : array_like
        The model's parameter vector (SI units).
    speed : float
        The target speed (m/s).
    options : FastOptions
        Its ``newton_tolerance`` (converged when the residual's max-norm is at most this), ``max_iter``
        and ``residual_tolerance``.
    """
    try:
        w, r, status, it = _newton(funcs, w0, p, speed, options)
    except (NonConvergenceError, ResidualNaNError) as err:
        _log.debug("compiled Newton failed: %s (best residual %.3g)", err.summary, err.best_residual)
        raise
    if _log.isEnabledFor(logging.DEBUG):
        _log.debug("compiled Newton: %s in %d iterations, residual %.3g", status, it, max(map(abs, r.tolist())))
    return w, r, status, it


def sum_of_squares(v: np.ndarray) -> float:
    """The sum of squares of ``v``'s entries, added in order (NaN and inf propagate through it): the Newton's
    measure of a residual, stated so that the lanes' Newton (:func:`hipslip_casadi.backends.batched.lanes`) adds
    the same products in the same order, bit for bit (a BLAS dot product may add them in another)."""
    return sum(x * x for x in v.tolist())


def _newton(funcs: Any, w0: Any, p: Any, speed: float, options: FastOptions
            ) -> Tuple[np.ndarray, np.ndarray, str, int]:
    """:func:`newton`'s iterations (without its debug lines)."""
    w = np.array(w0, float)
    r, dw = funcs.newton_step(w, p, speed)
    ss = sum_of_squares(r)
    if not math.isfinite(ss):
        raise ResidualNaNError(
            "the residual is NaN at the starting point (the trial stride never returns to touchdown height)"
        )
    rmax = max(map(abs, r.tolist()))  # r is finite here (its sum of squares is)
    best = rmax
    if rmax <= options.newton_tolerance:
        return w, r, "converged", 0
    for it in range(1, options.max_iter + 1):
        if not math.isfinite(sum_of_squares(dw)):
            raise NonConvergenceError("the Jacobian of the gait equations is singular", best_residual=best)
        lam = 1.0
        while True:
            wt = w + lam * dw
            if wt[3] > 0:
                rt = funcs.residual(wt, p, speed)  # the residual alone: the Jacobian only if the trial is kept
                sst = sum_of_squares(rt)
                if math.isfinite(sst) and sst <= (1.0 - 1e-4 * lam) ** 2 * ss:
                    break
            lam *= 0.5
            if lam < 1e-3:
                if rmax <= options.residual_tolerance:
                    # no further decrease at round-off level; the verification re-checks the residual
                    return w, r, "stagnated below residual_tolerance", it - 1
                raise NonConvergenceError(
                    f"Newton's line search failed in iteration {it} (no decrease of the residual "
                    "along the Newton direction)",
                    best_residual=best,
                )
        w, r, ss = wt, rt, sst
        rmax = max(map(abs, r.tolist()))
        _log.debug("compiled Newton iteration %d: residual %.3g", it, rmax)
        best = min(best, rmax)
        if rmax <= options.newton_tolerance:
            return w, r, "converged", it
        _, dw = funcs.newton_step(w, p, speed)  # its residual is r, bit for bit
    raise NonConvergenceError(f"Newton did not converge in {options.max_iter} iterations", best_residual=best,
                              remedy=Remedy("raise_max_iter", "FastOptions.max_iter", options.max_iter))
