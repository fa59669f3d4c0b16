"""CasADi pieces shared by the transcription and the re-simulation (built once, cached)."""

from __future__ import annotations

import functools

import casadi as ca

from ..dynamics import stance_quantities


def _torque_at(a, b, s):
    """Torque a + (b - a) s at scaled time s in [0, 1] of an interval."""
    return a + (b - a) * s


@functools.lru_cache(maxsize=None)
def _point_function(damping_model):
    """(z[4], tau, p[6]) -> (F_y, thetadot, ...) at one stance point."""
    z = ca.SX.sym("z", 4)
    tau = ca.SX.sym("tau")
    p = ca.SX.sym("p", 6)
    q = stance_quantities(z, tau, [p[i] for i in range(6)], damping_model)
    return ca.Function("opt_point", [z, tau, p], [q["F_y"], q["thetadot"]], ["z", "tau", "p"], ["F_y", "thetadot"])
