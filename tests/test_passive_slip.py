"""The passive SLIP through the package's one door: gait equations with the energy given (issue 23, item 1).

Every number is checked against tests/springmass_reference.py, an independent numpy integration of the passive
SLIP (its own equations, Dormand-Prince with event location; no code of the package), to 1e-7 in the states.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from hipslip_casadi import GaitGuess, ParameterError, Parameters, solve_gait
from hipslip_casadi.cli import main
from hipslip_casadi.continuation import continue_gait
from hipslip_casadi.gait import GaitEquations
from hipslip_casadi.loaders import load_sweep
from hipslip_casadi.sweep.spec import SweepSpec, parse_axis

from springmass_reference import Slip, slip_fixed_point_near, slip_map_slope, slip_stride

#: Seyfarth et al. 2002 (Seyfarth, Geyer & Herr 2003, Fig. 6): 80 kg, l0 1 m, k 20 kN/m, the energy of 5 m/s at an
#: apex height of 1 m, angle of attack 68 deg from the ground (the package's landing angle).
SEYFARTH = dict(mass=80.0, stiffness=20000.0, damping=0.0, leg_length=1.0, landing_angle=math.radians(68.0))
ENERGY = 80.0 * (0.5 * 5.0**2 + 9.81 * 1.0)
#: The window's ends located by the reference (tests/test_springmass_reference.py: FOLD and FLIP, checked there by
#: their defining properties, slope +1 and -1), in degrees.
FOLD_DEG = math.degrees(1.1572492039679596)
FLIP_DEG = math.degrees(1.2017220007023859)


@pytest.fixture(scope="module")
def reference():
    """The reference's self-stable fixed point at 68 deg: its stride and the apex map's slope there."""
    model = Slip()
    y = slip_fixed_point_near(model, 0.93, 1.0)
    return slip_stride(model, y), slip_map_slope(model, y, h=2e-5)[0]


@pytest.fixture(scope="module")
def passive():
    return solve_gait(Parameters(**SEYFARTH), energy=ENERGY)


@pytest.mark.parametrize("backend", ["cvodes", "compiled"])
def test_the_passive_gait_is_the_independent_reference(backend, reference, request):
    """Both backends find the reference's fixed point from the energy alone: the touchdown state, the stance
    time, the peak force, the mean speed and the apex map's slope, with a torque of zero."""
    if backend == "compiled":
        request.getfixturevalue("c_compiler")
    stride, slope = reference
    g = solve_gait(Parameters(**SEYFARTH), energy=ENERGY, backend=backend)
    td = stride.touchdown_state
    np.testing.assert_allclose(g.touchdown_velocity, td[2:], rtol=0, atol=1e-7)
    assert g.stance_time == pytest.approx(stride.stance_time, abs=1e-7)
    assert g.speed == pytest.approx(stride.mean_speed, abs=1e-7)
    assert g.peak_vertical_force == pytest.approx(stride.peak_vertical_force, rel=1e-6)
    assert g.apex_map_slope == pytest.approx(slope, abs=1e-6)
    np.testing.assert_allclose(g.liftoff_state, stride.liftoff_state, rtol=0, atol=1e-7)
    assert abs(g.torque) < 1e-6 and abs(g.net_work) < 1e-6 and g.damper_dissipation == 0.0
    assert g.system_energy == pytest.approx(ENERGY, rel=1e-10) and g.energy == ENERGY and g.target == ENERGY
    # the map keeps the energy: one multiplier is 1, the other the apex map's slope
    mults = sorted(m[0] for m in g.floquet_multipliers)
    assert mults == pytest.approx(sorted([slope, 1.0]), abs=1e-6)
    assert math.isnan(g.regulated_multipliers[0][0])  # the torque does not move the energy at touchdown


