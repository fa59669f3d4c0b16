"""One rule for the verdicts the reports state: whether a model curve *follows* a data set, and how a
reported number is rounded.

**Follows.** Over the informative conditions only (a reference condition that is 100% by definition in model
and data alike carries no information and is left out), the statistic is the RMS of the standardised
differences, ``R = sqrt(mean(((model - mean) / sem)^2))``. Its own uncertainty comes from the data's: each
mean is uncertain by its s.e.m., so each standardised difference by 1, and to first order
``sd(R) = sqrt(sum(z_i^2)) / (n R) = 1 / sqrt(n)`` for n conditions (independent of the differences).
The 95% interval is ``R ± Z95 / sqrt(n)`` (clipped at 0). Three outcomes against the limit:
:data:`HOLDS` when the whole interval is at or below it, :data:`FAILS` when the whole interval is above
it, :data:`BORDERLINE` when the limit lies inside the interval (the data cannot tell). Every study and
report that says a setting "follows" a figure's data decides it here (:func:`follow_verdict`).

**Rounding.** A reported value is rounded once, half to even, from its stored number (the shortest
decimal that reads back as the same float), so a value that is a tie at the printed digit prints the same
in every run (:func:`round_half_even`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import ROUND_HALF_EVEN, Decimal, localcontext
from fractions import Fraction
from typing import Iterable, Mapping, Optional, Sequence, Tuple, Union

__all__ = ["FOLLOW_LIMIT", "HOLDS", "FAILS", "BORDERLINE", "OUTCOMES", "Z95", "Verdict", "follow_verdict",
           "round_half_even", "combine_all", "combine_any"]

#: A model curve follows the data when the RMS of (model - mean) / s.e.m. over the informative conditions is
#: at most this: on average within two standard errors of the mean.
FOLLOW_LIMIT = 2.0
#: The two-sided 95% point of the standard normal distribution (the statistic's interval).
Z95 = 1.959963984540054
#: The outcome when the whole interval is at or below the limit: the model follows the data.
HOLDS = "holds"
#: The outcome when the whole interval is above the limit: the model does not follow the data.
FAILS = "fails"
#: The outcome when the limit lies inside the interval: the data cannot tell.
BORDERLINE = "borderline"
#: The three outcomes of the rule.
OUTCOMES = (HOLDS, FAILS, BORDERLINE)


@dataclass(frozen=True)
class Verdict:
    """Whether a model curve follows a data set (:func:`follow_verdict`).

    Attributes
    ----------
    statistic : float
        RMS of (model - mean) / s.e.m. over ``conditions`` (in s.e.m.).
    low, high : float
        Its 95% interval, ``statistic ± Z95 / sqrt(n)``, the lower end clipped at 0.
    limit : float
        The limit the statistic is compared with.
    outcome : str
        :data:`HOLDS` (``high <= limit``), :data:`FAILS` (``low > limit``) or :data:`BORDERLINE`.
    conditions : tuple of str
        The informative conditions compared.
    rms_points : float
        RMS of (model - mean) over ``conditions``, in the data's unit (percentage points).
    """

    statistic: float
    low: float
    high: float
    limit: float
    outcome: str
    conditions: Tuple[str, ...]
    rms_points: float

    @property
    def follows(self) -> Optional[bool]:
        """True (holds), False (fails) or None (borderline)."""
        return {HOLDS: True, FAILS: False}.get(self.outcome)

    def text(self) -> str:
        """The verdict as the reports state it: statistic, interval, limit, outcome."""
        return (f"RMS {self.statistic:.2f} s.e.m. (95%: {self.low:.2f}-{self.high:.2f}; "
                f"{len(self.conditions)} conditions) against {self.limit:g}: {self.outcome}")


def follow_verdict(model: Mapping[str, float], mean: Mapping[str, float], sem: Mapping[str, float],
                   conditions: Iterable[str], *, reference: Optional[str] = "100/100",
                   limit: float = FOLLOW_LIMIT) -> Verdict:
    """Whether ``model`` follows the data ``mean`` ± ``sem`` over ``conditions`` (see the module docstring).

    Parameters
    ----------
    model : Mapping[str, float]
        ``{condition: model value}``, in the data's unit (e.g. % of the reference condition).
    mean : Mapping[str, float]
        ``{condition: measured mean}``.
    sem : Mapping[str, float]
        ``{condition: standard error of the mean}``, each > 0.
    conditions : iterable of str
        The conditions of the comparison (a figure's); ``reference`` among them is left out.
    reference : str or None
        The condition that is 100% by definition in model and data (no information), left out of the
        statistic; None keeps every condition. Default ``"100/100"``.
    limit : float
        The RMS limit in s.e.m. Default :data:`FOLLOW_LIMIT`.

    Returns
    -------
    Verdict

    Raises
    ------
    ValueError
        If no informative condition is left, a value is not finite, an s.e.m. is not > 0, or the limit is
        not > 0.
    """
    conds = tuple(c for c in conditions if c != reference)
    if not conds:
        raise ValueError("conditions: no informative condition to compare (only the reference was given)")
    if not (math.isfinite(limit) and limit > 0):
        raise ValueError(f"limit must be a finite number > 0, got {limit!r}")
    d, z = [], []
    for c in conds:
        m, x, s = float(model[c]), float(mean[c]), float(sem[c])
        if not (math.isfinite(m) and math.isfinite(x)):
            raise ValueError(f"condition {c}: model {m!r} and mean {x!r} must be finite")
        if not (math.isfinite(s) and s > 0):
            raise ValueError(f"condition {c}: sem must be a finite number > 0, got {s!r}")
        d.append(m - x)
        z.append((m - x) / s)
    n = len(conds)
    stat = math.sqrt(sum(v * v for v in z) / n)
    half = Z95 / math.sqrt(n)
    low, high = max(0.0, stat - half), stat + half
    outcome = HOLDS if high <= limit else FAILS if low > limit else BORDERLINE
    return Verdict(stat, low, high, float(limit), outcome, conds, math.sqrt(sum(v * v for v in d) / n))


def combine_all(outcomes: Sequence[Optional[bool]]) -> Optional[bool]:
    """Three-valued AND of verdicts: False if any is False, True if all are True, else None.

    Parameters
    ----------
    outcomes : sequence of bool or None
        Verdicts' :attr:`Verdict.follows` (True, False, None = borderline), or their negations.
    """
    if any(o is False for o in outcomes):
        return False
    return True if all(o is True for o in outcomes) else None


def combine_any(outcomes: Sequence[Optional[bool]]) -> Optional[bool]:
    """Three-valued OR of verdicts: True if any is True, False if all are False, else None.

    Parameters
    ----------
    outcomes : sequence of bool or None
        As in :func:`combine_all`.
    """
    if any(o is True for o in outcomes):
        return True
    return False if all(o is False for o in outcomes) else None


def round_half_even(value: Union[float, int, Fraction, Decimal], digits: int = 1) -> str:
    """``value`` rounded once to ``digits`` decimals, half to even, as text.

    A float is read as its shortest round-trip decimal (``repr``), the number that is stored and written,
    so the nearest double to a tie (20.85) rounds as the tie it stands for (20.8), in every run alike;
    a Fraction or Decimal is rounded exactly.

    Parameters
    ----------
    value : float, int, Fraction or Decimal
        The stored value; NaN and infinities are returned as ``"nan"``, ``"inf"``, ``"-inf"``.
    digits : int
        Decimals kept, >= 0. Default 1.

    Returns
    -------
    str
        The rounded value (``"-0.0"`` is written ``"0.0"``).

    Raises
    ------
    ValueError
        If ``digits`` is negative or not an integer.
    """
    if isinstance(digits, bool) or not isinstance(digits, int) or digits < 0:
        raise ValueError(f"digits must be an integer >= 0, got {digits!r}")
    if isinstance(value, Fraction):  # exact to 80 digits: a non-terminating decimal is never a tie
        with localcontext() as ctx:
            ctx.prec = 80
            dec = Decimal(value.numerator) / Decimal(value.denominator)
    elif isinstance(value, Decimal):
        dec = value
    else:
        f = float(value)
        if not math.isfinite(f):
            return repr(f)
        dec = Decimal(repr(f))
    q = dec.quantize(Decimal(1).scaleb(-digits), rounding=ROUND_HALF_EVEN)
    if q == 0:
        q = abs(q)
    return f"{q:.{digits}f}"
