"""The compiled step doubling's liftoff is the gait layer's first zero of the liftoff force."""

import numpy as np
import pytest

from hipslip_casadi import Parameters
from hipslip_casadi.backends import backend_for
from hipslip_casadi.gait.liftoff import LiftoffSearch


@pytest.mark.parametrize("params", [Parameters(), Parameters(gravity=0.5 * 9.81)])
def test_step_doubling_liftoff_is_the_gait_layers_first_zero(c_compiler, params):
    """On a gait and on stance times 0.2 ms off it, the step doubling's liftoff (one Newton step on its last
    node, generated code) is where the gait layer's search (gait/liftoff.py, on CVODES) finds the first zero
    of the liftoff force of the same free stance, to the Newton step's second-order error."""
    from hipslip_casadi.backends.compiled import compiled_backend, solve_gait_fast

    fb = compiled_backend()
    gait = solve_gait_fast(params, 3.0)
    p = params.vector()
    bw = params.mass * params.gravity
    w0 = gait.unknowns()
    cvodes = backend_for(None)
    search = LiftoffSearch(interval=0.01, points=20, max_time=2.0, tolerance=1e-13, max_iter=50)
    t_first, _ = cvodes.locate_liftoff(w0[0], w0[1], w0[2], p, search)
    assert t_first == pytest.approx(gait.stance_time, abs=1e-8)
    for shift in (0.0, 2e-4, -2e-4):
        w = w0 + np.array([0.0, 0.0, 0.0, shift])
        coarse = fb.funcs.evaluate(w, p, 3.0)
        got = fb.fine.step_doubling(w, p, 3.0, coarse["residual"], coarse["node_liftoff_force"], bw)
        assert got.finite
        assert w[3] + got.liftoff_shift == pytest.approx(t_first, abs=2e-6 if shift else 1e-8)
        assert abs(got.liftoff_shift + shift) < 1e-5 if shift else True


def test_closed_bracket_ends_on_the_zeros_far_side():
    """safeguarded_newton(close_bracket=True), the re-simulation's refinement: the bracket closes to the given
    width around the zero and the point returned is on its far side (value <= 0), from either end's side."""
    import math

    from hipslip_casadi.gait.verification import safeguarded_newton

    root = math.sqrt(2.0)
    for start in (1.01, 1.9):
        x, data = safeguarded_newton(lambda x: (2.0 - x * x, -2.0 * x, x), start, 1.0, 2.0, xtol=1e-12,
                                     max_iter=100, close_bracket=True)
        assert x == data and 2.0 - x * x <= 0.0 and -1e-15 <= x - root <= 1e-12
    with pytest.raises(ValueError, match="bracket"):
        safeguarded_newton(lambda x: (x, 1.0, None), 0.0, xtol=1e-12, close_bracket=True)
