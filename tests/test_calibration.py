"""Calibration (hipslip_casadi.calibration): exact gradients, recovery of known parameters, out-of-reach targets.

Kept cheap: three or four conditions (plus the reference), one or two free parameters except in the
three-parameter recovery; the full calibration runs in ``hipslip study reanalysis`` and the benchmark.
"""

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hipslip_casadi import IntegratorSettings, Parameters, SolverOptions, schema
from hipslip_casadi.calibration import (
    CHI2_95,
    MECHANICS_ASSUMED_SE,
    TARGETS,
    CalibrationTarget,
    TargetPoint,
    calibrate,
    chi_square_survival,
    combined_target,
    mechanics_target,
    metabolic_target,
    predict,
    profile_likelihood,
)
from hipslip_casadi.cli import exit_status, main
from hipslip_casadi.datasets import METABOLIC_UNCERTAINTY, paper_table
from hipslip_casadi.exceptions import CalibrationError, ParameterError, TargetOutOfReachError
from hipslip_casadi.model import SwingLegRetraction

#: Three Teunissen conditions, one per figure, with the experiment's s.e.m. (values replaced per test).
POINTS = (
    TargetPoint("100/50", 1.0, 0.5, 62.0, 2.1),
    TargetPoint("130/130", 1.3, 1.0, 138.0, 3.8),
    TargetPoint("130/100", 1.3, 1 / 1.3, 104.0, 3.0),
)
TARGET = CalibrationTarget("three conditions", POINTS, "s.e.m. (test)")
TRUE = {"relative_stiffness": 26.0, "damping": 17_000.0, "landing_angle": math.radians(63.0)}
#: Finite differences need gaits converged beyond the default integrator's 1e-10 noise.
TIGHT = SolverOptions(integrator=IntegratorSettings(reltol=3e-12, abstol=3e-12))
#: Default options in an object of their own, so that the solves at other landing angles run on a backend of
#: their own: the cached default CVODES backend carries state from one solve to the next (a gait solved at
#: beta = 64 deg moves a later, unrelated solve by 1e-13 relative), which tests/test_sweep.py's bitwise
#: comparison of in-process and worker results would see.
OWN = SolverOptions(residual_tolerance=0.999e-9)


@pytest.mark.parametrize("normalisation", ["per-stride", "per-second"])
def test_gradient_matches_central_differences(normalisation):
    """d prediction / d (Krel, c, beta) from the IFT sensitivities equals central differences to 1e-5 relative,
    for work and for the derived timing quantities (duty factor, step frequency)."""
    target = CalibrationTarget("mixed", POINTS[:2] + (
        TargetPoint("130/100", 1.3, 1 / 1.3, 100.0, 2.5, "duty_factor"),
        TargetPoint("130/100", 1.3, 1 / 1.3, 100.0, 2.5, "step_frequency")), "test")
    theta = {"relative_stiffness": 22.0, "damping": 18_000.0, "landing_angle": math.radians(64.0)}
    exact = predict(target, theta, normalisation=normalisation, jacobian=True, options=OWN)
    fd = np.empty_like(exact.jacobian)
    for j, (name, v) in enumerate(theta.items()):
        h = 1e-4 * v
        up = predict(target, {**theta, name: v + h}, normalisation=normalisation, gaits=exact.gaits, options=TIGHT)
        down = predict(target, {**theta, name: v - h}, normalisation=normalisation, gaits=exact.gaits, options=TIGHT)
        fd[:, j] = (up.values - down.values) / (2 * h)
    assert np.all(np.abs(exact.jacobian) > 1e-6)  # no column is trivially zero
    np.testing.assert_array_less(np.abs(fd - exact.jacobian), 1e-5 * np.abs(exact.jacobian))


