"""Verification: a gait is accepted only under the model's own rules, independently of the backend that solved it.

The backends impose liftoff as an equation at a fixed stance time ``T_s`` and
integrate the stance with their own discretisation (CVODES Adams at 1e-10, or
40 fixed Runge-Kutta steps). :func:`verify` accepts a candidate ``w`` only if

1. the gait equations, re-evaluated by the backend that solved them, hold
   within ``residual_tolerance`` (:func:`own_residual_check`; NaN, too large,
   and the worst equation are reported distinctly);
2. the stride holds under the model's own rules, checked with another
   discretisation (the backend's ``model_check``; the reference is
   :func:`check_model_rules`): liftoff is the *first* zero of the liftoff
   force (eq 11 by default) wherever it falls, and periodicity and speed,
   re-evaluated at that liftoff, hold within ``model_tolerance``;
3. it is a running gait: positive flight time, the swing foot clear of the
   ground at liftoff, a descending next touchdown, finite Floquet multipliers;
4. the solver's work quadratures agree with the check's within :data:`WORK_TOLERANCE`
   where their integrands are smooth (``stride`` of :func:`check_model_rules`); where the
   hip power P changes sign in stance, ``max(P, 0)`` has a kink the solvers' steps cross,
   and the gait reports the check's positive work, integrated piecewise between the sign
   changes (located on the dense grid, then by Newton's method on the exact power).

:func:`check_model_rules` re-simulates the stance with CVODES at
``reltol = abstol = 1e-12`` (:data:`CHECK_INTEGRATOR`) with dense output on ``verify_points`` intervals; the
liftoff force and its rate at the nodes are joined by cubic Hermite
interpolation, whose minimum on every interval is found in closed form, with
an error bound from the third differences of the rates (``h^4/384 |F''''|``);
an interval not certified positive is resolved by evaluating the exact force
(one more integration); the first zero found before ``T_s`` is the model's
liftoff, located by safeguarded Newton iterations on the exact force; with none,
the liftoff beside ``T_s`` is located from the force and its rate there; the
stride is completed from the located liftoff by the model's flight.

The default ``model_tolerance`` 1e-7 (m/s) is set by measurement
(``tests/test_fast_path.py::test_table2_gaits_hold_under_the_model_rules_with_margin``):
gaits solved by the CVODES path (integrator 1e-10) re-evaluate at 1e-12 to a
few 1e-9, at worst 1.3e-8 on the 40 Table 2 gaits; the wrong gaits this check
exists to reject were 3e-6 to 1e-2 m/s from periodic.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Mapping, Optional, Protocol, Sequence, Tuple, Union, runtime_checkable

import casadi as ca
import numpy as np

from ..exceptions import (
    GaitNotFoundError,
    InvalidGaitError,
    ParameterError,
    ResidualNaNError,
    ResidualToleranceError,
)
from ..parameters import Parameters
from ..quiet import captured_stderr
from ..validation import check_int, check_real
from .equations import UNKNOWNS, VERTICAL_FORCE, GaitEquations
from .integration import BufferedFunction, stance_integrator
from .result import GaitResult, ModelCheck
from .return_map import energy_map_slope, max_modulus, return_map_multipliers, return_map_multipliers_lanes

if TYPE_CHECKING:  # the protocol module imports this one
    from .backend import GaitBackend

__all__ = [
    "MODEL_TOLERANCE",
    "LIFTOFF_TOLERANCE",
    "WORK_TOLERANCE",
    "TOUCHDOWN_FORCE_ROUNDOFF",
    "CONSERVED_ENERGY_TOLERANCE",
    "conserves_energy",
    "CLEARANCE_ROUNDOFF",
    "rises_from_zero",
    "clear_of_ground",
    "works_agree",
    "node_quadrature",
    "CHECK_INTEGRATOR",
    "check_model_rules",
    "hermite_extrema",
    "dense_force_check",
    "DenseForceCheck",
    "own_residual_check",
    "check_unknowns",
    "safeguarded_newton",
    "check_running",
    "verify",
    "verify_lanes",
    "LaneBackend",
]

#: Default bound on the periodicity and speed residuals of the event-located stride (m/s).
MODEL_TOLERANCE = 1e-7
#: Default bound on |located liftoff - imposed stance time| (s). The located liftoff is
#: ill-conditioned where the force falls slowly (grazing liftoff at the end of a family, where
#: 1.6e-8 s was measured with a model residual of 4e-8 m/s): the residual re-evaluated at the
#: located liftoff is the decisive test; 1e-6 s bounds the change of the work by ~1e-5 relative.
LIFTOFF_TOLERANCE = 1e-6
#: Bound on the disagreement of a solver's work quadratures (positive work, net work, damper dissipation, at the
#: stance time) with the verification's, relative to the larger of the two and the energy scale m g l0
#: (:func:`works_agree`). Measured on the 40 Table 2 gaits: the CVODES solve (1e-10, quadratures not
#: error-controlled) agrees with the check to 1.1e-8 on that scale (the damper dissipation, 3.3e-8 of its value:
#: the solve's own error; the check's node quadrature of it is within 9e-10 of CVODES at 1e-13), the compiled
#: 40-step stance with its 80-step re-evaluation to 2.1e-9; where the hip power changes sign in stance the
#: solvers' fixed or uncontrolled steps across the kink of max(P, 0) were 1e-6 to 1.2e-4 off (issue 18).
WORK_TOLERANCE = 1e-7
#: The check's own integrator: another discretisation than the solver's (Adams at 1e-10 without error control on
#: the quadratures): a 100x tighter tolerance with the quadratures under error control, so another step sequence
#: and order. Adams, not BDF (the check's first method), because it is as accurate and cheaper, measured on
#: the 40 Table 2 gaits against a BDF re-simulation at 1e-14: model residual within 1.2e-10 (BDF at 1e-12:
#: 1.4e-10), liftoff time 4e-12 s (1.2e-11 s), positive work 7e-12 relative (2e-11), peak force 4e-11 relative
#: (5e-11); on gaits of a deliberately coarse solver (integrator 1e-7, model residuals 1.7e-7 to 3.6e-6) both
#: checks see the same residuals to 1.2e-10 (Adams) and 1.4e-10 (BDF)
#: (tests/test_speed.py::test_check_integrator_is_as_accurate_as_bdf).
CHECK_INTEGRATOR = {
    "reltol": 1e-12,
    "abstol": 1e-12,
    "max_num_steps": 200000,
    "linear_multistep_method": "adams",
    "nonlinear_solver_iteration": "functional",
    "quad_err_con": True,
    "disable_internal_warnings": True,
    "show_eval_warnings": False,
}


def hermite_extrema(values: np.ndarray, rates: np.ndarray, h: float,
                    open_start: bool = False) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimum and maximum of the cubic Hermite interpolant on each interval.

    Parameters
    ----------
    values, rates : ndarray, shape (n + 1,)
        Node values and derivatives along a uniform grid of spacing ``h``.
    open_start : bool
        Leave the first node out of the first interval's candidates (its
        extrema are then taken over (0, 1]).

    Returns
    -------
    lo, lo_at, hi, hi_at : ndarray, shape (n,)
        Per interval the minimum and maximum of the interpolant and where they
        are, as a fraction ``u`` in [0, 1] of the interval.
    """
    y0, y1 = values[:-1], values[1:]
    d0, d1 = h * rates[:-1], h * rates[1:]
    # p(u) = a3 u^3 + a2 u^2 + a1 u + y0
    a3 = 2 * y0 + d0 - 2 * y1 + d1
    a2 = -3 * y0 - 2 * d0 + 3 * y1 - d1
    a1 = d0
    start = np.zeros_like(y0)
    if open_start:
        start[0] = 1.0  # the u = 0 candidate of the first interval becomes a duplicate of u = 1
    cand_u = [start, np.ones_like(y0)]
    # stationary points: 3 a3 u^2 + 2 a2 u + a1 = 0
    A, B, C = 3 * a3, 2 * a2, a1
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = B * B - 4 * A * C
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        q = -0.5 * (B + np.copysign(sq, B))
        r1 = np.where(A != 0, q / A, np.where(B != 0, -C / B, np.nan))
        r2 = np.where(q != 0, C / q, np.nan)
    for r in (r1, r2):
        cand_u.append(np.where((r > 0) & (r < 1), r, 1.0))  # no stationary point inside: u = 1 again
    U = np.vstack(cand_u)
    P = ((a3 * U + a2) * U + a1) * U + y0
    i_lo, i_hi = np.argmin(P, axis=0), np.argmax(P, axis=0)
    cols = np.arange(P.shape[1])
    return P[i_lo, cols], U[i_lo, cols], P[i_hi, cols], U[i_hi, cols]


