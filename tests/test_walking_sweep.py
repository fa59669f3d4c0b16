"""Sweeps of walking gaits (issue 23): a grid of verified walking steps through the sweep's one door.

``run_sweep`` of a :class:`~hipslip_casadi.model.SpringMassWalking` spec solves each point with the walking
equations, warm-started along its line as a running sweep is; its rows are checked against direct
``solve_gait`` on the same chain (to 1e-9 in the unknowns) and one against the independent NumPy walking map of
``tests/springmass_reference.py`` (to 1e-7); the journal's walking records are re-verified on resume (an edited
one is rejected and solved again, and the resumed rows are the fresh ones); a point without a gait is a failed
row with its reason; what the walker does not have is refused with one line.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

import hipslip_casadi as h
from hipslip_casadi.cli import main
from hipslip_casadi.exceptions import GaitNotFoundError, ParameterError
from hipslip_casadi.gait import GaitEquations, WalkingGait
from hipslip_casadi.gait.walking import WALKING_GAIT_COLUMNS
from hipslip_casadi.model import GEYER_2006, SpringMassWalking
from hipslip_casadi.sweep import SweepSpec, executors, journal_path, parse_axis, read_journal, run_sweep
from hipslip_casadi.sweep.journal import gait_from_record, gait_record, pack_record, unpack_record
from springmass_reference import Walker, walking_step, walking_symmetric_fixed_point

MODEL = SpringMassWalking()
PARAMS, ENERGY = GEYER_2006
#: k 12-16 kN/m x alpha0 68-70 deg at the preset's 816 J, lines along the angle: 9 points, every one a gait.
GRID = ("stiffness=12000:16000:3", "landing_angle_deg=68:70:3")
#: The sweep's unknowns against direct solves on the same chain, and against the independent reference.
SAME = 1e-9
STATE_TOLERANCE = 1e-7


def _spec(grid=GRID, **kw):
    return SweepSpec(tuple(parse_axis(g, model=MODEL) for g in grid), model=MODEL, **kw)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    return run_sweep(_spec(), tmp_path_factory.mktemp("walking_sweep") / "out")


def _unknowns(row):
    return np.array([row[c] for c in ("touchdown_vx", "touchdown_vy", "foot_spacing", "double_support_time",
                                      "single_support_time")], float)


def test_the_rows_are_the_direct_solves_on_the_same_chain(fresh):
    spec = fresh.spec
    assert spec.walking and spec.given == "energy" and fresh.failed == 0 and len(fresh.rows) == 9
    direct = {}
    for row in fresh.rows:  # in point order: every warm start is an earlier point
        params, energy = spec.point_inputs((row["i_stiffness"], row["i_landing_angle_deg"]))
        assert energy == ENERGY and params.damping == 0 and params.mass == PARAMS.mass  # the preset's defaults
        assert (params.stiffness, params.landing_angle_deg) == pytest.approx((row["stiffness"],
                                                                              row["landing_angle_deg"]), rel=1e-15)
        warm = row["warm_start"]
        assert warm == ("reference" if row["point"] == 0 else row["point"] - 1 if row["i_landing_angle_deg"]
                        else row["point"] - 3)  # along its line, a line's first point from the line before
        gait = h.solve_gait(params, energy=energy, model=MODEL,
                            initial_guess=None if warm == "reference" else direct[warm])
        direct[row["point"]] = gait
        assert isinstance(gait, WalkingGait) and row["status"] == "verified"
        np.testing.assert_allclose(_unknowns(row), gait.unknowns(), rtol=0, atol=SAME)
        assert row["max_eigenvalue_modulus"] == pytest.approx(gait.max_eigenvalue_modulus, abs=1e-7)
        assert row["stable"] is gait.stable and row["residual"] <= 1e-9
        assert set(WALKING_GAIT_COLUMNS) <= set(row) and "torque" not in row and "percent_positive_work" not in row
    # both sides of the stability boundary are on this grid (0.897 at 12 kN/m, 68 deg; 1.215 at 12 kN/m, 70 deg)
    assert {r["stable"] for r in fresh.rows} == {True, False}


@pytest.mark.parametrize("point", [4, 8])
def test_a_row_is_the_independent_walking_map(fresh, point):
    """Point 4 (14 kN/m, 69 deg: Geyer et al.'s gait) and point 8 (16 kN/m, 70 deg, unstable, the end of the
    grid's chain) against the NumPy Dormand-Prince walker of tests/springmass_reference.py."""
    row = fresh.rows[point]
    params, energy = fresh.spec.point_inputs((row["i_stiffness"], row["i_landing_angle_deg"]))
    walker = Walker(mass=params.mass, leg_length=params.leg_length, stiffness=params.stiffness,
                    gravity=params.gravity, angle_of_attack=params.landing_angle, energy=energy)
    apex = gait_from_record(fresh.records[point]["gait"], fresh.spec.equations).apex_height
    y = walking_symmetric_fixed_point(walker, apex - 2e-3, apex + 2e-3)
    step = walking_step(walker, 0.0, y)
    td = step.touchdown_state
    assert (row["touchdown_vx"], row["touchdown_vy"]) == pytest.approx((td[2], td[3]), abs=STATE_TOLERANCE)
    assert row["foot_spacing"] == pytest.approx(step.next_foot, abs=STATE_TOLERANCE)
    assert row["double_support_time"] == pytest.approx(step.double_support_time, abs=STATE_TOLERANCE)
    assert row["step_time"] == pytest.approx(step.step_time, abs=STATE_TOLERANCE)
    assert row["speed"] == pytest.approx(step.mean_speed, abs=STATE_TOLERANCE)
    assert abs(row["apex_offset"]) < STATE_TOLERANCE  # the symmetric gait
    assert row["stable"] is (point == 4)


def _stop_when(condition):
    def progress(done, total, failed, elapsed):
        if condition(done, total, failed):
            raise KeyboardInterrupt
    return progress


def test_a_resumed_walking_sweep_verifies_its_journal_and_publishes_the_fresh_rows(fresh, tmp_path, monkeypatch):
    """Point 1's step is journaled with its foot spacing off by 1 mm (an edit sealed again) and the run stopped
    after 5 points (the spine 0, 3, 6 and the first line 1, 2): the resumed run verifies every journaled step
    again, rejects that one and solves it; its rows are the fresh run's."""
    spec, out = _spec(), tmp_path / "out"
    edited_inputs = spec.point_inputs((0, 1))  # point 1
    real = executors.gait_record

    def edited(g):
        d = real(g)
        if (g.parameters, g.energy) == edited_inputs:
            d["foot_spacing"] += 1e-3
        return d

    monkeypatch.setattr(executors, "gait_record", edited)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, progress=_stop_when(lambda done, total, failed: done >= 5))
    monkeypatch.undo()
    _, records = read_journal(journal_path(out), equations=spec.equations)
    assert sorted(records) == [0, 1, 2, 3, 6]
    assert records[1]["gait"]["foot_spacing"] == fresh.records[1]["gait"]["foot_spacing"] + 1e-3
    again = run_sweep(spec, out)
    assert (again.resumed, again.rejected, again.computed) == (4, 1, 5)
    assert again.rows == fresh.rows


