"""The compiled check's dense force check as one CasADi call: what :func:`~hipslip_casadi.gait.dense_force_check`
computes on the step-doubled stance nodes, without NumPy's per-operation overhead.

The step-doubling check (:meth:`CompiledBackend.model_check`) needs, of the dense
Hermite check of the liftoff force on the 2N-step nodes, only whether an interval
before the last is a suspect, the smallest interior minimum, the error bound and
the largest value (and the largest vertical force, for a liftoff rule other than
the vertical force). :func:`summary_function` states the same arithmetic as
:func:`~hipslip_casadi.gait.hermite_extrema` and
:func:`~hipslip_casadi.gait.dense_force_check`, operation by operation and in their
order, as one SX function of the node data, generated into the compiled library
(:func:`~hipslip_casadi.backends.compiled.generate_source`): compiled, it costs a
fraction of the NumPy check's per-operation overhead. The NumPy functions stay the
definition: ``tests/test_fast_path.py::test_compiled_dense_summary_is_the_dense_force_check`` holds
this one to them, bit for bit, on the stance nodes of real gaits and on random
node data (touchdown rising or not, dips below zero).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple, Tuple

import casadi as ca
import numpy as np


__all__ = ["DenseSummary", "summary_function", "summary_name", "summary_of"]


class DenseSummary(NamedTuple):
    """What the step-doubling check uses of :class:`~hipslip_casadi.gait.verification.DenseForceCheck` (body weights)."""

    suspect: bool  #: some interval before the last is not certified positive (``DenseForceCheck.suspects`` not empty)
    min_interior: float
    error_bound: float
    peak: float  #: largest interpolated liftoff force
    peak_vertical: float  #: largest interpolated vertical force


def _interval_extrema() -> ca.Function:
    """Minimum and maximum of the cubic Hermite interpolant on one interval (hermite_extrema's arithmetic).

    ``(y0, y1, d0, d1, u0) -> (lo, hi)`` with the rates ``d`` already times the spacing and ``u0`` the first
    candidate (0, or 1 for an open start).
    """
    y0, y1, d0, d1, u0 = (ca.SX.sym(n) for n in ("y0", "y1", "d0", "d1", "u0"))
    a3 = 2 * y0 + d0 - 2 * y1 + d1
    a2 = -3 * y0 - 2 * d0 + 3 * y1 - d1
    a1 = d0
    A, B, C = 3 * a3, 2 * a2, a1
    disc = B * B - 4 * A * C
    nan = ca.SX(np.nan)
    sq = ca.if_else(disc >= 0, ca.sqrt(disc), nan, True)
    q = -0.5 * (B + ca.copysign(sq, B))
    r1 = ca.if_else(A != 0, q / A, ca.if_else(B != 0, -C / B, nan, True), True)
    r2 = ca.if_else(q != 0, C / q, nan, True)
    cands = [u0, ca.SX(1.0)] + [ca.if_else(ca.logic_and(r > 0, r < 1), r, 1.0, True) for r in (r1, r2)]
    P = [((a3 * u + a2) * u + a1) * u + y0 for u in cands]
    lo, hi = P[0], P[0]
    for v in P[1:]:  # np.argmin/argmax pick the first of equal values: the same value
        lo = ca.if_else(v < lo, v, lo, True)
        hi = ca.if_else(v > hi, v, hi, True)
    return ca.Function("hipslip_hermite_interval", [y0, y1, d0, d1, u0], [lo, hi])


def _extrema(values: Any, rates: Any, h: float, n: int) -> Tuple[Any, Any]:
    """Per interval the interpolant's minimum and maximum (MX, one loop in the generated code)."""
    open_start = ca.if_else(ca.logic_and(values[0] >= 0, rates[0] > 0), 1.0, 0.0)
    u0 = ca.vertcat(open_start, ca.MX.zeros(n - 1, 1))
    lo, hi = _interval_extrema().map(n)(values[:-1].T, values[1:].T, (h * rates[:-1]).T, (h * rates[1:]).T, u0.T)
    return lo.T, hi.T


def summary_name(steps: int) -> str:
    """The name of :func:`summary_function` for a stance of ``steps`` steps in the generated code."""
    return f"hipslip_dense_summary_{steps + 1}"


@functools.lru_cache(maxsize=None)
def summary_function(steps: int) -> ca.Function:
    """The dense check on the ``steps + 1`` nodes of a stance, as one SX function (generated into its library).

    ``(f, d, Fy, dFy, value_error) -> [suspect, min_interior, error_bound, peak, peak_Fy]`` (see :class:`DenseSummary`).
    """
    n = steps
    h = 1.0 / n
    f, d, Fy, dFy = (ca.MX.sym(s, n + 1) for s in ("f", "d", "Fy", "dFy"))
    value_error = ca.MX.sym("value_error")
    lo, hi = _extrema(f, d, h, n)
    diff = d
    for _ in range(3):  # np.diff(d, 3): three first differences, in its order
        diff = diff[1:] - diff[:-1]
    d3 = ca.fabs(diff) / h**3
    d3 = ca.vertcat(d3, d3[-1], d3[-1], d3[-1])[:n]
    eps = float(np.finfo(float).eps)
    err = 4.0 * h**4 / 384.0 * d3 + 64 * eps * ca.fmax(1.0, ca.fabs(f[:-1])) + value_error
    suspect = ca.mmin(lo[:-1] - err[:-1]) <= 0.0
    _, hi_y = _extrema(Fy, dFy, h, n)
    out = ca.vertcat(suspect, ca.mmin(lo[:-1]), ca.mmax(err), ca.mmax(hi), ca.mmax(hi_y))
    return ca.Function(summary_name(steps), [f, d, Fy, dFy, value_error], [ca.densify(out)],
                       ["f", "d", "Fy", "dFy", "value_error"], ["summary"])


def summary_of(out: np.ndarray) -> DenseSummary:
    """The :class:`DenseSummary` of the function's output vector.

    Parameters
    ----------
    out : array_like of 5 floats
        The output of :func:`summary_function`: suspect flag (0 or 1), smallest interior minimum, error bound,
        peak liftoff force, peak vertical force (body weights).
    """
    return DenseSummary(bool(out[0]), float(out[1]), float(out[2]), float(out[3]), float(out[4]))