@dataclass(frozen=True)
class DenseForceCheck:
    """The liftoff force between the nodes of a stance grid (see :func:`dense_force_check`).

    Attributes
    ----------
    lo, lo_at : ndarray
        Per interval the interpolant's minimum (body weights) and where it is (fraction of the interval).
    error_bound : float
        Largest bound on the interpolation error plus ``value_error`` (body weights).
    suspects : ndarray of int
        Intervals before the last whose minimum is not positive beyond the error bound,
        in order: where liftoff could come before the imposed one.
    min_interior : float
        Smallest interpolated force over all intervals but the last (body weights).
    peak : float
        Largest interpolated force (body weights).
    """

    lo: np.ndarray
    lo_at: np.ndarray
    error_bound: float
    suspects: np.ndarray
    min_interior: float
    peak: float


#: A liftoff force this close to zero at touchdown (body weights) is zero there, if it rises: without torque and
#: damping (the passive SLIP) the leg lands unloaded, F(0) = 0 exactly, and the integration leaves round-off.
TOUCHDOWN_FORCE_ROUNDOFF = 1e-9
#: A liftoff this little below the touchdown height of the swing leg (m) is at it: the passive SLIP's stance is
#: symmetric, so it lifts off at exactly the touchdown height, up to round-off, rising.
CLEARANCE_ROUNDOFF = 1e-9
#: A stride whose net torque work and damper dissipation are each within this fraction of m g l0 conserves the
#: system energy (the passive SLIP: the torque solves to zero within the solver's tolerance): its return map at
#: fixed energy has a slope (:func:`~hipslip_casadi.gait.return_map.energy_map_slope`).
CONSERVED_ENERGY_TOLERANCE = 1e-8


def conserves_energy(out: Mapping[str, Any], params: Parameters) -> bool:
    """Whether a stride conserves the system energy: net torque work and damper dissipation within
    :data:`CONSERVED_ENERGY_TOLERANCE` of m g l0.

    Parameters
    ----------
    out : mapping
        The stride quantities (``net_work``, ``damper_dissipation``, J).
    params : Parameters
        The gait's parameters (m, g, l0).
    """
    scale = CONSERVED_ENERGY_TOLERANCE * params.mass * params.gravity * params.leg_length
    return bool(abs(float(out["net_work"])) <= scale and abs(float(out["damper_dissipation"])) <= scale)


def rises_from_zero(f0: float, d0: float) -> bool:
    """Whether a liftoff force starts at zero (within :data:`TOUCHDOWN_FORCE_ROUNDOFF`) and rises at touchdown.

    Parameters
    ----------
    f0, d0 : float
        The force (body weights) and its rate at touchdown (only its sign is read: along the scaled stance
        time or per second alike).
    """
    return bool(f0 >= -TOUCHDOWN_FORCE_ROUNDOFF and d0 > 0)


def clear_of_ground(clearance: float) -> bool:
    """Whether the swing foot at the landing angle is not below the ground at liftoff (within round-off).

    Parameters
    ----------
    clearance : float
        Height of the liftoff state above the swing leg's touchdown height (m; the stride's ``clearance``).
    """
    return bool(clearance >= -CLEARANCE_ROUNDOFF)


def dense_force_check(f: np.ndarray, d: np.ndarray, value_error: float = 0.0) -> DenseForceCheck:
    """Where the liftoff force may reach zero between the nodes of a uniform stance grid.

    Parameters
    ----------
    f, d : ndarray, shape (n + 1,)
        Force (body weights) and its rate along the scaled stance time s in
        [0, 1] at ``n + 1`` uniform nodes, touchdown first, the imposed liftoff last.
    value_error : float
        Bound on the error of the node values themselves (body weights), for a
        fixed-step integration; 0 for an error-controlled one.

    Notes
    -----
    The bound on the Hermite interpolation error of an interval is
    ``h^4 / 384 max|f''''|``, with ``f''''`` from the third differences of the
    node rates (times a safety factor 4), plus round-off.
    """
    n = f.size - 1
    h = 1.0 / n
    # touchdown is not a liftoff: a force rising from zero at touchdown (no torque, bilinear damping)
    # is judged on the first interval away from u = 0
    lo, lo_at, hi, _ = hermite_extrema(f, d, h, open_start=rises_from_zero(f[0], d[0]))
    d3 = np.abs(np.diff(d, 3)) / h**3 if n >= 3 else np.zeros(1)
    d3 = np.r_[d3, np.full(3, d3[-1])][:n]
    err = 4.0 * h**4 / 384.0 * d3 + 64 * np.finfo(float).eps * np.maximum(1.0, np.abs(f[:-1])) + value_error
    suspects = np.flatnonzero(lo[:-1] - err[:-1] <= 0.0)
    return DenseForceCheck(lo=lo, lo_at=lo_at, error_bound=float(err.max()), suspects=suspects,
                           min_interior=float(lo[:-1].min()) if n > 1 else float("nan"), peak=float(hi.max()))


