"""Butcher's explicit 7-stage Runge-Kutta method of order 6: the one fixed RK step of the package."""

from __future__ import annotations

from fractions import Fraction
from typing import Any

__all__ = ["rk6_step"]

# Butcher's explicit 7-stage Runge-Kutta method of order 6 (Butcher 1964), exact rationals.
_F = Fraction
_RK_A = (
    (),
    (_F(1, 3),),
    (_F(0), _F(2, 3)),
    (_F(1, 12), _F(1, 3), _F(-1, 12)),
    (_F(-1, 16), _F(9, 8), _F(-3, 16), _F(-3, 8)),
    (_F(0), _F(9, 8), _F(-3, 8), _F(-3, 4), _F(1, 2)),
    (_F(9, 44), _F(-9, 11), _F(63, 44), _F(18, 11), _F(0), _F(-16, 11)),
)
_RK_B = (_F(11, 120), _F(0), _F(27, 40), _F(27, 40), _F(-4, 15), _F(-4, 15), _F(11, 120))


def rk6_step(f: Any, y: Any, t: Any, h: Any) -> Any:
    """One step of Butcher's 6th-order method from ``(t, y)`` with step ``h``; ``f(y, t)`` is the right-hand side.

    The one RK step of the package: the compiled backend's stance and the optimal control's fixed-step
    intervals (symbolic or numeric).

    Parameters
    ----------
    f : callable
        ``f(y, t)``: the right-hand side.
    y : casadi.SX, casadi.MX or ndarray
        The state at ``t``.
    t : float or casadi.SX
        The time of ``y``.
    h : float or casadi.SX
        The step.

    Returns
    -------
    The state at ``t + h`` (of the type of ``y``).
    """
    k: list = []
    for i in range(len(_RK_B)):
        yi = y
        for j, a in enumerate(_RK_A[i]):
            if a != 0:
                yi = yi + (h * float(a)) * k[j]
        k.append(f(yi, t + h * float(sum(_RK_A[i]))))
    y_next = y
    for b, ki in zip(_RK_B, k):
        if b != 0:
            y_next = y_next + (h * float(b)) * ki
    return y_next
