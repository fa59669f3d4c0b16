"""CasADi pieces shared by the transcription and the re-simulation (built once, cached)."""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca

__all__ = ["torque_at", "point_function"]


def torque_at(a: Any, b: Any, s: Any) -> Any:
    """Torque a + (b - a) s at scaled time s in [0, 1] of an interval."""
    return a + (b - a) * s


@functools.lru_cache(maxsize=None)
def point_function(model):
    """(z[4], tau, p) -> (F_y, thetadot) at one stance point of ``model``."""
    z = ca.SX.sym("z", 4)
    tau = ca.SX.sym("tau")
    p = model.symbolic_vector(ca.SX)
    q = model.stance_quantities(z, tau, model.symbols(p))
    return ca.Function("opt_point", [z, tau, p], [q["F_y"], q["thetadot"]], ["z", "tau", "p"], ["F_y", "thetadot"])
