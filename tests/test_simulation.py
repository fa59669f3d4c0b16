"""Stride-by-stride simulation (the paper's method) and its CLI (the torque-gap study: tests/test_torque_gap_study.py)."""

import csv
import json
import math
import re

import numpy as np
import pytest

from hipslip_casadi import Parameters, ParameterError, solve_gait
from hipslip_casadi.cli import main
from hipslip_casadi.simulation import (
    BodyFellError,
    RegulatorError,
    SimulationOptions,
    proportional_multipliers,
    simulate,
)


@pytest.fixture(scope="module")
def gait():
    return solve_gait(Parameters())


@pytest.fixture(scope="module")
def perturbed_start(gait):
    vx, vy = gait.touchdown_velocity
    return (vx, 1.05 * vy), 1.05 * gait.torque


@pytest.fixture(scope="module")
def regulated(gait, perturbed_start):
    v, tau = perturbed_start
    return simulate(gait.parameters, 25, v, tau, regulator="solve", speed=3.0)


def test_regulated_converges_to_fixed_point(gait, regulated):
    """The paper's regulator from a perturbed start reaches the solver's fixed point."""
    s = regulated.strides
    assert abs(s[0].torque / gait.torque - 1) > 1e-2  # the start really is away from the fixed point
    for rec in s:
        assert rec.average_speed == pytest.approx(3.0, abs=1e-9)  # every stride regulated to 3 m/s
    last = s[-1]
    assert abs(last.torque / gait.torque - 1) < 1e-6
    assert math.hypot(last.touchdown_vx - gait.touchdown_velocity[0],
                      last.touchdown_vy - gait.touchdown_velocity[1]) < 1e-6
    assert last.stance_time == pytest.approx(gait.stance_time, abs=1e-7)
    assert last.positive_work == pytest.approx(gait.positive_work, rel=1e-6)
    # it converges at the rate of the regulated multiplier (about -0.32): alternating, ratio matches
    mu = gait.regulated_multipliers[0][0]
    e = regulated.torques[:12] - gait.torque
    ratios = e[4:12] / e[3:11]
    assert np.all(ratios < 0)
    assert np.median(ratios) == pytest.approx(mu, abs=0.02)


def test_open_loop_from_fixed_point_stays(gait):
    sim = simulate(gait.parameters, 8, gait.touchdown_velocity, gait.torque)
    dev = np.abs(sim.touchdown_velocities - np.array(gait.touchdown_velocity)).max()
    assert dev < 1e-7
    assert np.all(np.abs(sim.average_speeds - 3.0) < 1e-7)
    assert sim.strides[0].stance_time == pytest.approx(gait.stance_time, abs=1e-9)  # first zero of eq (11)
    assert np.all(sim.torques == gait.torque)


def test_open_loop_perturbed_converges_to_gait_at_same_torque(gait, perturbed_start):
    """Open loop keeps the torque: it settles on the periodic gait of that torque, not at 3 m/s."""
    v, tau = perturbed_start
    sim = simulate(gait.parameters, 40, v, tau, regulator="none")
    vel = sim.touchdown_velocities
    assert np.abs(vel[-1] - vel[-2]).max() < 1e-8  # a periodic gait
    assert abs(sim.strides[-1].average_speed - 3.0) > 0.02  # speed not controlled (5% more torque: faster)
    # it is the solver's gait at that torque: solve for the speed that this torque gives
    other = solve_gait(gait.parameters, speed=sim.strides[-1].average_speed, initial_guess=gait)
    assert other.torque == pytest.approx(tau, rel=1e-7)
    assert np.allclose(other.touchdown_velocity, vel[-1], atol=1e-7)


def test_proportional_regulator_converges(gait, perturbed_start):
    v, tau = perturbed_start
    mult = proportional_multipliers(gait, 40.0)
    rate = math.hypot(*mult[0])
    assert rate < 0.8  # predicted by the linearised closed loop
    assert math.hypot(*proportional_multipliers(gait, 0.0)[0]) == pytest.approx(1.0, abs=1e-9)  # torque neutral
    sim = simulate(gait.parameters, 70, v, tau, regulator="proportional", gain=40.0)
    assert abs(sim.strides[-1].torque / gait.torque - 1) < 1e-6
    assert sim.strides[-1].average_speed == pytest.approx(3.0, abs=1e-6)
    # the next torque follows the rule
    s = sim.strides
    assert s[1].torque == pytest.approx(s[0].torque + 40.0 * (3.0 - s[0].average_speed), rel=1e-14)
    # the error shrinks at about the predicted rate
    e = np.abs(sim.torques - gait.torque)
    assert (e[60] / e[20]) ** (1 / 40) == pytest.approx(rate, abs=0.05)


