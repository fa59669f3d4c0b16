"""One vocabulary: every quantity a gait is given by, stated once, and the one way a name is read.

A quantity is a :class:`ParameterSpec`: its canonical name, unit, valid range, aliases, command-line
option, how continuations step in it, the box a calibration searches and what it means. The six
parameters every model has (:data:`CORE_PARAMETERS`, in vector order), the two quantities derived from
them (the relative stiffness Krel = k l0 / (m g), eq 5, and the landing angle in degrees), the target speed
and a model's own parameters (``GaitModel.extra_parameters``) make the vocabulary of a model
(:func:`vocabulary`). Parameters' validation, the continuation, the sweep's axes, calibration's free
parameters and the command line read it; :func:`resolve_parameter` turns a name as given (the canonical
name, its command-line spelling with ``-`` or an alias, any case) into the canonical name, so an alias is
accepted everywhere or nowhere. Files and records spell a parameter by its canonical name only; the
spelling with hyphens is the command line's option.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Iterable, Optional, Tuple

from .exceptions import ParameterError
from .validation import check_real, did_you_mean

__all__ = [
    "ParameterSpec",
    "CORE_PARAMETERS",
    "RELATIVE_STIFFNESS",
    "LANDING_ANGLE_DEG",
    "SPEED",
    "ENERGY",
    "unit_hint",
    "check_quantity",
    "vocabulary",
    "parameter_spec",
    "lookup_parameter",
    "resolve_parameter",
    "free_parameter_specs",
    "option_of",
]


@dataclass(frozen=True)
class ParameterSpec:
    """A named quantity of a gait: its unit, valid range and how it is spelled and varied.

    Parameters
    ----------
    name : str
        The canonical name, in every file, record and message.
    unit : str
    low, high : float
        The valid range; ``high`` is open, ``low`` open unless ``low_open`` is False.
    low_open : bool
    default : float or None
        Value used when :class:`~hipslip_casadi.Parameters` does not give one (a model's own parameter;
        for :data:`SPEED` the speed a command solves at without ``--speed``).
    description : str
        What it is, in words (the command line's help).
    step_scale : float or None
        How continuations step in this parameter: None in its logarithm (a
        positive quantity: 0.1 is about 10% per step), else linearly in units of
        ``step_scale`` (damping per 20,000 Ns/m^2, angles per rad).
    aliases : tuple of str
        Other names accepted for it wherever a name is read (``krel``, ``beta``); lower case.
    flag : str
        Its command-line option (``--relative-stiffness``); ``""``: none (a model's own parameter is given
        with ``--set NAME=VALUE``, the landing angle in degrees).
    metavar : str
        The option's value in the help (``KREL``).
    sets : str or None
        For a derived quantity, the parameter it determines: ``stiffness`` for the relative stiffness
        (k = m g Krel / l0, eq 6 at the given m, g, l0), ``landing_angle`` for its degree view.
    factor : float
        For a view of another unit (``sets`` given): the value of ``sets`` per unit of this one
        (pi / 180 for degrees); 1.0 otherwise.
    fit_range : tuple of (float, float) or None
        The box a calibration searches for it (SI; narrower than the valid range: the plausible values;
        a best fit on its edge is out of reach), None when it is not fitted.
    fit_log : bool
        A calibration searches in ln(value) (a positive quantity) rather than in the value.
    """

    name: str
    unit: str
    low: float
    high: float
    low_open: bool = True
    default: Any = None
    description: str = ""
    step_scale: Any = None
    aliases: Tuple[str, ...] = ()
    flag: str = ""
    metavar: str = ""
    sets: Optional[str] = None
    factor: float = 1.0
    fit_range: Optional[Tuple[float, float]] = None
    fit_log: bool = True

    def check(self, value: Any, label: str = "", *, text: bool = False) -> float:
        """``value`` as float, or ParameterError naming the parameter and its range.

        Parameters
        ----------
        value : float
            The value in ``unit``; finite and below ``high``, above ``low`` (or equal to it when
            ``low_open`` is False).
        label : str
            Name in the error message; default ``""``: :attr:`name`.
        text : bool
            Accept a ``str`` holding a number (command-line and configuration text).
        """
        return check_quantity(self.name, value, self.unit, label=label, low=self.low, high=self.high,
                              low_open=self.low_open, text=text)

    @property
    def range(self) -> Tuple[str, float, float, bool]:
        """``(unit, low, high, low_open)``: the form of the tables that predate the vocabulary."""
        return (self.unit, self.low, self.high, self.low_open)

    @property
    def si_name(self) -> str:
        """The quantity in SI units this one gives: :attr:`sets` for a view in another unit
        (``landing_angle`` for ``landing_angle_deg``), else :attr:`name` itself."""
        return self.sets if self.sets is not None and self.factor != 1.0 else self.name

    @property
    def cli_name(self) -> str:
        """The name as the command line spells it, with ``-`` for ``_`` (``relative-stiffness``)."""
        return self.name.replace("_", "-")


def _core(name: str, unit: str, low: float, high: float, description: str, flag: str, metavar: str, *,
          low_open: bool = True, aliases: Tuple[str, ...] = (), step_scale: Any = None,
          fit_range: Optional[Tuple[float, float]] = None, fit_log: bool = True) -> ParameterSpec:
    return ParameterSpec(name, unit, low, high, low_open, description=description, step_scale=step_scale,
                         aliases=aliases, flag=flag, metavar=metavar, fit_range=fit_range, fit_log=fit_log)


# The calibration's boxes: Krel 2-200 (human running is about 10-40; the paper uses 20-25), k 1-1000 kN/m,
# c 1,000-100,000 (1/20 to 5 times the paper's 20,000), beta 50-80 deg (the paper's 65 +/- 15).
#: The six parameters every model of this family has, in vector order (the fields of Parameters).
CORE_PARAMETERS: Tuple[ParameterSpec, ...] = (
    _core("mass", "kg", 0.0, 1e5, "body mass m", "--mass", "KG", aliases=("m",)),
    _core("gravity", "m/s^2", 0.0, 1e3, "gravitational acceleration g", "--gravity", "M/S2", aliases=("g",)),
    _core("stiffness", "N/m", 0.0, 1e9, "leg stiffness k", "--stiffness", "N/M", aliases=("k",),
          fit_range=(1e3, 1e6)),
    _core("damping", "Ns/m^2 (bilinear) or Ns/m (linear)", 0.0, 1e9, "leg damping coefficient c", "--damping",
          "NS/M2", low_open=False, aliases=("c",), step_scale=20000.0, fit_range=(1e3, 1e5)),
    _core("leg_length", "m", 0.0, 100.0, "rest leg length l0", "--leg-length", "M", aliases=("l0",)),
    _core("landing_angle", "rad", 0.0, math.pi / 2, "leg landing angle beta from the horizontal", "", "",
          aliases=("beta",), step_scale=1.0, fit_range=(math.radians(50.0), math.radians(80.0)), fit_log=False),
)
_CORE = {s.name: s for s in CORE_PARAMETERS}
#: Krel = k l0 / (m g) (eq 5): gives the stiffness k = m g Krel / l0 (eq 6) at the given m, g, l0.
RELATIVE_STIFFNESS = ParameterSpec(
    "relative_stiffness", "(dimensionless)", 0.0, 1e6, description="relative leg stiffness Krel = k l0/(m g), eq 5",
    aliases=("krel",), flag="--relative-stiffness", metavar="KREL", sets="stiffness", fit_range=(2.0, 200.0))
_DEG = math.pi / 180.0
#: The landing angle in degrees: the command line's unit for it (its range is the landing angle's, in degrees).
LANDING_ANGLE_DEG = ParameterSpec(
    "landing_angle_deg", "deg", _CORE["landing_angle"].low / _DEG, _CORE["landing_angle"].high / _DEG,
    description="leg landing angle beta from the horizontal, in degrees", aliases=("beta_deg",),
    flag="--landing-angle-deg", metavar="DEG", sets="landing_angle", factor=_DEG)
#: The target average running speed; ``default`` the speed of the paper's nominal gait.
SPEED = ParameterSpec("speed", "m/s", 0.0, 100.0, default=3.0, description="target average speed",
                      aliases=("v",), flag="--speed", metavar="M/S")
#: The target system energy of a gait solved with the energy given (:attr:`GaitEquations.given` ``"energy"``): kinetic,
#: potential (above the ground) and spring energy at touchdown, the passive SLIP's family parameter.
ENERGY = ParameterSpec("energy", "J", 0.0, 1e7, description="target system energy at touchdown (kinetic, potential, "
                       "spring)", aliases=("system_energy",), flag="--energy", metavar="J")
#: Every model's part of the vocabulary, in its order: the core parameters with the derived quantities next to
#: the one they set, then the speed.
_COMMON: Tuple[ParameterSpec, ...] = (
    _CORE["mass"], _CORE["gravity"], _CORE["stiffness"], RELATIVE_STIFFNESS, _CORE["damping"], _CORE["leg_length"],
    _CORE["landing_angle"], LANDING_ANGLE_DEG, SPEED, ENERGY)


def _own(model: Any) -> Tuple[ParameterSpec, ...]:
    return tuple(getattr(model, "extra_parameters", ())) if model is not None else ()


def vocabulary(model: Any = None) -> Dict[str, ParameterSpec]:
    """Every quantity of ``model``'s gaits by canonical name: the core parameters, the relative stiffness, the
    landing angle in degrees, the speed, then the model's own parameters (its ``extra_parameters``).

    Parameters
    ----------
    model : GaitModel, optional
        Whose own parameters are added; default None: the paper's model (it has none).
    """
    out = {s.name: s for s in _COMMON}
    for s in _own(model):
        if s.name in out:
            raise ParameterError(f"the model's own parameter {s.name!r} repeats a parameter of every model")
        out[s.name] = s
    return out


def check_quantity(name: str, value: Any, unit: str, *, label: str = "", **bounds: Any) -> float:
    """:func:`~hipslip_casadi.validation.check_real` of quantity ``name``'s ``value`` in ``unit``, its range error
    ending with :func:`unit_hint` (a landing angle given in degrees to what takes rad is told how to give it).

    Parameters
    ----------
    name : str
        The quantity's canonical name.
    value : object
        The value to check.
    unit : str
        Its unit, for the message.
    label : str
        Name in the message; default ``""``: ``name``.
    **bounds
        ``low``, ``high``, ``low_open``, ``high_open``, ``text`` as :func:`check_real` takes them.
    """
    try:
        return check_real(label or name, value, unit, **bounds)
    except ParameterError as err:
        hint = unit_hint(name, value)
        if not hint:
            raise
        raise ParameterError(f"{err}{hint}") from None


def unit_hint(name: str, value: Any) -> str:
    """What to add to the range error of SI quantity ``name`` when ``value`` looks given in degrees, the unit of
    its degree view: too large for an angle in rad, a plausible one in degrees (65 for the landing angle);
    ``""`` otherwise.

    Parameters
    ----------
    name : str
        The quantity's canonical name (``landing_angle``).
    value : object
        The value refused.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return ""
    for view in _COMMON:
        if view.sets == name and view.unit == "deg" and _CORE[name].high < value < view.high:  # no angle in rad
            si = value * view.factor
            return (f"; the API takes {_CORE[name].unit}: for {value:g} {view.unit} give "
                    f"{name}=math.radians({value:g}) (= {si:.6g}); {view.unit} are the command line's "
                    f"({view.flag})")
    return ""


def _spelling(text: str) -> str:
    return text.strip().lower().replace("-", "_")


def lookup_parameter(text: Any, model: Any = None) -> Optional[str]:
    """The canonical name ``text`` spells in ``model``'s :func:`vocabulary`, or None.

    Parameters
    ----------
    text : object
        A name as given: the canonical name, its command-line spelling with ``-`` for ``_`` or an alias
        (``Krel``, ``beta_deg``, ``l0``), any case, surrounding blanks ignored. Anything but a str is None.
    model : GaitModel, optional
        Whose own parameters (and their aliases) are also known; default the paper's model.
    """
    if not isinstance(text, str):
        return None
    vocab = vocabulary(model)
    if text in vocab:  # a model's own parameter may have capitals
        return text
    key = _spelling(text)
    for spec in vocab.values():
        if key == _spelling(spec.name) or key in (_spelling(a) for a in spec.aliases):
            return spec.name
    return None


def resolve_parameter(text: Any, model: Any = None, *, among: Optional[Iterable[str]] = None,
                      what: str = "parameter") -> str:
    """The canonical name of ``text`` (:func:`lookup_parameter`), or ParameterError naming the valid names.

    Parameters
    ----------
    text : object
        A name as given (see :func:`lookup_parameter`).
    model : GaitModel, optional
        Whose own parameters are also accepted; default the paper's model.
    among : iterable of str, optional
        The canonical names this use accepts (a continuation: not the degree view); default the whole
        vocabulary.
    what : str
        What the name is, for the message (``"parameter"``, ``"free parameter"``).

    Raises
    ------
    ParameterError
        ``text`` names no quantity of ``among``: one line listing them, with the closest as a hint.
    """
    names = tuple(vocabulary(model) if among is None else among)
    name = lookup_parameter(text, model)
    if name is None or name not in names:
        hint = did_you_mean(_spelling(text), names) if isinstance(text, str) else ""
        raise ParameterError(f"{what} must be one of {', '.join(names)}; got {str(text)!r}{hint}")
    return name


def parameter_spec(name: Any, model: Any = None) -> ParameterSpec:
    """The :class:`ParameterSpec` of a quantity by any of its names (:func:`resolve_parameter`).

    Parameters
    ----------
    name : str
        Its canonical name, command-line spelling or an alias.
    model : GaitModel, optional
        Whose own parameters are also known; default the paper's model.
    """
    return vocabulary(model)[resolve_parameter(name, model)]


def free_parameter_specs() -> Tuple[ParameterSpec, ...]:
    """The quantities a calibration can fit (those with a ``fit_range``), in vocabulary order."""
    return tuple(s for s in _COMMON if s.fit_range is not None)


def option_of(name: str, model: Any = None) -> str:
    """The command-line option that gives quantity ``name`` (its own ``flag``, or its view's: the landing angle
    is given as ``--landing-angle-deg``); ``""`` for a model's own parameter (``--set``).

    Parameters
    ----------
    name : str
        A canonical name of :func:`vocabulary`.
    model : GaitModel, optional
        Whose own parameters are also known; default the paper's model.
    """
    vocab = vocabulary(model)
    spec = vocab[name]
    if spec.flag:
        return spec.flag
    return next((v.flag for v in vocab.values() if v.si_name == name and v.flag), "")