class _Check:
    """The check's CasADi functions for one set of gait equations (their model's damping law included) and grid (built once)."""

    def __init__(self, equations: GaitEquations, intervals: int):
        self.equations = equations
        self.intervals = intervals
        grid = list(np.linspace(0.0, 1.0, intervals + 1)[1:])
        # the check integrates the quadratures it uses: positive work and a speed measure's integral
        self.rows = (0,) + tuple(range(3, equations.quadrature_count))
        self.grid = stance_integrator(equations, CHECK_INTEGRATOR, grid, quadratures=self.rows,
                                      name="model_check_grid")
        self.single = stance_integrator(equations, CHECK_INTEGRATOR, quadratures=self.rows,
                                        name="model_check_point")
        self.point = equations.point_function()
        self.completion = equations.completion_function()
        # one call from the candidate to the check's node data: touchdown, the dense integration and, at every
        # node, the liftoff force, the vertical force and their rates (the four point quantities it uses)
        z, tau = ca.SX.sym("z", 4), ca.SX.sym("tau")
        ps = equations.model.symbolic_vector(ca.SX)
        q = dict(zip(self.point.name_out(), self.point(z, tau, ps)))
        # the work integrands (W) and their rates d/dt: the hip power P (the net work's; the positive work's is
        # max(P, 0)) and the damper's power (:meth:`GaitEquations.work_integrands`)
        powers = equations.work_integrands(z, tau, ps)
        self.power = ca.Function("check_power", [z, tau, ps], [powers[0], powers[1]])
        used = ca.Function("check_point", [z, tau, ps], [ca.vertcat(q["liftoff_force"], q["liftoff_force_rate"],
                                                                   q["F_y"], q["F_y_rate"], powers)])
        w = ca.MX.sym("w", 4)
        p = equations.model.symbolic_vector(ca.MX)
        z0 = equations.touchdown(w, p)
        sol = self.grid(x0=z0, p=ca.vertcat(w[0], w[3], p))
        Z = ca.horzcat(z0, sol["xf"])
        F = used.map(intervals + 1)(Z, w[0], ca.repmat(p, 1, intervals + 1))
        rhs = self.point(Z[:, -1], w[0], p)[2]  # dz/dt at the imposed liftoff
        self.nodes = BufferedFunction(ca.Function("model_check_nodes", [w, p], [Z, sol["qf"], F, rhs]))

    def quadratures(self, integrated):
        """All quadrature rows from the integrated ones (the rows the check does not use are NaN)."""
        q = np.full(self.equations.quadrature_count, np.nan)
        q[list(self.rows)] = np.asarray(integrated, float).ravel()
        return q

    def state_at(self, z0, tau, T, p):
        """(z, quadratures) after a stance of duration ``T`` (one integration)."""
        with captured_stderr():
            sol = self.single(x0=z0, p=np.r_[tau, T, p])
        return np.array(sol["xf"], float).ravel(), self.quadratures(sol["qf"])

    def force_at(self, z, tau, p):
        """(liftoff force N, its rate N/s, dz/dt) at a stance state."""
        out = self.point(z, tau, p)
        return float(out[0]), float(out[1]), np.array(out[2], float).ravel()

    def power_at(self, z, tau, p):
        """(hip power W, its rate W/s) at a stance state."""
        out = self.power(z, tau, p)
        return float(out[0]), float(out[1])


@functools.lru_cache(maxsize=None)
def _check_functions(equations: GaitEquations, intervals: int) -> _Check:
    return _Check(equations, intervals)


def works_agree(solved: float, verified: float, energy_scale: float) -> bool:
    """Whether a solver's work quadrature agrees with the verification's within :data:`WORK_TOLERANCE`.

    Parameters
    ----------
    solved, verified : float
        The two values (J).
    energy_scale : float
        The model's energy scale m g l0 (J): the tolerance is relative to the largest of the three (a net work
        near zero is compared on that scale).
    """
    return abs(solved - verified) <= WORK_TOLERANCE * max(abs(solved), abs(verified), energy_scale)


def node_quadrature(values: np.ndarray, rates: np.ndarray, duration: float) -> float:
    """The integral over a uniform grid of a smooth integrand from its node values and rates (J for powers).

    The corrected trapezoidal rule (the integral of the cubic Hermite interpolant): the trapezoids plus
    ``h^2/12 (f'(0) - f'(T))``; its error is ``h^4/720 |f^(3)(T) - f^(3)(0)|`` to leading order, far below
    the integration error of the nodes on the check's 400 intervals.

    Parameters
    ----------
    values, rates : ndarray, shape (n + 1,)
        The integrand and its rate d/dt (per s) at ``n + 1`` uniform nodes from 0 to ``duration``.
    duration : float
        The length of the grid (s).
    """
    h = duration / (values.size - 1)
    return float(h * (values.sum() - 0.5 * (values[0] + values[-1])) + h * h / 12.0 * (rates[0] - rates[-1]))


def _power_crossings(fn, Z, P, dP, tau, Ts, p, s_end):
    """The sign changes of the hip power P in (0, s_end) of the scaled stance time: [(s, z, sign before)].

    ``P`` and ``dP`` (its rate along s) are given at the nodes of the dense grid. Candidates are the
    intervals whose nodes differ in sign, or whose cubic Hermite interpolant takes the other sign between
    nodes of one sign (then the exact power at the interpolant's extremum decides, and two crossings are
    bracketed); each is located by safeguarded Newton iterations on the exact power, integrated from the
    interval's first node.
    """
    n = P.size - 1
    h = 1.0 / n
    # the cubic Hermite interpolant of an interval is within 4/27 (|d0| + |d1|) h of its nodes' range (the
    # derivative basis functions are at most 4/27): where that certifies one sign throughout, nothing to split
    slack = (4.0 / 27.0 * h) * (np.abs(dP[:-1]) + np.abs(dP[1:]))
    if (np.minimum(P[:-1], P[1:]) - slack).min() > 0 or (np.maximum(P[:-1], P[1:]) + slack).max() < 0:
        return []
    pos = P > 0
    lo, lo_at, hi, hi_at = hermite_extrema(P, dP, h)
    brackets = []  # (node, a, b, sign of P at a)
    for i in np.flatnonzero((pos[:-1] != pos[1:]) | (pos[:-1] & (lo < 0)) | (~pos[:-1] & (hi > 0))):
        a, b = i * h, (i + 1) * h
        if a >= s_end:
            break
        sign = 1.0 if pos[i] else -1.0
        if pos[i] != pos[i + 1]:
            brackets.append((i, a, b, sign))
            continue
        u = float(lo_at[i] if pos[i] else hi_at[i])
        z_m, _ = fn.state_at(Z[:, i], tau, u * h * Ts, p)
        if (fn.power_at(z_m, tau, p)[0] > 0) != pos[i]:  # a dip to the other sign: two crossings
            brackets += [(i, a, (i + u) * h, sign), (i, (i + u) * h, b, -sign)]
    crossings = []
    for i, a, b, sign in brackets:
        def phi(s, z_i=Z[:, i], s_i=i * h, sign=sign):
            z, _ = fn.state_at(z_i, tau, (s - s_i) * Ts, p)
            value, rate = fn.power_at(z, tau, p)
            return sign * value, sign * Ts * rate, z

        s, z = safeguarded_newton(phi, 0.5 * (a + b), a, b, xtol=1e-13)
        if s < s_end:
            crossings.append((s, z, sign))
    return crossings