def test_energy_per_stride_is_kinetic_energy_change(regulated):
    for rec in regulated.strides[:6]:
        balance = rec.net_work - rec.damper_dissipation - rec.spring_energy_at_liftoff
        assert balance == pytest.approx(rec.kinetic_energy_change, abs=1e-5)  # J; work ~130 J
    assert abs(regulated.strides[0].kinetic_energy_change) > 1.0  # the transient really exchanges energy


def test_liftoff_is_first_zero(gait, regulated):
    from hipslip_casadi.simulation import stance_forces

    rec = regulated.strides[0]
    f = stance_forces(gait.parameters, rec, n=400)
    assert np.all(f["F_y"][1:-1] > 0)
    assert abs(f["F_y"][-1]) < 1e-6 * gait.parameters.mass * gait.parameters.gravity


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(n_strides=0), r"n_strides must be an integer in \[1, 100000\]"),
    (dict(n_strides=2.5), r"n_strides must be an integer"),
    (dict(n_strides=True), r"n_strides must be an integer"),
    (dict(regulator="pid"), r"regulator must be one of none, solve, proportional"),
    (dict(gain=-1.0), r"gain must be in \(0, 1e\+06\) N m per m/s"),
    (dict(speed=0.0), r"speed must be in \(0, 100\) m/s"),
    (dict(torque=-5.0), r"torque must be in \[0, 100000\) N m"),  # held: zero allowed (the passive SLIP)
    (dict(torque=0.0, regulator="solve"), r"torque must be in \(0, 100000\) N m"),
    (dict(touchdown_velocity=(3.0, 0.5)), r"touchdown_vy must be in \(-100, 0\)"),
    (dict(touchdown_velocity=(3.0,)), r"touchdown_velocity must be a pair"),
    (dict(touchdown_velocity=(-3.0, -0.5)), r"^touchdown_vx must be in \(-1.07225, 100\) m/s with touchdown_vy -0.5 "
                                             r"m/s, got -3: the leg must compress at touchdown"),
    (dict(params="nominal"), r"params must be a hipslip_casadi.Parameters"),
    (dict(options=1), r"options must be a SimulationOptions"),
])
def test_bad_inputs(gait, kwargs, pattern):
    args = dict(params=gait.parameters, n_strides=3, touchdown_velocity=gait.touchdown_velocity,
                torque=gait.torque)
    args.update(kwargs)
    with pytest.raises(ParameterError, match=pattern):
        simulate(args.pop("params"), args.pop("n_strides"), args.pop("touchdown_velocity"), args.pop("torque"),
                 **args)


def test_a_start_is_valid_exactly_when_the_leg_compresses_at_touchdown():
    """The bound on vx is vy tan(beta) at the leg's touchdown angle: beta0 for the paper's model, beta0 - omega vy / g
    with swing-leg retraction (written here from the model's definition, not from the package's code)."""
    from hipslip_casadi.model import SwingLegRetraction
    from hipslip_casadi.simulation import check_touchdown_velocity

    p = Parameters()
    vy = -0.5
    for model, beta in ((None, p.landing_angle), (SwingLegRetraction(), p.landing_angle - 2.0 * vy / p.gravity)):
        params = p.with_extra("retraction_rate", 2.0) if model is not None else p
        bound = vy * math.tan(beta)
        assert check_touchdown_velocity(params, (bound + 1e-9, vy), model=model) == (bound + 1e-9, vy)
        with pytest.raises(ParameterError, match=rf"touchdown_vx must be in \({bound:g}, 100\) m/s .* "
                                                 rf"beta = {math.degrees(beta):.4g} deg"):
            check_touchdown_velocity(params, (bound - 1e-9, vy), model=model)
    assert check_touchdown_velocity(p, ("3", "-0.7"), text=True) == (3.0, -0.7)


def test_bad_options():
    with pytest.raises(ParameterError, match=r"search_interval must be in \(0, 0.05\]"):
        SimulationOptions(search_interval=0.1)
    with pytest.raises(ParameterError, match=r"chunk_points must be an integer in \[5, 1000000\]"):
        SimulationOptions(chunk_points=2)


def test_falling_start(gait):
    with pytest.raises(BodyFellError, match=r"stride 0: liftoff at height .* below the touchdown height"):
        simulate(gait.parameters, 5, (3.0, -3.0), gait.torque)
    with pytest.raises(RegulatorError, match=r"stride 0: no torque found"):
        simulate(gait.parameters, 5, (3.0, -3.0), gait.torque, regulator="solve")
    # a tiny torque on a slow, flat landing: the body never lifts off again in time
    with pytest.raises(BodyFellError, match=r"stride 0: "):
        simulate(gait.parameters, 3, (0.3, -0.05), 1.0, options=SimulationOptions(max_stance_time=0.5))


