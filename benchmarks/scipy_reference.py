"""A plain SciPy implementation of the Hip-Actuated SLIP gait problem: what a user would otherwise write.

Benchmark-only (needs SciPy, the ``benchmark`` extra). Written from the model
equations (README, ``hipslip_casadi/dynamics.py`` docstrings), not from the
package's code:

* stance in foot coordinates (X = x - x_f, y, vx, vy), eqs (1)-(9), plus the
  positive torque work max(tau thetadot, 0) as a fifth state, integrated by
  ``scipy.integrate.solve_ivp`` (DOP853) from touchdown (eq 10) until a
  terminal event on the vertical ground force F_y = F_L sin(theta) + F_T cos(theta)
  crossing zero downwards (eq 11): the first zero;
* ballistic flight in closed form to the descending crossing of y = l0 sin(beta);
* unknowns (tau, vx, vy): the stance time follows from the event, and
  ``scipy.optimize.fsolve`` solves the three equations vx, vy periodicity and
  step length / stride time = target speed;
* warm starts as in the package: from a neighbouring gait, natural-parameter
  continuation in log(m, g, k, l0, speed), c / 20,000 and beta, with steps of
  at most 0.1 and a secant predictor.

Tolerances (rtol 1e-10, atol 1e-11, as the CVODES path, and a finite-difference step of about 1e-6
relative in fsolve) are chosen so that the torques agree with the CVODES path
to ~1e-8 relative (the benchmark prints the measured agreement).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

__all__ = ["ScipyGait", "stride", "solve", "solve_continued", "REFERENCE"]

#: The start of every continuation: Table 1 parameters (m, g, k, c, l0, beta), 3 m/s and a guess (tau, vx, vy).
REFERENCE = ((63.3, 9.81, 10_000.0, 20_000.0, 1.0, math.radians(65.0)), 3.0, (210.0, 3.15, -0.73))

RTOL = 1e-10
ATOL = 1e-11
MAX_STANCE_TIME = 2.0  # s


class ScipyGait:
    """A solved gait: unknowns, stance time, positive work, residual, function evaluations, solves."""

    def __init__(self, p, speed, x, stance_time, positive_work, residual, nfev, solves):
        self.p, self.speed = tuple(p), speed
        self.torque, self.vx, self.vy = (float(v) for v in x)
        self.stance_time = stance_time
        self.positive_work = positive_work
        self.residual = residual
        self.nfev = nfev
        self.solves = solves


def _forces(X, y, vx, vy, tau, p, model):
    m, g, k, c, l0, beta = p
    l = math.sqrt(X * X + y * y)
    ldot = (X * vx + y * vy) / l
    cos_t, sin_t = -X / l, y / l
    defl = l0 - l
    F_leg = k * defl - (c * ldot * defl if model == "bilinear" else c * ldot)
    F_tau = tau / l
    thetadot = (y * vx - X * vy) / (l * l)
    return F_tau * sin_t - F_leg * cos_t, F_leg * sin_t + F_tau * cos_t, thetadot


def stride(x, p, speed, model="bilinear"):
    """One stride from touchdown: (residual[3], stance time, positive work); residual NaN if it fails."""
    tau, vx, vy = x
    m, g, k, c, l0, beta = p
    X0, y0 = -l0 * math.cos(beta), l0 * math.sin(beta)

    def rhs(t, s):
        Fx, Fy, thetadot = _forces(s[0], s[1], s[2], s[3], tau, p, model)
        return [s[2], s[3], Fx / m, Fy / m - g, max(tau * thetadot, 0.0)]

    def liftoff(t, s):
        return _forces(s[0], s[1], s[2], s[3], tau, p, model)[1]

    liftoff.terminal = True
    liftoff.direction = -1
    sol = solve_ivp(rhs, (0.0, MAX_STANCE_TIME), [X0, y0, vx, vy, 0.0], method="DOP853", rtol=RTOL, atol=ATOL,
                    events=liftoff)
    nan = (np.full(3, np.nan), float("nan"), float("nan"))
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        return nan
    Ts = float(sol.t_events[0][0])
    X, y, vxl, vyl, work = sol.y_events[0][0]
    disc = vyl * vyl + 2.0 * g * (y - y0)
    if disc < 0:
        return nan
    t_f = (vyl + math.sqrt(disc)) / g
    step = X - X0 + vxl * t_f
    r = np.array([vxl - vx, (vyl - g * t_f) - vy, step / (Ts + t_f) - speed])
    return r, Ts, float(work)


def solve(x0, p, speed, model="bilinear", *, tol=1e-9):
    """fsolve from ``x0``; returns a :class:`ScipyGait` or raises RuntimeError."""
    count = [0]

    def F(x):
        count[0] += 1
        return stride(x, p, speed, model)[0]

    x, info, ier, msg = fsolve(F, np.asarray(x0, float), full_output=True, xtol=1e-13, epsfcn=1e-12)
    r, Ts, work = stride(x, p, speed, model)
    rmax = float(np.abs(r).max())
    if not (rmax <= tol):  # also catches NaN
        raise RuntimeError(f"fsolve failed (ier={ier}: {msg.strip()}); residual {rmax:.3g}")
    return ScipyGait(p, speed, x, Ts, work, rmax, count[0], 1)


def _path(p, speed):
    m, g, k, c, l0, beta = p
    return np.array([math.log(m), math.log(g), math.log(k), c / 20000.0, math.log(l0), beta, math.log(speed)])


def _unpath(s):
    return (math.exp(s[0]), math.exp(s[1]), math.exp(s[2]), max(s[3] * 20000.0, 0.0), math.exp(s[4]), s[5]), \
        math.exp(s[6])


def solve_continued(p, speed, start=None, model="bilinear", *, max_step=0.1, min_step=1e-4):
    """The gait at ``p``, ``speed`` continued from ``start`` (a ScipyGait) or from :data:`REFERENCE`."""
    if start is None:
        p0, v0, x0 = REFERENCE
        start = solve(x0, p0, v0, model)
        nfev, solves = start.nfev, 1
    else:
        nfev, solves = 0, 0
    s0, s1 = _path(start.p, start.speed), _path(p, speed)
    dist = float(np.abs(s1 - s0).max())
    x = np.array([start.torque, start.vx, start.vy])
    if dist == 0.0:
        g = solve(x, p, speed, model)
        g.nfev += nfev
        g.solves += solves
        return g
    h_max = min(1.0, max_step / dist)
    h, lam, lam_prev, x_prev, g = h_max, 0.0, None, None, None
    while lam < 1.0:
        lam_try = min(1.0, lam + h)
        guess = x if x_prev is None else x + (x - x_prev) * (lam_try - lam) / (lam - lam_prev)
        p_try, v_try = (p, speed) if lam_try == 1.0 else _unpath(s0 + lam_try * (s1 - s0))
        try:
            g = solve(guess, p_try, v_try, model)
        except RuntimeError:
            h /= 2
            if h < min_step:
                raise
            continue
        nfev += g.nfev
        solves += 1
        lam_prev, x_prev, lam, x = lam, x, lam_try, np.array([g.torque, g.vx, g.vy])
        h = min(1.5 * h, h_max)
    g.nfev, g.solves = nfev, solves
    return g