def _split_positive_work(fn, z0, tau, Ts, p, crossings, s_end):
    """The positive work to ``s_end`` integrated piecewise between the sign changes of the hip power (J).

    On each piece ``max(P, 0)`` is smooth (P itself, or 0: not integrated), so the error-controlled
    quadrature of each piece holds the check's tolerance.
    """
    starts = [(0.0, z0, crossings[0][2] > 0)] + [(s, z, sign < 0) for s, z, sign in crossings]
    ends = [s for s, _, _ in crossings] + [s_end]
    work = 0.0
    for (a, z_a, positive), b in zip(starts, ends):
        if positive and b > a:
            work += float(fn.state_at(z_a, tau, (b - a) * Ts, p)[1][0])
    return work


def _check_works(stride, Q_end, F, Ts, energy_scale, split, best_residual):
    """Raise ResidualToleranceError unless the solver's work quadratures at ``T_s`` agree with the check's.

    The net work and the damper dissipation (smooth integrands) against the corrected trapezoidal rule on the
    check's nodes (:func:`node_quadrature`); the positive work against the check's error-controlled
    integration, unless ``split`` (the hip power changes sign: the solver's integration of max(P, 0) crossed a
    kink, and the check's split value replaces it). ``best_residual`` is the error's (the model residual, m/s).
    """
    verified = {"net_work": node_quadrature(F[4], F[5], Ts),
                "damper_dissipation": node_quadrature(F[6], F[7], Ts)}
    if not split:
        verified["positive_work"] = float(Q_end)
    for name, value in verified.items():
        solved = float(stride[name])
        if not works_agree(solved, value, energy_scale):
            raise ResidualToleranceError(
                f"the solver's {name.replace('_', ' ')} {solved:.10g} J disagrees with the check's {value:.10g} J "
                f"(WORK_TOLERANCE {WORK_TOLERANCE:g} of max(|W|, m g l0)): its stance integration is not accurate "
                "enough here", best_residual=best_residual)


def check_model_rules(params: Parameters, speed: float, unknowns: Any, *,
                      equations: Optional[GaitEquations] = None, verify_points: int = 400,
                      model_tolerance: float = MODEL_TOLERANCE,
                      liftoff_tolerance: float = LIFTOFF_TOLERANCE,
                      stride: Optional[Mapping[str, Any]] = None) -> ModelCheck:
    """Re-simulate a candidate stride with liftoff at the first zero of the liftoff force; accept it or raise.

    Parameters
    ----------
    params : Parameters
    speed : float
        Target speed (m/s).
    unknowns : array_like of 4 floats
        The candidate (tau, vx, vy, T_s) in N m, m/s, m/s, s.
    equations : GaitEquations, optional
        The model and gait equations (default the paper's).
    verify_points : int
        Intervals of the dense check over the stance, in [10, 100000].
    model_tolerance : float
        Bound on the re-evaluated periodicity and speed residuals (m/s), in (0, 1).
    liftoff_tolerance : float
        Bound on |located liftoff - T_s| (s), in (0, 1).
    stride : mapping, optional
        The solving backend's ``positive_work``, ``net_work`` and ``damper_dissipation`` at ``T_s`` (J):
        compared with the check's where their integrands are smooth (:func:`works_agree`); None: not compared.

    Returns
    -------
    ModelCheck
        Its ``positive_work`` is integrated with error control to the located liftoff, piecewise between the
        sign changes of the hip power where it has any (the kinks of max(P, 0), located on the dense grid).

    Raises
    ------
    InvalidGaitError
        The force reaches zero before ``T_s`` (liftoff is not its first zero),
        is negative at touchdown, or does not cross zero at ``T_s``.
    ResidualToleranceError
        The re-simulated stride is not periodic, or not at the speed, within ``model_tolerance``; or a work
        quadrature of ``stride`` disagrees with the check's.
    ResidualNaNError
        The re-simulation failed or produced non-finite values.
    """
    equations = GaitEquations() if equations is None else equations
    check_real("model_tolerance", model_tolerance, low=0.0, high=1.0)
    check_real("liftoff_tolerance", liftoff_tolerance, "s", low=0.0, high=1.0)
    check_int("verify_points", verify_points, 10, 100000)
    st = _CheckedStance(params, equations, unknowns, verify_points)
    dense = dense_force_check(st.f, st.d)
    located, min_interior = _zero_before_imposed(st, dense)
    if located is not None:
        _raise_early_liftoff(st, located, speed)
    s_lo, z_lo, q_lo = _liftoff_beside_imposed(st)
    T_lo = s_lo * st.Ts
    r, rmax = _located_residual(st, z_lo, q_lo, T_lo, speed, model_tolerance, liftoff_tolerance)
    # the positive work: split at the sign changes of the hip power (the kinks of its integrand max(P, 0))
    fn, F, Ts = st.fn, st.F, st.Ts
    crossings = _power_crossings(fn, st.Z, F[4], Ts * F[5], st.tau, Ts, st.p, s_lo)
    work = _split_positive_work(fn, st.z0, st.tau, Ts, st.p, crossings, s_lo) if crossings else float(q_lo[0])
    if stride is not None:
        _check_works(stride, st.Q[0, -1], F, Ts, st.bw * params.leg_length, bool(crossings), rmax)
    split = (f", positive work split at {len(crossings)} sign change{'s' * (len(crossings) > 1)} of the hip power"
             if crossings else "")
    return ModelCheck(
        method=f"CVODES Adams 1e-12, {st.n}-interval dense Hermite check, Newton-located liftoff{split}",
        liftoff_time=float(T_lo),
        liftoff_shift=float(T_lo - Ts),
        model_residual=rmax,
        model_residual_vector=tuple(float(v) for v in r),
        min_interior_force=float(min_interior),
        positive_work=work,
        error_bound=dense.error_bound,
        peak_vertical_force=_peak_vertical_force(st, dense) * st.bw,
    )


class _CheckedStance:
    """The check's integration of a candidate's stance on its dense grid (:func:`check_model_rules`).

    ``Z``, ``Q``, ``F``: node states, quadratures and point quantities (liftoff force, vertical force, their
    rates, the work integrands and their rates); ``f``, ``d``: the liftoff force (body weights) and its rate
    along the scaled stance time s = t / T_s; ``Fy``, ``dFy``: the vertical force likewise.
    Raises ResidualNaNError if the integration fails or is not finite, InvalidGaitError if the liftoff force
    is negative at touchdown.
    """

    def __init__(self, params, equations, unknowns, verify_points):
        self.equations = equations
        self.w = w = np.asarray(unknowns, float).ravel()
        self.p = p = equations.model.vector(params)
        self.tau, self.Ts = float(w[0]), float(w[3])
        self.bw = bw = params.mass * params.gravity
        self.fn = fn = _check_functions(equations, verify_points)
        self.n = fn.intervals
        try:
            with captured_stderr():
                Z, Q, F, self.rhs_end = fn.nodes(w, p)
        except RuntimeError:
            raise ResidualNaNError("the event-located re-simulation of the stance failed") from None
        self.Z, self.F, self.z0 = Z, F, Z[:, 0]
        self.Q = Q.reshape(len(fn.rows), -1)
        # the liftoff force along the scaled stance time s: dF/ds = T_s dF/dt
        self.f, self.d = F[0] / bw, self.Ts * F[1] / bw
        self.Fy, self.dFy = F[2] / bw, self.Ts * F[3] / bw
        if not (np.all(np.isfinite(self.f)) and np.all(np.isfinite(self.d)) and np.all(np.isfinite(Z))):
            raise ResidualNaNError("the event-located re-simulation of the stance is not finite")
        if self.f[0] < 0 and not rises_from_zero(self.f[0], self.d[0]):
            raise InvalidGaitError(f"the liftoff force is negative at touchdown ({self.f[0] * bw:.4g} N): "
                                   "the foot would leave the ground at once")

    def force_after(self, s):
        """The liftoff force (body weights) after the scaled stance time ``s`` (one integration)."""
        z, _ = self.fn.state_at(self.z0, self.tau, s * self.Ts, self.p)
        return self.fn.force_at(z, self.tau, self.p)[0] / self.bw


