"""Pseudo-arclength continuation: a real fold, a simple family against solve_gait, errors and the CLI."""

import csv
import json
import math
import re

import numpy as np
import pytest

from hipslip_casadi import GaitNotFoundError, ParameterError, Parameters, solve_gait, verify_gait
from hipslip_casadi.cli import main
from hipslip_casadi.presentation import bifurcation_figure
from hipslip_casadi.continuation import (
    PARAMETERS,
    ContinuationError,
    ContinuationOptions,
    continue_gait,
    parameter_value,
)

K15 = Parameters(stiffness=15_000.0)  # c = 20,000 bilinear, nominal mass and gravity


@pytest.fixture(scope="module")
def k15_start():
    return solve_gait(K15, 3.0)


@pytest.fixture(scope="module")
def k15_family(k15_start):
    """The k = 15 kN/m family continued in speed from 3 m/s towards 1.5 m/s (it folds near 2.03 m/s)."""
    return continue_gait(k15_start, "speed", 1.5, max_points=400)


def _scaled(gait, w0):
    return np.r_[gait.unknowns() / np.abs(w0), math.log(gait.speed)]


# ----------------------------------------------------------------------------- the fold


def test_fold_detected_and_located(k15_family):
    folds = k15_family.folds
    assert len(folds) >= 1
    fold = folds[0]
    assert 2.02 <= fold.parameter_value <= 2.05
    assert 130.0 <= fold.torque <= 175.0
    assert fold.located
    # the fold is the speed minimum of the family
    speeds = k15_family.parameter_values
    assert fold.parameter_value <= speeds.min() + 1e-9
    # at a turning point in speed the regulated map (torque re-solved to hold the speed) has a
    # multiplier +1: an independent check of the location (regulated multipliers from verify_gait)
    assert fold.gait.regulated_max_multiplier == pytest.approx(1.0, abs=1e-6)
    reg = fold.gait.regulated_multipliers[0]
    assert reg[0] == pytest.approx(1.0, abs=1e-6) and reg[1] == 0.0
    assert fold.gait.residual <= 1e-9


def test_continuation_passes_the_fold(k15_family):
    fold = k15_family.folds[0]
    i, j = fold.interval
    before = k15_family.points[: i + 1]
    after = k15_family.points[j:]
    assert len(after) >= 5
    # speed decreases up to the fold and increases again after it
    sb = np.array([p.parameter_value for p in before])
    sa = np.array([p.parameter_value for p in after])
    assert np.all(np.diff(sb) < 0)
    assert np.all(np.diff(sa[:5]) > 0)
    assert sa.max() > fold.parameter_value + 2e-3
    assert all(p.tangent[4] < 0 for p in before) and all(p.tangent[4] > 0 for p in after[:5])
    # several gaits share one speed: a speed crossed on both sides of the fold, at different torques
    v = 0.5 * (fold.parameter_value + sa.max())
    tb = np.interp(v, sb[::-1], [p.torque for p in before][::-1])
    k = int(np.argmax(sa > v))
    ta = np.interp(v, sa[: k + 1], [p.torque for p in after[: k + 1]])
    assert abs(tb - ta) > 5.0
    # torque falls monotonically through the fold region (no return to the upper branch)
    torques = np.array([p.torque for p in k15_family.points])
    assert np.all(np.diff(torques) < 0)


def test_every_point_verified_and_no_jump(k15_family, k15_start):
    opts = ContinuationOptions()
    assert len(k15_family.points) >= 20
    w0 = k15_start.unknowns()
    prev = None
    for p in k15_family.points:
        g = p.gait
        assert g.residual <= 1e-9
        assert g.speed == p.parameter_value
        assert g.parameters == K15
        again = verify_gait(g.parameters, g.speed, g.unknowns())  # independent re-verification
        assert again.residual <= 1e-9
        assert again.torque == g.torque
        x = _scaled(g, w0)
        if prev is not None:
            x_prev, t_prev = prev
            # consecutive points close in scaled (w, ln v): at most a step and its correction
            assert np.linalg.norm(x - x_prev) <= 1.2 * opts.max_step
            assert math.acos(min(1.0, float(np.dot(t_prev, p.tangent)))) <= opts.max_tangent_angle + 1e-12
        prev = (x, np.array(p.tangent))
    arcs = [p.arclength for p in k15_family.points]
    assert np.all(np.diff(arcs) > 0)


