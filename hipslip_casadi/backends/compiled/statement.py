"""The compiled backend's problem statement: the stride by fixed-step Runge-Kutta, as CasADi functions.

The stance DAE of :meth:`~hipslip_casadi.gait.GaitEquations.stance_dae` (the
stance of the model, eqs 8-9 in the paper's, with the work quadratures) is
integrated over the scaled stance time ``s`` in [0, 1] by ``steps`` fixed steps
of Butcher's explicit 7-stage, 6th-order Runge-Kutta method, built in CasADi
SX. The forward sensitivities ``dz/dw`` are propagated through every step by
the exact derivative of the discrete step, so Newton's Jacobian is exact for
the discrete map. One step is a CasADi Function wrapped by ``mapaccum``: the
generated C has one loop, not ``steps`` unrolled copies. The rest of the stride
is :meth:`~hipslip_casadi.gait.GaitEquations.stride_outputs`.

Four functions of ``(w, p, speed)`` are stated here (and generated as C by
:mod:`.codegen`):

* ``newton`` -> ``(r[4], J[4x4], dw = -J^-1 r)`` from the lean stance (no
  quadratures, no node forces);
* ``details`` -> :data:`DETAIL_OUTPUTS`: every stride quantity, the Jacobian,
  and at every node the liftoff force and the vertical force with their rates
  along the scaled stance time (for the dense checks and the peak force);
* ``residual`` -> ``r[4]`` and ``check`` -> :data:`CHECK_OUTPUTS`: the same values
  from a stance without the sensitivities, for what needs no Jacobian (the
  continuation's tangent; the step-doubling check at twice the steps).
"""

from __future__ import annotations

import functools
import re
from typing import Any, Tuple

import casadi as ca

from ...exceptions import ParameterError
from ...gait import STRIDE_OUTPUTS, GaitEquations, WalkingEquations
from ...gait.runge_kutta import rk6_step

__all__ = ["DETAIL_OUTPUTS", "CHECK_OUTPUTS", "symbolic_functions", "function_suffix"]

#: Outputs of the compiled ``details`` function, in order.
DETAIL_OUTPUTS = STRIDE_OUTPUTS + ("jacobian", "node_liftoff_force", "node_liftoff_force_rate",
                                   "node_vertical_force", "node_vertical_force_rate")
#: Outputs of the compiled ``check`` function (what the step-doubling check reads), in order.
CHECK_OUTPUTS = ("residual", "positive_work", "net_work", "damper_dissipation", "node_liftoff_force",
                 "node_liftoff_force_rate", "node_vertical_force", "node_vertical_force_rate", "node_power",
                 "node_power_rate")


def function_suffix(equations: "GaitEquations | WalkingEquations", steps: int) -> str:
    """The part of the generated functions' names that says what they compute: ``MODEL_DAMPING_STEPS``.

    Parameters
    ----------
    equations : GaitEquations or WalkingEquations
        Whose model's name (non-alphanumeric runs replaced by ``_``) comes first, then its damping law.
    steps : int
        Runge-Kutta steps over the stance (0 for a function without a stance, the flight).
    """
    name = re.sub(r"[^0-9A-Za-z]+", "_", equations.model.name)
    return f"{name}_{equations.model.damping_model}_{steps}"


def _rk_step_function(equations: GaitEquations, steps: int, detailed: bool,
                      sensitivities: bool = True) -> ca.Function:
    """One Runge-Kutta step, a CasADi SX Function ``(x, u) -> x_next [, node forces]``.

    ``x`` = (z[4], vec(dz/dw)[16]) with ``w = (tau, vx, vy, T_s)`` (without
    ``sensitivities``: z only), and with ``detailed`` also the work quadratures
    after z, and a second output (liftoff force, its rate, F_y, its rate) at the
    new node; ``u`` = (tau, T_s, p). Time is scaled by ``T_s``, so a step is
    ``1/steps`` of the stance. The state's own update is the same expression
    with or without the sensitivities (the same bits).
    """
    dae = equations.stance_dae()
    nq = equations.quadrature_count
    f_dae = ca.Function("dae", [dae["x"], dae["p"]], [dae["ode"], dae["quad"]])
    n = equations.model.size
    z = ca.SX.sym("z", 4)
    q = ca.SX.sym("q", nq)
    S = ca.SX.sym("S", 4, 4)
    tau, Ts = ca.SX.sym("tau"), ca.SX.sym("T_s")
    p = ca.SX.sym("p", n)
    u = ca.vertcat(tau, Ts, p)
    h = 1.0 / steps

    def f(y, t):  # the stance in scaled time is autonomous
        ode, quad = f_dae(y[0:4], u)
        return ca.vertcat(ode, quad) if detailed else ode

    y = ca.vertcat(z, q) if detailed else z
    y_next = rk6_step(f, y, 0.0, h)
    z_next = y_next[0:4]
    if sensitivities:  # exact derivative of the discrete step, applied to the sensitivities
        A = ca.jacobian(z_next, z)
        B = ca.jacobian(z_next, ca.vertcat(tau, Ts))
        S_next = ca.mtimes(A, S) + ca.horzcat(B[:, 0], ca.SX.zeros(4, 2), B[:, 1])
        x = ca.vertcat(y, ca.vec(S))
        x_next = ca.vertcat(y_next, ca.vec(S_next))
    else:
        x, x_next = y, y_next
    kind = ("detailed" if detailed else "lean") + ("" if sensitivities else "_values")
    suffix = function_suffix(equations, steps)
    if not detailed:
        return ca.Function(f"hipslip_rk6_{kind}_{suffix}", [x, u], [x_next], ["x", "u"], ["x_next"])
    force = _node_forces(equations)(z_next, tau, Ts, p)
    return ca.Function(f"hipslip_rk6_{kind}_{suffix}", [x, u], [x_next, force], ["x", "u"], ["x_next", "force"])