def _zero_before_imposed(st, dense):
    """The first zero of the liftoff force before ``T_s``, (s, z, quadratures) or None, and the smallest force
    inside stance (body weights): the dense check's suspect intervals are resolved on the exact force."""
    n, min_interior = st.n, dense.min_interior
    for i in dense.suspects:
        s_min = (i + dense.lo_at[i]) / n
        f_min = st.force_after(s_min)
        min_interior = min(min_interior, f_min)
        if f_min <= 0.0:
            return _bracketed_zero(st.fn, st.z0, st.tau, st.Ts, st.p, st.bw, i / n, s_min), min_interior
    if n > 1 and dense.lo_at[-1] < 1.0 and dense.lo[-1] < -dense.error_bound:
        # the last interval ends at the imposed liftoff (F = 0 there): a dip below zero inside it is an earlier zero
        s_min = (n - 1 + dense.lo_at[-1]) / n
        if st.force_after(s_min) < 0.0 and st.f[-2] > 0:
            return _bracketed_zero(st.fn, st.z0, st.tau, st.Ts, st.p, st.bw, (n - 1) / n, s_min), min_interior
    return None, min_interior


def _raise_early_liftoff(st, located, speed):
    """InvalidGaitError: the liftoff force reaches zero at ``located`` (s, z, quadratures), before ``T_s``."""
    s_lo, z_lo, q_lo = located
    T_lo = s_lo * st.Ts
    r = np.array(st.fn.completion(z_lo, q_lo, np.r_[st.w[:3], T_lo], st.p, speed)[0], float).ravel()[:3]
    rmax = float(np.abs(r).max()) if np.all(np.isfinite(r)) else float("nan")
    raise InvalidGaitError(
        f"under the model's rule liftoff is at t = {T_lo:.6g} s, the first zero of the {_force_name(st.equations)}, "
        f"before the imposed liftoff at {st.Ts:.6g} s; re-simulated from there the stride is {rmax:.3g} m/s from "
        "periodic",
        best_residual=rmax,
    )


def _liftoff_beside_imposed(st):
    """The zero of the liftoff force beside ``T_s`` (no earlier one): (s, z, quadratures), s the scaled stance
    time; from the force and its rate at ``T_s`` for a round-off shift, else by Newton's method on the exact
    force."""
    Ts, fN, dN = st.Ts, st.f[-1], st.d[-1]
    if not dN < 0:
        raise InvalidGaitError(
            f"the {_force_name(st.equations)} is not falling at the imposed liftoff (rate {dN * st.bw / Ts:.3g} "
            "N/s): liftoff is not a zero crossing"
        )
    delta = -fN / dN  # in units of the scaled stance time
    if abs(delta) * Ts > 1e-7:  # not a round-off shift: locate it with exact evaluations
        s_lo, z_lo, q_lo = _newton_zero(st.fn, st.z0, st.tau, Ts, st.p, st.bw, 1.0 + delta)
    else:
        s_lo = 1.0 + delta
        z_lo = st.Z[:, -1] + delta * Ts * st.rhs_end
        q_lo = st.fn.quadratures(st.Q[:, -1])
    return s_lo, z_lo, q_lo


def _located_residual(st, z_lo, q_lo, T_lo, speed, model_tolerance, liftoff_tolerance):
    """The gait equations re-evaluated at the located liftoff: (residual, its max-norm); raises unless the
    liftoff is within ``liftoff_tolerance`` of ``T_s``, the model's touchdown condition holds and the stride is
    periodic and on speed within ``model_tolerance``."""
    Ts, equations = st.Ts, st.equations
    comp = st.fn.completion(z_lo, q_lo, np.r_[st.w[:3], T_lo], st.p, speed)
    r = np.array(comp[0], float).ravel()[:3]
    event = float(comp[3])
    if not (np.all(np.isfinite(r)) and math.isfinite(event)):
        raise ResidualNaNError("the re-simulated stride never returns to touchdown")
    rmax = float(np.abs(r).max())
    shift = T_lo - Ts
    if abs(shift) > liftoff_tolerance:
        raise InvalidGaitError(
            f"under the model's rule liftoff is at t = {T_lo:.9g} s, {shift:.3g} s from the imposed {Ts:.9g} s "
            f"(liftoff_tolerance {liftoff_tolerance:g} s)",
            best_residual=rmax,
        )
    if abs(event) > 1e-9:
        raise ResidualToleranceError(f"the model's touchdown condition holds only to {event:.3g} m at the "
                                     "re-simulated touchdown", best_residual=rmax)
    if rmax > model_tolerance:
        worst = equations.residual_names[int(np.argmax(np.abs(r)))]
        raise ResidualToleranceError(
            f"re-simulated with liftoff at the first zero of the {_force_name(equations)}, the stride is {rmax:.3g} "
            f"from the candidate (model_tolerance {model_tolerance:g}; worst: {worst}): the solver's discretisation "
            "is not accurate enough here",
            best_residual=rmax,
        )
    return r, rmax


def _peak_vertical_force(st, dense):
    """The largest vertical force (body weights); for the paper's rule it is the liftoff force, whose
    interpolant is the dense check's."""
    f, d = st.f, st.d
    vertical = st.equations.liftoff_rule == VERTICAL_FORCE and not rises_from_zero(f[0], d[0])
    return dense.peak if vertical else float(hermite_extrema(st.Fy, st.dFy, 1.0 / st.n)[2].max())


def _force_name(equations: GaitEquations) -> str:
    return "vertical force (eq 11)" if equations.liftoff_rule == VERTICAL_FORCE else \
        f"liftoff force ({equations.liftoff_rule.name})"


