"""Sweeps on the batched backend: each chain's runs of points solved as lines, every lane that failed solved alone
as on the compiled path; the same gaits as the compiled sweep; the command line offers it, not for walking."""

import csv
import dataclasses
import json
import sys

import pytest

from hipslip_casadi import NonConvergenceError
from hipslip_casadi.backends.batched import BatchedBackend
from hipslip_casadi.cli import main
from hipslip_casadi.sweep import SweepSpec, executors, parse_axis, run_sweep
from hipslip_casadi.sweep.executors import NEIGHBOUR_FAILED_NOTE as NOTE
from hipslip_casadi.sweep.executors import SOLVED, SweepTask, solve_task

# lines of 9 along Krel; the 0.8 g0 ... 1.3 g0 spine; four points without a gait (no flight phase at high g, low Krel)
GRID = ("gravity=0.8g0:1.3g0:4", "relative_stiffness=10:30:9")
FIXED = {"damping": 20_000.0}
RTOL = 1e-8


@pytest.fixture(autouse=True)
def _compiler(c_compiler):
    """Every test here needs the compiled code (skipped, with the reason, where no C compiler works)."""


def _spec(backend, grid=GRID):
    return SweepSpec(tuple(parse_axis(g) for g in grid), FIXED, backend=backend)


@pytest.fixture
def lines(monkeypatch):
    """The lines the batched backend solves, alone or several together, as (points, gaits found) of each line."""
    seen = []
    real, real_lines = BatchedBackend.solve_line, BatchedBackend.solve_lines

    def spy(self, params_list, speed=3.0, start_guess=None, before=None):
        out = real(self, params_list, speed, start_guess, before)
        seen.append((len(out), sum(g is not None for g in out.gaits)))
        return out

    def spy_lines(self, lines, speed=3.0, start_guess=None, before=None, speeds=None):
        out = real_lines(self, lines, speed, start_guess, before, speeds)
        seen.extend((len(line), sum(g is not None for g in line.gaits)) for line in out)
        return out

    monkeypatch.setattr(BatchedBackend, "solve_line", spy)
    monkeypatch.setattr(BatchedBackend, "solve_lines", spy_lines)
    return seen


def test_the_batched_sweep_finds_the_compiled_sweeps_gaits(tmp_path, lines):
    compiled = run_sweep(_spec("compiled"), tmp_path / "compiled")
    batched = run_sweep(_spec("batched"), tmp_path / "batched")
    assert lines and max(n for n, _ in lines) >= 3 and sum(found for _, found in lines) > 0  # (tasks sized by time)
    assert [r["status"] for r in batched.rows] == [r["status"] for r in compiled.rows]
    assert sum(r["status"] != "verified" for r in batched.rows) == batched.failed == 4
    for a, b in zip(compiled.rows, batched.rows):
        assert b["failure_type"] == a["failure_type"]
        if a["status"] == "verified":
            assert b["torque"] == pytest.approx(a["torque"], rel=RTOL)
            assert b["stance_time"] == pytest.approx(a["stance_time"], rel=RTOL)
    records = [r for r in batched.records if r["status"] == "ok"]
    assert {r["gait"]["solver"] for r in records} == {"batched"}
    assert all(r["solve_time"] > 0 for r in batched.records)


def test_the_batched_sweep_does_not_depend_on_the_workers(tmp_path):
    """Its lines are whole (their lanes' predictors and chunks follow the line, not tasks cut by measured times)
    and its spine is solved point by point: on two workers every cell of every row is the inline sweep's."""
    inline = run_sweep(_spec("batched"), tmp_path / "inline")
    pooled = run_sweep(_spec("batched"), tmp_path / "pooled", workers=2, parent_helps=False)  # the workers solve
    assert (tmp_path / "inline" / "sweep.csv").read_bytes() == (tmp_path / "pooled" / "sweep.csv").read_bytes()
    assert sum(r["status"] == "verified" for r in pooled.rows) == len(pooled.rows) - 4


def _line_task(spec, first, n):
    """A task of ``n`` points of the line along Krel at the first gravity, from ``first``, warm-started at the
    point before it (solved here on the compiled backend)."""
    from hipslip_casadi import solve_gait

    points = tuple((k, *spec.point_inputs((0, k))) for k in range(first, first + n))
    p, v = spec.point_inputs((0, first - 1))
    warm = solve_gait(p, v, backend="compiled")
    return SweepTask(points, warm, first - 1, spec.backend, spec.equations)


