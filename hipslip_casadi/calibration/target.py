"""What a calibration target is: measured points, each one quantity of one mass/gravity condition as % of the
reference condition, with its uncertainty."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import numpy as np

from ..exceptions import ParameterError
from ..validation import check_choice, check_instance, check_real

__all__ = ["QUANTITIES", "TargetPoint", "CalibrationTarget"]

#: Quantities a target point can give (each as % of the reference condition): the positive work (by the
#: normalisation), the contact (stance), aerial (flight) and stride times, the duty factor
#: (stance / (2 x stride time): one leg's contact share of its two-step stride) and the step frequency
#: (1 / stride time; a stride of the model is one step).
QUANTITIES = ("work", "stance_time", "flight_time", "stride_time", "duty_factor", "step_frequency")


@dataclass(frozen=True)
class TargetPoint:
    """One measured value: a quantity of one condition, as % of the reference condition.

    Parameters
    ----------
    condition : str
        Its name (e.g. ``"100/50"``, % body mass / % body weight).
    mass_factor, gravity_factor : float
        m / m0 and g / g0 of the condition (> 0).
    value : float
        The measured value, % of the reference condition.
    uncertainty : float
        One standard error of ``value`` (percentage points), > 0.
    quantity : str
        One of :data:`QUANTITIES` (default ``"work"``).
    """

    condition: str
    mass_factor: float
    gravity_factor: float
    value: float
    uncertainty: float
    quantity: str = "work"

    def __post_init__(self):
        if not isinstance(self.condition, str) or not self.condition:
            raise ParameterError(f"condition must be a non-empty name, got {self.condition!r}")
        for name in ("mass_factor", "gravity_factor"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), low=0.0, high=100.0))
        object.__setattr__(self, "value", check_real(f"value of {self.condition}", self.value, "%"))
        object.__setattr__(self, "uncertainty", check_real(f"uncertainty of {self.condition}", self.uncertainty,
                                                           "percentage points", low=0.0))
        check_choice("quantity", self.quantity, QUANTITIES)

    @property
    def factors(self) -> Tuple[float, float]:
        return (self.mass_factor, self.gravity_factor)


@dataclass(frozen=True)
class CalibrationTarget:
    """Measured values to calibrate the model to.

    Parameters
    ----------
    name : str
    points : sequence of TargetPoint
        None at the reference condition (mass and gravity factors 1): it is 100% by definition.
    uncertainty_label : str
        What the uncertainties are (e.g. ``"s.e.m., n = 10 runners"``); the covariance and the
        intervals carry this label.
    reference : str
        The reference condition's name (default ``"100/100"``).
    source : str
        Where the values come from.
    """

    name: str
    points: Tuple[TargetPoint, ...]
    uncertainty_label: str
    reference: str = "100/100"
    source: str = ""

    def __post_init__(self):
        points = tuple(self.points)
        if not points:
            raise ParameterError("a calibration target needs at least one point")
        for p in points:
            check_instance("target point", p, TargetPoint)
        object.__setattr__(self, "points", points)
        seen: Dict[str, Tuple[float, float]] = {self.reference: (1.0, 1.0)}
        keys = set()
        for p in points:
            if seen.setdefault(p.condition, p.factors) != p.factors:
                raise ParameterError(f"condition {p.condition!r} is given with two sets of mass and gravity factors")
            if p.factors == (1.0, 1.0):
                raise ParameterError(f"point {p.condition!r} is at the reference condition (mass and gravity "
                                     "factors 1), which is 100% by definition: leave it out")
            if (p.condition, p.quantity) in keys:
                raise ParameterError(f"point {p.condition!r} {p.quantity} is given twice")
            keys.add((p.condition, p.quantity))

    @property
    def conditions(self) -> Dict[str, Tuple[float, float]]:
        """``{name: (mass factor, gravity factor)}``, the reference first."""
        out = {self.reference: (1.0, 1.0)}
        for p in self.points:
            out.setdefault(p.condition, p.factors)
        return out

    @property
    def values(self) -> np.ndarray:
        return np.array([p.value for p in self.points])

    @property
    def uncertainties(self) -> np.ndarray:
        return np.array([p.uncertainty for p in self.points])

    def with_values(self, values: Sequence[float], *, name: Optional[str] = None) -> "CalibrationTarget":
        """The same points with other values (e.g. a synthetic target made by the model).

        Parameters
        ----------
        values : sequence of float
            One value per point, in the points' order and quantity (% of the reference).
        name : str, optional
            The new target's name; None: this one's.
        """
        values = list(values)
        if len(values) != len(self.points):
            raise ParameterError(f"values must have {len(self.points)} entries, got {len(values)}")
        pts = tuple(TargetPoint(p.condition, p.mass_factor, p.gravity_factor, float(v), p.uncertainty, p.quantity)
                    for p, v in zip(self.points, values))
        return CalibrationTarget(name or self.name, pts, self.uncertainty_label, self.reference, self.source)