def test_energy_given_re_solves_the_paper_gait_at_its_own_energy():
    """The paper's (damped) nominal gait solved again with its energy given: the same gait, its speed measured."""
    by_speed = solve_gait(Parameters(), 3.0)
    by_energy = solve_gait(Parameters(), energy=by_speed.system_energy)
    assert by_energy.torque == pytest.approx(by_speed.torque, rel=1e-8)
    assert by_energy.speed == pytest.approx(3.0, abs=1e-9)
    np.testing.assert_allclose(by_energy.touchdown_velocity, by_speed.touchdown_velocity, rtol=0, atol=1e-9)
    assert by_energy.apex_map_slope is None  # a damped stride has no map at fixed energy
    assert by_speed.apex_map_slope is None and by_speed.energy is None


def test_the_passive_slip_is_the_limit_of_the_paper_model_at_zero_damping(passive):
    """The paper's model, its speed held at the passive gait's, followed as the damping goes to 0: the torque
    goes to 0 with it and the gait lands on the passive family's member of that speed."""
    damped = solve_gait(Parameters(**{**SEYFARTH, "damping": 5000.0}), passive.speed,
                        initial_guess=GaitGuess(100.0, *passive.touchdown_velocity, passive.stance_time))
    family = continue_gait(damped, "damping", 0.0)
    c = family.parameter_values
    tau = np.array([p.gait.torque for p in family.points])
    assert c[-1] < 0.01 and np.all(np.diff(c) < 0) and np.all(np.diff(tau) < 0) and tau[-1] < 1e-3
    limit = solve_gait(Parameters(**SEYFARTH), passive.speed, initial_guess=family.points[-1].gait)
    assert abs(limit.torque) < 1e-6
    np.testing.assert_allclose(limit.touchdown_velocity, passive.touchdown_velocity, rtol=0, atol=1e-8)
    assert limit.system_energy == pytest.approx(ENERGY, rel=1e-9)


def test_the_self_stable_window_is_located_by_continuation(passive):
    """Continued in the angle of attack at fixed energy, the family's apex map slope passes -1 (period doubling)
    and the family turns (the fold, the fixed points merging) at the reference's window ends."""
    up = continue_gait(passive, "landing_angle_deg", 70.0)
    flip = [s for s in up.special_points if s.type == "period_doubling"]
    assert len(flip) == 1 and math.degrees(flip[0].parameter_value) == pytest.approx(FLIP_DEG, abs=1e-4)
    down = continue_gait(passive, "landing_angle_deg", 60.0)
    fold = [s for s in down.special_points if s.type == "fold"]
    assert len(fold) == 1 and math.degrees(fold[0].parameter_value) == pytest.approx(FOLD_DEG, abs=1e-4)
    slopes = [p.gait.apex_map_slope for p in down.points]
    assert all(math.isfinite(s) for s in slopes)
    before = [s for p, s in zip(down.points, slopes) if math.degrees(p.parameter_value) > FOLD_DEG + 0.01]
    assert all(-1 < s < 1 for s in before[:5])  # self-stable inside the window


def test_the_energy_target_is_checked_and_exclusive():
    with pytest.raises(ParameterError, match="speed or its energy, not both"):
        solve_gait(Parameters(**SEYFARTH), 5.0, energy=ENERGY)
    with pytest.raises(ParameterError, match=r"energy must be .*\(0, 1e\+07\) J"):
        solve_gait(Parameters(**SEYFARTH), energy=-1.0)
    with pytest.raises(ParameterError, match="given"):
        GaitEquations(given="apex")


def test_a_family_of_given_energy_is_not_followed_in_speed(passive):
    with pytest.raises(ParameterError, match="fix its energy, not its speed"):
        continue_gait(passive, "speed", 5.5)
    by_speed = solve_gait(Parameters(), 3.0)
    with pytest.raises(ParameterError, match="fix its speed, not its energy"):
        continue_gait(by_speed, "energy", 900.0)


