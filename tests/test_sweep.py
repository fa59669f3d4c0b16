"""hipslip sweep: grid parsing, continuation order, serial = processes = Dask, kill and resume, CLI errors."""

import csv
import dataclasses
import gc
import io
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hipslip_casadi.model import HipSlip
from hipslip_casadi import NOMINAL_GRAVITY, NOMINAL_MASS, ParameterError, get_stride_map
from hipslip_casadi.cli import main
from hipslip_casadi.commands.sweep import progress_bar
from hipslip_casadi.presentation import sweep_figures
from hipslip_casadi.sweep import (
    Axis,
    SweepSpec,
    journal_path,
    load_config,
    parse_axis,
    read_journal,
    run_sweep,
)
from hipslip_casadi.sweep.journal import journaled_points

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "sweep_example.toml"
# lines along relative_stiffness; the spine (Krel = 10) fails at 1.2 g0: no flight phase there
SMALL = ("gravity=0.5g0:1.2g0:4", "relative_stiffness=10:30:3")
# 54 points, about 1.5 s serial; the killed subprocess sleeps KILL_DELAY s a point (HIPSLIP_SWEEP_TEST_DELAY),
# so after the first 2 journaled points it is busy for >= 52 x 0.1 s = 5 s more: it cannot finish before the kill
KILL_GRID = ("damping=15000:25000:6", "speed=2.6:3.4:9")
KILL_DELAY = "0.1"
UNREACHABLE = "tcp://127.0.0.1:1"  # nothing listens on port 1


def _spec(grid, **kw):
    return SweepSpec(tuple(parse_axis(g) for g in grid), **kw)


def _comparable(rows):
    """The rows as they are: a table has no timing column, so a rerun gives the same rows."""
    assert not any("time" in k and k not in ("stance_time", "flight_time", "stride_time") for r in rows for k in r)
    return rows


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return run_sweep(_spec(SMALL), out, command="test serial", figures=sweep_figures), out


# --------------------------------------------------------------------------- the grid


def test_parse_axis_forms():
    a = parse_axis("relative-stiffness=10:30:5")
    assert a.name == "relative_stiffness"
    np.testing.assert_allclose(a.values, [10, 15, 20, 25, 30], rtol=0, atol=1e-12)
    g = parse_axis("gravity=0.2g0:1.5g0:14")
    assert g.relative and g.values[0] == 0.2 * NOMINAL_GRAVITY and g.values[-1] == 1.5 * NOMINAL_GRAVITY
    np.testing.assert_allclose(g.display_values, np.linspace(0.2, 1.5, 14), rtol=1e-14)
    assert parse_axis("mass=1m0,1.2m0").values == (NOMINAL_MASS, 1.2 * NOMINAL_MASS)
    assert parse_axis("speed=3.4:2.6:3").values == pytest.approx((3.4, 3.0, 2.6), abs=1e-12)
    assert parse_axis("Krel=20").values == (20.0,)
    assert parse_axis({"start": 1, "stop": 2, "num": 3}, name="leg_length").values == (1.0, 1.5, 2.0)
    assert parse_axis([60, "65"], name="landing-angle-deg").values == (60.0, 65.0)


@pytest.mark.parametrize("text, match", [
    ("gravity", r"grid must be NAME=START:STOP:N"),
    ("gravity=1:2", r"gravity: a range is START:STOP:N \(three fields\)"),
    ("gravty=1:2:3", r"parameter must be one of mass, .*did you mean 'gravity'"),
    ("gravity=-1:2:3", r"gravity must be in \(0, 1000\) m/s\^2"),
    ("landing_angle_deg=60:95:3", r"landing_angle_deg must be in \(0, 90\) deg"),
    ("mass=1:2:2.5", r"mass number of values N must be an integer in \[2, 10000\]"),
    ("mass=1:2:1", r"mass number of values N must be in \[2, 10000\]"),
    ("mass=2:2:3", r"START and STOP of a range must differ"),
    ("mass=a,b", r"mass must be a real number in \(0, 100000\) kg \(or a multiple of m0"),
    ("mass=1,1", r"grid values must be distinct"),
    ("gravity=0.5g0:10:3", r"both with or both without the g0 suffix"),
    ("damping=-5", r"damping must be in \[0, 1e\+09\) Ns/m\^2"),
])
def test_parse_axis_errors(text, match):
    with pytest.raises(ParameterError, match=match):
        parse_axis(text)


def test_spec_validation_and_hash():
    with pytest.raises(ParameterError, match="either stiffness or relative_stiffness"):
        _spec(("stiffness=1e4:2e4:2", "krel=10:20:2"))
    with pytest.raises(ParameterError, match="gravity is given more than once"):
        _spec(("gravity=5:9:2", "gravity=1,2"))
    with pytest.raises(ParameterError, match="backend must be one of cvodes, compiled"):
        _spec(SMALL, backend="gpu")
    a, b = _spec(SMALL), _spec(SMALL)
    linear = _spec(SMALL, model=HipSlip(damping_model="linear"))
    assert linear.damping_model == "linear" and linear.to_dict()["damping_model"] == "linear"
    assert "model" not in linear.to_dict() and a.spec_hash() != linear.spec_hash()
    assert a.spec_hash() == b.spec_hash()
    assert a.spec_hash() != _spec(SMALL, fixed={"speed": 3.1}).spec_hash()
    assert a.spec_hash() != _spec(SMALL[::-1]).spec_hash()  # the line direction changes the warm starts


