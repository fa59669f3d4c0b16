"""The chi-square distribution the fit's statistics need: its 95% quantile with one degree of freedom and its
upper tail (the p-value of a fit)."""

from __future__ import annotations

import math

from ..validation import check_int, check_real

__all__ = ["CHI2_95", "chi_square_survival"]

#: chi^2 - chi^2_min of the 95% profile-likelihood interval of one parameter (the chi^2(1) quantile 3.8415).
CHI2_95 = 3.841458820694124


def chi_square_survival(x: float, k: int) -> float:
    """P(X >= x) for X ~ chi^2 with k degrees of freedom: the regularised upper incomplete gamma Q(k/2, x/2).

    Series for x < a + 1, continued fraction (modified Lentz) otherwise, to 1e-14 relative.
    """
    x = check_real("x", x, low=0.0, low_open=False)
    k = check_int("k", k, 1, 10 ** 6)
    a, z = 0.5 * k, 0.5 * x
    if z == 0.0:
        return 1.0
    log_front = a * math.log(z) - z - math.lgamma(a)
    if z < a + 1.0:
        term = total = 1.0 / a
        n = a
        while abs(term) > 1e-16 * abs(total):
            n += 1.0
            term *= z / n
            total += term
        return max(0.0, 1.0 - total * math.exp(log_front))
    tiny = 1e-300
    b = z + 1.0 - a
    c, d = 1.0 / tiny, 1.0 / b
    h = d
    for i in range(1, 10_000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h * math.exp(log_front)