def test_stability_change_and_period_doubling(k15_family):
    changes = k15_family.special("stability_change")
    assert len(changes) >= 1
    sc = changes[0]
    assert sc.located
    assert sc.gait.max_multiplier == pytest.approx(1.0, abs=1e-6)
    assert 2.02 <= sc.parameter_value <= 2.05
    i, j = sc.interval
    assert k15_family.points[i].gait.stable and not k15_family.points[j].gait.stable
    # the multiplier leaves the unit circle through -1: a period doubling at the same point
    pd = k15_family.special("period_doubling")
    assert len(pd) >= 1
    re, im = pd[0].gait.floquet_multipliers[0]
    assert re == pytest.approx(-1.0, abs=1e-6) and im == 0.0
    assert pd[0].parameter_value == pytest.approx(sc.parameter_value, rel=1e-9)
    # every point's stability agrees with its multipliers, and the stable points precede the change
    stable = [p.gait.stable for p in k15_family.points]
    assert all(stable[: i + 1]) and not any(stable[j:])
    assert all((p.gait.max_multiplier < 1) == p.gait.stable for p in k15_family.points)
    # the special points are verified gaits too
    assert all(s.gait.residual <= 1e-9 for s in k15_family.special_points)
    assert [s.arclength for s in k15_family.special_points] == sorted(s.arclength for s in k15_family.special_points)


def test_family_ends_where_the_flight_vanishes(k15_family):
    # after the fold the family is followed until it stops being a running gait (flight time -> 0)
    assert not k15_family.reached_target
    assert "family ends" in k15_family.stop_reason and "flight time" in k15_family.stop_reason
    assert k15_family.points[-1].gait.flight_time < 1e-3


def test_figure(k15_family):
    fig = bifurcation_figure(k15_family)
    assert len(fig.axes) == 4
    styles = {line.get_linestyle() for line in fig.axes[0].lines}
    assert "-" in styles and "--" in styles


# ----------------------------------------------------------------------------- simple families


@pytest.fixture(scope="module")
def nominal():
    return solve_gait(Parameters(), 3.0)