def test_relative_stiffness_follows_mass_and_gravity_unless_stiffness_fixed():
    spec = _spec(("mass=1m0,1.2m0", "gravity=0.5g0,1g0"), fixed={"relative_stiffness": 20})
    p, _ = spec.point_inputs((1, 0))
    assert p.relative_stiffness == pytest.approx(20, rel=1e-14)
    assert p.stiffness == pytest.approx(20 * 1.2 * NOMINAL_MASS * 0.5 * NOMINAL_GRAVITY, rel=1e-14)
    held = _spec(("mass=1m0,1.2m0",), fixed={"stiffness": 12_000})
    assert held.point_inputs((1,))[0].stiffness == 12_000


def test_grid_inputs_are_the_parameters_of_each_point():
    """SweepSpec.grid_inputs builds each point's Parameters once from the fixed values worked out once: bit for bit
    the Parameters built directly (Krel through from_relative_stiffness, degrees through radians), and invalid ones
    refused with Parameters' own message."""
    from hipslip_casadi import Parameters
    from hipslip_casadi.model import SwingLegRetraction

    spec = _spec(("relative_stiffness=10,25", "landing_angle_deg=60,70", "mass=0.8m0,1.3m0"),
                 fixed={"gravity": 5.0, "speed": 2.5, "damping": 1000.0}, model=HipSlip(damping_model="linear"))
    indices = [tuple(int(i) for i in ix) for ix in np.ndindex(*spec.shape)]
    got = spec.grid_inputs(indices)
    for ix, (p, speed) in zip(indices, got):
        krel, deg, m = (a.values[i] for a, i in zip(spec.axes, ix))
        want = Parameters.from_relative_stiffness(krel, mass=m, gravity=5.0, damping=1000.0, leg_length=1.0,
                                                  landing_angle=math.radians(deg))
        assert (p, speed) == (want, 2.5) and p.stiffness == want.stiffness
        assert spec.point_inputs(ix) == (p, speed)
    model = SwingLegRetraction()
    swept = SweepSpec((Axis("retraction_rate", (-1.0, 2.0), model=model), parse_axis("stiffness=9000,11000")),
                      model=model)
    assert swept.grid_inputs([(1, 0)]) == [(Parameters(stiffness=9000.0, extra={"retraction_rate": 2.0}), 3.0)]
    with pytest.raises(ParameterError, match=r"stiffness must be in \(0, 1e\+09\) N/m"):
        _spec(("relative_stiffness=1e4,1e5",), fixed={"mass": 1e4}).grid_inputs([(0,), (1,)])


def test_example_config_parses():
    cfg = load_config(EXAMPLE)
    spec = SweepSpec(tuple(cfg["axes"]), tuple(cfg["fixed"].items()),
                     model=HipSlip(damping_model=cfg["damping_model"]))
    assert spec.shape == (21, 27) and spec.names == ["relative_stiffness", "gravity"]
    assert spec.reference_index(cfg["reference"]) == (10, 16)  # Krel 20, 1.0 g0
    assert cfg["heatmap"] == ["relative_stiffness", "gravity"]


# --------------------------------------------------------------------------- results


