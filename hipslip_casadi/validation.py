"""Input checks shared by the parameters, the option classes and the command line.

Each check returns the value in its canonical type or raises
:class:`~hipslip_casadi.exceptions.ParameterError` with a message that names
the input and its valid range or choices. A real number is anything :func:`float` converts that is not text, a bool or
complex (int, float, NumPy scalars, Fraction, Decimal); text is a number only
where the caller says so (``text=True``: command-line and configuration values).
A NumPy scalar or 0-d array is checked as the Python value it holds (``np.bool_``
as a bool, ``np.array(2.5)`` as 2.5); an array with dimensions is never a scalar.
"""

from __future__ import annotations

import difflib
import math
import numbers
from typing import Any, Iterable, Optional, Tuple, Type, TypeVar, Union

import numpy as np

from .exceptions import ParameterError

__all__ = [
    "check_real",
    "check_positive",
    "check_int",
    "check_bool",
    "check_choice",
    "check_instance",
    "check_count",
    "range_text",
    "did_you_mean",
]

#: The type :func:`check_instance` returns: the checked value is an instance of ``kind``.
T = TypeVar("T")


def range_text(low: Optional[float], high: Optional[float], unit: str = "", *, low_open: bool = True,
               high_open: bool = True) -> str:
    """The interval as it is written in messages, e.g. ``(0, 1e+05) kg`` or ``[0, inf)``.

    Parameters
    ----------
    low, high : float or None
        The ends; None for unbounded (written ``-inf`` / ``inf``, always open).
    unit : str
        Written after the interval; ``""`` for none.
    low_open, high_open : bool
        Whether each end is excluded (``(`` / ``)``) or included (``[`` / ``]``); both excluded by default.
    """
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    text = f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"
    return f"{text} {unit}" if unit else text


def _python_value(value: Any) -> Any:
    """The Python value of a NumPy scalar or 0-d array (``np.bool_(True)`` -> True), anything else as it is.

    So a NumPy value passes or fails a check as the Python value it holds does: NumPy's bool is no
    ``bool`` (nor a ``numbers`` type), and ``float()`` converts a bool, a 0-d array of text and, in older
    NumPy, an array of one element.
    """
    if isinstance(value, (np.generic, np.ndarray)) and np.ndim(value) == 0:
        return value.item()  # an np.longdouble stays itself (no Python type holds it): a numbers.Real
    return value


def _is_real(value: Any) -> bool:
    value = _python_value(value)
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_real(name: str, value: object, unit: str = "", *, low: Optional[float] = None, high: Optional[float] = None,
               low_open: bool = True, high_open: bool = True, text: bool = False) -> float:
    """Return ``value`` as a float in the range, or raise ParameterError naming ``name`` and the range.

    A real number is an int, a float or anything else :func:`float` converts
    that is not text, a bool or complex (numpy scalars, Fraction, Decimal); a
    NumPy scalar or 0-d array is checked as the Python value it holds, an array
    with dimensions is refused. An object whose conversion raises is refused
    (the message names the error).
    Text (``"63"``, ``b"63"``) is not a real number in the Python API; the
    command line converts its arguments with ``text=True``, which also accepts
    a ``str`` holding a decimal number (never bytes). ``-0`` is returned as ``0.0``.

    Parameters
    ----------
    name : str
        The parameter's name, used in the message.
    value : object
    unit : str
        Unit shown after the range ("" for none).
    low, high : float, optional
        The range; None for unbounded.
    low_open, high_open : bool
        Whether the ends are excluded (both are by default).
    text : bool
        Accept a ``str`` holding a number (command-line and configuration text).

    Raises
    ------
    ParameterError
        ``value`` is not a real number (or numeric text with ``text=True``), not
        finite or outside the range.
    """
    if type(value) is float:  # the common case, without the ABC checks
        v = value
    else:
        held = _python_value(value)
        why: Optional[str] = None  # set when value is not a real number: what float() raised, if that says more
        try:
            if isinstance(held, (bool, bytes, bytearray, memoryview, np.ndarray)) or (isinstance(held, str) and not text):
                raise TypeError
            if isinstance(held, numbers.Complex) and not isinstance(held, numbers.Real):
                raise TypeError
            try:
                v = float(held)  # type: ignore[arg-type]  # any object float() converts
            except OverflowError:  # an int beyond the float range: a real number, out of range
                v = math.inf
        except (TypeError, ValueError):
            why = ""
        except Exception as err:  # a broken __float__: the parameter is named, not a traceback from inside
            why = f" (float() raised {type(err).__name__}: {err})"
        if why is not None:
            rng = range_text(low, high, unit, low_open=low_open, high_open=high_open)
            raise ParameterError(f"{name} must be a real number in {rng}, got {_shown(value)}{why}") from None
    ok = math.isfinite(v)
    if ok and low is not None:
        ok = v > low if low_open else v >= low
    if ok and high is not None:
        ok = v < high if high_open else v <= high
    if not ok:
        rng = range_text(low, high, unit, low_open=low_open, high_open=high_open)
        raise ParameterError(f"{name} must be in {rng}, got {_shown(value)}")
    return v + 0.0  # -0.0 -> 0.0


