"""The paper's model: the Hip-Actuated SLIP of Ackerman & Seipel (2016), eqs (1)-(15).

A point mass on a massless telescoping leg with a spring and a damper in
parallel (eq 4, bilinear or linear damping, the model option ``HipSlip(damping_model=...)``)
and a constant hip torque (eq 7); liftoff where the vertical ground force
vanishes (eq 11); a ballistic flight (eqs 12-13) to the next touchdown at the
landing angle (eq 10). The equations, with their numbers, are in
:mod:`hipslip_casadi.dynamics`.
"""

from __future__ import annotations

from typing import Any, Dict, Tuple

from ..dynamics import spring_force, stance_quantities
from .base import GaitModel, SymbolicParameters

__all__ = ["HipSlip"]


class HipSlip(GaitModel):
    """The Hip-Actuated SLIP of the paper (Table 1 parameters, eqs 1-15).

    ``HipSlip(damping_model="linear")`` uses the linear damper F_L = k(l0 - l) - c l' instead of eq (4)'s
    bilinear one (the default); the law is a structural option of the model, not a physical parameter.
    Subclasses may change only the leg spring by overriding :meth:`leg_spring`
    (see ``examples/progressive_spring.py``).
    """

    name = "hipslip"

    def leg_spring(self, l: Any, P: SymbolicParameters) -> Tuple[Any, Any]:
        """Spring force along the leg (N, positive pushing the body away from the foot) and its energy (J).

        The paper's linear spring, eq (4): F = k (l0 - l), E = k (l0 - l)^2 / 2.

        Parameters
        ----------
        l : casadi expression
            Leg length (m), ``sqrt(X^2 + y^2)`` of the stance state.
        P : SymbolicParameters
            The model's parameters by name (SI units; k is ``P.stiffness``, l0 ``P.leg_length``).
        """
        return spring_force(l, P.values)

    def stance_quantities(self, z: Any, tau: Any, P: SymbolicParameters) -> Dict[str, Any]:
        """:func:`hipslip_casadi.dynamics.stance_quantities` (eqs 1-7, 14-15) with the spring of :meth:`leg_spring`.

        The damper follows the model's :attr:`~hipslip_casadi.model.GaitModel.damping_model` (eq 4, or Shen &
        Seipel 2012).

        Parameters
        ----------
        z : casadi.SX or casadi.MX, shape (4,)
            Stance state ``(X, y, vx, vy)``: centre of mass relative to the foot (m) and its velocity (m/s).
        tau : casadi expression
            Constant hip torque (N m), positive pushes the body forward.
        P : SymbolicParameters
            The model's parameters by name (SI units, angles in rad).
        """
        return stance_quantities(z, tau, P.values, self.damping_model, spring=lambda l, _: self.leg_spring(l, P))