def _node_forces(equations: GaitEquations) -> ca.Function:
    """``(z, tau, T_s, p) -> (liftoff force, its rate d/ds, F_y, its rate d/ds)`` (N, N per unit s), SX."""
    point = equations.point_function()
    zs, tau, Ts = ca.SX.sym("z", 4), ca.SX.sym("tau"), ca.SX.sym("T_s")
    ps = equations.model.symbolic_vector(ca.SX)
    out = dict(zip(point.name_out(), point(zs, tau, ps)))
    return ca.Function("node_forces", [zs, tau, Ts, ps],
                       [ca.vertcat(out["liftoff_force"], Ts * out["liftoff_force_rate"], out["F_y"],
                                   Ts * out["F_y_rate"])])


def _node_values(equations: GaitEquations, z0: Any, tau: Any, Ts: Any, p: Any,
                 force: Any) -> dict:
    """The four node outputs (liftoff force, its rate, F_y, its rate) from the touchdown node and the steps' nodes
    (``force``, the stepped stance's second output), as columns."""
    force = ca.horzcat(_node_forces(equations)(z0, tau, Ts, p), force)
    return {"node_liftoff_force": force[0, :].T, "node_liftoff_force_rate": force[1, :].T,
            "node_vertical_force": force[2, :].T, "node_vertical_force_rate": force[3, :].T}


def _flight_function(equations: GaitEquations) -> ca.Function:
    """The stride from the liftoff state: ``(z_lo, q_lo, w, p, speed)`` -> stride outputs, dr/dz, dr/dw (SX)."""
    zf = ca.SX.sym("z_lo", 4)
    qf = ca.SX.sym("q_lo", equations.quadrature_count)
    w = ca.SX.sym("w", 4)
    p = equations.model.symbolic_vector(ca.SX)
    speed = ca.SX.sym("speed")
    out = equations.stride_outputs(w, p, speed, zf, qf)
    r = out["residual"]
    names = [n for n in STRIDE_OUTPUTS if n not in ("liftoff_state", "positive_work", "net_work",
                                                     "damper_dissipation")]
    values = [out[n] for n in names] + [ca.jacobian(r, zf), ca.jacobian(r, w)]
    return ca.Function(f"hipslip_flight_{function_suffix(equations, 0)}", [zf, qf, w, p, speed],
                       values, ["z_lo", "q_lo", "w", "p", "speed"], names + ["dr_dz", "dr_dw"])


