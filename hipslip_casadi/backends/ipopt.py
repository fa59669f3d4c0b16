"""IPOPT on the gait equations: the four equations as the constraints of a feasibility problem with bounds.

The unknowns ``w = (tau, vx, vy, T_s)`` are NLP variables with the physical
range as bounds (:data:`BOUNDS`: a descending touchdown, a positive stance
time at most 2 s, a torque of at most 10 kN m either way), the gait equations
(the CVODES stride of :class:`~hipslip_casadi.backends.cvodes.StrideMap`) are
equality constraints and the objective is zero: IPOPT's interior-point steps
keep every iterate strictly inside the bounds, so a far start cannot wander to
a negative stance time or an ascending touchdown, where Newton's method would
need its line search or the continuation. The Jacobian of the constraints is
CasADi's (CVODES forward sensitivities); the Hessian of the Lagrangian is
IPOPT's limited-memory approximation (exact second-order sensitivities through
CVODES cost more than they save on four unknowns).

``SolverOptions(method="ipopt")`` selects it; the gait it returns is verified
like every other (:func:`hipslip_casadi.gait.verify`): IPOPT's status is never
trusted alone.
"""

from __future__ import annotations

from typing import Any, Tuple

import casadi as ca
import numpy as np

from ..exceptions import NonConvergenceError, Remedy

__all__ = ["BOUNDS", "ipopt_solver", "ipopt_solve"]

#: Bounds of (tau N m, vx m/s, vy m/s, T_s s): the physical range of a running gait.
BOUNDS = (np.array([-1e4, 0.0, -50.0, 1e-3]), np.array([1e4, 50.0, 0.0, 2.0]))
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def ipopt_solver(backend: Any) -> ca.Function:
    """The IPOPT nlpsol of a CVODES backend: ``x`` = w, ``p`` = (model parameters, speed), ``g`` = R(w)."""
    n = backend.equations.model.size
    w = ca.MX.sym("w", 4)
    pv = ca.MX.sym("pv", n + 1)
    g = backend.stride_map.residual(w, pv[:n], pv[n])
    o = backend.options
    ipopt = {"print_level": 0, "sb": "yes", "tol": 1e-12, "constr_viol_tol": o.rootfinder_tolerance,
             "max_iter": o.max_iter, "hessian_approximation": "limited-memory", "mu_strategy": "adaptive"}
    return ca.nlpsol("gait_ipopt", "ipopt", {"x": w, "p": pv, "f": ca.MX(0), "g": g},
                     {"ipopt": ipopt, "print_time": False, "error_on_fail": False})


def ipopt_solve(solver: ca.Function, w0: Any, p: np.ndarray, speed: float) -> Tuple[np.ndarray, str, int]:
    """One solve by ``solver`` (:func:`ipopt_solver`) from ``w0`` (clipped into :data:`BOUNDS`): (w, status, iterations).

    Raises NonConvergenceError when IPOPT stops without success or with a non-finite point.

    Parameters
    ----------
    solver : casadi.Function
        The nlpsol of :func:`ipopt_solver`.
    w0, p, speed
        As in :meth:`hipslip_casadi.backends.GaitBackend.solve`: the start (tau, vx, vy, T_s), the model's
        parameter vector, the target speed (m/s).
    """
    lo, hi = BOUNDS
    x0 = np.clip(np.asarray(w0, float), lo, hi)
    try:
        sol = solver(x0=x0, p=np.r_[p, speed], lbx=lo, ubx=hi, lbg=0.0, ubg=0.0)
    except RuntimeError as err:
        raise NonConvergenceError(f"IPOPT failed: {str(err).strip().splitlines()[-1][:200]}") from None
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iters = int(stats.get("iter_count", -1))
    w = np.array(sol["x"], float).ravel()
    if status not in _SUCCESS or not np.all(np.isfinite(w)):
        raise NonConvergenceError(f"IPOPT did not solve the gait equations (status {status} after {iters} "
                                  "iterations)", remedy=Remedy("other_method"))
    return w, status, iters