def test_synthetic_target_recovered_with_three_parameters():
    """A target made by the model at known (Krel, c, beta) is fitted from the paper's values back to them, to 1e-6."""
    target = CalibrationTarget("four", POINTS + (TargetPoint("130/100", 1.3, 1 / 1.3, 100.0, 2.5, "stance_time"),),
                               "test")
    made = predict(target, TRUE, options=OWN)
    r = calibrate(target.with_values(made.values), tuple(TRUE),
                  start={"relative_stiffness": 20.0, "damping": 20_000.0, "landing_angle": math.radians(65.0)},
                  options=OWN)
    for name, v in TRUE.items():
        assert r.values[name] == pytest.approx(v, rel=1e-6), name
    assert r.chi_square < 1e-10
    assert r.verification_difference <= 1e-6
    assert all(g.residual <= 1e-9 for g in r.gaits.values())
    assert np.all(np.isfinite(r.covariance)) and np.all(np.linalg.eigvalsh(r.covariance) > 0)


@pytest.fixture(scope="module")
def krel_fit():
    """Krel alone on the real means of the three conditions of TARGET, from Krel = 15."""
    return calibrate(TARGET, ["relative_stiffness"], start={"relative_stiffness": 15.0})


def test_two_starts_reach_the_same_optimum_and_the_profile_agrees(krel_fit):
    """Krel alone on the real means of three conditions: starts 15 and 40 give one optimum; its chi^2 is the
    profile's minimum, and the profile's 95% interval contains it and lies within a factor 2 of Gauss-Newton's."""
    a = krel_fit
    b = calibrate(TARGET, ["relative_stiffness"], start={"relative_stiffness": 40.0})
    assert a.values["relative_stiffness"] == pytest.approx(b.values["relative_stiffness"], rel=1e-6)
    assert a.chi_square == pytest.approx(b.chi_square, rel=1e-9)
    k, se = a.values["relative_stiffness"], a.standard_errors["relative_stiffness"]
    prof = profile_likelihood(a, "relative_stiffness", [k - 3 * se, k - 1.5 * se, k, k + 1.5 * se, k + 3 * se])
    assert prof.chi_square[2] == pytest.approx(a.chi_square, abs=1e-8)
    assert np.all(prof.chi_square >= a.chi_square - 1e-8)
    lo, hi = prof.interval
    gn_lo, gn_hi = a.confidence_intervals["relative_stiffness"]
    assert lo < k < hi
    assert 0.5 < (hi - lo) / (gn_hi - gn_lo) < 2.0
    assert prof.level == CHI2_95
    with pytest.raises(ParameterError, match=r"max_iterations must be an integer in \[1, 10000\]"):
        profile_likelihood(a, "relative_stiffness", [k], max_iterations=0)


def test_profile_edges_by_root_finding_match_a_fine_scan(krel_fit):
    """Krel alone on three conditions: the profile's 95% edges from a 5-point grid are within 1e-3 of where a fine
    scan of chi^2 (1e-3 apart, solved independently by predict) crosses chi^2_min + 3.84; the linear interpolation
    on the grid is not (it misses the upper edge by about 0.1)."""
    a = krel_fit
    k, se = a.values["relative_stiffness"], a.standard_errors["relative_stiffness"]
    grid = [k - 3 * se, k - 1.5 * se, k, k + 1.5 * se, k + 3 * se]
    prof = profile_likelihood(a, "relative_stiffness", grid)
    linear = profile_likelihood(a, "relative_stiffness", grid, edge_tolerance=None)
    for edge, rough in zip(prof.interval, linear.interval):
        xs = np.round(edge, 3) + 1e-3 * np.arange(-3, 4)
        c = np.array([np.sum(((predict(TARGET, {"relative_stiffness": x}, gaits=a.gaits).values - TARGET.values)
                              / TARGET.uncertainties) ** 2) for x in xs]) - a.chi_square - prof.level
        j = int(np.flatnonzero(np.sign(c[:-1]) != np.sign(c[1:]))[0])
        fine = xs[j] - c[j] * (xs[j + 1] - xs[j]) / (c[j + 1] - c[j])
        assert abs(edge - fine) <= 1e-3
    assert abs(linear.interval[1] - prof.interval[1]) > 1e-2


