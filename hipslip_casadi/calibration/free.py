"""The parameters a calibration can fit: their units and search box, and the checks of the values and names given.

The one table of them is :data:`FREE_PARAMETERS`; every other module of the calibration reads it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Dict, Literal, Tuple, Union, get_args

from ..exceptions import ParameterError, describe_values  # describe_values: re-exported, one format
from ..vocabulary import check_quantity, free_parameter_specs, resolve_parameter

__all__ = ["FreeParameter", "FREE_PARAMETERS", "StiffnessLaw", "STIFFNESS_LAWS", "check_values", "check_free", "describe_values"]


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


#: The parameters a calibration can fit, with the box the search explores: each quantity of the vocabulary with a
#: ``fit_range`` (:func:`hipslip_casadi.vocabulary.free_parameter_specs`, where the boxes are stated with their
#: reasons), its unit and ``fit_log``. A best fit on an edge is reported as out of reach, not as a fit.
FREE_PARAMETERS = {s.name: FreeParameter(s.name, s.unit, s.fit_log, *(s.fit_range or (math.nan, math.nan)))
                   for s in free_parameter_specs()}  # free_parameter_specs gives only specs with a fit_range
#: How the leg stiffness follows the condition: one relative stiffness (k = m g Krel / l0, eq 6) or one stiffness k.
StiffnessLaw = Literal["relative_stiffness", "stiffness"]
#: The stiffness laws, :data:`StiffnessLaw`'s values.
STIFFNESS_LAWS: Tuple[StiffnessLaw, ...] = get_args(StiffnessLaw)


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
    for text, v in values.items():
        name = resolve_parameter(text, among=FREE_PARAMETERS, what=f"{what}: parameter")
        spec = FREE_PARAMETERS[name]
        out[name] = check_quantity(name, v, spec.unit, low=spec.low, high=spec.high, low_open=False,
                                   high_open=False)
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
    names = tuple(resolve_parameter(f, among=FREE_PARAMETERS, what="free parameter") for f in names)
    if len(set(names)) != len(names):
        raise ParameterError(f"free names a parameter twice: {', '.join(names)}")
    if all(law in names for law in STIFFNESS_LAWS):
        raise ParameterError("free: fit relative_stiffness or stiffness, not both")
    return names