def safeguarded_newton(phi: Callable[[float], Tuple[float, float, Any]], x: float, lo: Optional[float] = None,
                       hi: Optional[float] = None, *, xtol: float, ftol: float = 0.0,
                       max_iter: int = 30, close_bracket: bool = False) -> Tuple[float, Any]:
    """Newton's method on ``phi(x) -> (value, derivative, data)``, kept inside a bracket by bisection.

    With a bracket ``[lo, hi]`` of a falling zero (positive at ``lo``), a positive
    value moves ``lo`` up and any other ``hi`` down, and a step leaving the bracket
    is replaced by its midpoint. Stops when the step is at most ``xtol`` or
    ``|value| <= ftol``. Returns ``(x, data)`` of the last evaluation (also when ``max_iter`` ends it:
    the point and its data always belong together; the caller checks the point).

    With ``close_bracket`` (a bracket needed) it stops instead when the bracket is at most ``xtol``
    wide, a converged step is taken ``xtol / 2`` past the zero so the bracket closes, and it returns
    the last evaluation on the ``hi`` side (value <= 0; ``hi`` itself if none was), so a located zero
    of a force less a threshold is at or below the threshold.

    Parameters
    ----------
    phi : callable
        ``phi(x) -> (value, derivative, data)``.
    x : float
        The starting point.
    lo, hi : float, optional
        The bracket (value positive at ``lo``); None: that end is unknown until a value of its sign is met
        (neither: plain Newton steps).
    xtol : float
        Stop when a step (or, with ``close_bracket``, the bracket) is at most this.
    ftol : float
        Stop when ``|value|`` is at most this; default 0 (steps only). Not used with ``close_bracket``.
    max_iter : int
        Most evaluations of ``phi``; default 30. Reaching it returns the last point evaluated.
    close_bracket : bool
        Refine the bracket to ``xtol`` and return its ``hi`` side (see above); default False.
    """
    if close_bracket:
        if lo is None or hi is None:
            raise ValueError("close_bracket needs a bracket [lo, hi]")
        return _close_bracket(phi, x, lo, hi, xtol, max_iter)
    data = None
    x_done = x
    for _ in range(max_iter):
        v, d, data = phi(x)
        x_done = x
        if lo is not None:
            if v > 0:
                lo = x
            else:
                hi = x
        x_new = x + (-v / d if d != 0 else math.inf)
        if lo is not None and hi is not None and not (lo < x_new < hi):
            x_new = 0.5 * (lo + hi)
        if abs(x_new - x) <= xtol or abs(v) <= ftol:
            return x, data
        x = x_new
    return x_done, data


def _close_bracket(phi: Callable[[float], Tuple[float, float, Any]], x: float, lo: float, hi: float, xtol: float,
                   max_iter: int) -> Tuple[float, Any]:
    """:func:`safeguarded_newton` with ``close_bracket``."""
    best = None
    for _ in range(max_iter):
        v, d, data = phi(x)
        low_side = v > 0
        if low_side:
            lo = x
        else:
            hi, best = x, (x, data)
        if hi - lo <= xtol:
            break
        step = v / d if d != 0 and math.isfinite(d) else math.inf
        if abs(step) <= 0.5 * xtol:  # converged: step just past the zero to close the bracket
            step -= 0.5 * xtol if low_side else -0.5 * xtol
        x_new = x - step
        x = x_new if lo < x_new < hi else 0.5 * (lo + hi)
    if best is None:  # every trial fell on the lo side: the zero is at hi
        best = (hi, phi(hi)[2])
    return best


def _newton_zero(fn, z0, tau, Ts, p, bw, s, lo=None, hi=None):
    """Zero of the exact liftoff force along the scaled stance time from ``s``: (s, z, quadratures)."""
    def phi(s):
        z, q = fn.state_at(z0, tau, s * Ts, p)
        F, dF, _ = fn.force_at(z, tau, p)
        return F / bw, Ts * dF / bw, (z, q)

    s, (z, q) = safeguarded_newton(phi, s, lo, hi, xtol=1e-14 / Ts)
    return s, z, q


def _bracketed_zero(fn, z0, tau, Ts, p, bw, s_lo, s_hi):
    """The first zero of the force in [s_lo, s_hi] where F(s_lo) > 0 >= F(s_hi): (s, z, quadratures)."""
    return _newton_zero(fn, z0, tau, Ts, p, bw, 0.5 * (s_lo + s_hi), lo=s_lo, hi=s_hi)


def check_unknowns(unknowns: Any, expected: Sequence[Tuple[str, str]] = UNKNOWNS) -> np.ndarray:
    """The unknowns of a gait as a float array of the equations' length, or ParameterError naming them.

    Parameters
    ----------
    unknowns : array_like
        As many numbers as ``expected`` names; by default four: hip torque (N m), touchdown velocity vx, vy
        (m/s) and stance time (s).
    expected : sequence of tuple
        The equations' unknowns, (name, unit) pairs (:attr:`GaitEquations.unknowns`); default :data:`UNKNOWNS`.
    """
    names = ", ".join(name for name, _ in expected)
    try:
        w = np.asarray(unknowns, float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"unknowns must be {len(expected)} real numbers ({names}), got {unknowns!r}") from None
    if w.shape != (len(expected),):
        raise ParameterError(f"unknowns must have {len(expected)} entries ({names}), got {w.size}")
    return w


def own_residual_check(residual: Any, tolerance: float, names: Sequence[str]) -> float:
    """Raise unless the gait equations, re-evaluated by the solver's own discretisation, hold within ``tolerance``.

    Returns the max-norm. NaN, above tolerance and the worst equation (named from ``names``) are reported distinctly.

    Parameters
    ----------
    residual : array_like of 4 floats
        The gait equations at the candidate (m/s and body weights; :attr:`GaitEquations.residual_names`).
    tolerance : float
        The acceptance threshold on the max-norm (the options' ``residual_tolerance``).
    names : sequence of str
        The equations' names, in the order of ``residual``.
    """
    r = np.asarray(residual, float).ravel()
    if not np.isfinite(r).all():
        raise ResidualNaNError("the gait residual is NaN or infinite (the flight never reaches touchdown height?)")
    rmax = max(map(abs, r.tolist()))
    if rmax > tolerance:
        worst = names[int(np.argmax(np.abs(r)))]
        raise ResidualToleranceError(
            f"residual {rmax:.3g} exceeds residual_tolerance {tolerance:g} "
            f"(worst equation: {worst}); tighten the rootfinder tolerance or the integrator tolerances",
            best_residual=rmax,
        )
    return rmax


def check_running(out: dict, r: Any) -> None:
    """Raise InvalidGaitError if a solution of the gait equations has no real flight phase.

    ``out`` holds the stride quantities (``flight_time``, ``clearance``); used on
    every continuation step, so a family is never followed onto non-physical solutions.

    Parameters
    ----------
    out : dict
        The stride quantities at the solution (``flight_time`` s, ``clearance`` m).
    r : array_like or None
        Its residual, reported as the error's best residual (NaN when None).
    """
    best = float(np.abs(np.asarray(r, float)).max()) if r is not None else float("nan")
    if not out["flight_time"] > 0:
        raise InvalidGaitError(
            f"the running gait ends here: flight time {out['flight_time']:.3g} s is not positive", best_residual=best)
    if not clear_of_ground(out["clearance"]):
        raise InvalidGaitError("the running gait ends here: liftoff below touchdown height", best_residual=best)


