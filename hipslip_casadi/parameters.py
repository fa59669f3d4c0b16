"""Model parameters of the Hip-Actuated SLIP (Ackerman & Seipel 2016, Table 1)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any, Dict, List, Literal, Optional, Tuple, get_args

from .exceptions import ParameterError
from .validation import check_real
from .vocabulary import CORE_PARAMETERS, vocabulary

__all__ = [
    "NOMINAL_MASS",
    "NOMINAL_GRAVITY",
    "DAMPING_MODELS",
    "DampingLaw",
    "damping_law_moved",
    "Parameters",
    "check_speed",
    "check_range",
    "stiffness_from_relative",
    "PARAMETER_RANGES",
]

#: Nominal body mass m0 of Table 1 and 2 (kg).
NOMINAL_MASS = 63.3
#: Nominal gravity g0 of Table 1 and 2 (m/s^2).
NOMINAL_GRAVITY = 9.81
_VOCABULARY = vocabulary()
#: Valid range of every model input: name -> (unit, low, high, low_open); the high end is open. A view of the
#: vocabulary (:mod:`hipslip_casadi.vocabulary`, where each range is stated), kept for the callers that read it.
PARAMETER_RANGES = {name: spec.range for name, spec in _VOCABULARY.items() if spec.si_name == name}
#: The numbers of a Parameters, each checked against its range.
_CHECKED = tuple(s.name for s in CORE_PARAMETERS)
_FIELDS = ("mass", "gravity", "stiffness", "damping", "leg_length", "landing_angle", "extra")
#: A leg damping law: ``"bilinear"`` is eq (4), ``"linear"`` is F_L = k(l0 - l) - c l'.
DampingLaw = Literal["bilinear", "linear"]
#: Supported leg damping models, :data:`DampingLaw`'s values.
DAMPING_MODELS: Tuple[DampingLaw, ...] = get_args(DampingLaw)


def damping_law_moved(value: Any) -> str:
    """The message for a damping law given as a physical parameter: it is a model option.

    Parameters
    ----------
    value : object
        The damping law that was given (shown in the message when it is one of :data:`DAMPING_MODELS`).
    """
    law = value if value in DAMPING_MODELS else "linear"
    return (f"damping_model is not a parameter: the damping law is a model option: "
            f"HipSlip(damping_model={law!r}) or --damping-model {law} (one of {', '.join(DAMPING_MODELS)})")


def check_range(name: str, value: Any, label: Optional[str] = None, *, text: bool = False) -> float:
    """Validate ``value`` against the range of quantity ``name`` (its :class:`~hipslip_casadi.vocabulary.ParameterSpec`);
    the message names ``label`` (default ``name``).

    ``value`` must be a real number; numeric text only with ``text=True`` (see :func:`check_real`).
    """
    return _VOCABULARY[name].check(value, label or name, text=text)


def _extra_pairs(extra: Any) -> Tuple[Tuple[str, float], ...]:
    """``extra`` as sorted (name, float) pairs; the model checks names and ranges."""
    if isinstance(extra, Mapping):
        items = list(extra.items())
    else:
        try:
            items = [tuple(pair) for pair in extra]
        except TypeError:
            raise ParameterError(f"extra must be a mapping of parameter names to numbers, got {extra!r}") from None
    pairs = {}
    for item in items:
        if len(item) != 2 or not isinstance(item[0], str) or not item[0].isidentifier():
            raise ParameterError(f"extra must map parameter names to numbers, got the entry {item!r}")
        name, value = item
        if name in _FIELDS:
            raise ParameterError(f"extra must not repeat the parameter {name!r}: give it as Parameters({name}=...)")
        pairs[name] = check_real(name, value)
    return tuple(sorted(pairs.items()))


def stiffness_from_relative(relative_stiffness: float, mass: float, gravity: float, leg_length: float) -> float:
    """Leg stiffness k = m g Krel / l0 (eq 6), in N/m, of valid values (nothing is checked here).

    Parameters
    ----------
    relative_stiffness : float
        Krel, dimensionless.
    mass, gravity, leg_length : float
        m (kg), g (m/s^2), l0 (m).
    """
    return mass * gravity * relative_stiffness / leg_length


def check_speed(speed: Any) -> float:
    """Validate a target average running speed (m/s) and return it as float."""
    return check_range("speed", speed)


@dataclass(frozen=True)
class Parameters:
    """Physical parameters of the Hip-Actuated SLIP model (SI units).

    The physics values only: the leg damping law is a structural option of the model,
    ``HipSlip(damping_model="linear")``, given as ``--damping-model linear`` on the command line;
    ``Parameters(damping_model=...)`` raises a ParameterError saying so.

    Defaults are Table 1 of Ackerman & Seipel (2016) with the constant
    stiffness k = 10 kN/m of their Table 2, setting A.

    Parameters
    ----------
    mass : float
        Body mass m (kg), > 0. Default 63.3.
    gravity : float
        Gravitational acceleration g (m/s^2), > 0. Default 9.81.
    stiffness : float
        Leg stiffness k (N/m), > 0. Default 10,000.
    damping : float
        Leg damping coefficient c, >= 0: Ns/m^2 for the bilinear model,
        Ns/m for the linear model. Default 20,000 (bilinear).
    leg_length : float
        Rest leg length l0 (m), > 0. Default 1.
    landing_angle : float
        Leg landing angle beta (rad) from the horizontal, in (0, pi/2).
        Default 65 degrees.
    extra : Mapping[str, float], optional
        Parameters of a model beyond these six (for example
        ``{"retraction_rate": 0.5}`` for :class:`hipslip_casadi.model.SwingLegRetraction`);
        their names, units and ranges are the model's (it checks them). Stored
        sorted by name as a tuple of pairs.

    Notes
    -----
    Every number must be a real number (int, float, numpy scalar), not text:
    ``Parameters(mass="63")`` and ``Parameters(mass=b"63")`` raise. The command
    line converts its text arguments before building a Parameters.

    Raises
    ------
    ParameterError
        If a value is not a real number or is outside its range; the message names the parameter.
    """

    mass: float = NOMINAL_MASS
    gravity: float = NOMINAL_GRAVITY
    stiffness: float = 10_000.0
    damping: float = 20_000.0
    leg_length: float = 1.0
    landing_angle: float = math.radians(65.0)
    extra: Tuple[Tuple[str, float], ...] = ()

    def __new__(cls, *args: Any, **kwargs: Any) -> "Parameters":
        """Refuse the damping law with a message saying where it went (it is a model option)."""
        if "damping_model" in kwargs:
            raise ParameterError(damping_law_moved(kwargs["damping_model"]))
        return super().__new__(cls)

    def __post_init__(self) -> None:
        for name in _CHECKED:
            object.__setattr__(self, name, _VOCABULARY[name].check(getattr(self, name)))
        object.__setattr__(self, "extra", _extra_pairs(self.extra))

    @classmethod
    def from_relative_stiffness(cls, relative_stiffness: float, **kwargs: Any) -> "Parameters":
        """Build parameters with k = m g Krel / l0 (eq 6).

        Parameters
        ----------
        relative_stiffness : float
            Dimensionless relative leg stiffness Krel = k l0 / (m g) (eq 5), > 0.
        **kwargs
            Any other field of :class:`Parameters` except ``stiffness``.
        """
        if "stiffness" in kwargs:
            raise ParameterError("give either stiffness or relative_stiffness, not both")
        krel = check_range("relative_stiffness", relative_stiffness)
        base = cls(**kwargs)  # validates mass, gravity, leg length
        return replace(base, stiffness=stiffness_from_relative(krel, base.mass, base.gravity, base.leg_length))

    @property
    def relative_stiffness(self) -> float:
        """Krel = k l0 / (m g) (eq 5), dimensionless."""
        return self.stiffness * self.leg_length / (self.mass * self.gravity)

    @property
    def landing_angle_deg(self) -> float:
        """Landing angle beta in degrees."""
        return math.degrees(self.landing_angle)

    @property
    def touchdown_height(self) -> float:
        """Centre-of-mass height at touchdown, y = l0 sin(beta) (eq 10), in m."""
        return self.leg_length * math.sin(self.landing_angle)

    def replace(self, **changes: Any) -> "Parameters":
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @property
    def extra_names(self) -> Tuple[str, ...]:
        """Names of the model parameters given in ``extra``."""
        return tuple(name for name, _ in self.extra)

    def has_extra(self, name: str) -> bool:
        """Whether model parameter ``name`` is given in ``extra``."""
        return name in self.extra_names

    def extra_value(self, name: str) -> float:
        """The value of model parameter ``name`` given in ``extra`` (KeyError if absent)."""
        return dict(self.extra)[name]

    def with_extra(self, name: str, value: float) -> "Parameters":
        """A copy with model parameter ``name`` of ``extra`` set to ``value``."""
        return replace(self, extra=_extra_pairs({**dict(self.extra), name: value}))

    def to_dict(self) -> Dict[str, object]:
        """The fields as a JSON-able dict (SI units, angle in rad); ``extra`` as a dict, only when given."""
        d = asdict(self)
        if self.extra:
            d["extra"] = dict(self.extra)
        else:
            del d["extra"]
        return d

    def vector(self) -> List[float]:
        """The six values (m, g, k, c, l0, beta); a model's whole vector is ``model.vector(params)``."""
        return [self.mass, self.gravity, self.stiffness, self.damping, self.leg_length, self.landing_angle]
