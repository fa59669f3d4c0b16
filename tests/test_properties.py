"""Property-based tests (hypothesis): a solve returns an independently verified gait or raises GaitNotFoundError.

Valid range drawn from (the documented range of the sweeps and studies):
mass 40-120 kg, gravity 0.2-1.5 g0, relative stiffness Krel 10-30
(k = m g Krel / l0), bilinear damping 10,000-40,000 Ns/m^2, speed 2.5-4 m/s;
landing angle 65 deg and l0 = 1 m as in Table 1. Some of these combinations
have no running gait (for example low Krel at high gravity: no flight phase);
then the solver must say so with a GaitNotFoundError, never return an
unverified result or raise anything else.

The verification here is independent of :func:`verify_gait`: the residual is
re-evaluated through ``get_stride_map().residual``, the vertical ground force
is re-sampled on a stance grid of its own, and the flight is recomputed from
the liftoff state in closed form.
"""

import importlib.util
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from hipslip_casadi import (
    NOMINAL_GRAVITY,
    GaitNotFoundError,
    GaitResult,
    IntegratorSettings,
    Parameters,
    get_stride_map,
    solve_gait,
)
from hipslip_casadi.sweep import parse_axis

# On a failure hypothesis writes a patch with libcst when that is installed; libcst's import warns
# (mypy_extensions.TypedDict is deprecated), which filterwarnings = error would turn into an INTERNALERROR
# hiding the falsifying example. Import it once here with that one warning silenced.
if importlib.util.find_spec("libcst") is not None:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "mypy_extensions.TypedDict is deprecated", DeprecationWarning)
        import hypothesis.extra._patching  # noqa: F401