def check_count(name: str, value: object, low: int, high: int, *, text: bool = False) -> int:
    """Return ``value`` as an int in ``[low, high]`` or raise ParameterError naming ``name`` and the range.

    Accepts an integral real number (``3``, ``3.0``) or, with ``text=True``,
    its decimal text (``"3"``, ``"1e3"``); fractional, huge or non-finite counts are refused.

    Parameters
    ----------
    name : str
        The input's name, used in the message.
    value : object
    low, high : int
        The range, both ends included.
    text : bool
        Accept a ``str`` holding the number (command-line and configuration text).
    """
    try:
        v = check_real(name, value, "", text=text)
    except ParameterError:
        v = math.nan
    if not (math.isfinite(v) and v == int(v) and low <= v <= high):
        raise ParameterError(f"{name} must be an integer in [{low}, {high}], got {_shown(value)}")
    return int(v)


def _shown(value, limit=60):
    """``repr(value)`` for one-line messages, shortened beyond ``limit`` characters."""
    try:
        text = repr(value)
    except Exception:  # an int too long to print (sys.get_int_max_str_digits), or a broken __repr__
        return "an integer too long to print" if isinstance(value, int) else f"a {type(value).__name__}"
    return text if len(text) <= limit else f"{text[:limit - 3]}... ({len(text)} characters)"


def check_positive(name: str, value: Any) -> float:
    """A positive finite number, as float.

    Parameters
    ----------
    name : str
        The input's name, used in the message.
    value : object
        A real number (not a bool) > 0 and finite; text is refused.
    """
    held = _python_value(value)
    if not _is_real(held) or not (math.isfinite(float(held)) and float(held) > 0):
        raise ParameterError(f"{name} must be a positive finite number, got {_shown(value)}")
    return float(held)


def check_int(name: str, value: Any, low: int, high: int) -> int:
    """An integer (not a bool, not a float) in ``[low, high]``.

    Parameters
    ----------
    name : str
        The input's name, used in the message.
    value : object
        An int (any ``numbers.Integral``).
    low, high : int
        The range, both ends included.
    """
    held = _python_value(value)
    if isinstance(held, bool) or not isinstance(held, numbers.Integral) or not low <= int(held) <= high:
        raise ParameterError(f"{name} must be an integer in [{low}, {high}], got {_shown(value)}")
    return int(held)


def check_bool(name: str, value: Any) -> bool:
    """True or False (not 0/1).

    Parameters
    ----------
    name : str
        The input's name, used in the message.
    value : object
    """
    held = _python_value(value)
    if not isinstance(held, bool):
        raise ParameterError(f"{name} must be True or False, got {_shown(value)}")
    return held


def check_choice(name: str, value: Any, choices: Iterable[str]) -> str:
    """One of ``choices`` (strings).

    Parameters
    ----------
    name : str
        The input's name, used in the message.
    value : object
        A str equal to one of ``choices``.
    choices : iterable of str
        The accepted values, listed in the message.
    """
    choices = tuple(choices)
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return value


def did_you_mean(text: Any, choices: Iterable[str]) -> str:
    """`` (did you mean 'X'?)`` for the choice closest to ``text`` (difflib's), or ``""`` when none is close.

    Parameters
    ----------
    text : object
        What was given (no hint unless a str).
    choices : iterable of str
        The accepted names.
    """
    if not isinstance(text, str):
        return ""
    close = difflib.get_close_matches(text, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_instance(name: str, value: Any, kind: Union[Type[T], Tuple[type, ...]], what: str = "") -> T:
    """``value`` if it is an instance of ``kind``; the message names the expected type (or ``what``).

    Parameters
    ----------
    name : str
        The input's name, used in the message.
    value : object
    kind : type or tuple of type
        The accepted type(s), as for :func:`isinstance`.
    what : str
        The expected type as the message writes it; default ``""``: the name(s) of ``kind``.
    """
    if not isinstance(value, kind):
        expected = what or (kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind))
        article = "an" if expected[:1].lower() in "aeiou" else "a"
        raise ParameterError(f"{name} must be {article} {expected}, got {type(value).__name__}")
    return value  # type: ignore[return-value]
