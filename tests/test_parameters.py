import math

import numpy as np
import pytest

from hipslip_casadi import NOMINAL_GRAVITY, NOMINAL_MASS, ParameterError, Parameters
from hipslip_casadi.exceptions import HipSlipError


def test_defaults_are_table_1():
    p = Parameters()
    assert p.mass == 63.3 and p.gravity == 9.81
    assert p.leg_length == 1.0 and p.damping == 20_000.0
    assert math.isclose(p.landing_angle_deg, 65.0)
    assert p.stiffness == 10_000.0
    assert math.isclose(p.touchdown_height, math.sin(math.radians(65)))


def test_relative_stiffness_eq6():
    p = Parameters.from_relative_stiffness(20, mass=NOMINAL_MASS, gravity=NOMINAL_GRAVITY)
    # Table 2: Krel = 20 at 100/100 is k = 12.4 kN/m
    assert p.stiffness == pytest.approx(63.3 * 9.81 * 20, rel=1e-12)
    assert round(p.stiffness / 1000, 1) == 12.4
    assert p.relative_stiffness == pytest.approx(20.0, rel=1e-12)
    q = Parameters.from_relative_stiffness(25, mass=1.3 * NOMINAL_MASS, gravity=NOMINAL_GRAVITY / 1.3)
    assert round(q.stiffness / 1000, 1) == 15.5


def test_frozen():
    p = Parameters()
    with pytest.raises(AttributeError):
        p.mass = 70.0
    assert p.replace(mass=70.0).mass == 70.0


@pytest.mark.parametrize(
    "field, value, pattern",
    [
        ("mass", -1.0, r"mass must be in \(0, 100000\) kg"),
        ("mass", 0.0, r"mass must be in \(0"),
        ("gravity", float("nan"), r"gravity must be in \(0"),
        ("stiffness", float("inf"), r"stiffness must be in \(0"),
        ("damping", -5.0, r"damping must be in \[0"),
        ("leg_length", 0.0, r"leg_length must be in \(0"),
        ("landing_angle", 65.0, r"landing_angle must be in \(0, 1.5708\) rad"),
        ("mass", "heavy", r"mass must be a real number"),
        ("mass", True, r"mass must be a real number"),
    ],
)
def test_invalid_values_name_parameter_and_range(field, value, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Parameters(**{field: value})


def test_parameter_error_is_a_value_error():
    with pytest.raises(ValueError, match="mass"):
        Parameters(mass=-1)
    with pytest.raises(HipSlipError, match="mass"):
        Parameters(mass=-1)


def test_damping_model_is_a_model_option():
    with pytest.raises(ParameterError, match=r"damping law is a model option: HipSlip\(damping_model="):
        Parameters(damping_model="quadratic")


def test_relative_stiffness_errors():
    with pytest.raises(ParameterError, match="relative_stiffness must be in"):
        Parameters.from_relative_stiffness(-3)
    with pytest.raises(ParameterError, match="either stiffness or relative_stiffness"):
        Parameters.from_relative_stiffness(20, stiffness=1000)


def test_zero_damping_is_allowed():
    assert Parameters(damping=0.0).damping == 0.0
    assert math.copysign(1.0, Parameters(damping=-0.0).damping) == 1.0  # -0 is stored as 0 (a float or an int)
    assert math.copysign(1.0, Parameters(damping=-0).damping) == 1.0


def test_did_you_mean_names_the_closest_choice_only_when_one_is_close():
    from hipslip_casadi.validation import did_you_mean

    names = ("stiffness", "relative_stiffness", "mass")
    assert did_you_mean("stifness", names) == " (did you mean 'stiffness'?)"
    assert did_you_mean("relative_stifness", names) == " (did you mean 'relative_stiffness'?)"
    assert did_you_mean("colour", names) == ""
    assert did_you_mean(3.0, names) == ""  # not text: no hint


@pytest.mark.parametrize("value, accepted", [
    (np.float64(70.0), True), (np.int64(70), True), (np.array(70.0), True), (np.array(70), True),
    (np.bool_(True), False), (np.array(True), False), (np.array("70"), False), (np.array(70 + 0j), False),
    (np.array([70.0]), False), (np.zeros((1, 1)) + 70.0, False), (np.complex128(70), False),
])
def test_numpy_scalars_and_0d_arrays_are_checked_as_their_python_values(value, accepted):
    """A NumPy bool is refused as a Python bool is, a 0-d array is its element; an array of one element is no number."""
    if accepted:
        assert Parameters(mass=value).mass == 70.0 and type(Parameters(mass=value).mass) is float
    else:
        with pytest.raises(ParameterError, match=r"^mass must be a real number in \(0, 100000\) kg, got "):
            Parameters(mass=value)


def test_a_value_whose_float_conversion_fails_is_a_parameter_error_naming_the_parameter():
    class Broken:
        def __float__(self):
            raise RuntimeError("no float today")

        def __repr__(self):
            raise RuntimeError("no repr either")

    with pytest.raises(ParameterError, match=r"^damping must be a real number in \[0, .*, got a Broken "
                                             r"\(float\(\) raised RuntimeError: no float today\)$"):
        Parameters(damping=Broken())


def test_the_other_checks_treat_numpy_values_as_their_python_values():
    from hipslip_casadi.validation import check_bool, check_int, check_positive

    assert check_bool("flag", np.bool_(False)) is False and check_bool("flag", np.array(True)) is True
    assert check_int("n", np.array(3), 0, 5) == 3 and type(check_int("n", np.int32(3), 0, 5)) is int
    assert check_positive("x", np.array(2.5)) == 2.5
    for bad in (np.bool_(True), np.array(True), np.array([3])):
        with pytest.raises(ParameterError, match="^n must be an integer"):
            check_int("n", bad, 0, 5)
        with pytest.raises(ParameterError, match="^x must be a positive finite number"):
            check_positive("x", bad)
    with pytest.raises(ParameterError, match="^flag must be True or False"):
        check_bool("flag", np.array([True]))