def test_a_model_of_its_own_reaches_every_solve():
    """predict and calibrate with another model (swing-leg retraction at a rate of its own): every gait is solved
    with that model and its parameter, which moves the prediction; the fit recovers the value that made the
    target and records the model; the model's parameter out of its range is named before any solve."""
    model, base = SwingLegRetraction(), Parameters(extra=(("retraction_rate", 0.5),))
    target = CalibrationTarget("one point", POINTS[:1], "test")
    own = predict(target, {"relative_stiffness": 20.0}, base=base, model=model)
    assert [(g.model, g.parameters.extra_value("retraction_rate")) for g in own.gaits.values()] == [(model, 0.5)] * 2
    assert abs(own.values[0] - predict(target, {"relative_stiffness": 20.0}).values[0]) > 0.01
    fit = calibrate(target.with_values(own.values), start={"relative_stiffness": 18.0}, base=base, model=model)
    assert fit.values["relative_stiffness"] == pytest.approx(20.0, rel=1e-4)
    d = fit.to_dict()
    assert d["model"]["name"] == "swing-leg-retraction" and d["model_parameters"] == {"retraction_rate": 0.5}
    with pytest.raises(ParameterError, match="retraction_rate"):
        predict(target, {"relative_stiffness": 20.0}, base=Parameters(extra=(("retraction_rate", 25.0),)), model=model)


def test_target_out_of_reach_gives_a_clear_message_and_no_fit():
    """Values no Krel can give (half weight at 10% of the work, added weight and mass at 200%)."""
    target = CalibrationTarget("impossible", (TargetPoint("100/50", 1.0, 0.5, 10.0, 2.0),
                                              TargetPoint("130/130", 1.3, 1.0, 200.0, 3.0)), "test")
    with pytest.raises(TargetOutOfReachError) as info:
        calibrate(target, ["relative_stiffness"], start={"relative_stiffness": 20.0})
    err = info.value
    assert isinstance(err, CalibrationError) and isinstance(err, RuntimeError)
    assert "misses the target" in str(err) and "p = " in str(err)
    assert err.best_chi_square > 100 and set(err.best_values) == {"relative_stiffness"}
    assert exit_status(err)[0] == 1


@pytest.mark.parametrize("kwargs, message", [
    (dict(free=["relative_stiffness", "stiffness"]), "not both"),
    (dict(free=["mass"]), "free parameter must be one of"),
    (dict(free=[]), "at least one"),
    (dict(free=["damping", "damping"]), "twice"),
    (dict(start={"relative_stiffness": 1000.0}), "relative_stiffness must be in [2, 200]"),
    (dict(start={"landing_angle": 65.0}), "landing_angle must be in"),
    (dict(normalisation="per-hour"), "normalisation must be one of"),
    (dict(start={"stiffness": 12_000.0}), "stiffness law is relative_stiffness"),
    (dict(free=["relative_stiffness", "damping", "landing_angle"], target=CalibrationTarget(
        "one", POINTS[:1], "test")), "fewer than the 3 free parameters"),
])
def test_invalid_input_is_named(kwargs, message):
    target = kwargs.pop("target", TARGET)
    with pytest.raises(ParameterError, match=message.replace("[", r"\[").replace("]", r"\]")):
        calibrate(target, **kwargs)


def test_invalid_targets():
    with pytest.raises(ParameterError, match="reference condition"):
        CalibrationTarget("x", (TargetPoint("100/100", 1.0, 1.0, 100.0, 1.0),), "test")
    with pytest.raises(ParameterError, match="uncertainty of 100/50"):
        TargetPoint("100/50", 1.0, 0.5, 62.0, 0.0)
    with pytest.raises(ParameterError, match="two sets of mass and gravity factors"):
        CalibrationTarget("x", (POINTS[0], TargetPoint("100/50", 1.0, 0.4, 62.0, 1.0, "stance_time")), "test")
    with pytest.raises(ParameterError, match="quantity"):
        TargetPoint("100/50", 1.0, 0.5, 62.0, 1.0, "torque")


def test_chi_square_survival_against_closed_forms():
    assert chi_square_survival(CHI2_95, 1) == pytest.approx(0.05, rel=1e-12)
    for x in (0.3, 2.0, 7.5, 40.0):
        assert chi_square_survival(x, 2) == pytest.approx(math.exp(-x / 2), rel=1e-12)  # exact for k = 2
        # k = 4: Q = exp(-x/2) (1 + x/2)
        assert chi_square_survival(x, 4) == pytest.approx(math.exp(-x / 2) * (1 + x / 2), rel=1e-12)
    assert chi_square_survival(0.0, 3) == 1.0


