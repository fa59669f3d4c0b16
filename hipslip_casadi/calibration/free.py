"""The parameters a calibration can fit: their units and search box, and the checks of the values and names given.

The one table of them is :data:`FREE_PARAMETERS`; every other module of the calibration reads it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Dict, Tuple, Union

from ..exceptions import ParameterError
from ..validation import check_real

__all__ = ["FreeParameter", "FREE_PARAMETERS", "STIFFNESS_LAWS", "check_values", "check_free", "describe_values"]


@dataclass(frozen=True)
class FreeParameter:
    """A parameter the calibration can fit.

    Attributes
    ----------
    name : str
    unit : str
    log : bool
        The search runs in ln(value) (a positive parameter) rather than in the value.
    low, high : float
        The search box (SI units). A best fit on its edge is out of reach
        (:class:`~hipslip_casadi.exceptions.TargetOutOfReachError`).
    """

    name: str
    unit: str
    log: bool
    low: float
    high: float


#: The parameters a calibration can fit, with the box the search explores: Krel 2-200 (human running is
#: about 10-40; the paper uses 20-25), k 1-1000 kN/m, c 1,000-100,000 (1/20 to 5 times the paper's 20,000),
#: beta 50-80 deg (the paper's 65 +/- 15). A best fit on an edge is reported as out of reach, not as a fit.
FREE_PARAMETERS = {
    "relative_stiffness": FreeParameter("relative_stiffness", "(dimensionless)", True, 2.0, 200.0),
    "stiffness": FreeParameter("stiffness", "N/m", True, 1e3, 1e6),
    "damping": FreeParameter("damping", "Ns/m^2 (bilinear) or Ns/m (linear)", True, 1e3, 1e5),
    "landing_angle": FreeParameter("landing_angle", "rad", False, math.radians(50.0), math.radians(80.0)),
}
#: How the leg stiffness follows the condition: one relative stiffness (k = m g Krel / l0, eq 6) or one stiffness k.
STIFFNESS_LAWS = ("relative_stiffness", "stiffness")


def check_values(values: Mapping[str, float], what: str = "start") -> Dict[str, float]:
    """Values of free parameters, each name one of :data:`FREE_PARAMETERS` and each value inside its search box.

    Parameters
    ----------
    values : mapping
        ``{name: value}`` (SI; the landing angle in rad).
    what : str
        What the values are, for the error message (e.g. ``"start"``, ``"parameters"``).

    Returns
    -------
    dict
        The values as floats, in the order given.

    Raises
    ------
    ParameterError
        Not a mapping, an unknown name, a value outside its box, or both stiffness laws given.
    """
    if not isinstance(values, Mapping):
        raise ParameterError(f"{what} must be a mapping of parameter names to numbers, got {type(values).__name__}")
    out = {}
    for name, v in values.items():
        spec = FREE_PARAMETERS.get(name)
        if spec is None:
            raise ParameterError(f"{what}: parameter must be one of {', '.join(FREE_PARAMETERS)}, got {name!r}")
        out[name] = check_real(name, v, spec.unit, low=spec.low, high=spec.high, low_open=False, high_open=False)
    if all(law in out for law in STIFFNESS_LAWS):
        raise ParameterError(f"{what}: give relative_stiffness or stiffness, not both")
    return out


def check_free(free: Union[str, Iterable[str]]) -> Tuple[str, ...]:
    """The names of the parameters to fit, each one of :data:`FREE_PARAMETERS`, once, and one stiffness law at most.

    Parameters
    ----------
    free : sequence of str, or str
        The names, or one comma-separated string of them.

    Returns
    -------
    tuple of str

    Raises
    ------
    ParameterError
        Not a sequence of names, none, an unknown one, one twice, or both stiffness laws.
    """
    if isinstance(free, str):
        free = tuple(f.strip() for f in free.split(",") if f.strip())
    try:
        names = tuple(free)
    except TypeError:
        raise ParameterError(f"free must be a sequence of parameter names, got {free!r}") from None
    if not names:
        raise ParameterError(f"free must name at least one of {', '.join(FREE_PARAMETERS)}")
    for f in names:
        if f not in FREE_PARAMETERS:
            raise ParameterError(f"free parameter must be one of {', '.join(FREE_PARAMETERS)}, got {f!r}")
    if len(set(names)) != len(names):
        raise ParameterError(f"free names a parameter twice: {', '.join(names)}")
    if all(law in names for law in STIFFNESS_LAWS):
        raise ParameterError("free: fit relative_stiffness or stiffness, not both")
    return names


def describe_values(values: Mapping[str, float]) -> str:
    """``"name = value, ..."`` of parameter values for a message (the landing angle in degrees).

    Parameters
    ----------
    values : mapping
        ``{name: value}`` (SI; the landing angle in rad).
    """
    return ", ".join(f"landing_angle = {math.degrees(v):.4g} deg" if k == "landing_angle" else f"{k} = {v:.6g}"
                     for k, v in values.items())