def test_a_walking_record_round_trips_through_the_journal_and_is_no_running_gait(fresh):
    rec = dict(fresh.records[4])
    packed = pack_record(rec)
    back = unpack_record(packed)
    assert back["gait"] == rec["gait"]
    gait = gait_from_record(back["gait"], fresh.spec.equations)
    assert isinstance(gait, WalkingGait) and gait_record(gait) == rec["gait"]
    with pytest.raises(ValueError, match="do not match GaitResult"):
        gait_from_record(back["gait"], GaitEquations())


def test_a_point_without_a_walking_step_is_a_failed_row_with_its_reason(tmp_path):
    """At 800 J the walker at 72 deg has no step (its single support has two highest points): the row says so,
    and a direct solve from its neighbour fails too."""
    res = run_sweep(_spec(("energy=800", "landing_angle_deg=70,72")), tmp_path / "out")
    ok, bad = res.rows
    assert ok["status"] == "verified" and bad["status"] == "failed" and res.failed == 1
    assert bad["failure_type"] and "single support" in bad["failure_reason"] and bad["retries"] >= 1
    assert all(bad.get(c) is None for c in WALKING_GAIT_COLUMNS)
    params, energy = res.spec.point_inputs((0, 1))
    start = gait_from_record(res.records[0]["gait"], res.spec.equations)
    with pytest.raises(GaitNotFoundError):
        h.solve_gait(params, energy=energy, model=MODEL, initial_guess=start)


@pytest.mark.parametrize("argv, named", [
    (["--grid", "speed=1:2:2"], "speed"),
    (["--grid", "torque=1:2:2"], "torque"),
    (["--speed", "1.2", "--grid", "stiffness=13000,14000"], "speed"),
    (["--damping", "5", "--grid", "stiffness=13000,14000"], "damping"),
])
def test_what_the_walker_does_not_have_is_refused_in_one_line(capsys, tmp_path, argv, named):
    code = main(["sweep", "--model", "spring-mass-walking", *argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and f"{named}:" in err and "spring-mass-walking" in err
    assert not (tmp_path / "out").exists()


def test_the_api_refuses_a_speed_or_a_damped_walker():
    with pytest.raises(ParameterError, match="^speed: spring-mass-walking has no speed"):
        _spec(("stiffness=13000,14000",), fixed={"speed": 1.2})
    with pytest.raises(ParameterError, match="^damping: spring-mass-walking has no leg damping: damping must be 0"):
        _spec(("damping=0,10",))


def test_the_cli_takes_the_model_preset_and_writes_walking_rows(capsys, tmp_path):
    code = main(["sweep", "--model", "spring-mass-walking", "--grid", "stiffness=14000", "--grid",
                 "landing-angle-deg=69", "--out", str(tmp_path / "out"), "--format", "png", "--quiet"])
    capsys.readouterr()
    assert code == 0
    with open(tmp_path / "out" / "sweep.csv", newline="") as fh:
        (row,) = list(csv.DictReader(fh))
    assert (float(row["mass"]), float(row["energy"]), float(row["leg_length"])) == (80.0, 816.0, 1.0)
    direct = h.solve_gait(PARAMS, energy=ENERGY, model=MODEL)
    assert float(row["touchdown_vx"]) == pytest.approx(direct.touchdown_velocity[0], abs=SAME)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["report.md", "speed.png", "summary.json",
                                                                    "sweep.csv"]
    assert "has no figure yet" in (tmp_path / "out" / "report.md").read_text()
    assert math.isclose(float(row["landing_angle_deg"]), 69.0)


def test_two_workers_give_the_serial_rows(fresh, tmp_path):
    """The 9-point grid on a pool of two worker processes: the same rows as the serial run, point by point."""
    pooled = run_sweep(_spec(), tmp_path / "out", workers=2)
    assert pooled.rows == fresh.rows
