"""Newton's method on arrays of lanes: every lane converges or fails on its own, the lanes in lock step.

Each lane runs the compiled backend's Newton (:func:`~hipslip_casadi.backends.compiled.newton.newton`: a
backtracking line search on the residual 2-norm, trials first evaluated by the residual alone, the Jacobian only
where a trial is kept and not yet converged); here the lanes take their steps together. A round is one mapped
call of the residual at every lane's trial point and one mapped call of the Newton step at the lanes whose trial
was kept (:class:`~.mapped.MappedFunctions`), so a lane's iterates are those the one-gait Newton takes from the
same start. A lane leaves the rounds when it converges (it stops moving) or fails (a NaN residual at the start,
a singular Jacobian, a line search without decrease, the iteration limit): its failure is an exception of its
own (:class:`~hipslip_casadi.exceptions.NonConvergenceError` or
:class:`~hipslip_casadi.exceptions.ResidualNaNError`, with the start tried and the best residual), the other
lanes go on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Optional

import numpy as np

from ...exceptions import GaitNotFoundError, NonConvergenceError, Remedy, ResidualNaNError
from ..compiled.options import FastOptions

__all__ = ["LaneSolution", "newton_lanes", "CONVERGED", "STAGNATED"]

#: A lane's status when its residual's max-norm reached ``newton_tolerance``.
CONVERGED = "converged"
#: A lane's status when its line search stopped at round-off with the residual at most ``residual_tolerance``
#: (the verification re-checks it).
STAGNATED = "stagnated below residual_tolerance"


@dataclass
class LaneSolution:
    """What :func:`newton_lanes` found, lane by lane (rows).

    Attributes
    ----------
    w : ndarray
        (n, 4): the last iterate of each lane (tau N m, vx m/s, vy m/s, T_s s): the solution where it converged.
    r : ndarray
        (n, 4): its residual.
    status : list of str
        :data:`CONVERGED`, :data:`STAGNATED` or ``"failed"``.
    iterations : ndarray
        (n,) ints: Newton steps taken (kept trials).
    errors : list
        None where the lane converged, else its exception (a GaitNotFoundError).
    rounds : int
        Lock-step rounds (each at most one mapped residual call and one mapped Newton call).
    """

    w: np.ndarray
    r: np.ndarray
    status: List[str]
    iterations: np.ndarray
    errors: List[Optional[GaitNotFoundError]]
    rounds: int

    @property
    def converged(self) -> np.ndarray:
        """A boolean per lane: it converged (no error)."""
        return np.array([e is None for e in self.errors], bool)


def _rows(a: np.ndarray) -> np.ndarray:
    """Each row's sum of squares, its products added in order, as the compiled Newton's
    (:func:`~hipslip_casadi.backends.compiled.newton.sum_of_squares`), bit for bit (NaN and inf propagate)."""
    ss = a[:, 0] * a[:, 0]
    for j in range(1, a.shape[1]):
        ss = ss + a[:, j] * a[:, j]
    return ss


def _start(w0: np.ndarray) -> str:
    return "the batched Newton from (tau, vx, vy, T_s) = (" + ", ".join(f"{v:.6g}" for v in w0) + ")"


def newton_lanes(funcs: Any, W0: Any, P: Any, S: Any, options: FastOptions, tried: bool = True) -> LaneSolution:
    """Newton's method with backtracking on ``n`` lanes at once, each lane on its own (see the module docstring).

    Parameters
    ----------
    funcs : MappedFunctions
        The mapped functions (:meth:`~.mapped.MappedFunctions.newton_step` and
        :meth:`~.mapped.MappedFunctions.residual` are called).
    W0 : array_like
        (n, 4): the lanes' starts (tau N m, vx m/s, vy m/s, T_s s); trial points with T_s <= 0 are not evaluated.
    P : array_like
        (n, model size): the lanes' parameter vectors (SI units).
    S : array_like
        (n,): the lanes' target speeds (m/s).
    options : FastOptions
        Its ``newton_tolerance`` (a lane has converged when its residual's max-norm is at most this),
        ``max_iter`` (Newton steps a lane) and ``residual_tolerance``.
    tried : bool
        Whether a lane's error names its start (default True); False: the compiled Newton's errors, word for
        word (a lane that stands for one solve of it).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # NaN and inf lanes fail by the tests below, not by warnings
        return _newton_lanes(funcs, W0, P, S, options, tried)


def _newton_lanes(funcs: Any, W0: Any, P: Any, S: Any, options: FastOptions, tried: bool = True) -> LaneSolution:
    W0 = np.array(W0, float, ndmin=2)
    n = len(W0)
    P = np.array(P, float, ndmin=2)
    S = np.broadcast_to(np.asarray(S, float), (n,)).copy()
    w = W0.copy()
    errors: List[Optional[GaitNotFoundError]] = [None] * n
    status = ["failed"] * n
    it = np.zeros(n, int)
    lam = np.ones(n)
    r, dw = funcs.newton_step(w, P, S)
    ss = _rows(r)
    rmax = np.abs(r).max(axis=1)
    best = rmax.copy()
    active = np.ones(n, bool)
    for i in np.flatnonzero(~np.isfinite(ss)):
        errors[i] = ResidualNaNError("the residual is NaN at the starting point (the trial stride never returns to "
                                     "touchdown height)", tried=_start(W0[i]) if tried else "")
        active[i] = False
    for i in np.flatnonzero(active & (rmax <= options.newton_tolerance)):
        status[i] = CONVERGED
        active[i] = False
    fresh = active.copy()  # lanes at the top of an iteration (a new Newton step)
    rounds = 0

    def fail(i: int, message: str, remedy: Optional[Remedy] = None) -> None:
        errors[i] = NonConvergenceError(message, tried=_start(W0[i]) if tried else "", best_residual=float(best[i]),
                                        remedy=remedy)
        active[i] = False

    while True:
        top = np.flatnonzero(fresh)
        fresh[:] = False
        it[top] += 1
        lam[top] = 1.0
        for i in top[~np.isfinite(_rows(dw[top]))]:  # as the compiled Newton: its sum of squares is not finite
            fail(i, "the Jacobian of the gait equations is singular")
        lane = np.flatnonzero(active)
        if not lane.size:
            break
        rounds += 1
        wt = w[lane] + lam[lane, None] * dw[lane]
        rt = np.full_like(wt, np.nan)
        evaluated = wt[:, 3] > 0
        if evaluated.any():
            rt[evaluated] = funcs.residual(wt[evaluated], P[lane[evaluated]], S[lane[evaluated]])
        sst = _rows(rt)
        kept = np.isfinite(sst) & (sst <= (1.0 - 1e-4 * lam[lane]) ** 2 * ss[lane])
        rejected = lane[~kept]
        lam[rejected] *= 0.5
        for i in rejected[lam[rejected] < 1e-3]:
            if rmax[i] <= options.residual_tolerance:  # no further decrease at round-off level
                status[i] = STAGNATED
                it[i] -= 1
                active[i] = False
            else:
                fail(i, f"Newton's line search failed in iteration {it[i]} (no decrease of the residual along the "
                        "Newton direction)")
        moved = lane[kept]
        w[moved], r[moved], ss[moved] = wt[kept], rt[kept], sst[kept]
        rmax[moved] = np.abs(r[moved]).max(axis=1)
        best[moved] = np.minimum(best[moved], rmax[moved])
        done = moved[rmax[moved] <= options.newton_tolerance]
        for i in done:
            status[i] = CONVERGED
        active[done] = False
        going = moved[rmax[moved] > options.newton_tolerance]
        for i in going[it[going] >= options.max_iter]:
            fail(i, f"Newton did not converge in {options.max_iter} iterations",  # as the compiled Newton says it
                 Remedy("raise_max_iter", "FastOptions.max_iter", options.max_iter))
        going = going[it[going] < options.max_iter]
        if going.size:
            _, dw[going] = funcs.newton_step(w[going], P[going], S[going])  # its residual is r, bit for bit
            fresh[going] = True
    return LaneSolution(w=w, r=r, status=status, iterations=it, errors=errors, rounds=rounds)