def _same_json(a, b):
    """``a == b`` with the same types throughout (a tuple is not a list, an np.float64 not a float)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same_json(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same_json(x, y) for x, y in zip(a, b))
    return a == b or (a != a and b != b)


@pytest.mark.parametrize("backend", ["cvodes", "compiled"])
def test_task_records_are_their_packed_records_read_back(backend, request):
    if backend == "compiled":
        request.getfixturevalue("c_compiler")  # skips where no C compiler works
    """A worker hands the parent each point's record as a dict beside its packed record (the parent keeps the
    dict, without reading the packed record back): the dict is the record read back, key order and types
    included, for a verified gait and a failure."""
    from hipslip_casadi.sweep.executors import SOLVED, SweepTask, solve_task
    from hipslip_casadi.sweep.journal import unpack_record

    spec = _spec(SMALL, backend=backend)
    chain = [(0, (0, 0)), (9, (3, 0))]  # 0.5 g0 has a gait, 1.2 g0 (Krel 10) has no flight phase
    points = [(pid, *spec.point_inputs(ix)) for pid, ix in chain]
    entries, _ = solve_task(SweepTask(tuple(points), None, None, backend, spec.equations))
    assert [(e[0], e[1]) for e in entries] == [(0, True), (9, False)]
    for pid, ok, t, packed, rec, state in entries:
        assert state == SOLVED
        back = unpack_record(packed)
        assert _same_json(rec, back) and back["solve_time"] == t and rec["id"] == pid


def test_serial_rows_are_verified_and_complete(serial):
    res, out = serial
    spec = res.spec
    rows = _csv(out / "sweep.csv")
    assert [int(r["point"]) for r in rows] == list(range(spec.size)) == [r["point"] for r in res.rows]
    sm = get_stride_map()
    ok = [r for r in rows if r["status"] == "verified"]
    assert len(ok) == spec.size - 1 == spec.size - res.failed
    for r in ok:  # every reported gait solves the gait equations at its grid parameters (independent re-evaluation)
        p, speed = spec.point_inputs((int(r["i_gravity"]), int(r["i_relative_stiffness"])))
        assert float(r["gravity"]) == p.gravity and float(r["relative_stiffness"]) == pytest.approx(
            p.relative_stiffness, rel=1e-14)
        w = [float(r[k]) for k in ("torque", "touchdown_vx", "touchdown_vy", "stance_time")]
        assert np.abs(np.asarray(sm.residual(w, p.vector(), speed), float)).max() <= 1e-9
        assert float(r["max_multiplier"]) == pytest.approx(
            math.hypot(float(r["multiplier_1_re"]), float(r["multiplier_1_im"])), rel=1e-14)
        assert float(r["stride_time"]) == pytest.approx(float(r["stance_time"]) + float(r["flight_time"]), rel=1e-12)
    ref = [r for r in rows if (int(r["i_gravity"]), int(r["i_relative_stiffness"])) == res.reference]
    assert res.reference == (2, 1)  # nearest 1 g0 (0.967 g0) and the Krel of k = 10 kN/m (16.1 -> 20)
    assert float(ref[0]["percent_positive_work"]) == 100.0
    for r in ok:
        assert float(r["percent_positive_work"]) == pytest.approx(
            100 * float(r["positive_work"]) / float(ref[0]["positive_work"]), rel=1e-12)
    bad = [r for r in rows if r["status"] != "verified"]
    assert bad[0]["gravity_factor"] == "1.2" and bad[0]["relative_stiffness"] == "10.0"
    assert bad[0]["failure_type"] and "flight time" in bad[0]["failure_reason"] and bad[0]["torque"] == ""


def test_continuation_order_and_restart_after_failure(serial):
    res, _ = serial
    warm = {r["point"]: r["warm_start"] for r in res.rows}
    # lines along Krel (3 values); first points of the lines (spine) continue from the previous first point
    assert warm[0] == "reference" and warm[1] == 0 and warm[2] == 1
    assert warm[3] == 0 and warm[6] == 3 and warm[9] == 6
    assert res.rows[9]["status"] == "failed"
    # the point after the failed spine point restarts from the last success on its chain (point 6)
    assert warm[10] == 6 and warm[11] == 10
    assert res.rows[10]["status"] == "verified"


def test_journal_gait_dict_round_trips_exactly(nominal_gait):
    from hipslip_casadi.sweep import gait_from_record, gait_record, pack_record
    from hipslip_casadi.sweep.journal import unpack_record

    d = gait_record(nominal_gait)  # the journal's own record (the GaitResult fields), not the output schema
    assert set(d) == {f.name for f in dataclasses.fields(nominal_gait)} - {"equations"}
    rec = {"type": "point", "id": 0, "status": "ok", "failure_type": "", "failure_reason": "", "warm_start": None,
           "gait": d, "solve_time": nominal_gait.solve_time}
    back = gait_from_record(unpack_record(pack_record(rec))["gait"])
    assert back == nominal_gait and back.unknowns().tolist() == nominal_gait.unknowns().tolist()


def test_outputs_and_provenance(serial):
    res, out = serial
    assert {p.name for p in res.written} == {"sweep.csv", "summary.json", "report.md", "percent_positive_work.png",
                                            "max_multiplier.png", "percent_positive_work.pdf", "max_multiplier.pdf"}
    assert not (out / ".partial").exists()
    s = json.loads((out / "summary.json").read_text())
    import casadi

    import hipslip_casadi
    assert s["provenance"]["casadi"] == casadi.__version__
    assert s["provenance"]["hipslip_casadi"] == hipslip_casadi.__version__
    assert s["provenance"]["command"] == "test serial"
    assert s["points"] == 12 and s["failed"] == 1 and s["spec_hash"] == res.spec.spec_hash()
    assert [a["name"] for a in s["spec"]["axes"]] == ["gravity", "relative_stiffness"]
    assert s["max_residual"] <= 1e-9
    assert (out / "percent_positive_work.png").read_bytes()[:4] == b"\x89PNG"


def test_the_figures_are_drawn_by_the_caller(serial, tmp_path):
    """run_sweep writes the data; the figures are the presentation's, drawn with the result set when handed in
    (as hipslip sweep does) or afterwards from the result, to the same bytes."""
    res, out = serial
    drawn = sweep_figures(res.spec, res.rows, res.reference, ("gravity", "relative_stiffness"))
    assert set(drawn) == {"percent_positive_work.png", "max_multiplier.png", "percent_positive_work.pdf",
                          "max_multiplier.pdf"}
    assert all(drawn[name] == (out / name).read_bytes() for name in drawn)
    report = (out / "report.md").read_text()
    assert "![% positive work](percent_positive_work.png)" in report and "](percent_positive_work.pdf)" not in report
    assert "`percent_positive_work.pdf`" in report  # listed, not shown
    alone = run_sweep(_spec(("relative_stiffness=18,20",)), tmp_path / "alone")
    assert {p.name for p in alone.written} == {"sweep.csv", "summary.json", "report.md"}
    assert "![" not in (tmp_path / "alone" / "report.md").read_text()  # no link to a figure not drawn
    lines = sweep_figures(alone.spec, alone.rows, alone.reference, None)  # one axis: line plots
    assert sorted(lines) == ["max_multiplier.pdf", "max_multiplier.png", "percent_positive_work.pdf",
                             "percent_positive_work.png"]
    assert all(data[:4] == (b"\x89PNG" if name.endswith(".png") else b"%PDF") for name, data in lines.items())


def test_the_command_lines_figures_are_drawn_one_a_worker(serial, tmp_path):
    """hipslip sweep's figure function splits into one a figure (parts: chosen without matplotlib), each drawing
    only its own files; on two workers each part goes to a worker and the files are the serial sweep's bytes;
    a figure the sweep does not draw is refused."""
    from hipslip_casadi.commands.sweep import _Figures
    from hipslip_casadi.presentation import FigureOutput

    res, out = serial
    hm = ("gravity", "relative_stiffness")
    figures = _Figures(FigureOutput())
    parts = figures.parts(res.spec, hm)
    assert [p.only for p in parts] == [("percent_positive_work",), ("max_multiplier",)]
    assert sorted(parts[1](res.spec, res.rows, res.reference, hm)) == ["max_multiplier.pdf", "max_multiplier.png"]
    par = run_sweep(res.spec, tmp_path / "par", workers=2, figures=figures)
    drawn = sorted(p.name for p in out.iterdir() if p.suffix in (".png", ".pdf"))
    assert sorted(p.name for p in par.written if p.suffix in (".png", ".pdf")) == drawn
    assert all((tmp_path / "par" / name).read_bytes() == (out / name).read_bytes() for name in drawn)
    with pytest.raises(ParameterError, match="only must name figures of this sweep"):
        sweep_figures(res.spec, res.rows, res.reference, hm, only=("speed",))


def test_two_workers_equal_serial(serial, tmp_path, monkeypatch):
    """Two worker processes give the serial rows; the figures, drawn by a worker while the parent writes the
    rows, are the serial sweep's bytes."""
    from hipslip_casadi.sweep import runner

    from hipslip_casadi.sweep import executors

    res, out = serial
    sent, here = [], []
    real, run_here = runner._draw_elsewhere, executors._run_here
    monkeypatch.setattr(runner, "_draw_elsewhere", lambda *a: sent.append(real(*a)) or sent[-1])
    monkeypatch.setattr(executors, "_run_here", lambda fn, arg: here.append(fn) or run_here(fn, arg))
    par = run_sweep(res.spec, tmp_path / "par", workers=2, figures=sweep_figures, parent_helps=False)
    assert not here  # every task went to the workers (none solved in this process while they started)
    assert _comparable(par.rows) == _comparable(res.rows)
    assert len(sent) == 1 and sent[0] is not None  # the figures went to a worker (a future of the pool)
    drawn = sorted(p.name for p in out.iterdir() if p.suffix in (".png", ".pdf"))
    assert drawn and all((tmp_path / "par" / name).read_bytes() == (out / name).read_bytes() for name in drawn)