def test_a_lane_that_fails_is_solved_alone_from_the_last_gait_before_it(monkeypatch):
    """Two lanes made to fail in the line (points 3 and 4): each solved alone, as the compiled task solves it,
    from the last verified gait before it (point 3's fallback gait for point 4); their records are verified
    gaits, equal to the compiled task's."""
    spec = _spec("batched")
    failing = {2, 3}  # the line: points 1 ... 5 (from the warm gait at point 0), so points 3 and 4
    real = BatchedBackend.solve_line

    def failing_line(self, params_list, speed=3.0, start_guess=None, before=None):
        out = real(self, params_list, speed, start_guess, before)
        gone = NonConvergenceError("a lane made to fail (test)")
        points = tuple(dataclasses.replace(pt, gait=None, error=gone) if pt.index in failing else pt
                       for pt in out.points)
        return dataclasses.replace(out, points=points)

    monkeypatch.setattr(BatchedBackend, "solve_line", failing_line)
    alone = []
    real_solver = executors._solver

    def solver(backend):
        solve = real_solver(backend)

        def counted(params, speed, **kw):
            alone.append((params.relative_stiffness, kw["initial_guess"].parameters.relative_stiffness))
            return solve(params, speed, **kw)

        return counted

    monkeypatch.setattr(executors, "_solver", solver)
    task = _line_task(spec, 1, 5)  # points 1 ... 5, warm at point 0; the line: 1 ... 5 continued from point 0
    entries, handed = solve_task(task)
    krel = [spec.point_inputs((0, k))[0].relative_stiffness for k in range(6)]
    assert alone == [(krel[3], krel[2]), (krel[4], krel[3])]
    assert [(e[0], e[1], e[5]) for e in entries] == [(k, True, SOLVED) for k in range(1, 6)]
    assert [e[4]["warm_start"] for e in entries] == [0, 1, 2, 3, 4]
    assert handed == {5: (handed[5][0], 5)} and handed[5][0].torque == entries[-1][4]["gait"]["torque"]
    compiled, _ = solve_task(dataclasses.replace(task, backend="compiled"))
    for a, b in zip(compiled, entries):
        assert b[4]["gait"]["torque"] == pytest.approx(a[4]["gait"]["torque"], rel=RTOL)
        assert b[4]["gait"]["solver"] == "batched"


def test_a_journaled_point_splits_the_line_and_is_verified_again(lines):
    """A task whose third point an earlier run journaled: the points before it are one line, it is verified
    again (not solved), and the points after it are a line from its gait."""
    from hipslip_casadi.sweep.executors import REVERIFIED, journal_candidate

    spec = _spec("batched")
    task = _line_task(spec, 1, 5)
    compiled, _ = solve_task(dataclasses.replace(task, backend="compiled"))
    task = dataclasses.replace(task, journaled={3: journal_candidate(compiled[2][4])})
    entries, _ = solve_task(task)
    assert lines == [(2, 2), (2, 2)]  # (points 1, 2 from the warm gait), (points 4, 5 from point 3's gait)
    assert [(e[0], e[1], e[5]) for e in entries] == [(1, True, SOLVED), (2, True, SOLVED), (3, True, REVERIFIED),
                                                    (4, True, SOLVED), (5, True, SOLVED)]
    assert [e[4]["warm_start"] for e in entries] == [0, 1, 2, 3, 4]


def test_a_point_the_line_and_its_own_solve_miss_has_its_own_solves_failure(lines):
    """The Krel 10 line at 1.3 g0 (no flight phase from 1.13 g0 on at Krel 10) run from the gait at 0.8 g0 on the
    spine: the failure record is the compiled task's (type and reason), the points after it as the compiled
    task's too."""
    spec = _spec("batched", ("relative_stiffness=10:12:2", "gravity=0.8g0:1.3g0:4"))
    from hipslip_casadi import solve_gait

    points = tuple((k, *spec.point_inputs((0, k))) for k in range(1, 4))
    warm = solve_gait(*spec.point_inputs((0, 0)), backend="compiled")
    task = SweepTask(points, warm, 0, "batched", spec.equations)
    entries, _ = solve_task(task)
    compiled, _ = solve_task(dataclasses.replace(task, backend="compiled"))
    assert lines == [(3, lines[0][1])]  # points 1 ... 3, from the warm gait
    assert [e[1] for e in entries] == [e[1] for e in compiled] and not all(e[1] for e in entries)
    for a, b in zip(compiled, entries):
        assert (b[4]["failure_type"], b[4]["warm_start"]) == (a[4]["failure_type"], a[4]["warm_start"])
        assert b[4]["failure_reason"].endswith(NOTE) == a[4]["failure_reason"].endswith(NOTE)
    assert [e[4]["failure_reason"].endswith(NOTE) for e in entries] == [False, False, True]  # the coarse walk


