"""Bipedal spring-mass walking (Geyer, Seyfarth & Blickhan 2006): two massless spring legs, double support.

The first model with its own mode sequence. A step, from the touchdown of the leading leg, has two integrated
phases and no flight:

1. **double support**: both legs on the ground, the leading one (foot at x = 0) and the trailing one (foot at
   x = -d, ``d`` the foot spacing); it ends when the trailing leg is back at its rest length (its compression,
   and so its force, which was positive, reaches zero: the trailing foot lifts off);
2. **single support** on the leading leg; it ends at the touchdown of the swing leg, placed at the angle of
   attack: the first descending zero of the height above ``l0 sin(alpha0)`` after the mid-stance (the event is
   armed once the body has passed its highest point, as the body starts single support at or below that
   height: the gap starts negative or zero).

The new foot lands at ``X + l0 cos(alpha0)`` ahead of the stance foot; the step's section state, relative to the
new leading foot, is again ``(-l0 cos(alpha0), l0 sin(alpha0), vx, vy)`` with the old stance foot ``d'`` behind.
Each leg pushes along itself with ``k (l0 - l)`` (no damping, no torque: the system energy, the kinetic, the
potential and both springs', is conserved). Conventions: the angle of attack alpha0 is the landing angle, from
the ground; the six parameters are those of :class:`~hipslip_casadi.Parameters` (the damping must be 0); the
model's gaits are solved with the system energy given (:class:`hipslip_casadi.gait.WalkingEquations`).

The model states its phases (:attr:`SpringMassWalking.phases`), their dynamics, their end events and what must
stay positive through each (:meth:`SpringMassWalking.phase_quantities`); the gait layer chains them.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Dict, Tuple

import casadi as ca

from ..exceptions import ParameterError
from ..parameters import Parameters
from .base import SymbolicParameters
from .phased import Phase, PhasedModel

__all__ = ["Phase", "SpringMassWalking", "GEYER_2006"]


#: Geyer et al. (2006) Fig. 3A as public reimplementations use it: m 80 kg, l0 1 m, k 14 kN/m, alpha0 69 deg,
#: g 9.81 m/s^2, the system energy 816 J (the parameters and the energy).
GEYER_2006 = (Parameters(mass=80.0, gravity=9.81, stiffness=14000.0, damping=0.0, leg_length=1.0,
                         landing_angle=math.radians(69.0)), 816.0)


class SpringMassWalking(PhasedModel):
    """Bipedal spring-mass walking with double support (see the module docstring)."""

    name = "spring-mass-walking"
    undamped = True  # the legs are springs: GaitModel.check refuses any damping
    #: The mode sequence (the gait layer picks its equations by it): double then single support, no flight.
    mode_sequence: ClassVar[str] = "walking"
    #: The phases of a step, in order.
    phases: ClassVar[Tuple[Phase, ...]] = (
        Phase("double_support", ("leading", "trailing"),
              "the trailing leg at its rest length (its compression in leg lengths)"),
        Phase("single_support", ("leading",),
              "the swing leg's touchdown (the height above l0 sin(alpha0), in leg lengths)", armed_after_apex=True),
    )

    # ------------------------------------------------------------------ one leg

    def leg(self, z: Any, foot: Any, P: SymbolicParameters) -> Dict[str, Any]:
        """One spring leg from the foot at ``x = foot`` to the centre of mass: length, force and spring energy.

        Returns ``l`` (m), ``F_L`` = k (l0 - l) (N, positive compressed), its components on the body ``F_x``,
        ``F_y`` (N) and ``E_spring`` (J).

        Parameters
        ----------
        z : casadi expression, shape (4,)
            ``(X, y, vx, vy)``: the centre of mass relative to the leading foot (m) and its velocity (m/s).
        foot : casadi expression or float
            The foot's x relative to the leading foot (m).
        P : SymbolicParameters
        """
        dx, y = z[0] - foot, z[1]
        l = ca.sqrt(dx**2 + y**2)
        F = P.stiffness * (P.leg_length - l)
        return {"l": l, "F_L": F, "F_x": F * dx / l, "F_y": F * y / l,
                "E_spring": 0.5 * P.stiffness * (P.leg_length - l) ** 2}

    def stance_quantities(self, z: Any, tau: Any, P: SymbolicParameters) -> Dict[str, Any]:
        """The single-support stance on the leading leg (:meth:`GaitModel.stance_quantities`; ``tau`` unused).

        Parameters
        ----------
        z, tau, P
            The stance state ``(X, y, vx, vy)`` (m, m/s), a hip torque (ignored: the walker has none) and the
            parameters.
        """
        q = self.leg(z, 0.0, P)
        zero = 0.0 * q["l"]
        dl = (z[0] * z[2] + z[1] * z[3]) / q["l"]
        return {**q, "ldot": dl, "theta": ca.atan2(z[1], z[0]), "thetadot": (z[0] * z[3] - z[1] * z[2]) / q["l"]**2,
                "P_tau": zero, "P_damper": zero}

    # ------------------------------------------------------------------ the phases

    def phase_quantities(self, k: int, z: Any, d: Any, P: SymbolicParameters) -> Dict[str, Any]:
        """Phase ``k``'s dynamics at a state: ``rhs`` (dz/dt), ``end`` (the end event's value), ``positive``
        (what must stay positive through the phase, by name), the legs' forces and ``energy`` (J).

        Parameters
        ----------
        k : int
            The phase's index in :attr:`phases`.
        z : casadi expression, shape (4,)
            ``(X, y, vx, vy)`` relative to the leading foot (m, m/s).
        d : casadi expression
            The foot spacing: the trailing foot is at x = -d (m).
        P : SymbolicParameters
        """
        phase = self.phases[k]
        feet = {"leading": 0.0, "trailing": -d}
        legs = {name: self.leg(z, feet[name], P) for name in phase.legs}
        fx = sum(q["F_x"] for q in legs.values())
        fy = sum(q["F_y"] for q in legs.values())
        rhs = ca.vertcat(z[2], z[3], fx / P.mass, fy / P.mass - P.gravity)
        bw = P.mass * P.gravity
        energy = (0.5 * P.mass * (z[2] ** 2 + z[3] ** 2) + P.mass * P.gravity * z[1]
                  + sum(q["E_spring"] for q in legs.values()))
        out: Dict[str, Any] = {"rhs": rhs, "energy": energy, "F_x": fx, "F_y": fy, "height": z[1]}
        for name, q in legs.items():
            out[f"{name}_force"] = q["F_L"]
            out[f"{name}_length"] = q["l"]
        if phase.name == "double_support":
            out["end"] = (P.leg_length - legs["trailing"]["l"]) / P.leg_length
            out["positive"] = {"leading leg force (body weights)": legs["leading"]["F_L"] / bw,
                               "height (leg lengths)": z[1] / P.leg_length}
        else:
            out["end"] = (z[1] - self.touchdown_height(P)) / P.leg_length
            out["positive"] = {"stance leg force (body weights)": legs["leading"]["F_L"] / bw,
                               "height (leg lengths)": z[1] / P.leg_length}
        return out

    def touchdown_height(self, P: SymbolicParameters) -> Any:
        """The height of the centre of mass at the swing leg's touchdown, ``l0 sin(alpha0)`` (m).

        Parameters
        ----------
        P : SymbolicParameters
        """
        return P.leg_length * ca.sin(P.landing_angle)

    def section_state(self, vx: Any, vy: Any, P: SymbolicParameters) -> Any:
        """The state at the leading leg's touchdown: ``(-l0 cos(alpha0), l0 sin(alpha0), vx, vy)`` (m, m/s).

        Parameters
        ----------
        vx, vy : casadi expressions
            The velocity at touchdown (m/s).
        P : SymbolicParameters
        """
        return ca.vertcat(-P.leg_length * ca.cos(P.landing_angle), self.touchdown_height(P), vx, vy)

    def reference_start(self, given: str = "energy") -> Tuple[Parameters, float, Tuple[float, ...]]:
        """``(params, energy, (vx, vy, d, T_ds, T_ss))``: the symmetric gait of :data:`GEYER_2006`.

        Its unknowns to about 1e-9, from the independent integration of ``tests/springmass_reference.py``.

        Parameters
        ----------
        given : {"energy"}
            The walker's gaits have their energy given; ``"speed"`` raises ParameterError.
        """
        if given != "energy":
            raise ParameterError(f"{self.name}'s gaits are solved with the system energy given, not the {given}: "
                                 "use solve_gait(params, energy=...)")
        params, energy = GEYER_2006
        return params, energy, (1.1808761030, -0.4334049366, 0.5142361144, 0.1665629900, 0.2779697130)