@runtime_checkable
class LaneBackend(Protocol):
    """A backend that also evaluates and checks many candidates at once: what the verification in array form
    (:func:`verify_lanes`) uses where a :class:`~hipslip_casadi.gait.GaitBackend` has it (any other backend is
    verified lane by lane by its ``evaluate`` and ``model_check``). Each lane's
    values must be those of the one-lane methods at that lane."""

    def evaluate_lanes(self, W: np.ndarray, P: np.ndarray, S: np.ndarray) -> List[Dict[str, Any]]:
        """:meth:`hipslip_casadi.gait.GaitBackend.evaluate` with the Jacobian of ``n`` lanes: a dict a lane.

        Parameters
        ----------
        W : ndarray
            (n, 4): the lanes' unknowns.
        P : ndarray
            (n, model size): their parameter vectors (SI units).
        S : ndarray
            (n,): their target speeds (m/s).
        """
        ...

    def solve_lanes(self, W0: np.ndarray, P: np.ndarray, S: np.ndarray, check: bool = True,
                    tolerance: Optional[float] = None) -> List[Any]:
        """:meth:`hipslip_casadi.gait.GaitBackend.solve` from ``n`` starts (what
        :func:`~hipslip_casadi.gait.lockstep.drive_lanes` batches): a lane's ``(w, residual, status, iterations)``,
        or the GaitNotFoundError its solve raises alone.

        Parameters
        ----------
        W0, P, S : ndarray
            The lanes' starts (n, 4), parameter vectors (n, model size) and speeds (n,).
        check, tolerance
            As in :meth:`hipslip_casadi.gait.GaitBackend.solve`, for every lane.
        """
        ...

    def residual_lanes(self, W: np.ndarray, P: np.ndarray, S: np.ndarray) -> np.ndarray:
        """The residuals (n, 4) of :meth:`hipslip_casadi.gait.GaitBackend.evaluate` with ``residual_only`` at ``n``
        lanes.

        Parameters
        ----------
        W, P, S : ndarray
            The lanes' unknowns (n, 4), parameter vectors (n, model size) and speeds (n,).
        """
        ...

    def model_check_lanes(self, params_list: Sequence[Parameters], speeds: np.ndarray, W: np.ndarray,
                          outs: Sequence[Dict[str, Any]], P: np.ndarray) -> List[Any]:
        """:meth:`hipslip_casadi.gait.GaitBackend.model_check` of ``n`` lanes: a lane's ModelCheck, or the GaitNotFoundError that
        rejects it.

        Parameters
        ----------
        params_list, speeds, W, outs, P
            Each lane's parameters, target speed (m/s), candidate (n, 4), :meth:`evaluate_lanes` quantities and
            parameter vector (n, model size).
        """
        ...


def verify(backend: "GaitBackend", params: Parameters, speed: float, w: np.ndarray, *, status: str = "unverified",
           iterations: Optional[int] = None, steps: int = 0, t_start: Optional[float] = None) -> GaitResult:
    """Verify a candidate gait solved by ``backend`` and build its :class:`GaitResult` (every backend's gaits).

    ``backend`` provides ``equations``, ``options`` (``residual_tolerance``), ``name``,
    ``evaluate(w, p, speed, jacobian=True)`` and ``model_check(params, speed, w, out)``.

    Parameters
    ----------
    backend : GaitBackend
        The backend that solved (above).
    params : Parameters
        The gait's parameters.
    speed : float
        The target speed (m/s).
    w : array_like of 4 floats
        The candidate (tau N m, vx m/s, vy m/s, T_s s); non-finite values or T_s <= 0 are refused.
    status : str
        The solver's status, recorded in the result (never trusted); default ``"unverified"``.
    iterations : int, optional
        The solver's iteration count, recorded (None: not reported).
    steps : int
        Rootfinder solves of the continuation that led here, recorded as ``continuation_steps``.
    t_start : float, optional
        :func:`time.perf_counter` at the start of the solve, for ``solve_time``; None: now.

    Raises
    ------
    ResidualNaNError, ResidualToleranceError, InvalidGaitError
    """
    if not isinstance(backend.equations, GaitEquations):  # a model with its own phases verifies them itself
        return backend.equations.verify(backend, params, speed, w, status=status, iterations=iterations,
                                        steps=steps, t_start=t_start)
    t_start = time.perf_counter() if t_start is None else t_start
    result = verify_lanes(backend, [params], [speed], np.asarray(w, float).reshape(1, -1), statuses=[status],
                          iterations=[iterations], steps=[steps], t_starts=[t_start])[0]
    if isinstance(result, GaitNotFoundError):
        raise result
    return result