def test_parent_helps_must_be_a_bool(serial, tmp_path):
    res, _ = serial
    with pytest.raises(ParameterError, match="parent_helps must be a bool, got str"):
        run_sweep(res.spec, tmp_path / "no", workers=2, parent_helps="yes")
    assert not (tmp_path / "no").exists()  # refused before anything is written


def test_dask_local_cluster_equals_serial(serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    res, _ = serial
    # the scheduler always serves HTTP (health, metrics); dashboard_address=None means its default port 8787,
    # which another program may hold (a warning, an error under filterwarnings=error): a port the OS picks, on
    # the loopback interface, and no dashboard on it
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False}) as cluster:
        dask_res = run_sweep(res.spec, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert dask_res.computed == res.spec.size
    assert _comparable(dask_res.rows) == _comparable(res.rows)


@pytest.mark.parametrize("address, match", [
    (UNREACHABLE, r"scheduler: cannot connect to 'tcp://127\.0\.0\.1:1': .*after 0\.5 s"),
    ("bogus", r"scheduler: cannot connect to 'bogus': missing port number"),
])
def test_unusable_scheduler_is_one_line_and_writes_nothing(address, match, monkeypatch, capsys):
    pytest.importorskip("distributed")
    from hipslip_casadi.sweep import executors

    monkeypatch.setattr(executors, "SCHEDULER_TIMEOUT", 0.5)
    t0 = time.monotonic()
    assert main(["sweep", "--grid", "mass=60", "--scheduler", address]) == 2
    assert time.monotonic() - t0 < 5.0  # the short timeout applied (distributed's own default is 10 s)
    gc.collect()  # an unclosed Client would complain here (an unraisable exception fails the test)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err
    assert not Path("results").exists()  # no journal, no .partial folder


def test_bad_scheduler_address_exits_cleanly_in_a_subprocess():
    """The real command: one line on stderr, no traceback from an unclosed Client at exit, nothing written."""
    pytest.importorskip("distributed")
    proc = subprocess.run([sys.executable, "-m", "hipslip_casadi.cli", "sweep", "--grid", "mass=60",
                           "--scheduler", "bogus"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr == ("hipslip: invalid input: scheduler: cannot connect to 'bogus': "
                           "missing port number in address 'bogus'\n"), proc.stderr
    assert not Path("results").exists()


def test_unreachable_scheduler_through_the_api(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "api"
    with pytest.raises(ParameterError, match=r"cannot connect to 'tcp://127\.0\.0\.1:1'.*after 0\.3 s"):
        run_sweep(_spec(("mass=60",)), out, scheduler=UNREACHABLE, scheduler_timeout=0.3)
    assert not out.exists()
    for bad in (0, -1.0, 601, True, "5"):
        with pytest.raises(ParameterError, match=r"scheduler_timeout must be a number of seconds in \(0, 600\]"):
            run_sweep(_spec(("mass=60",)), out, scheduler=UNREACHABLE, scheduler_timeout=bad)
    assert not out.exists()


def test_test_delay_variable_is_validated(tmp_path, monkeypatch):
    monkeypatch.setenv("HIPSLIP_SWEEP_TEST_DELAY", "-1")
    with pytest.raises(ParameterError,
                       match=r"HIPSLIP_SWEEP_TEST_DELAY \(test only\) must be .* in \[0, 10\], got '-1'"):
        run_sweep(_spec(("speed=3",)), tmp_path / "d")
    assert not (tmp_path / "d").exists()


def _compiled_available():
    fast_path = pytest.importorskip("hipslip_casadi.backends.compiled")
    try:
        fast_path.compiled_gait_functions()
    except fast_path.CompilationError as err:  # no C compiler on this machine
        pytest.skip(f"the fast path cannot be compiled here: {err}")
    return fast_path


def test_compiled_backend_agrees_with_cvodes(serial, tmp_path):
    _compiled_available()
    res, _ = serial
    spec = SweepSpec(res.spec.axes, res.spec.fixed, backend="compiled")
    fast = run_sweep(spec, tmp_path / "fast")
    for a, b in zip(res.rows, fast.rows):
        assert a["status"] == b["status"]
        if a["status"] == "verified":
            assert b["torque"] == pytest.approx(a["torque"], rel=1e-7)


# crosses the end of the running region (flight time -> 0 with mass at Krel 10, 1.09 g0; later at Krel 12.5):
# the spine fails from 1.1 m0 on, and two line points after a failed spine point have gaits
BOUNDARY = ("gravity=1.09g0", "mass=0.8m0:1.5m0:8", "relative_stiffness=10,12.5")


def test_a_point_after_a_failed_neighbour_is_walked_coarsely_and_not_lost(tmp_path):
    """The compiled path's coarser walk after a failed predecessor (NEIGHBOUR_FAILED_MIN_STEP) against the CVODES
    backend's fine one: the same statuses across the boundary, the gaits after a failure found, the reason said."""
    _compiled_available()
    from hipslip_casadi.sweep.executors import NEIGHBOUR_FAILED_NOTE

    ref = run_sweep(_spec(BOUNDARY), tmp_path / "cvodes")
    fast = run_sweep(_spec(BOUNDARY, backend="compiled"), tmp_path / "compiled")
    assert [r["status"] for r in fast.rows] == [r["status"] for r in ref.rows]
    status = {r["point"]: r["status"] for r in fast.rows}
    pred = {p: (p - 2 if p % 2 == 0 else p - 1) for p in status if p > 0}  # lines of two along Krel; spine Krel 10
    after_failure = [r for r in fast.rows if r["point"] in pred and status[pred[r["point"]]] == "failed"]
    assert [r["point"] for r in after_failure if r["status"] == "verified"] == [7, 9]  # inside the region: not lost
    outside = [r for r in after_failure if r["status"] != "verified"]
    assert len(outside) == 7 and all(r["failure_reason"].endswith(NEIGHBOUR_FAILED_NOTE) for r in outside)
    assert all(r["failure_type"] == "NonConvergenceError" for r in outside)
    first = [r for r in fast.rows if r["status"] != "verified" and r not in outside]  # after a success: the fine walk
    assert [r["point"] for r in first] == [6] and NEIGHBOUR_FAILED_NOTE not in first[0]["failure_reason"]
    assert not any(NEIGHBOUR_FAILED_NOTE in r["failure_reason"] for r in ref.rows)  # the reference walks finely
    for a, b in zip(ref.rows, fast.rows):
        if a["status"] == "verified":
            assert b["torque"] == pytest.approx(a["torque"], rel=1e-7)


def test_missing_fast_path_is_a_clear_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "hipslip_casadi.backends.compiled", None)  # import fails
    assert main(["sweep", "--grid", "speed=3", "--backend", "compiled"]) == 2
    err = capsys.readouterr().err
    assert "backend 'compiled' is not available" in err and "use backend 'cvodes'" in err and err.count("\n") == 1
    assert not Path("results").exists()


# --------------------------------------------------------------------------- resume


def test_killed_sweep_resumes_without_recomputing_or_losing_points(tmp_path, capsys):
    out = tmp_path / "kill"
    args = ["sweep", *[x for g in KILL_GRID for x in ("--grid", g)], "--out", str(out)]
    env = {**os.environ, "HIPSLIP_SWEEP_TEST_DELAY": KILL_DELAY}
    proc = subprocess.Popen([sys.executable, "-m", "hipslip_casadi.cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = journal_path(out)
    deadline = time.monotonic() + 60
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            if journaled_points(journal) >= 2:
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.005)
    finally:
        if proc.poll() is None and time.monotonic() >= deadline:
            proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the sweep finished (or failed) before it could be killed"
    header, done = read_journal(journal)
    n = 54
    assert 2 <= len(done) < n and not (out / "sweep.csv").exists()
    assert all(rec["solve_time"] >= float(KILL_DELAY) for rec in done.values())  # the delay was honoured

    assert main(args) == 0
    stdout = capsys.readouterr().out
    gaits = {pid: rec for pid, rec in done.items() if rec["status"] == "ok"}  # journaled failures are solved again
    assert f"{len(gaits)} resumed from the journal, {n - len(gaits)} computed," in stdout
    rows = _csv(out / "sweep.csv")
    assert sorted(int(r["point"]) for r in rows) == list(range(n))  # complete, no duplicates
    by_id = {int(r["point"]): r for r in rows}
    for pid, rec in gaits.items():  # journaled gaits were verified again, not solved again (the same bits)
        assert float(by_id[pid]["torque"]) == rec["gait"]["torque"]
    assert not journal.exists()
    # nothing lost or changed: the same as an uninterrupted run
    fresh = run_sweep(_spec(KILL_GRID), tmp_path / "fresh")
    assert _comparable(_csv(out / "sweep.csv")) == _comparable(_csv(tmp_path / "fresh" / "sweep.csv"))
    assert fresh.computed == n


_SELF_KILL = """
import os, signal, sys
from hipslip_casadi.sweep import SweepSpec, parse_axis, run_sweep

def kill_after(done, total, failed, elapsed):
    if done >= int(sys.argv[2]):
        os.kill(os.getpid(), signal.SIGKILL)

run_sweep(SweepSpec(tuple(parse_axis(g) for g in sys.argv[3:])), sys.argv[1], progress=kill_after)
"""


def test_sweep_killed_at_a_known_point_resumes_to_the_serial_result(serial, tmp_path):
    """Deterministic variant: the subprocess SIGKILLs itself right after its 4th journaled point."""
    res, _ = serial
    out = tmp_path / "selfkill"
    proc = subprocess.run([sys.executable, "-c", _SELF_KILL, str(out), "4", *SMALL], capture_output=True,
                          timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    _, done = read_journal(journal_path(out))
    assert 4 <= len(done) < res.spec.size and not (out / "sweep.csv").exists()
    resumed = run_sweep(res.spec, out)
    n_ok = sum(rec["status"] == "ok" for rec in done.values())  # the journaled failures are solved again
    assert (resumed.resumed, resumed.computed, resumed.rejected) == (n_ok, res.spec.size - n_ok, 0)
    assert _comparable(resumed.rows) == _comparable(res.rows)
    assert not journal_path(out).exists()


def _interrupted(out, n_done=3):
    """A sweep of 6 points stopped (Ctrl-C) after ``n_done`` points: its journal is left in ``out``."""
    spec = _spec(("speed=2.9:3.1:3", "damping=19000,21000"))

    def stop(done, total, failed, elapsed):
        if done == n_done:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, progress=stop)
    return spec


def test_journal_of_other_gait_code_is_not_resumed(tmp_path, capsys, monkeypatch, journal_bytes):
    from hipslip_casadi.commands import sweep as sweep_command
    from hipslip_casadi.sweep import code_fingerprint, pack_record

    out = tmp_path / "fp"
    argv = ["sweep", "--grid", "speed=2.9:3.1:3", "--grid", "damping=19000,21000", "--out", str(out)]

    def stop_after_3(done, total, failed, elapsed):
        if done == 3:
            raise KeyboardInterrupt

    with monkeypatch.context() as m:  # the CLI run is interrupted (Ctrl-C) after 3 points
        m.setattr(sweep_command, "progress_bar", lambda stream: stop_after_3)
        assert main(argv) == 130
    capsys.readouterr()
    journal = journal_path(out)
    header, done = read_journal(journal)
    fp = code_fingerprint()
    assert header["code_fingerprint"] == fp and len(fp) == 64 and int(fp, 16) >= 0
    blocks = [[pack_record(rec)] for rec in done.values()]
    header["code_fingerprint"] = "0" * 64  # as if written by another commit (a valid, sealed header)
    journal.write_bytes(journal_bytes.seal(header, blocks))
    before = journal.read_bytes()
    assert len(done) == 3 and main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert re.search(r"was computed by different gait code \(code fingerprint 000000000000, this code "
                     + fp[:12] + r"\).*delete the \.partial folder or use a new --out", err), err
    assert journal.read_bytes() == before and not (out / "sweep.csv").exists()  # untouched, nothing written

    del header["code_fingerprint"]  # a header without the fingerprint
    journal.write_bytes(journal_bytes.seal(header, blocks))
    assert main(argv) == 2
    assert "different gait code (code fingerprint None, this code" in capsys.readouterr().err
    assert not (out / "sweep.csv").exists()


def test_code_fingerprint_covers_the_sources_and_casadi(tmp_path):
    from hipslip_casadi.sweep import GAIT_CODE
    from hipslip_casadi.sweep.journal import _fingerprint

    import hipslip_casadi
    root = Path(hipslip_casadi.__file__).resolve().parent
    assert all((root / name).exists() for name in GAIT_CODE)
    assert set(GAIT_CODE) == {"dynamics.py", "parameters.py", "model", "gait", "backends"}
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    base = _fingerprint([a, b], "3.8.2")
    assert _fingerprint([a, b], "3.8.2") == base
    assert _fingerprint([a, b], "3.7.0") != base  # another CasADi
    b.write_text("y = 3\n")
    assert _fingerprint([a, b], "3.8.2") != base  # one changed byte
    pkg = tmp_path / "pkg"  # a package: its .py files, recursively
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "m.py").write_text("z = 1\n")
    first = _fingerprint([pkg], "3.8.2")
    (pkg / "sub" / "m.py").write_text("z = 2\n")
    assert _fingerprint([pkg], "3.8.2") != first


def test_interrupted_sweep_refuses_a_different_spec_and_drops_a_torn_block(tmp_path, capsys, journal_bytes):
    from hipslip_casadi.sweep import pack_record

    out = tmp_path / "int"
    spec = _interrupted(out)
    journal = journal_path(out)
    _, done = read_journal(journal)
    assert sorted(done) == [0, 2, 4] and not (out / "sweep.csv").exists()  # the spine (first points) goes first

    assert main(["sweep", "--grid", "speed=2.9:3.1:4", "--grid", "damping=19000,21000", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds an unfinished different sweep" in err and err.count("\n") == 1
    assert sorted(read_journal(journal)[1]) == [0, 2, 4]  # untouched

    header, done = read_journal(journal)
    blocks = [[pack_record(rec)] for rec in done.values()]
    sealed = journal_bytes.seal(header, blocks)
    assert sealed == journal.read_bytes()  # the documented layout, exactly
    torn = journal_bytes.seal(header, [*blocks, [pack_record({**done[2], "id": 3})]])
    journal.write_bytes(torn[:len(sealed) + 100])  # a torn last block (power cut in the middle of a write)
    res = run_sweep(spec, out)
    assert (res.resumed, res.computed) == (3, 3)
    assert [r["point"] for r in res.rows] == list(range(6))


# --------------------------------------------------------------------------- CLI


def test_cli_sweep_writes_results(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["sweep", "--grid", "mass=1m0,1.2m0", "--grid", "gravity=0.9g0,1g0", "--relative-stiffness", "20",
                 "--heatmap", "gravity,mass", "--reference", "mass=1.2m0", "--out", str(out)])
    assert code == 0
    assert "4 points: 4 verified gaits, 0 without a gait" in capsys.readouterr().out
    rows = _csv(out / "sweep.csv")
    ref = [r for r in rows if r["mass_factor"] == "1.2" and r["gravity_factor"] == "1.0"]
    assert float(ref[0]["percent_positive_work"]) == 100.0
    assert all(float(r["relative_stiffness"]) == pytest.approx(20, rel=1e-12) for r in rows)
    s = json.loads((out / "summary.json").read_text())
    assert s["heatmap_axes"] == ["gravity", "mass"]
    assert "--relative-stiffness 20" in s["provenance"]["command"] and "--grid mass=1m0,1.2m0" in s["provenance"][
        "command"]


@pytest.mark.parametrize("argv, match", [
    (["sweep"], r"no grid: give --grid"),
    (["sweep", "--grid", "gravity=1:2"], r"gravity: a range is START:STOP:N"),
    (["sweep", "--grid", "stifness=1e4:2e4:3"], r"parameter must be one of .*did you mean 'stiffness'"),
    (["sweep", "--grid", "speed=0:4:3"], r"speed must be in \(0, 100\) m/s, got 0"),
    (["sweep", "--grid", "speed=3", "--workers", "0"], r"workers must be an integer in \[1, 256\]"),
    (["sweep", "--grid", "speed=3", "--workers", "2", "--scheduler", "tcp://x:1"], r"either --workers .* not both"),
    (["sweep", "--grid", "speed=3", "--heatmap", "speed,mass"], r"mass is not an axis of this sweep"),
    (["sweep", "--grid", "speed=3,4", "--reference", "speed=3.5"], r"reference speed must be one of the grid values"),
    (["sweep", "--grid", "speed=3", "--mass", "-1"], r"mass must be in \(0, 100000\) kg"),
    (["sweep", "--grid", "speed=3", "--config", "x.toml"], r"either with --grid or in --config, not both"),
    (["sweep", "--config", "missing.toml"], r"config file 'missing.toml' does not exist"),
    (["sweep", "--grid", "krel=1e4:1e5:2", "--mass", "1e4"], r"stiffness must be in \(0, 1e\+09\) N/m"),
])
def test_cli_errors_are_one_line_exit_2(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    import re
    assert re.search(match, err), err
    assert not Path("results").exists()


@pytest.mark.parametrize("text, match", [
    ("[grid\nmass = 1", r"is not valid TOML"),
    ("[fixed]\nmass = 63.3\n", r"needs a non-empty \[grid\] table"),
    ("colour = 'red'\n[grid]\nmass = '60:70:2'\n", r"unknown key 'colour'"),
    ("[grid]\nmass = '60:70:2'\n[fixed]\nstiffness = 1e4\nrelative_stiffness = 20\n",
     r"fix either stiffness or relative_stiffness"),
    ("heatmap = ['mass']\n[grid]\nmass = '60:70:2'\n", r"heatmap must be a list of two axis names"),
    ("[grid]\nmass = {start = 60, stop = 70}\n", r"a grid table needs exactly the keys start, stop, num"),
    # a swept parameter that [fixed] also gives, by any of its names: refused, not run with the fixed value ignored
    ("[grid]\nmass = '60:70:2'\n[fixed]\nmass = 65\n",
     r"\[grid\] sweeps mass \(as 'mass'\) and \[fixed\] gives 'mass' = 65: the grid would override it"),
    ("[grid]\nm = '60:70:2'\n[fixed]\nMass = 65\n", r"\[grid\] sweeps mass \(as 'm'\) and \[fixed\] gives 'Mass'"),
    ("[grid]\nbeta_deg = '60:70:2'\n[fixed]\nbeta = 1.1\n",
     r"sweeps landing_angle_deg .* gives 'beta' = 1\.1: the grid would override landing_angle, which "),
    ("[grid]\nkrel = '15:25:2'\n[fixed]\nk = 12000\n", r"sweeps relative_stiffness .* gives 'k' = 12000"),
    ("[grid]\nspeed = '2.8:3.2:2'\n[fixed]\nm = 60\nmass = 70\n", r"\[fixed\] gives mass twice"),
])
def test_config_errors(text, match, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=match):
        cfg = load_config(path)
        SweepSpec(tuple(cfg["axes"]), tuple(cfg["fixed"].items()))


def test_progress_bar_rewrites_a_terminal_line_and_logs_elsewhere(caplog):
    from hipslip_casadi.commands.arguments import progress_reporter

    plain = io.StringIO()
    with caplog.at_level("INFO", logger="hipslip_casadi"):
        bar = progress_bar(plain)  # not a terminal: a logged line every PROGRESS_INTERVAL seconds, never \r
        bar(5, 10, 1, 2.0)
        assert plain.getvalue() == "" and caplog.messages == []  # the first line comes after the interval
        report = progress_reporter(plain, interval=0.0)
        report("[###] 5/10 points", False)
    assert plain.getvalue() == "" and caplog.messages == ["[###] 5/10 points"]
    with caplog.at_level("WARNING", logger="hipslip_casadi"):
        assert progress_bar(plain) is None  # --quiet

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    with caplog.at_level("INFO", logger="hipslip_casadi"):
        bar = progress_bar(tty)
        bar(5, 10, 1, 2.0)
        bar(10, 10, 1, 4.0)
    text = tty.getvalue()
    assert "5/10 points, 1 failed" in text and text.endswith("10/10 points, 1 failed,    4.0 s (2.5/s)\n")


def test_axis_rejects_bad_values():
    with pytest.raises(ParameterError, match=r"leg_length must be in \(0, 100\) m"):
        Axis("leg_length", (1.0, 200.0))
    with pytest.raises(ParameterError, match="needs 1 to 10000 grid values, got 0"):
        Axis("mass", ())


@pytest.mark.parametrize("key, value, expected_deg", [("landing_angle_deg", 60, 60.0), ("beta_deg", 60, 60.0),
                                                      ("beta", math.radians(70.0), 70.0)])
def test_a_config_fixes_the_landing_angle_by_any_of_its_names(key, value, expected_deg, tmp_path):
    """A config's [fixed] landing angle (in degrees or rad, by its name or an alias) overrides the command line's,
    converted once, by SweepSpec."""
    import argparse

    from hipslip_casadi.commands import sweep as sweep_command

    path = tmp_path / "s.toml"
    path.write_text(f"[fixed]\n{key} = {value!r}\n[grid]\nrelative_stiffness = '15:25:3'\n")
    parser = argparse.ArgumentParser()
    sweep_command.add_arguments(parser)
    spec, _, _ = sweep_command.build_spec(parser.parse_args(["--config", str(path), "--landing-angle-deg", "65"]))
    (params, _), = spec.grid_inputs([(0,)])
    assert math.degrees(params.landing_angle) == pytest.approx(expected_deg, abs=1e-12)


def test_a_config_that_sweeps_and_fixes_one_parameter_exits_2_naming_it(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text("[grid]\nmass = '60:70:2'\nspeed = '2.9:3.1:2'\n[fixed]\nm = 65\n")
    assert main(["sweep", "--config", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[grid] sweeps mass (as 'mass') and [fixed] gives 'm' = 65" in err, err
    assert not (tmp_path / "out").exists()