def test_cli_simulate_writes_and_json(capsys, tmp_path):
    out = tmp_path / "sim"
    code = main(["simulate", "--strides", "6", "--out", str(out), "--json", "--format", "png,svg", "--dpi", "100"])
    stdout, _ = capsys.readouterr()
    assert code == 0
    d = json.loads(stdout)
    assert d["kind"] == "simulation" and d["files"] == [str(out / f) for f in (
        "strides.csv", "simulation.json", "com_path.png", "com_path.svg", "ground_force.png", "ground_force.svg",
        "speed_torque.png", "speed_torque.svg")]
    rows = d["strides"]
    assert len(rows) == 6 and rows[0]["stride"] == 0
    assert all(abs(r["average_speed"] - 3.0) < 1e-9 for r in rows)
    assert sorted(p.name for p in out.iterdir()) == ["com_path.png", "com_path.svg", "ground_force.png",
                                                      "ground_force.svg", "simulation.json", "speed_torque.png",
                                                      "speed_torque.svg", "strides.csv"]
    png = (out / "com_path.png").read_bytes()  # --dpi 100: the pixels of the printed width at 100 dpi
    assert int.from_bytes(png[16:20], "big") == pytest.approx(100 * 7.0, abs=2)
    with open(out / "strides.csv") as fh:
        table = list(csv.DictReader(fh))
    assert float(table[-1]["torque"]) == pytest.approx(rows[-1]["torque"], rel=1e-15)
    summary = json.loads((out / "simulation.json").read_text())
    assert summary["inputs"]["regulator"] == "solve"
    assert summary["inputs"]["start_torque"] == pytest.approx(1.05 * summary["fixed_point"]["torque"], rel=1e-12)


@pytest.mark.parametrize("args, pattern", [
    (["--strides", "0"], r"strides must be an integer in \[1, 10000\]"),
    (["--strides", "2.5"], r"strides must be an integer"),
    (["--regulator", "pid"], r"regulator must be one of none, solve, proportional"),
    (["--regulator", "proportional", "--gain", "x"], r"gain must be a real number"),
    (["--gain", "5"], r"--gain applies only to --regulator proportional"),
    (["--perturb", "0.9"], r"perturb must be in \[-0.5, 0.5\]"),
    (["--touchdown-vx", "3"], r"give both --touchdown-vx and --touchdown-vy"),
    (["--touchdown-vx", "3", "--touchdown-vy", "1"], r"touchdown_vy must be in \(-100, 0\)"),
    (["--torque", "-1"], r"torque must be in \(0, 100000\) N m"),
    (["--touchdown-vx", "-3", "--touchdown-vy", "-0.5"], r"touchdown_vx must be in \(-1.07225, 100\) m/s with "
                                                         r"touchdown_vy -0.5 m/s, got -3: the leg must compress"),
])
def test_cli_bad_input(capsys, tmp_path, monkeypatch, args, pattern):
    import hipslip_casadi.commands.simulate as command

    def no_work(*a, **k):
        raise AssertionError("the fixed point was solved before the input was checked")

    monkeypatch.setattr(command, "solve_gait", no_work)
    out = tmp_path / "never"
    code = main(["simulate", "--out", str(out), *args])
    _, err = capsys.readouterr()
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and re.search(pattern, err)
    assert not out.exists()


def test_cli_out_dir_is_a_file_checked_first(capsys, tmp_path):
    f = tmp_path / "occupied"
    f.write_text("x")
    code = main(["simulate", "--strides", "10000", "--out", str(f)])  # would take minutes if it ran first
    _, err = capsys.readouterr()
    assert code == 2 and "exists and is not a directory" in err and f.read_text() == "x"


def test_cli_fall_exit_1(capsys, tmp_path):
    out = tmp_path / "never"
    code = main(["simulate", "--touchdown-vx", "3", "--touchdown-vy", "-3", "--regulator", "none",
                 "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 1 and "stride 0" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def _touchdown_vx(stride, P):  # a speed measure's function is module-level (SpeedMeasure's rule)
    return stride["touchdown_velocity"][0]


def test_solve_regulator_with_equations_of_another_speed_measure():
    """The "solve" regulator regulates the stride's average speed whatever the equations' speed measure: with a
    measure of the touchdown velocity (whose Jacobian row says nothing of the torque) it used to divide by
    that row's zero and fall (torque -inf); now it starts its secant from a probe and finds the same torques."""
    from hipslip_casadi.gait import GaitEquations, SpeedMeasure

    g = solve_gait(Parameters())
    v = (g.touchdown_velocity[0] * 1.03, g.touchdown_velocity[1])
    eq = GaitEquations(speed_measure=SpeedMeasure("touchdown_vx", "touchdown vx (m/s)", _touchdown_vx))
    ref = simulate(Parameters(), 3, touchdown_velocity=v, torque=g.torque, regulator="solve", speed=3.0)
    other = simulate(Parameters(), 3, touchdown_velocity=v, torque=g.torque, regulator="solve", speed=3.0,
                     equations=eq)
    tol = SimulationOptions().speed_tolerance
    for a, b in zip(ref.strides, other.strides):
        assert abs(b.average_speed - 3.0) <= 100 * tol
        assert b.torque == pytest.approx(a.torque, rel=1e-8)