def test_gravity_family_matches_solve_gait(nominal):
    res = continue_gait(nominal, "gravity", 0.5 * 9.81)
    assert res.reached_target and res.points[-1].parameter_value == 0.5 * 9.81
    assert res.points[-1].gait.parameters.gravity == 0.5 * 9.81
    g = res.parameter_values
    assert np.all(np.diff(g) < 0)
    for k in (len(res.points) // 3, 2 * len(res.points) // 3, len(res.points) - 1):
        pt = res.points[k]
        ref = solve_gait(pt.gait.parameters, 3.0)
        assert pt.gait.torque == pytest.approx(ref.torque, rel=1e-7)
        assert pt.gait.positive_work == pytest.approx(ref.positive_work, rel=1e-7)
    assert res.special_points == ()


def test_relative_stiffness_at_fixed_mass_gravity(nominal):
    res = continue_gait(nominal, "relative_stiffness", 25.0)
    end = res.points[-1].gait
    assert res.reached_target
    assert end.parameters.relative_stiffness == pytest.approx(25.0, rel=1e-12)
    assert end.parameters.mass == nominal.parameters.mass and end.parameters.gravity == nominal.parameters.gravity
    ref = solve_gait(Parameters.from_relative_stiffness(25.0), 3.0)
    assert end.torque == pytest.approx(ref.torque, rel=1e-7)


def test_damping_down_and_max_points(nominal):
    res = continue_gait(nominal, "damping", 15_000.0)
    assert res.reached_target
    ref = solve_gait(Parameters(damping=15_000.0), 3.0)
    assert res.points[-1].gait.torque == pytest.approx(ref.torque, rel=1e-7)
    short = continue_gait(nominal, "landing_angle", math.radians(66.0), max_points=3)
    assert len(short.points) == 3 and not short.reached_target
    assert "max_points" in short.stop_reason
    assert parameter_value(short.points[-1].gait.parameters, 3.0, "landing_angle") > nominal.parameters.landing_angle


# ----------------------------------------------------------------------------- errors


def test_errors(nominal):
    with pytest.raises(ParameterError, match=r"parameter must be one of mass, gravity.*did you mean 'speed'"):
        continue_gait(nominal, "sped", 2.0)
    with pytest.raises(ParameterError, match=r"parameter must be one of"):
        continue_gait(nominal, 3, 2.0)
    with pytest.raises(ParameterError, match=r"to must differ from the start value speed = 3"):
        continue_gait(nominal, "speed", 3.0)
    with pytest.raises(ParameterError, match=r"to must be in \(0, 1000\) m/s\^2"):
        continue_gait(nominal, "gravity", -1.0)
    with pytest.raises(ParameterError, match=r"to must be a real number"):
        continue_gait(nominal, "mass", "heavy")
    with pytest.raises(ParameterError, match=r"max_points must be an integer in \[2, 100000\]"):
        continue_gait(nominal, "mass", 70.0, max_points=1)
    with pytest.raises(ParameterError, match=r"start must be a GaitResult"):
        continue_gait(Parameters(), "mass", 70.0)
    with pytest.raises(ParameterError, match=r"options must be a ContinuationOptions"):
        continue_gait(nominal, "mass", 70.0, options={})
    with pytest.raises(ParameterError, match=r"step must be in \(0, 1\]?"):
        continue_gait(nominal, "mass", 70.0, step=0.0)
    with pytest.raises(ParameterError, match=r"min_step must be < max_step"):
        ContinuationOptions(min_step=0.1, max_step=0.01)
    with pytest.raises(ParameterError, match=r"step \(0.5\) must not exceed max_step \(0.1\)"):
        continue_gait(nominal, "mass", 70.0, step=0.5, options=ContinuationOptions(max_step=0.1))
    with pytest.raises(ParameterError, match=r"max_newton_iterations must be an integer"):
        ContinuationOptions(max_newton_iterations=0)
    with pytest.raises(ParameterError, match=r"noise_tolerance must be in \[newton_tolerance, solver.residual_"):
        ContinuationOptions(noise_tolerance=1e-9)
    with pytest.raises(ParameterError, match=r"max_tangent_angle must be in"):
        ContinuationOptions(max_tangent_angle=2.0)
    assert set(PARAMETERS) >= {"speed", "gravity", "mass", "stiffness", "relative_stiffness", "damping",
                               "landing_angle", "leg_length"}


def test_no_step_succeeds(nominal):
    # a corrector that can never meet its tolerance: every step is rejected
    opts = ContinuationOptions(newton_tolerance=1e-300, noise_tolerance=1e-300, max_newton_iterations=1, min_step=1e-3)
    with pytest.raises(ContinuationError, match=r"no continuation step succeeded from mass = 63.3 kg") as info:
        continue_gait(nominal, "mass", 70.0, options=opts)
    assert isinstance(info.value, GaitNotFoundError)


# ----------------------------------------------------------------------------- CLI


def _run(capsys, *args):
    code = main(["continue", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_follows_the_family_on_the_compiled_backend(capsys, tmp_path, monkeypatch, c_compiler):
    """hipslip continue --backend compiled: the family on the generated-code stance, every point verified by the
    compiled check (counted here) and the summary says so; its end gait is the CVODES one within the backends'
    agreement (1e-7 in the torque)."""
    from hipslip_casadi.backends.compiled import CompiledBackend

    checks = []
    real = CompiledBackend.model_check

    def counted(self, *a, **k):
        check = real(self, *a, **k)
        checks.append(check.method)
        return check

    monkeypatch.setattr(CompiledBackend, "model_check", counted)
    code, out, err = _run(capsys, "--parameter", "speed", "--to", "3.1", "--backend", "compiled", "--out", "fam")
    assert code == 0, err
    with open(tmp_path / "fam" / "continuation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    summary = json.loads((tmp_path / "fam" / "summary.json").read_text())
    assert summary["backend"] == "compiled" and len(checks) >= len(rows) - 1
    assert all(m.startswith("compiled RK6 step doubling") for m in checks)
    assert float(rows[-1]["speed"]) == pytest.approx(3.1, abs=1e-12)
    assert all(float(r["residual"]) <= 1e-9 for r in rows)
    ref = solve_gait(Parameters(), 3.1)
    assert float(rows[-1]["torque"]) == pytest.approx(ref.torque, rel=1e-7)
    assert all("(80 and 160 steps)" in m for m in checks)  # the family's default --steps
    code, _, err = _run(capsys, "--parameter", "speed", "--to", "3.1", "--backend", "fast", "--out", "x")
    assert code == 2 and "--backend must be one of cvodes, compiled, batched, got 'fast'" in err
    code, _, err = _run(capsys, "--parameter", "speed", "--to", "3.1", "--steps", "40", "--out", "x")
    assert code == 2 and "--steps applies to the compiled backend only" in err
    assert not (tmp_path / "x").exists()

def test_cli_writes_csv_plot_summary(capsys, tmp_path):
    code, out, err = _run(capsys, "--parameter", "landing-angle-deg", "--to", "66", "--points", "30",
                          "--out", "fam")
    assert code == 0, err
    d = tmp_path / "fam"
    assert sorted(p.name for p in d.iterdir()) == ["bifurcation.pdf", "bifurcation.png", "continuation.csv",
                                                   "summary.json"]
    with open(d / "continuation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[0]["landing_angle_deg"]) == pytest.approx(65.0, abs=1e-12)
    assert float(rows[-1]["landing_angle_deg"]) == pytest.approx(66.0, abs=1e-12)
    assert all(float(r["residual"]) <= 1e-9 for r in rows)
    assert rows[0]["stable"] == "True" and rows[0]["point"] == "0"
    summary = json.loads((d / "summary.json").read_text())
    assert summary["reached_target"] and summary["points"] == len(rows) - len(summary["special_points"])
    ref = solve_gait(Parameters(landing_angle=math.radians(66.0)), 3.0)
    assert float(rows[-1]["torque"]) == pytest.approx(ref.torque, rel=1e-7)
    assert (d / "bifurcation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (d / "bifurcation.pdf").read_bytes()[:5] == b"%PDF-"
    # named relative to the folder they are in (the folder may move with its checkout)
    assert summary["files"] == ["continuation.csv", "bifurcation.png", "bifurcation.pdf", "summary.json"]
    assert all((d / f).is_file() for f in summary["files"])
    assert "verified gaits" in out


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["--parameter", "sped", "--to", "2"], r"parameter must be one of mass, .*did you mean 'speed'"),
        (["--parameter", "landing-angle", "--to", "1.6"], r"to must be in \(0, 1.5708\) rad"),
        (["--parameter", "speed", "--to", "3"], r"to must differ from the start value speed = 3 m/s"),
        (["--parameter", "gravity", "--to", "fast"], r"to must be a real number"),
        (["--parameter", "landing-angle-deg", "--to", "95"], r"to must be in \(0, 90\) deg"),
        (["--parameter", "mass", "--to", "70", "--points", "1"], r"points must be an integer in \[2, 10000\]"),
        (["--parameter", "mass", "--to", "70", "--points", "2.5"], r"points must be an integer"),
        (["--parameter", "mass", "--to", "70", "--mass", "-1"], r"mass must be in \(0, 100000\) kg"),
        (["--parameter", "mass", "--to", "70", "--out", "afile"], r"output folder 'afile' exists and is not a dir"),
        (["--to", "70"], r"required: --parameter"),
    ],
)
def test_cli_bad_input(capsys, tmp_path, args, pattern):
    (tmp_path / "afile").write_text("keep\n")
    code, out, err = _run(capsys, *args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert re.search(pattern, err), err
    assert out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing written
    assert (tmp_path / "afile").read_text() == "keep\n"