def verify_lanes(backend: "GaitBackend", params_list: Sequence[Parameters], speeds: Sequence[float], W: Any, *,
                 statuses: Optional[Sequence[str]] = None, iterations: Optional[Sequence[Optional[int]]] = None,
                 steps: Optional[Sequence[int]] = None, t_starts: Optional[Sequence[float]] = None,
                 vectors: Optional[np.ndarray] = None, evaluations: Optional[Sequence[Dict[str, Any]]] = None
                 ) -> List[Union[GaitResult, GaitNotFoundError]]:
    """Verify ``n`` candidate gaits solved by ``backend`` at once: each lane's :class:`GaitResult`, or why it has none.

    The verification of :func:`verify` (which is this function on one lane), in array form: the stride
    quantities of every lane by one call of the backend's ``evaluate_lanes`` and the check under the model's
    own rules by one of its ``model_check_lanes`` where it has them (a
    :class:`LaneBackend`; else ``evaluate`` and ``model_check`` lane by lane), the Floquet multipliers of every lane by one LAPACK call
    (:func:`~.return_map.return_map_multipliers_lanes`). Lane by lane, in this order and with the messages of
    :func:`verify`: finite unknowns and a positive stance time, the gait equations within
    ``residual_tolerance`` (:func:`own_residual_check`), the model check, a flight phase, finite multipliers.
    A lane's result is the one :func:`verify` gives it alone, bit for bit (``tests/test_batched_backend.py``).

    Parameters
    ----------
    backend : GaitBackend
        The backend that solved (as in :func:`verify`); its equations are stance-flight gait equations.
    params_list : sequence of Parameters
        Each lane's parameters.
    speeds : sequence of float
        Each lane's target speed (m/s; the energy, J, for equations with the energy given).
    W : array_like
        (n, 4): the candidates (tau N m, vx m/s, vy m/s, T_s s).
    statuses, iterations, steps : sequence, optional
        Each lane's solver status, iteration count and continuation steps, recorded as by :func:`verify`
        (defaults ``"unverified"``, None, 0).
    t_starts : sequence of float, optional
        Each lane's :func:`time.perf_counter` at the start of its solve; a lane's ``solve_time`` is its time
        before this call and its share of this call. Default: now.
    vectors : ndarray, optional
        (n, model size): the lanes' parameter vectors, where the caller has them (else from ``params_list``).
    evaluations : sequence of dict, optional
        Each lane's stride quantities with the Jacobian at its candidate, where the caller has them from the
        backend (its ``evaluate`` or ``evaluate_lanes``; the solve's own check that a solution is a running
        gait evaluates them); else evaluated here.

    Returns
    -------
    list
        A GaitResult or a GaitNotFoundError (ResidualNaNError, ResidualToleranceError, InvalidGaitError) a lane.
    """
    t0 = time.perf_counter()
    n = len(params_list)
    W = np.asarray(W, float).reshape(n, -1)
    statuses = ["unverified"] * n if statuses is None else list(statuses)
    iterations = [None] * n if iterations is None else list(iterations)
    steps = [0] * n if steps is None else list(steps)
    t_starts = [t0] * n if t_starts is None else list(t_starts)
    results: List[Any] = [None] * n
    for i, w in enumerate(W):
        if not np.isfinite(w).all():
            results[i] = ResidualNaNError("the candidate gait has non-finite unknowns")
        elif w[3] <= 0:
            results[i] = InvalidGaitError(f"stance time must be positive, got {w[3]:.3g} s")
    equations = backend.equations
    live = [i for i in range(n) if results[i] is None]
    if not live:
        return results
    P = (np.array([equations.model.vector(params_list[i]) for i in live]) if vectors is None
         else np.asarray(vectors, float)[live])
    S = np.array([speeds[i] for i in live], float)
    lanes = backend if len(live) > 1 and isinstance(backend, LaneBackend) else None
    if evaluations is not None:
        outs = [evaluations[i] for i in live]
    elif lanes is not None:
        outs = lanes.evaluate_lanes(W[live], P, S)
    else:
        outs = [backend.evaluate(W[i], p, s, jacobian=True) for i, p, s in zip(live, P, S.tolist())]
    rmax: Dict[int, float] = {}
    for i, out in zip(live, outs):
        try:
            rmax[i] = own_residual_check(out["residual"], backend.options.residual_tolerance,
                                         equations.residual_names)
        except GaitNotFoundError as err:
            results[i] = err
    checked = [(k, i, out) for k, (i, out) in enumerate(zip(live, outs)) if results[i] is None]
    if lanes is not None and len(checked) > 1:
        ks = [k for k, _, _ in checked]
        checks = lanes.model_check_lanes([params_list[i] for _, i, _ in checked], S[ks],
                                         W[[i for _, i, _ in checked]], [out for _, _, out in checked], P[ks])
    else:
        checks = [_model_check(backend, params_list[i], speeds[i], W[i], out) for _, i, out in checked]
    kept = []
    for (_, i, out), check in zip(checked, checks):
        if isinstance(check, GaitNotFoundError):
            results[i] = check
            continue
        try:
            _check_flight(out, rmax[i])
        except GaitNotFoundError as err:
            results[i] = err
            continue
        kept.append((i, out, check))
    # the regulated map does not exist where the torque does not move the speed measure (e.g. a measure of the
    # touchdown velocity alone): its multipliers are then NaN, and the gait is not called regulated-stable
    multipliers = (return_map_multipliers_lanes(np.array([out["jacobian"] for _, out, _ in kept])) if len(kept) > 1
                   else [return_map_multipliers(out["jacobian"]) for _, out, _ in kept])
    share = (time.perf_counter() - t0) / n
    for (i, out, check), (mult, mult_reg) in zip(kept, multipliers):
        if math.isnan(mult[0][0]):
            results[i] = ResidualNaNError("the Floquet multipliers are not finite (singular liftoff condition)",
                                          best_residual=rmax[i])
            continue
        # the solver's positive work where it is within WORK_TOLERANCE of the check's, relative to the work
        # itself (the model check compared it, and the net work and the damper dissipation, where their
        # integrands are smooth); else the check's, integrated piecewise between the sign changes of the hip
        # power, where the solver's integration crossed a kink of max(P, 0)
        work = float(out["positive_work"])
        if not works_agree(work, check.positive_work, 0.0):
            work = float(check.positive_work)
        slope = (energy_map_slope(out["jacobian"])
                 if equations.given == "energy" and conserves_energy(out, params_list[i]) else None)
        results[i] = _gait_result(backend, params_list[i], speeds[i], W[i], out, check, work, (mult, mult_reg),
                                  rmax[i], statuses[i], iterations[i], steps[i], t0 - t_starts[i] + share, slope)
    return results


def _model_check(backend: "GaitBackend", params: Parameters, speed: float, w: np.ndarray,
                 out: Dict[str, Any]) -> Union[ModelCheck, GaitNotFoundError]:
    """``backend.model_check`` of one lane, or the GaitNotFoundError it raised."""
    try:
        return backend.model_check(params, speed, w, out)
    except GaitNotFoundError as err:
        return err


def _check_flight(out: Mapping[str, Any], rmax: float) -> None:
    """Raise InvalidGaitError unless the stride has a flight: positive flight time, the swing foot clear of
    the ground at liftoff, a descending next touchdown."""
    t_f = out["flight_time"]
    if not (t_f > 0):
        raise InvalidGaitError(f"flight time {t_f:.3g} s is not positive", best_residual=rmax)
    if not clear_of_ground(out["clearance"]):
        raise InvalidGaitError(
            f"liftoff height {out['liftoff_state'][1]:.4g} m is {-out['clearance']:.3g} m below the touchdown height "
            "of the swing leg: the swing foot at the landing angle would be below the ground",
            best_residual=rmax,
        )
    if not (out["next_velocity"][1] < 0):
        raise InvalidGaitError("the next touchdown is not descending", best_residual=rmax)


def _gait_result(backend: "GaitBackend", params: Parameters, speed: float, w: np.ndarray, out: Mapping[str, Any],
                 check: ModelCheck, W: float, multipliers: Tuple[Any, Any], rmax: float, status: str,
                 iterations: Optional[int], steps: int, solve_time: float, slope: Optional[float] = None) -> GaitResult:
    """The :class:`GaitResult` of a verified candidate (:func:`verify`), with positive work ``W`` (J)."""
    mult, mult_reg = multipliers
    vx, vy = float(w[1]), float(w[2])
    r = np.asarray(out["residual"], float)
    energy_given = backend.equations.given == "energy"
    return GaitResult(
        parameters=params,
        equations=backend.equations,
        speed=float(out["average_speed"]) if energy_given else float(speed),
        energy=float(speed) if energy_given else None,
        system_energy=float(out["system_energy"]),
        apex_map_slope=None if slope is None or not math.isfinite(slope) else float(slope),
        torque=float(w[0]),
        touchdown_velocity=(vx, vy),
        touchdown_speed=math.hypot(vx, vy),
        touchdown_angle=math.atan2(vy, vx),
        stance_time=float(w[3]),
        flight_time=float(out["flight_time"]),
        stride_time=float(out["stride_time"]),
        step_length=float(out["step_length"]),
        liftoff_state=tuple(np.asarray(out["liftoff_state"], float).tolist()),
        liftoff_leg_length=float(out["liftoff_leg_length"]),
        liftoff_leg_angle=float(out["liftoff_leg_angle"]),
        peak_vertical_force=float(check.peak_vertical_force),
        positive_work=float(W),
        positive_work_per_second=float(W / out["stride_time"]),
        positive_work_per_metre=float(W / out["step_length"]),
        net_work=float(out["net_work"]),
        damper_dissipation=float(out["damper_dissipation"]),
        spring_energy_at_liftoff=float(out["spring_energy"]),
        floquet_multipliers=mult,
        stable=bool(max_modulus(mult) < 1.0),
        regulated_multipliers=mult_reg,
        regulated_stable=bool(max_modulus(mult_reg) < 1.0),  # False for NaN
        residual=rmax,
        residual_vector=tuple(r.tolist()),
        solver=backend.solver_label,
        status=status,
        iterations=None if iterations is None else int(iterations),
        continuation_steps=int(steps),
        verification=check,
        solve_time=solve_time,
    )