@functools.lru_cache(maxsize=16)  # the compiled and the batched library are generated from the same functions
def symbolic_functions(equations: GaitEquations, steps: int) -> Tuple[Any, Any, Any, Any]:
    """The ``newton``, ``details``, ``residual`` and ``check`` CasADi functions (MX over the mapaccum'd steps).

    ``residual`` is ``newton``'s residual alone and ``check`` the outputs of ``details`` that the
    step-doubling check reads (:data:`CHECK_OUTPUTS`), both from a stance without the sensitivities (about
    a fifth of the work; the same values, bit for bit).

    Parameters
    ----------
    equations : GaitEquations
        The gait equations (model, speed measure, liftoff rule) stated.
    steps : int
        Fixed Runge-Kutta steps over the stance (:attr:`FastOptions.steps`).

    Raises
    ------
    ParameterError
        The speed measure is integrated over the stance (not supported here: use the CVODES backend).
    """
    if equations.speed_measure.stance_integrand is not None:
        raise ParameterError(f"the compiled backend does not integrate a speed measure over the stance "
                             f"({equations.speed_measure.name!r}); use the CVODES backend")
    flight = _flight_function(equations)
    nq = equations.quadrature_count
    w = ca.MX.sym("w", 4)
    p = equations.model.symbolic_vector(ca.MX)
    speed = ca.MX.sym("speed")
    tau, Ts = w[0], w[3]
    u = ca.vertcat(tau, Ts, p)
    z0 = equations.touchdown(w, p)
    S0 = ca.vec(ca.jacobian(z0, w))  # dz0/dw
    suffix = function_suffix(equations, steps)

    # Newton: residual, Jacobian and the Newton step, from the lean stance (no quadratures, no node forces)
    lean = _rk_step_function(equations, steps, detailed=False).mapaccum(
        f"hipslip_stance_lean_{suffix}", steps)
    xf = lean(ca.vertcat(z0, S0), u)[:, -1]
    fo = dict(zip(flight.name_out(), flight(xf[0:4], ca.DM.zeros(nq, 1), w, p, speed)))
    J = ca.densify(ca.mtimes(fo["dr_dz"], ca.reshape(xf[4:20], 4, 4)) + fo["dr_dw"])  # the buffers are dense
    r = fo["residual"]
    newton = ca.Function(f"hipslip_newton_{suffix}", [w, p, speed], [r, J, -ca.solve(J, r)], ["w", "p", "speed"],
                         ["r", "J", "dw"])

    # details: every stride quantity and the forces at the nodes
    full = _rk_step_function(equations, steps, detailed=True).mapaccum(
        f"hipslip_stance_full_{suffix}", steps)
    X, force = full(ca.vertcat(z0, ca.DM.zeros(nq, 1), S0), u)
    xf = X[:, -1]
    zf, qf = xf[0:4], xf[4:4 + nq]
    fo = dict(zip(flight.name_out(), flight(zf, qf, w, p, speed)))
    J = ca.mtimes(fo["dr_dz"], ca.reshape(xf[4 + nq:20 + nq], 4, 4)) + fo["dr_dw"]
    values = {
        "liftoff_state": zf,
        "positive_work": qf[0],
        "net_work": qf[1],
        "damper_dissipation": qf[2],
        **{n: fo[n] for n in DETAIL_OUTPUTS if n in fo},
        "jacobian": ca.densify(J),
        **_node_values(equations, z0, tau, Ts, p, force),
    }
    details = ca.Function(f"hipslip_details_{suffix}", [w, p, speed], [values[n] for n in DETAIL_OUTPUTS],
                          ["w", "p", "speed"], list(DETAIL_OUTPUTS))

    # the residual alone, and what the step-doubling check reads: the stance without the sensitivities
    lean_values = _rk_step_function(equations, steps, detailed=False, sensitivities=False).mapaccum(
        f"hipslip_stance_lean_values_{suffix}", steps)
    zf = lean_values(z0, u)[:, -1]
    r = dict(zip(flight.name_out(), flight(zf, ca.DM.zeros(nq, 1), w, p, speed)))["residual"]
    residual = ca.Function(f"hipslip_residual_{suffix}", [w, p, speed], [r], ["w", "p", "speed"], ["r"])
    full_values = _rk_step_function(equations, steps, detailed=True, sensitivities=False).mapaccum(
        f"hipslip_stance_full_values_{suffix}", steps)
    X, force = full_values(ca.vertcat(z0, ca.DM.zeros(nq, 1)), u)
    zf, qf = X[0:4, -1], X[4:4 + nq, -1]
    fo = dict(zip(flight.name_out(), flight(zf, qf, w, p, speed)))
    # the hip power at the nodes (and its rate along s): where it may change sign, max(P, 0) has a kink
    zs, taus = ca.SX.sym("z", 4), ca.SX.sym("tau")
    ps = equations.model.symbolic_vector(ca.SX)
    power = ca.Function("node_power", [zs, taus, ps], [equations.work_integrands(zs, taus, ps)[:2]])
    nodes = power.map(steps + 1)(ca.horzcat(z0, X[0:4, :]), tau, ca.repmat(p, 1, steps + 1))
    values = {"residual": fo["residual"], "positive_work": qf[0], "net_work": qf[1], "damper_dissipation": qf[2],
              "node_power": nodes[0, :].T, "node_power_rate": Ts * nodes[1, :].T,
              **_node_values(equations, z0, tau, Ts, p, force)}
    check = ca.Function(f"hipslip_check_{suffix}", [w, p, speed], [values[n] for n in CHECK_OUTPUTS],
                        ["w", "p", "speed"], list(CHECK_OUTPUTS))
    return newton, details, residual, check