SETTINGS = settings(max_examples=25, deadline=None, database=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

TIGHT = IntegratorSettings(reltol=1e-12, abstol=1e-12, max_num_steps=100000)
ACC = 2e-8

gait_inputs = st.fixed_dictionaries({
    "mass": st.floats(40.0, 120.0),
    "gravity_factor": st.floats(0.2, 1.5),
    "relative_stiffness": st.floats(10.0, 30.0),
    "damping": st.floats(10_000.0, 40_000.0),
    "speed": st.floats(2.5, 4.0),
})


def independent_check(gait, params, speed):
    """Re-verify a returned gait from the stride map's functions, not from the solver's own checks."""
    assert isinstance(gait, GaitResult)
    assert gait.parameters == params and gait.speed == speed
    # re-integrated 100x more tightly than the solver's CVODES (1e-10): the solver's own residual
    # is <= 1e-9 at its integrator; against this more accurate integration its gaits are good to a
    # few 1e-9 (CVODES noise), so 2e-8 here
    sm = get_stride_map(TIGHT, model=gait.model)
    w = np.array([gait.torque, *gait.touchdown_velocity, gait.stance_time])
    p = params.vector()
    assert np.all(np.isfinite(w)) and w[3] > 0
    r = np.asarray(sm.residual(w, p, speed), float).ravel()
    assert np.abs(r).max() <= ACC, r
    # the vertical ground force is positive inside stance (liftoff is its first zero), on a 257-point grid
    traj = sm.stance_trajectory(w, p, 256)
    assert traj["F_y"][0] >= 0 and np.all(traj["F_y"][1:-1] > 0)
    # F_y at the end of this re-integration (another step sequence than the solver's) is zero to integrator accuracy
    assert abs(traj["F_y"][-1]) <= 1e-7 * params.mass * params.gravity
    # flight: liftoff above touchdown height, ballistic descent to y = l0 sin(beta), positive flight time
    X, y, vx, vy = np.asarray(traj["z"])[:, -1]
    y_td = params.leg_length * math.sin(params.landing_angle)
    assert y >= y_td
    t_f = (vy + math.sqrt(vy * vy + 2 * params.gravity * (y - y_td))) / params.gravity
    assert t_f > 0
    assert gait.flight_time == pytest.approx(t_f, rel=1e-6, abs=1e-9)
    # periodicity recomputed from the closed-form flight: the touchdown velocity repeats
    assert vx == pytest.approx(gait.touchdown_velocity[0], abs=ACC)
    assert vy - params.gravity * t_f == pytest.approx(gait.touchdown_velocity[1], abs=ACC)
    # average speed = step length / stride time
    step = X - traj["z"][0, 0] + vx * t_f
    assert step / (gait.stance_time + t_f) == pytest.approx(speed, abs=ACC)
    # Floquet multipliers as returned are finite and consistent with the stability flag
    assert gait.stable == (gait.max_multiplier < 1.0) and math.isfinite(gait.max_multiplier)


def _params(d):
    return Parameters.from_relative_stiffness(d["relative_stiffness"], mass=d["mass"],
                                              gravity=d["gravity_factor"] * NOMINAL_GRAVITY, damping=d["damping"])


@SETTINGS
@given(gait_inputs)
def test_solve_gait_returns_a_verified_gait_or_raises_gait_not_found(d):
    params = _params(d)
    try:
        gait = solve_gait(params, d["speed"])
    except GaitNotFoundError as err:
        assert str(err)  # a reason is given
        event(f"no gait: {type(err).__name__}")
        return
    independent_check(gait, params, d["speed"])
    event("verified gait")


@settings(max_examples=10, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(gait_inputs)
# found by Hypothesis: CVODES's direct solve from the compiled gait stopped at 2.8e-9 (its integration
# noise, tolerance 1e-9) and failed; now returned for the verification, which polishes it
@example(d={"mass": 41.27174115926934, "gravity_factor": 1.4659851939073356, "relative_stiffness": 15.0,
            "damping": 35566.37561206306, "speed": 3.9})
def test_compiled_fast_path_returns_a_verified_gait_or_raises_gait_not_found(d):
    fast_path = pytest.importorskip("hipslip_casadi.backends.compiled")
    try:
        fast_path.compiled_gait_functions()
    except fast_path.CompilationError as err:  # no C compiler on this machine
        pytest.skip(f"the fast path cannot be compiled here: {err}")
    params = _params(d)
    try:
        gait = fast_path.solve_gait_fast(params, d["speed"])
    except GaitNotFoundError as err:
        event(f"no gait: {type(err).__name__}")
        return
    event("verified gait")
    # verified by the CVODES stride map: the fast path's fixed-step stance differs from it by < 1e-7 in
    # torque, so its residual is checked at a looser tolerance here, and the gait re-solved by CVODES from it
    reference = solve_gait(params, d["speed"], initial_guess=gait.guess())
    independent_check(reference, params, d["speed"])
    assert gait.torque == pytest.approx(reference.torque, rel=1e-6)


@settings(max_examples=50, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.floats(0.2, 1.5), st.floats(0.2, 1.5), st.integers(2, 200))
def test_grid_ranges_are_linspace_with_exact_ends(a, b, n):
    if a == b:
        return
    axis = parse_axis(f"gravity={a!r}g0:{b!r}g0:{n}")
    assert len(axis.values) == n
    assert axis.values[0] == pytest.approx(a * NOMINAL_GRAVITY, rel=1e-15)
    assert axis.values[-1] == pytest.approx(b * NOMINAL_GRAVITY, rel=1e-15)
    np.testing.assert_allclose(axis.display_values, np.linspace(a, b, n), rtol=1e-13, atol=1e-15)


# The core range: around the paper's conditions (Teunissen's added loads add mass and weight alike, so
# gravity is at most 1 g0). Above 1 g0 the box is not all running gaits: at 1.2 g0, K_rel = 15-17,
# v = 2.8 m/s the periodic solution has a negative flight time (-0.002 to -0.009 s, a stance-only
# gait) or the family ends, while at 1 g0 every corner of the box runs (flight 0.017 s at the least)
# and 150 random draws all did (flight 0.072 s at the least).
core_inputs = st.fixed_dictionaries({
    "mass": st.floats(50.0, 100.0),
    "gravity_factor": st.floats(0.5, 1.0),
    "relative_stiffness": st.floats(15.0, 30.0),
    "damping": st.floats(15_000.0, 30_000.0),
    "speed": st.floats(2.8, 3.5),
})


@SETTINGS
@given(core_inputs)
def test_core_range_always_has_a_verified_gait(d):
    """Around the paper's conditions the solver must succeed (so the test above cannot pass by always failing)."""
    params = _params(d)
    gait = solve_gait(params, d["speed"])
    independent_check(gait, params, d["speed"])