def test_the_command_line_sweeps_on_the_batched_backend(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["sweep", "--grid", "mass=1m0,1.2m0", "--grid", "relative_stiffness=15:25:3", "--backend", "batched",
                 "--out", str(out), "--format", "png", "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert "6 points: 6 verified gaits, 0 without a gait" in capsys.readouterr().out
    with open(out / "sweep.csv", newline="") as fh:
        assert [r["status"] for r in csv.DictReader(fh)] == ["verified"] * 6


@pytest.mark.parametrize("argv", [
    ["sweep", "--model", "spring-mass-walking", "--grid", "stiffness=14000", "--grid", "landing-angle-deg=69"],
    ["solve", "--model", "spring-mass-walking"],
])
def test_a_walking_model_on_the_batched_backend_is_one_line_exit_2(argv, tmp_path, capsys):
    out = tmp_path / "out"
    code = main([*argv, "--backend", "batched", *(["--out", str(out)] if argv[0] == "sweep" else [])])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "backend 'batched' solves stance-flight gaits; spring-mass-walking states its own phases" in err
    assert not out.exists()



def test_an_energy_given_line_takes_energies():
    """A line of the passive SLIP with its energy given checks its targets as energies (the sweep hands energy
    lines to the batched backend too): the reference energy (over 100, out of range as a speed) is a target, and
    the energy's own range is the one checked. (A whole
    energy sweep on both backends, 21 points, agreed in status and to 1e-11 in speed when this was written; it
    is not run here, for the ~8 s of building the passive model's vector library.)"""
    import types

    from hipslip_casadi import ParameterError
    from hipslip_casadi.backends.batched import line
    from hipslip_casadi.gait import GaitEquations
    from hipslip_casadi.model import PassiveSlip

    ref, energy, _ = PassiveSlip().reference_start("energy")
    backend = types.SimpleNamespace(equations=GaitEquations(PassiveSlip(), given="energy"))
    params, targets = line._points(backend, [ref, ref], energy)
    assert list(targets) == [energy, energy] and params == [ref, ref]
    assert energy > 100
    with pytest.raises(ParameterError, match=r"energy must be in \(0, 1e\+07\) J, got -5"):
        line._points(backend, [ref], -5.0)


def test_failed_lanes_and_retries_solved_in_lock_step_are_those_solved_one_by_one(tmp_path, monkeypatch):
    """The failed lanes after a failure on a line and a retry round's points are solved in lock step
    (gait.lockstep.drive_lanes); the sweep's rows are those of solving each alone (drive_lanes replaced by a loop
    of single drives), cell for cell but the solve times."""
    from hipslip_casadi.gait import lockstep
    from hipslip_casadi.gait.homotopy import drive

    # lines from stiff to soft at high gravity: each runs into the end of the running gaits (10 points without one)
    grid = ("gravity=1.4g0:1.5g0:2", "relative_stiffness=20:10:8")
    calls = []
    real = lockstep.drive_lanes

    def counted(items):
        calls.append((len(items), sys._getframe(1).f_code.co_name))
        return real(items)

    monkeypatch.setattr(lockstep, "drive_lanes", counted)
    together = run_sweep(_spec("batched", grid), tmp_path / "together")
    assert {name for n, name in calls if n >= 2} == {"_solved_ahead", "retry_task"}, calls

    def one_by_one(items):
        out = []
        for steps in items:
            try:
                out.append(drive(steps))
            except Exception as err:
                out.append(err)
        return out

    monkeypatch.setattr(lockstep, "drive_lanes", one_by_one)
    alone = run_sweep(_spec("batched", grid), tmp_path / "alone")
    assert 0 < together.failed < len(together.rows)
    def cells(row):  # every cell but the solve time, NaN equal to NaN (the reference point has no gait here)
        return json.dumps({k: v for k, v in row.items() if k != "solve_time"}, sort_keys=True)

    assert [cells(a) for a in alone.rows] == [cells(b) for b in together.rows]


def test_line_tasks_solved_together_are_the_tasks_solved_alone():
    """solve_tasks solves several line tasks' lines in lock step (one batch of every line's chunk a round):
    every record is that of solving each task alone, but the timings; the entries come task after task."""
    from hipslip_casadi.sweep.executors import solve_tasks

    spec = _spec("batched")
    tasks = (_line_task(spec, 1, 4), _line_task(spec, 5, 4))
    together, handed = solve_tasks(tasks)
    alone = [e for t in tasks for e in solve_task(t)[0]]

    def untimed(entry):
        rec = dict(entry[4], solve_time=None)
        if rec["gait"] is not None:
            rec["gait"] = dict(rec["gait"], solve_time=None)
        return entry[0], entry[1], rec

    assert [e[0] for e in together] == [1, 2, 3, 4, 5, 6, 7, 8]
    assert [untimed(e) for e in together] == [untimed(e) for e in alone]
    assert set(handed) == {4, 8}
