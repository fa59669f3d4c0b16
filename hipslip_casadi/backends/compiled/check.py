"""The compiled check's step doubling as one CasADi call: the stride at twice the steps and what the check
reads of it, in generated code.

The check under the model's own rules of a compiled candidate
(:meth:`~hipslip_casadi.backends.compiled.CompiledBackend.model_check`) re-evaluates
the stride with ``2N`` steps and compares it with the ``N``-step evaluation the
verification already has. :func:`step_doubling_function` states that comparison,
on the ``2N``-step library's ``check`` function (the stride without sensitivities:
the same values as ``details``, bit for bit), as one MX function generated
into that library (:func:`~hipslip_casadi.backends.compiled.generate_source`):

* the error estimate of the finer residual (6th order: ``|r_2N - r_N| / 63``, times
  :data:`STEP_DOUBLING_SAFETY`), added to ``|r_2N|``: periodicity and speed;
* the node values in body weights, their value error (the same estimate on the
  liftoff force at the common nodes), and the dense Hermite check of the liftoff
  force and the peak of the vertical force (:func:`.dense.summary_function`);
* the liftoff beside the stance time (one Newton step on the last node);
* the work quadratures at twice the steps, and whether the hip power may change sign in stance (its cubic
  Hermite interpolant on the nodes is not certified of one sign: max(P, 0) may have a kink the fixed steps
  cross).

It replaced the same arithmetic in NumPy, whose per-operation overhead was a visible share of a warm gait;
``tests/test_fast_path.py::test_compiled_step_doubling_is_its_numpy_statement``
holds it to a NumPy statement of those formulas, bit for bit, on real gaits.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from .dense import summary_function

__all__ = ["STEP_DOUBLING_SAFETY", "StepDoubling", "step_doubling_function", "step_doubling_name", "step_doubling_of"]

#: Safety factor on the step-doubling error estimate of the compiled check.
STEP_DOUBLING_SAFETY = 4.0


class StepDoubling(NamedTuple):
    """What the step-doubling check reads (forces in body weights, times in s)."""

    finite: bool  #: every estimate and node value is finite (NaN and inf propagate through their sum)
    first_force: float  #: the liftoff force at touchdown, 2N steps
    last_rate: float  #: its rate along the scaled stance time at the imposed liftoff
    model_residual: float  #: the largest estimated model residual (periodicity vx, vy and the speed)
    liftoff_shift: float  #: the located liftoff minus the stance time (one Newton step on the last node)
    suspect: bool  #: an interval before the last is not certified positive
    min_interior: float
    error_bound: float
    peak: float  #: largest interpolated liftoff force
    peak_vertical: float  #: largest interpolated vertical force
    positive_work: float  #: J, 2N steps
    residual: tuple  #: the 2N-step residual's first three rows
    power_may_change_sign: bool  #: the hip power is not certified of one sign on the nodes' interpolant
    net_work: float  #: J, 2N steps
    damper_dissipation: float  #: J, 2N steps


def step_doubling_name(steps: int) -> str:
    """The name of :func:`step_doubling_function` in the library of ``steps`` steps."""
    return f"hipslip_step_doubling_{steps}"


def step_doubling_function(check: ca.Function, steps: int) -> ca.Function:
    """The step-doubling comparison on the ``steps``-step ``check`` against a ``steps / 2``-step evaluation.

    ``(w, p, speed, r_coarse[3], f_coarse[steps/2 + 1], weight) -> check[17]``: the fields of
    :class:`StepDoubling` in order (the residual as three entries); ``weight`` is m g (N).

    Parameters
    ----------
    check : casadi.Function
        The ``check`` function of :func:`.statement.symbolic_functions` at ``steps`` steps (the outputs of
        :data:`.statement.CHECK_OUTPUTS`).
    steps : int
        Its step count, even.
    """
    if steps % 2:
        raise ValueError(f"step doubling needs an even step count, got {steps}")
    w, speed, weight = ca.MX.sym("w", 4), ca.MX.sym("speed"), ca.MX.sym("weight")
    p = ca.MX.sym("p", check.size1_in(1))
    r1 = ca.MX.sym("r_coarse", 3)
    f1_raw = ca.MX.sym("f_coarse", steps // 2 + 1)
    out = dict(zip(check.name_out(), check(w, p, speed)))
    r2 = out["residual"][:3]
    est = ca.fabs(r2) + STEP_DOUBLING_SAFETY * ca.fabs(r2 - r1) / 63.0
    f2 = out["node_liftoff_force"] / weight
    d2 = out["node_liftoff_force_rate"] / weight
    f1 = f1_raw / weight
    Fy = out["node_vertical_force"] / weight
    dFy = out["node_vertical_force_rate"] / weight
    # every input the check reads: NaN and inf propagate through the sum (mmax and mmin would skip a NaN)
    total = ca.sum1(est) + ca.sum1(f2) + ca.sum1(d2) + ca.sum1(f1) + ca.sum1(Fy) + ca.sum1(dFy)
    finite = ca.fabs(total) < ca.inf  # False for NaN and inf
    value_error = STEP_DOUBLING_SAFETY * ca.mmax(ca.fabs(f2[::2] - f1)) / 63.0
    dense = summary_function(steps)(f2, d2, Fy, dFy, value_error)
    shift = -f2[-1] / d2[-1] * w[3]
    # the fixed steps integrate max(P, 0) across a kink where the hip power changes sign: the CVODES check
    # then splits the positive work there. One sign is certified as by the CVODES check (the cubic Hermite
    # interpolant of an interval is within 4/27 (|d0| + |d1|) h of its nodes' range); without that, hand over
    P, dP = out["node_power"], out["node_power_rate"]
    slack = (4.0 / 27.0 / steps) * (ca.fabs(dP[:-1]) + ca.fabs(dP[1:]))
    one_sign = ca.logic_or(ca.mmin(ca.fmin(P[:-1], P[1:]) - slack) > 0, ca.mmax(ca.fmax(P[:-1], P[1:]) + slack) < 0)
    sign_change = ca.logic_not(one_sign)
    values = ca.vertcat(finite, f2[0], d2[-1], ca.mmax(est), shift, dense, out["positive_work"], r2, sign_change,
                        out["net_work"], out["damper_dissipation"])
    return ca.Function(step_doubling_name(steps), [w, p, speed, r1, f1_raw, weight], [ca.densify(values)],
                       ["w", "p", "speed", "r_coarse", "f_coarse", "weight"], ["check"])


def step_doubling_of(out: Any) -> StepDoubling:
    """The :class:`StepDoubling` of the function's output vector.

    Parameters
    ----------
    out : array_like of 17 floats
        The output of :func:`step_doubling_function`.
    """
    v = np.asarray(out, float).tolist()
    return StepDoubling(bool(v[0]), v[1], v[2], v[3], v[4], bool(v[5]), v[6], v[7], v[8], v[9], v[10],
                        tuple(v[11:14]), bool(v[14]), v[15], v[16])
