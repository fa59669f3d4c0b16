"""Exact parameter sensitivities (implicit function theorem through the CasADi solve).

Checked against central finite differences of re-solved gaits, against the
model's scaling symmetries (dimensional analysis gives exact identities between
elasticities) and against exact identities between outputs.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from hipslip_casadi.model import HipSlip
from hipslip_casadi import IntegratorSettings, Parameters, SolverOptions, solve_gait
from hipslip_casadi.exceptions import GaitNotFoundError, ParameterError
from hipslip_casadi.sensitivities import (
    DIRECTIONS,
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    Sensitivities,
    SingularGaitJacobianError,
    _eigen_derivatives,
    _elasticity,
    _ift,
    gait_sensitivities,
)
from hipslip_studies import sensitivities as study

# Finite differences of re-solved gaits: CVODES at 1e-13, KINSOL to 1e-13, relative steps 1e-4:
# truncation ~1e-8 and solver/integrator noise ~1e-10 / 1e-4 ~ 1e-6 of the derivative at most.
FD_OPTIONS = SolverOptions(
    integrator=IntegratorSettings(reltol=1e-13, abstol=1e-13, max_num_steps=100000),
    rootfinder_tolerance=1e-13,
    residual_tolerance=1e-9,
)
REL_STEP = 1e-4
RTOL = 1e-5
# Below an elasticity of 0.01 a relative comparison measures FD noise, not the derivative: the error is
# taken relative to max(|fd|, 0.01 |y| / |p|).
ELASTICITY_FLOOR = 0.01

CASES = {
    "nominal": (Parameters(), 3.0),
    "Krel=25 100/25": (Parameters.from_relative_stiffness(25, gravity=0.25 * 9.81), 3.0),
}
FD_OUTPUTS = {
    "torque": lambda g: g.torque,
    "positive_work": lambda g: g.positive_work,
    "stride_time": lambda g: g.stride_time,
    "stance_time": lambda g: g.stance_time,
    "touchdown_vx": lambda g: g.touchdown_velocity[0],
    "touchdown_vy": lambda g: g.touchdown_velocity[1],
    "positive_work_per_metre": lambda g: g.positive_work_per_metre,
    "max_multiplier": lambda g: g.max_multiplier,
    "regulated_max_multiplier": lambda g: g.regulated_max_multiplier,
}


def _perturbed(params, speed, name, value):
    if name == "speed":
        return params, value
    return params.replace(**{name: value}), speed


@pytest.fixture(scope="module", params=sorted(CASES))
def fd_case(request):
    """The gait, its sensitivities and central differences of re-solved gaits for every parameter."""
    params, speed = CASES[request.param]
    gait = solve_gait(params, speed)
    sens = gait_sensitivities(gait)
    fd = {}
    for j, name in enumerate(PARAMETER_NAMES):
        q = sens.parameter_values[j]
        h = REL_STEP * q
        sides = []
        for sign in (1.0, -1.0):
            p, v = _perturbed(params, speed, name, q + sign * h)
            sides.append(solve_gait(p, v, initial_guess=gait, options=FD_OPTIONS))
        fd[name] = {
            "outputs": {y: (f(sides[0]) - f(sides[1])) / (2 * h) for y, f in FD_OUTPUTS.items()},
            "open": (_mults(sides[0].floquet_multipliers) - _mults(sides[1].floquet_multipliers)) / (2 * h),
            "regulated": (_mults(sides[0].regulated_multipliers) - _mults(sides[1].regulated_multipliers)) / (2 * h),
        }
    return request.param, gait, sens, fd


def _mults(pairs):
    return np.array([complex(*z) for z in pairs])


def _rel_err(ours, fd, y, q):
    floor = ELASTICITY_FLOOR * abs(y) / abs(q)
    return abs(ours - fd) / max(abs(fd), floor)


def test_output_derivatives_match_finite_differences(fd_case):
    name, gait, sens, fd = fd_case
    worst = 0.0
    for j, q in enumerate(PARAMETER_NAMES):
        for y in FD_OUTPUTS:
            err = _rel_err(sens.derivative(y, q), fd[q]["outputs"][y], sens.value(y), sens.parameter_values[j])
            assert err <= RTOL, f"{name}: d{y}/d{q} ours {sens.derivative(y, q)!r} fd {fd[q]['outputs'][y]!r}"
            worst = max(worst, err)
    assert worst > 0  # the comparison ran on real numbers


def test_multiplier_derivatives_match_finite_differences(fd_case):
    name, gait, sens, fd = fd_case
    assert sens.multipliers_simple and sens.regulated_multipliers_simple
    for kind, mu, dmu in (("open", sens.multipliers, sens.multiplier_derivatives),
                          ("regulated", sens.regulated_multipliers, sens.regulated_multiplier_derivatives)):
        for j, q in enumerate(PARAMETER_NAMES):
            for i in range(2):
                err = _rel_err(dmu[i, j], fd[q][kind][i], abs(mu[i]), sens.parameter_values[j])
                assert err <= RTOL, f"{name} {kind} dmu{i}/d{q}: ours {dmu[i, j]} fd {fd[q][kind][i]}"


def test_multipliers_are_the_gaits(fd_case):
    _, gait, sens, _ = fd_case
    assert np.max(np.abs(sens.multipliers - _mults(gait.floquet_multipliers))) <= 1e-7
    assert np.max(np.abs(sens.regulated_multipliers - _mults(gait.regulated_multipliers))) <= 1e-7
    assert sens.value("torque") == gait.torque
    assert sens.value("positive_work") == pytest.approx(gait.positive_work, rel=1e-8)
    assert sens.value("stride_time") == pytest.approx(gait.stride_time, rel=1e-8)
    assert sens.residual <= 1e-9 and 1 <= sens.jacobian_condition < 1e6


def test_complex_pair_modulus_derivative():
    """The nominal regulated multipliers are a complex pair: d|mu| = Re(conj(mu) dmu)/|mu| for both."""
    s = gait_sensitivities(solve_gait(Parameters()))
    mu, dmu, dmod = s.regulated_multipliers, s.regulated_multiplier_derivatives, s.regulated_multiplier_modulus_derivatives
    assert abs(mu[0].imag) > 1e-3 and mu[0] == pytest.approx(np.conj(mu[1]), abs=1e-12)
    assert np.allclose(dmu[0], np.conj(dmu[1]), rtol=1e-9, atol=1e-12)
    assert np.allclose(dmod[0], dmod[1], rtol=1e-9, atol=1e-12)
    assert np.allclose(dmod[0], (np.conj(mu[0]) * dmu[0]).real / abs(mu[0]), rtol=1e-12)
    j = OUTPUT_NAMES.index("regulated_max_multiplier")
    assert np.array_equal(s.derivatives[j], dmod[0])


@pytest.fixture(scope="module")
def many():
    """Sensitivities of gaits with different damping models and conditions (no finite differences)."""
    out = {}
    linear = HipSlip(damping_model="linear")
    for key, (params, model) in {
        "nominal": (Parameters(), None),
        "linear c=1000": (Parameters(damping=1000.0), linear),
        "k=15kN/m 130/130": (Parameters(stiffness=15000.0, mass=1.3 * 63.3), None),
    }.items():
        out[key] = gait_sensitivities(solve_gait(params, model=model))
    return out


# (M, L, T) exponents; the damping's depend on the model.
_DIMS = dict(study.PARAMETER_DIMENSIONS)


@pytest.mark.parametrize("key", ["nominal", "linear c=1000", "k=15kN/m 130/130"])
def test_elasticities_obey_dimensional_analysis(many, key):
    """Scaling m, k, c and tau together (mass), or lengths, or times, maps gaits to gaits:
    sum_j dim_j e_j = dim_y for every output (Euler's theorem), e.g. e_m + e_k + e_c = 1 for the torque."""
    s = many[key]
    dims = dict(_DIMS)
    if s.gait.model.damping_model == "linear":
        dims["damping"] = (1, 0, -1)  # Ns/m
    for i, y in enumerate(s.output_names):
        for b in range(3):
            lhs = sum(dims[q][b] * s.elasticities[i, j] for j, q in enumerate(s.parameter_names))
            assert lhs == pytest.approx(study.OUTPUT_DIMENSIONS[y][b], abs=1e-6), (key, y, "MLT"[b])
    if s.gait.model.damping_model == "bilinear":  # the study's check (bilinear units) agrees
        assert study.dimension_check(s) <= 1e-6


def test_identities_between_outputs(many):
    """step = v T (so e_step = e_T + [q is speed]); W/s = W/T; W/m = W/step; the unknowns are outputs."""
    for s in many.values():
        for j, q in enumerate(PARAMETER_NAMES):
            e = lambda y: s.elasticities[OUTPUT_NAMES.index(y), j]  # noqa: E731
            assert e("step_length") == pytest.approx(e("stride_time") + (q == "speed"), abs=1e-7)
            assert e("positive_work_per_second") == pytest.approx(e("positive_work") - e("stride_time"), abs=1e-9)
            assert e("positive_work_per_metre") == pytest.approx(e("positive_work") - e("step_length"), abs=1e-9)
            assert e("stride_time") == pytest.approx(
                (s.derivative("stance_time", q) + s.derivative("flight_time", q)) * s.parameter_values[j]
                / s.value("stride_time"), abs=1e-9)
        rows = [OUTPUT_NAMES.index(y) for y in ("torque", "touchdown_vx", "touchdown_vy", "stance_time")]
        assert np.array_equal(s.derivatives[rows], s.unknowns_derivatives)


def test_directions_combine_elasticities(many):
    s = many["nominal"]
    for y in ("positive_work", "torque"):
        e = {q: s.elasticity(y, q) for q in PARAMETER_NAMES}
        assert s.elasticity(y, "gravity_at_constant_Krel") == pytest.approx(e["gravity"] + e["stiffness"], abs=1e-14)
        assert s.elasticity(y, "mass_at_constant_Krel") == pytest.approx(e["mass"] + e["stiffness"], abs=1e-14)
        assert s.elasticity(y, "mass_at_constant_weight") == pytest.approx(e["mass"] - e["gravity"], abs=1e-14)
        # a direction's derivative is per unit of its first parameter
        d = s.derivative(y, "gravity_at_constant_Krel")
        assert d * 9.81 / s.value(y) == pytest.approx(s.elasticity(y, "gravity_at_constant_Krel"), rel=1e-12)


def test_gravity_at_constant_relative_stiffness_matches_finite_differences(nominal_gait):
    """d W / d g with k = m g Krel / l0 following, against re-solved gaits at Krel fixed."""
    s = gait_sensitivities(nominal_gait)
    krel = nominal_gait.parameters.relative_stiffness
    h = REL_STEP * 9.81
    W = [solve_gait(Parameters.from_relative_stiffness(krel, gravity=9.81 + sg * h), initial_guess=nominal_gait,
                    options=FD_OPTIONS).positive_work for sg in (1, -1)]
    fd = (W[0] - W[1]) / (2 * h)
    assert s.derivative("positive_work", "gravity_at_constant_Krel") == pytest.approx(fd, rel=RTOL)


def test_result_is_frozen_and_json_able(nominal_gait):
    s = gait_sensitivities(nominal_gait)
    assert isinstance(s, Sensitivities)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.residual = 0.0
    with pytest.raises(ValueError, match="read-only"):
        s.derivatives[0, 0] = 1.0
    d = json.loads(json.dumps(s.to_dict()))
    assert d["sensitivities"]["positive_work"]["stiffness"]["elasticity"] == pytest.approx(
        s.elasticity("positive_work", "stiffness"), rel=1e-15)
    assert d["multipliers_simple"] is True
    rows = s.rows()
    assert len(rows) == len(OUTPUT_NAMES) * (len(PARAMETER_NAMES) + len(DIRECTIONS))
    assert all(r["defined"] for r in rows)
    assert len(s.rows(directions=False)) == len(OUTPUT_NAMES) * len(PARAMETER_NAMES)


def test_elasticity_definition():
    """(p / y) dy/dp; 0 at p = 0 (e.g. no damping), NaN when y = 0 or the derivative is undefined."""
    assert _elasticity(-2.0, 3.0, 4.0) == -6.0
    assert _elasticity(5.0, 3.0, 0.0) == 0.0
    assert math.isnan(_elasticity(0.0, 3.0, 1.0)) and math.isnan(_elasticity(1.0, math.nan, 1.0))


# ------------------------------------------------------------------ eigenvalue derivatives and error paths


def test_eigen_derivatives_of_a_matrix_family():
    """u^H dM v / (u^H v) against central differences of the eigenvalues of M + t dM (real and complex pairs)."""
    rng = np.random.default_rng(3)
    for M in (np.array([[0.5, 0.3], [0.1, -0.2]]), np.array([[0.1, -0.4], [0.3, 0.05]])):
        dM = rng.normal(size=(2, 2, 3))
        mu, dmu, dmod, dmax, simple = _eigen_derivatives(M, dM)
        assert simple
        for j in range(3):
            ev = [sorted(np.linalg.eigvals(M + t * dM[:, :, j]), key=lambda z: (-abs(z), -z.imag)) for t in (1e-6, -1e-6)]
            fd = (np.array(ev[0]) - np.array(ev[1])) / 2e-6
            assert np.allclose(dmu[:, j], fd, atol=1e-8)
            assert dmax[j] == pytest.approx((abs(ev[0][0]) - abs(ev[1][0])) / 2e-6, abs=1e-8)


def test_repeated_multiplier_is_flagged():
    """A defective double eigenvalue has no derivative: NaN and simple=False."""
    mu, dmu, dmod, dmax, simple = _eigen_derivatives([[0.5, 1.0], [0.0, 0.5]], np.ones((2, 2, 2)))
    assert not simple and np.all(mu == 0.5)
    assert np.all(np.isnan(dmu)) and np.all(np.isnan(dmod)) and np.all(np.isnan(dmax))


def test_max_modulus_of_opposite_real_multipliers_is_undefined():
    mu, dmu, dmod, dmax, simple = _eigen_derivatives([[0.0, 1.0], [0.25, 0.0]], np.ones((2, 2, 1)))
    assert simple and np.allclose(sorted(mu.real), [-0.5, 0.5])
    assert np.all(np.isfinite(dmu)) and np.isnan(dmax[0])


def test_singular_gait_jacobian_raises():
    A = np.array([[1.0, 2, 0, 0], [2, 4, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    with pytest.raises(SingularGaitJacobianError, match="fold"):
        _ift(A, np.ones((4, 7)), np.array([200.0, 3.0, -0.7, 0.2]))
    assert issubclass(SingularGaitJacobianError, GaitNotFoundError)


def test_rejects_non_gaits(nominal_gait):
    with pytest.raises(ParameterError, match="gait must be a hipslip_casadi.GaitResult, got dict"):
        gait_sensitivities(nominal_gait.to_dict())
    off = dataclasses.replace(nominal_gait, torque=nominal_gait.torque * 1.001)
    with pytest.raises(ParameterError, match="does not solve the gait equations"):
        gait_sensitivities(off)
    s = gait_sensitivities(nominal_gait)
    with pytest.raises(ParameterError, match="output must be one of torque"):
        s.elasticity("work", "mass")
    with pytest.raises(ParameterError, match="parameter must be one of mass.*mass_at_constant_weight, got 'Krel'"):
        s.derivative("torque", "Krel")


# ------------------------------------------------------------------ the study


def test_study_writes_tidy_table_report_and_figure(tmp_path):
    files = study.run(tmp_path / "out", command="hipslip study sensitivities")
    names = sorted(p.name for p in files)
    assert names == ["elasticities.pdf", "elasticities.png", "mechanism.csv", "report.md", "sensitivities.csv"]
    import csv

    with open(tmp_path / "out" / "sensitivities.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 40 * len(study.CSV_OUTPUTS) * (len(PARAMETER_NAMES) + len(DIRECTIONS))
    nominal = {(r["output"], r["parameter"]): r for r in rows if r["nominal"] == "True"}
    assert len(nominal) == len(study.CSV_OUTPUTS) * (len(PARAMETER_NAMES) + len(DIRECTIONS))
    s = gait_sensitivities(solve_gait(Parameters()))
    assert float(nominal[("positive_work", "gravity")]["elasticity"]) == pytest.approx(
        s.elasticity("positive_work", "gravity"), rel=1e-6)
    text = (tmp_path / "out" / "report.md").read_text()
    assert "## Provenance" in text and "hipslip study sensitivities" in text
    assert "| positive_work (" in text and "g (Krel fixed)" in text
    assert (tmp_path / "out" / "elasticities.png").read_bytes()[:4] == b"\x89PNG"
    with open(tmp_path / "out" / "mechanism.csv") as fh:
        mech = list(csv.DictReader(fh))
    assert len(mech) == 12
    for r in mech:  # integrated local elasticities reproduce the solved finite changes
        assert float(r["integrated_log_change"]) == pytest.approx(float(r["actual_log_change"]), abs=5e-3)
    # the body-weight share quoted is the one function's output on the CSV's W; the linear-fit elasticity
    # of the same W is a different number under its own name
    from hipslip_studies import teunissen2007

    work = {(r["condition"], r["setting"]): float(r["output_value"]) for r in rows if r["output"] == "positive_work"}
    share = [teunissen2007.body_weight_share({c: work[(c, s)] for c in teunissen2007.REDUCED_WEIGHT_CONDITIONS})
             for s in ("Krel=20", "Krel=25")]
    fit = [float(r["linear_fit_elasticity_at_100"]) for r in mech
           if r["manipulation"] == "reduced body weight" and r["setting"].startswith("Krel=")]
    assert "section 4.2 (`hipslip_studies.teunissen2007.body_weight_share`" in text
    assert f"is {min(share):.1f}-{max(share):.1f}% of W" in text
    assert f"linear-fit elasticity b / (a + b) is {min(fit):.3f}-{max(fit):.3f}, a different number" in text
    assert all(abs(100 * f - x) > 0.1 for f, x in zip(fit, share))
    assert "elasticity of W is the body-weight share" not in text


def test_study_writes_nothing_when_a_case_fails(tmp_path, monkeypatch):
    from hipslip_studies import teunissen2007
    from hipslip_casadi.sensitivities import SensitivityError

    calls = []

    def failing(gait):
        calls.append(gait)
        if len(calls) == 2:
            raise SensitivityError("the stance integration failed while computing the sensitivities")
        return gait_sensitivities(gait)

    monkeypatch.setattr(teunissen2007, "cases", _two_cases)
    monkeypatch.setattr(study, "gait_sensitivities", failing)
    with pytest.raises(SensitivityError, match="stance integration failed"):
        study.run(tmp_path / "out")
    assert len(calls) == 2 and not (tmp_path / "out").exists()


def _two_cases():
    from hipslip_casadi.study import Case

    return [Case(("100/100", "k=10kN/m"), Parameters()), Case(("100/75", "k=10kN/m"),
            Parameters(gravity=0.75 * 9.81), warm_from=("100/100", "k=10kN/m"))]
