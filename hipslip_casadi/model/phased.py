"""What a model with its own mode sequence states: its phases, their dynamics and the events between them.

A :class:`PhasedModel` is a :class:`~hipslip_casadi.model.base.GaitModel` whose step is not a stance and a
closed-form flight but a chain of integrated phases (:class:`Phase`), each ended by the first zero of a value
(:meth:`PhasedModel.phase_quantities`); the gait layer chains them by the model's
``mode_sequence``. The first such model is
:class:`~hipslip_casadi.model.walking.SpringMassWalking`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Dict, Tuple

from .base import GaitModel, SymbolicParameters

__all__ = ["Phase", "PhasedModel"]


@dataclass(frozen=True)
class Phase:
    """One integrated phase of a step: its name, the legs on the ground and how it ends.

    Parameters
    ----------
    name : str
        Its name in results and messages (``"double_support"``).
    legs : tuple of str
        The legs on the ground (``"leading"``: foot at x = 0; ``"trailing"``: foot at x = -d).
    end : str
        The end event in words (with the unit of its value in :meth:`PhasedModel.phase_quantities`).
    armed_after_apex : bool
        The end event counts only after the body's highest point in the phase (a gap that starts at or
        below zero); False: the first zero of the end value from the phase's start.
    """

    name: str
    legs: Tuple[str, ...]
    end: str
    armed_after_apex: bool = False



class PhasedModel(GaitModel):
    """A model that states its own mode sequence: integrated phases chained by events (abstract).

    Its gait equations are not the stance-flight ones but those of its ``mode_sequence``
    (``"walking"``: :class:`~hipslip_casadi.gait.walking.WalkingEquations`). Subclasses define :attr:`phases` and the
    methods below; see :class:`~hipslip_casadi.model.walking.SpringMassWalking`.
    """

    #: The phases of a step, in order.
    phases: ClassVar[Tuple[Phase, ...]] = ()

    def phase_quantities(self, k: int, z: Any, d: Any, P: SymbolicParameters) -> Dict[str, Any]:
        """Phase ``k``'s dynamics at a state: ``rhs`` (dz/dt), ``end`` (the value whose first zero ends the phase),
        ``positive`` (what must stay positive through the phase, by name, in the unit its name says),
        ``F_y`` (the vertical ground force, N) and ``energy`` (the system energy, J).

        Parameters
        ----------
        k : int
            The phase's index in :attr:`phases`.
        z : casadi expression, shape (4,)
            ``(X, y, vx, vy)``: the centre of mass relative to the leading foot (m) and its velocity (m/s).
        d : casadi expression
            The foot spacing (m): the trailing foot at x = -d.
        P : SymbolicParameters
        """
        raise NotImplementedError(f"{type(self).__name__} must define phase_quantities")

    def section_state(self, vx: Any, vy: Any, P: SymbolicParameters) -> Any:
        """The state at the step's section (the leading leg's touchdown) with velocity ``(vx, vy)`` (m/s).

        Parameters
        ----------
        vx, vy : casadi expressions
        P : SymbolicParameters
        """
        raise NotImplementedError(f"{type(self).__name__} must define section_state")