def test_cli_calibrate_json_and_exit_codes(capsys):
    """hipslip calibrate: exit 0 with a verified fit as JSON; exit 2 on invalid input before any work."""
    assert main(["calibrate", "--to", "teunissen2007", "--free", "relative_stiffness", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert schema.problems("calibration", d) == []
    assert d["kind"] == "calibration" and d["provenance"]["command"].startswith("hipslip calibrate")
    assert d["uncertainty_label"] == "mean ± s.e.m., n = 10 runners"
    assert d["free"] == ["relative_stiffness"] and d["degrees_of_freedom"] == 8
    lo, hi = d["confidence_intervals_95"]["relative_stiffness"]
    assert lo < d["values"]["relative_stiffness"] < hi
    assert d["verification_difference_percent"] <= 1e-6 and d["max_gait_residual"] <= 1e-9
    assert main(["calibrate", "--to", "teunissen2007", "--free", "relative_stiffness,mass"]) == 2
    assert "free parameter must be one of" in capsys.readouterr().err
    assert main(["calibrate", "--to", "nobody"]) == 2
    assert main(["calibrate", "--to", "teunissen2007", "--start", "landing_angle_deg=95"]) == 2


def test_cli_calibrate_does_not_import_the_studies(tmp_path):
    """The measured data are the package's: ``hipslip calibrate`` (its options, its help naming the targets,
    the target's lookup) imports nothing of hipslip_studies, which ``hipslip study`` alone imports."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "hipslip_casadi", "calibrate", "--to", "nobody"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and "target (--to) must be one of teunissen2007" in proc.stderr
    imported = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")}
    assert {"hipslip_casadi.calibration", "hipslip_casadi.datasets"} <= imported  # the log is the run's
    assert not {m for m in imported if m.split(".")[0] == "hipslip_studies"}


def test_the_measured_targets_are_the_tables():
    """metabolic_target: the nine conditions of Table 2 other than 100/100 with Teunissen et al.'s mean and
    s.e.m.; mechanics_target: contact and aerial time at 100% for the three added-mass conditions."""
    table = {c["condition"]: c for c in paper_table()}
    m = metabolic_target()
    assert [p.condition for p in m.points] == [c for c in table if c != "100/100"]
    assert all((p.value, p.uncertainty, p.factors, p.quantity) == (
        table[p.condition]["experimental_mean"], table[p.condition]["experimental_sem"],
        (table[p.condition]["mass_factor"], table[p.condition]["gravity_factor"]), "work") for p in m.points)
    assert m.uncertainty_label == METABOLIC_UNCERTAINTY == "mean ± s.e.m., n = 10 runners"
    k = mechanics_target()
    assert [(p.condition, p.quantity) for p in k.points] == [(c, q) for c in ("110/100", "120/100", "130/100")
                                                             for q in ("stance_time", "flight_time")]
    assert {(p.value, p.uncertainty) for p in k.points} == {(100.0, MECHANICS_ASSUMED_SE)}
    assert combined_target().points == m.points + k.points
    assert {n: f().name for n, f in TARGETS.items()} == {n: n for n in TARGETS}
    assert table["100/100"]["experimental_sem"] == 0.0 and len(table) == 10


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_cli_calibrate_interrupted(tmp_path, signum):
    """A real ``hipslip calibrate`` process stopped by a signal mid-fit: exit 130 / 143 and one line."""
    proc = subprocess.Popen([sys.executable, "-m", "hipslip_casadi.cli", "calibrate", "--to", "teunissen2007",
                             "--free", "relative_stiffness,damping,landing_angle"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)  # past the imports, inside the three-parameter fit
    assert proc.poll() is None, "the fit ended before the signal"
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 128 + signum
    assert err.strip() == (f"hipslip: interrupted by {signal.Signals(signum).name}; no result was recorded and no "
                           "partial output was left")
    assert out == ""
