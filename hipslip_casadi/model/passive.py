"""The passive spring-mass runner (the SLIP of Blickhan 1989 and Seyfarth et al. 2002): no hip torque, no damping.

The paper's model with one change, in the swing leg: the leg is placed at the angle of attack during the flight
(at the apex, massless), not at liftoff. The paper's model needs the swing foot, set to the landing angle at
liftoff, to be clear of the ground then (the liftoff at or above the touchdown height); here the only condition is
that the body rises above the touchdown height in flight, so that a descending touchdown at ``y = l0 sin(alpha0)``
exists (Seyfarth et al. 2002: "the leg is positioned at a fixed angle of attack alpha0 during the flight phase").
At a periodic gait the two agree: the passive stance is symmetric, so the body lifts off at the touchdown height.
Off the fixed points (the apex return map) the passive stance lifts off below the touchdown height, where the
paper's model would stop.

Conventions (those of the field's results): the angle of attack alpha0 is the landing angle, from the ground;
the system energy (:meth:`GaitModel.system_energy`) includes the spring's (zero at touchdown, the leg landing at
rest length). Its gaits are solved with the energy given (``solve_gait(params, energy=...)``): the hip torque is
then an unknown that solves to zero, the damping must be zero.
"""

from __future__ import annotations

from typing import Any, Tuple

import casadi as ca

from ..parameters import Parameters
from .base import SymbolicParameters
from .hipslip import HipSlip

__all__ = ["PassiveSlip"]


class PassiveSlip(HipSlip):
    """The passive SLIP: the paper's stance without torque or damping, the leg placed at the apex."""

    name = "passive-slip"
    undamped = True  # no leg damping: GaitModel.check refuses any

    def liftoff_clearance(self, z_lo: Any, P: SymbolicParameters) -> Any:
        """Height of the flight's apex above the touchdown height (m, >= 0): the leg, placed in flight, can land.

        Parameters
        ----------
        z_lo, P
            The liftoff state ``(X, y, vx, vy)`` (m, m/s) and the parameters.
        """
        y, vy = z_lo[1], z_lo[3]
        return y + ca.fmax(vy, 0) ** 2 / (2 * P.gravity) - P.leg_length * ca.sin(P.landing_angle)

    def reference_start(self, given: str = "speed") -> Tuple[Parameters, float, Tuple[float, ...]]:
        """Seyfarth et al. (2002)'s self-stable gait (:meth:`GaitModel.reference_start` of ``"energy"``), at its
        energy or, for ``"speed"``, at its speed (5.0593 m/s).

        Parameters
        ----------
        given : {"speed", "energy"}
            What the target is.
        """
        params, energy, w = super().reference_start("energy")
        return (params, energy, w) if given == "energy" else (params, 5.0593177, w)
