"""Solves in lock step (hipslip_casadi.gait.lockstep.drive_lanes): the steps of each solve stated once and driven
together, every gait and every failure the one its solve finds alone (only the wall times differ)."""

import math

import numpy as np
import pytest

from hipslip_casadi import GaitGuess, GaitNotFoundError, Parameters
from hipslip_casadi.backends import solve_gait, solve_gait_steps
from hipslip_casadi.gait.homotopy import drive
from hipslip_casadi.gait.lockstep import drive_lanes
from hipslip_casadi.sweep.executors import _neighbour_failed_options

from hipslip_casadi.parameters import NOMINAL_GRAVITY as G0

M0 = 63.3
FIXED = dict(damping=20_000.0, landing_angle=math.radians(65))


@pytest.fixture(autouse=True)
def _compiler(c_compiler):
    """Every test here needs the compiled code (skipped, with the reason, where no C compiler works)."""


def _params(krel, g, m):
    return Parameters(mass=m * M0, gravity=g * G0, stiffness=krel * m * M0 * g * G0, **FIXED)


def _same(a, b):
    """Whether two outcomes are the same: a GaitResult field for field but its solve time, an error of the same
    type, message and best residual."""
    if isinstance(a, BaseException) or isinstance(b, BaseException):
        return (type(a) is type(b) and str(a) == str(b)
                and (a.best_residual == b.best_residual or (math.isnan(a.best_residual) and math.isnan(b.best_residual))))
    da, db = a.to_dict(), b.to_dict()
    da.pop("wall_time"), db.pop("wall_time")
    return da == db


def _cases():
    """(params, speed, initial guess, extra solve arguments): gaits from the reference, from a neighbour and from
    a guess; points without one (no flight phase at 1.5 g0 and Krel 10, walked to from the reference and from a
    neighbour as a sweep retries them); a guess whose residual is NaN."""
    near = solve_gait(_params(20, 1.0, 1.0), 3.0, backend="batched")
    edge = solve_gait(_params(15, 12.030157894736844 / G0, 0.8), 3.0, backend="batched",
                      initial_guess=GaitGuess(153.05, 3.266, -0.776, 0.2438))  # near the end of the running gaits
    failed = _neighbour_failed_options("batched", near.equations)
    return [
        (_params(20, 1.0, 1.0), 3.0, None, {}),
        (_params(21, 1.05, 1.0), 3.0, near, {}),
        (_params(25, 0.6, 1.3), 3.0, near, {}),
        (_params(20, 1.0, 1.1), 3.2, GaitGuess(210.0, 3.2, -0.6, 0.25), {}),
        (_params(10, 1.5, 0.8), 3.0, None, failed),
        (_params(10, 1.5, 0.8), 3.0, edge, {}),
        (_params(11, 1.4, 0.8), 3.0, edge, failed),
        (_params(20, 1.0, 1.0), 3.0, GaitGuess(210.0, 3.0, 0.6, 3.0), {}),  # a 3 s stance: a NaN residual
    ]


def _outcome(steps):
    try:
        return drive(steps)
    except GaitNotFoundError as err:
        return err


def test_solves_in_lock_step_are_the_solves_alone():
    cases = _cases()
    alone = [_outcome(solve_gait_steps(p, v, initial_guess=g, backend="batched", **kw)) for p, v, g, kw in cases]
    together = drive_lanes([solve_gait_steps(p, v, initial_guess=g, backend="batched", **kw) for p, v, g, kw in cases])
    kinds = [type(x).__name__ for x in alone]
    assert kinds.count("GaitResult") >= 4 and len(set(kinds)) >= 3, kinds  # gaits and two kinds of failure
    for a, b, case in zip(alone, together, cases):
        assert _same(a, b), (case, a, b)
    # and the one-by-one drive is solve_gait itself
    p, v, g, kw = cases[1]
    assert _same(alone[1], solve_gait(p, v, initial_guess=g, backend="batched", **kw))


def test_an_error_that_is_not_a_failure_ends_only_its_own_steps():
    """A step that raises something else than a gait's failure (here a TypeError of the caller's steps) is that
    item's outcome; the others finish as alone."""
    p, v, g, kw = _cases()[0]

    def broken():
        yield from solve_gait_steps(p, v, backend="batched")
        raise TypeError("the caller's own error")

    got = drive_lanes([broken(), solve_gait_steps(p, v, backend="batched")])
    assert isinstance(got[0], TypeError) and _same(got[1], solve_gait(p, v, backend="batched"))
