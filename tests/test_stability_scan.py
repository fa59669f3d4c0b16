"""Stability boundaries in damping: the bisection really brackets |mu| = 1, failure paths."""

import math

import pytest

from hipslip_casadi import ParameterError, Parameters, solve_gait
from hipslip_casadi.stability import scan_stability


@pytest.fixture(scope="module")
def nominal():
    return solve_gait(Parameters())


@pytest.fixture(scope="module")
def scan(nominal):
    return scan_stability(nominal, "damping", floor=2000.0, ratio=0.85, tolerance=0.5)


def test_open_loop_limit_brackets_unit_modulus(nominal, scan):
    c = scan.open_loop_limit
    assert scan.open_loop_reason == "stability"
    assert 5000.0 < c < 14000.0
    above = solve_gait(Parameters(damping=c + 1.0), initial_guess=nominal)
    below = solve_gait(Parameters(damping=c - 1.0), initial_guess=nominal)
    assert above.stable and above.max_multiplier < 1.0
    assert not below.stable and below.max_multiplier > 1.0
    assert math.isclose(above.max_multiplier, 1.0, abs_tol=1e-3)


def test_scan_is_monotone_record(scan):
    assert list(scan.values) == sorted(scan.values, reverse=True)
    assert scan.values[0] == 20000.0 and min(scan.values) >= 2000.0
    assert len(scan.values) == len(scan.max_multiplier) == len(scan.regulated_max_multiplier)
    # every recorded gait above the limit is stable
    for c, mu in zip(scan.values, scan.max_multiplier):
        if c > scan.open_loop_limit:
            assert mu < 1.0


def test_regulation_keeps_nominal_stable_to_floor(scan):
    assert scan.regulated_reason == "floor"
    assert scan.regulated_limit == pytest.approx(2000.0)
    assert max(scan.regulated_max_multiplier) < 1.0


def test_gait_that_ceases_to_exist():
    """130/130 with k = 10 kN/m: the flight phase vanishes near c = 16,400 before stability is lost."""
    g = solve_gait(Parameters(mass=1.3 * 63.3))
    s = scan_stability(g, "damping", floor=10000.0, ratio=0.9, tolerance=20.0)
    assert s.open_loop_reason.startswith("gait ends") and "flight time" in s.open_loop_reason
    assert 15000.0 < s.gait_limit < 18000.0
    assert s.open_loop_limit == s.gait_limit


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(parameter="speed", floor=1.0), r"parameter must be one of mass, gravity"),
        (dict(floor=30000.0), r"floor must be in \(0, 20000\)"),
        (dict(floor=100.0, ratio=1.5), r"ratio must be in \(0.5, 1\)"),
        (dict(floor=100.0, tolerance=0.0), r"tolerance must be in \(0, 20000\) \(units of damping\)"),
        (dict(floor=100.0, ratio="fast"), r"ratio must be a real number"),
    ],
)
def test_bad_input(nominal, kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        scan_stability(nominal, **kwargs)


def test_start_must_be_a_gait():
    with pytest.raises(ParameterError, match="start must be a GaitResult"):
        scan_stability(Parameters(), floor=100.0)