def test_a_sweep_of_given_energy_maps_the_self_stable_region(tmp_path):
    """hipslip sweep over (energy, angle of attack) of the passive SLIP: each point a verified gait of given energy
    (the energy a column, the speed measured, the apex map slope beside the multipliers), the points the same gaits
    as solve_gait's; a sweep fixing both the speed and the energy is refused."""
    args = ["sweep", "--model", "passive-slip", "--mass", "80", "--stiffness", "20000", "--damping", "0",
            "--grid", "energy=1700:1800:2", "--grid", "landing-angle-deg=67.5:68.5:2"]
    assert main([*args, "--out", str(tmp_path / "s")]) == 0
    with open(tmp_path / "s" / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and all(r["status"] == "verified" for r in rows)
    # drawn as what it is (the measured speed, the slope at fixed energy: no work to compare), and loaded back
    files = sorted(p.name for p in (tmp_path / "s").iterdir())
    assert {"apex_map_slope.png", "apex_map_slope.pdf", "speed.png"} <= set(files), files
    assert not any(f.startswith(("percent_positive_work", "max_multiplier")) for f in files), files
    saved = load_sweep(tmp_path / "s")
    assert saved.spec.given == "energy" and saved.grid("apex_map_slope").shape == (2, 2)
    row = next(r for r in rows if float(r["energy"]) == 1800.0 and float(r["landing_angle_deg"]) == 68.5)
    direct = solve_gait(Parameters(**{**SEYFARTH, "landing_angle": math.radians(68.5)}), energy=1800.0)
    assert float(row["speed"]) == pytest.approx(direct.speed, abs=1e-9)
    assert float(row["apex_map_slope"]) == pytest.approx(direct.apex_map_slope, abs=1e-7)
    assert abs(float(row["torque"])) < 1e-6
    assert main([*args, "--speed", "5", "--out", str(tmp_path / "t")]) == 2
    with pytest.raises(ParameterError, match="the speed or the energy of its gaits"):
        SweepSpec((parse_axis("energy=1700,1800"),), (("speed", 5.0),))


def test_the_command_line_solves_and_checks_a_gait_of_given_energy(tmp_path, capsys):
    """hipslip solve --energy, then hipslip check re-solves it at its energy: passes, and fails on an edited
    torque; --energy with --speed is refused."""
    args = ["--mass", "80", "--stiffness", "20000", "--damping", "0", "--landing-angle-deg", "68"]
    assert main(["solve", *args, "--energy", str(ENERGY), "--json"]) == 0
    saved = json.loads(capsys.readouterr().out)
    assert saved["given"] == "energy" and saved["energy"] == ENERGY and saved["apex_map_slope"] < 0
    path = tmp_path / "g.json"
    path.write_text(json.dumps(saved))
    assert main(["check", str(path)]) == 0
    capsys.readouterr()
    path.write_text(json.dumps({**saved, "torque": 0.5}))
    assert main(["check", str(path)]) == 1
    assert "torque moved from 0.5" in capsys.readouterr().err
    assert main(["solve", "--energy", "900", "--speed", "3"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
    assert main(["simulate", "--energy", "900"]) == 2
    assert "--energy: this command solves at a target speed" in capsys.readouterr().err


def test_the_command_line_continues_a_family_of_given_energy(tmp_path, capsys):
    """hipslip continue --energy follows the passive family in the angle of attack and names the period doubling;
    following the speed of a gait of given energy exits 2 naming why."""
    args = ["continue", "--model", "passive-slip", "--mass", "80", "--stiffness", "20000", "--damping", "0",
            "--landing-angle-deg", "68", "--energy", str(ENERGY)]
    assert main([*args, "--parameter", "landing-angle-deg", "--to", "69.5", "--out", str(tmp_path / "f"),
                 "--json"]) == 0
    family = json.loads(capsys.readouterr().out)
    assert family["start_energy"] == ENERGY and family["start_speed"] == pytest.approx(5.0593177, abs=1e-6)
    flip = [s for s in family["special_points"] if s["type"] == "period_doubling"]
    assert len(flip) == 1 and flip[0]["parameter_value"] == pytest.approx(FLIP_DEG, abs=1e-4)
    assert main([*args, "--parameter", "speed", "--to", "5", "--out", str(tmp_path / "g")]) == 2
    assert "its speed is measured, not followed" in capsys.readouterr().err
