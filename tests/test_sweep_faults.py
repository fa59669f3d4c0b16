"""hipslip sweep under faults: real signals, a killed parent, corrupted journals, a scheduler that is not Dask,
bad TOML, unwritable output, a full disk, and the exit codes.

Every test that needs a running sweep starts a real subprocess (``python -m hipslip_casadi.cli``) and sends it
real signals; the journals are damaged on disk the way an editor, a bad disk or a power cut would.
"""

import csv
import http.server
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hipslip_casadi import ParameterError
from hipslip_casadi.cli import PROGRESS_PREFIX, main
from hipslip_casadi.sweep import (
    SweepSpec,
    journal_path,
    parse_axis,
    parse_record_line,
    read_journal,
    record_line,
    run_sweep,
)

# 80 points, every one has a verified gait (so any journaled failure would be an interrupt recorded as a result);
# about 2 s serial with CVODES
CLEAN_GRID = ("damping=18000:24000:8", "speed=2.8:3.4:10")
# 6 points, 0.3 s: for the journal tests
TINY_GRID = ("speed=2.9:3.1:3", "damping=19000,21000")
CLI = [sys.executable, "-m", "hipslip_casadi.cli"]
LINUX_PROC = Path("/proc/self/stat").exists()


def _spec(grid):
    return SweepSpec(tuple(parse_axis(g) for g in grid))


def _argv(grid, out, *extra):
    return ["sweep", *[x for g in grid for x in ("--grid", g)], "--out", str(out), *extra]


def _process_table():
    """{pid: (ppid, state)} from /proc."""
    table = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat", "rb") as fh:
                    fields = fh.read().rsplit(b")", 1)[1].split()
            except OSError:
                continue
            table[int(name)] = (int(fields[1]), fields[0].decode())
    return table


def _descendants(root):
    table, found, frontier = _process_table(), set(), {root}
    while frontier:
        frontier = {pid for pid, (ppid, _) in table.items() if ppid in frontier} - found
        found |= frontier
    return found


def _running(pids):
    """The pids that still run (a zombie, dead but not yet reaped by its new parent, does not)."""
    table = _process_table()
    return {pid for pid in pids if pid in table and table[pid][1] != "Z"}


def _wait_for_points(proc, journal, n, timeout=60.0):
    """Wait until ``journal`` holds ``n`` points (the sweep is running); fail if the process ends first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended (exit {proc.returncode}) before it could be interrupted: "
                        f"{proc.stderr.read()[-2000:] if proc.stderr else ''}")
        if journal.exists() and journal.read_bytes().count(b"\n") >= n + 1:
            return
        time.sleep(0.005)
    proc.kill()
    pytest.fail("the sweep journaled no point in time")


# --------------------------------------------------------------------------- signals (item 3)


@pytest.mark.parametrize("sig, workers", [(signal.SIGINT, 1), (signal.SIGTERM, 1), (signal.SIGINT, 2),
                                          (signal.SIGTERM, 2)])
def test_a_signal_stops_the_sweep_with_its_exit_code_and_never_journals_a_failure(sig, workers, tmp_path, capsys):
    """A real SIGINT / SIGTERM while points are solved (no test delay: the signal lands inside CasADi)."""
    out = tmp_path / "sig"
    journal = journal_path(out)
    proc = subprocess.Popen([*CLI, *_argv(CLEAN_GRID, out, "--workers", str(workers))],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_points(proc, journal, 3)
        children = _descendants(proc.pid) if LINUX_PROC else set()
        proc.send_signal(sig)
        t0 = time.monotonic()
        stdout, stderr = proc.communicate(timeout=30)
        latency = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + sig, stderr
    assert latency < 10.0  # prompt: the running tasks are abandoned, not finished (measured: 0.1-0.4 s)
    name = signal.Signals(sig).name
    # the one line of the exit code, after any progress lines (logged every 5 s when stderr is not a terminal: a
    # loaded machine may get there before the signal)
    lines = stderr.splitlines()
    assert all(line.startswith(PROGRESS_PREFIX) for line in lines[:-1]), stderr
    assert re.fullmatch(rf"hipslip: interrupted by {name}; \d+ finished points kept in "
                        rf"{re.escape(str(journal))}: rerun the same command to resume", lines[-1]), stderr
    assert stderr.endswith("\n")
    assert stdout == "" and not (out / "sweep.csv").exists()
    _, done = read_journal(journal)
    assert 3 <= len(done) < 80
    # every point of this grid has a gait: a journaled failure would be an interrupt recorded as a result
    assert {rec["status"] for rec in done.values()} == {"ok"}, [r["failure_reason"] for r in done.values()]
    if LINUX_PROC:  # the workers (and the forkserver and resource tracker) ended with the sweep
        deadline = time.monotonic() + 5.0
        while _running(children) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not _running(children)
    if (sig, workers) == (signal.SIGINT, 1):  # the same command resumes the journal
        assert main(_argv(CLEAN_GRID, out, "--workers", str(workers))) == 0
        assert (f"80 points: 80 verified gaits, 0 without a gait; {len(done)} resumed from the journal, "
                f"{80 - len(done)} computed") in capsys.readouterr().out
        with open(out / "sweep.csv", newline="") as fh:
            by_id = {int(r["point"]): r for r in csv.DictReader(fh)}
        assert sorted(by_id) == list(range(80))
        for pid, rec in done.items():  # taken over, not recomputed
            assert float(by_id[pid]["torque"]) == rec["gait"]["torque"]
        assert not journal.exists()


def test_an_interrupt_during_a_solve_is_not_journaled_as_a_failure(tmp_path, monkeypatch):
    """The solver fails *because* of the interrupt (as CasADi does): the sweep raises Interrupted, journals nothing."""
    from hipslip_casadi import interrupts
    from hipslip_casadi.exceptions import ResidualNaNError
    from hipslip_casadi.sweep import executors

    real = executors._solver("cvodes")
    calls = []

    def solve(params, speed, initial_guess=None, **kw):
        calls.append(params)
        if len(calls) == 3:  # a SIGTERM arrives while "CasADi" runs, and CasADi reports a NaN point
            try:
                os.kill(os.getpid(), signal.SIGTERM)
            except interrupts.Interrupted:  # the handler raised inside "CasADi", which swallowed it
                pass
            raise ResidualNaNError("the kinsol rootfinder returned a non-finite point (status KIN_LSETUP_FAIL)")
        return real(params, speed, initial_guess=initial_guess, **kw)

    monkeypatch.setattr(executors, "_solver", lambda backend: solve)
    out = tmp_path / "nan"
    with interrupts.handle_signals():
        with pytest.raises(interrupts.Interrupted) as info:
            run_sweep(_spec(TINY_GRID), out)
    assert info.value.signum == signal.SIGTERM
    _, done = read_journal(journal_path(out))
    assert len(done) == 2 and {r["status"] for r in done.values()} == {"ok"}  # the third point is not journaled


# --------------------------------------------------------------------------- a killed parent (item 5)


@pytest.mark.skipif(not LINUX_PROC, reason="reads the process table from /proc")
def test_workers_exit_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "orphans"
    env = {**os.environ, "HIPSLIP_SWEEP_TEST_DELAY": "0.2"}  # the workers are busy when the parent dies
    stderr = tmp_path / "stderr"  # also that of the workers and multiprocessing's resource tracker
    with open(stderr, "wb") as err:
        proc = subprocess.Popen([*CLI, *_argv(CLEAN_GRID, out, "--workers", "2")], env=env,
                                stdout=subprocess.DEVNULL, stderr=err)
    try:
        _wait_for_points(proc, journal_path(out), 1)
        children = _descendants(proc.pid)
        assert len(children) >= 3  # forkserver, workers, resource tracker
        proc.kill()  # SIGKILL: the parent cannot clean up
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 5.0
    while _running(children) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not _running(children), "processes left running after the parent was killed"
    assert read_journal(journal_path(out))[1]  # the journal survives for the resume
    # the workers unlink the pool's named semaphores the parent could not: the resource tracker finds nothing
    # left to clean up, and warns of nothing ("There appear to be 5 leaked semaphore objects" before); only the
    # parent's progress lines may be there (logged every 5 s when stderr is not a terminal: a slow start)
    text = stderr.read_text()
    assert all(line.startswith(("hipslip: [", "hipslip: progress: [")) for line in text.splitlines()), text


def test_a_pool_broken_before_it_takes_a_task_is_a_lost_worker(tmp_path, monkeypatch):
    """A worker killed between two tasks breaks the pool before the next task is submitted: the pool's submit
    raises BrokenProcessPool, which is the same lost worker (a SweepError naming the points held, the finished
    points journaled), not a traceback."""
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    from hipslip_casadi.exceptions import SweepError
    from hipslip_casadi.sweep import runner

    class Breaks:
        """Runs tasks in this process, one at a time; its third submit finds the pool broken."""

        capacity = 1
        submitted = 0

        def submit(self, fn, arg):
            Breaks.submitted += 1
            if Breaks.submitted == 3:
                raise BrokenProcessPool("A child process terminated abruptly")
            fut = Future()
            fut.set_result(fn(arg))
            return fut

        def release(self):
            pass

        def close(self, cancel=False):
            pass

    monkeypatch.setattr(runner, "make_executor", lambda *args: Breaks())
    out = tmp_path / "broken"
    with pytest.raises(SweepError, match=r"a worker process of the sweep was lost \(killed or crashed: A child "
                                         r"process terminated abruptly\); no point failed: the 1 points the workers "
                                         r"held \(point \d+\) are solved when the same command is run again, and the "
                                         r"2 finished points are kept in '.*journal\.jsonl'"):
        run_sweep(_spec(TINY_GRID), out)
    _, done = read_journal(journal_path(out))
    assert len(done) == 2


@pytest.mark.skipif(not LINUX_PROC, reason="reads the process table from /proc")
def test_a_killed_worker_is_a_lost_worker_not_a_failed_point_and_the_sweep_resumes(tmp_path, capsys):
    grid = ("damping=18000:24000:4", "speed=2.8:3.4:5")  # 20 points, each 0.3 s longer: busy at the kill
    out = tmp_path / "lost"
    env = {**os.environ, "HIPSLIP_SWEEP_TEST_DELAY": "0.3"}
    proc = subprocess.Popen([*CLI, *_argv(grid, out, "--workers", "2")], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_points(proc, journal_path(out), 1)
        table = _process_table()
        workers = {pid for pid in _descendants(proc.pid) if table.get(pid, (proc.pid,))[0] != proc.pid}
        assert workers  # the forkserver's children (the forkserver and the resource tracker are the sweep's)
        os.kill(min(workers), signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err
    assert err.count("\n") == 1 and re.fullmatch(
        r"hipslip: error: a worker process of the sweep was lost \(killed or crashed: .*\); no point failed: the "
        r"\d+ points the workers held \(point [\d, ]+(and \d+ more)?\) are solved when the same command is run "
        r"again, and the \d+ finished points are kept in '.*journal\.jsonl'\n", err), err
    _, done = read_journal(journal_path(out))
    assert done and all(rec["status"] == "ok" for rec in done.values())  # nothing journaled as a failure
    assert main(_argv(grid, out)) == 0
    assert f"20 points: 20 verified gaits, 0 without a gait; {len(done)} resumed from the journal, " \
        f"{20 - len(done)} computed" in capsys.readouterr().out


# --------------------------------------------------------------------------- corrupted journals (item 4)


@pytest.fixture(scope="module")
def interrupted_journal(tmp_path_factory):
    """An unfinished 6-point sweep: header and 3 journaled points (stopped by Ctrl-C after the third)."""
    from hipslip_casadi.commands import sweep as sweep_command

    out = tmp_path_factory.mktemp("base") / "int"

    def stop(done, total, failed, elapsed):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.MonkeyPatch.context() as m:  # the command is interrupted (Ctrl-C) after its third point
        m.setattr(sweep_command, "progress_bar", lambda stream: stop)
        assert main(_argv(TINY_GRID, out)) == 130
    lines = journal_path(out).read_bytes().split(b"\n")[:-1]
    assert len(lines) == 4
    return out, lines


def _sealed(**rec):
    return record_line(rec).rstrip(b"\n")


def _record(lines, k=1):
    return parse_record_line(lines[k])


def _point(lines, **changes):
    rec = {"type": "point", **{k: v for k, v in _record(lines).items() if k != "type"}}
    rec.update(changes)
    return record_line(rec).rstrip(b"\n")


def _gait_changed(lines, **changes):
    rec = _record(lines)
    rec["gait"] = {**rec["gait"], **changes}
    return record_line(rec).rstrip(b"\n")


def _gait_without(lines, field):
    rec = _record(lines)
    del rec["gait"][field]
    return record_line(rec).rstrip(b"\n")


def _edited_torque(lines):
    """Line 2 with its torque changed on disk (valid JSON, checksum not updated)."""
    torque = _record(lines)["gait"]["torque"]
    edited = lines[1].replace(f'"torque":{json.dumps(torque)}'.encode(), b'"torque":812.4', 1)
    assert edited != lines[1]
    return edited


def _deep(lines):
    """A correctly sealed line whose JSON nests 100,000 levels (RecursionError in json.loads)."""
    import hashlib

    body = b'{"a":' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    return body[:-1] + b',"sha256":"' + hashlib.sha256(body).hexdigest().encode() + b'"}'


def _flipped(lines):
    raw = bytearray(lines[2])
    raw[len(raw) // 2] ^= 0x04
    return bytes(raw)


def _replace(k, make):
    return lambda lines: [*lines[:k], make(lines), *lines[k + 1:]]


def _append(make):
    return lambda lines: [*lines, make(lines)]


CORRUPTIONS = {
    "a bare number": (_append(lambda lines: b"42"), 5, r"the line has no checksum"),
    "an unsealed point": (_append(lambda lines: b'{"type":"point"}'), 5, r"the line has no checksum"),
    "NUL bytes": (_append(lambda lines: b"\0" * 40), 5, r"the line has no checksum"),
    "not UTF-8": (_append(lambda lines: b"\xff\xfe{}"), 5, r"the line has no checksum"),
    "an edited torque": (_replace(1, _edited_torque), 2, r"fails its checksum \(edited or damaged on disk\)"),
    "a flipped bit": (_replace(2, _flipped), 3, r"fails its checksum|no checksum"),
    "a point with fields missing": (_append(lambda lines: _sealed(type="point")), 5,
                                    r"a point record lacks failure_reason, failure_type, gait, id, "),
    "an unknown field": (_replace(1, lambda lines: _point(lines, colour="red")), 2, r"has unknown colour"),
    "a string id": (_replace(1, lambda lines: _point(lines, id="x")), 2,
                    r"point id 'x' is not a non-negative integer"),
    "a fractional id": (_replace(1, lambda lines: _point(lines, id=1.5)), 2, r"point id 1\.5 is not"),
    "a boolean id": (_replace(1, lambda lines: _point(lines, id=True)), 2, r"point id True is not"),
    "a negative id": (_replace(1, lambda lines: _point(lines, id=-1)), 2, r"point id -1 is not"),
    "a success without a gait": (_replace(1, lambda lines: _point(lines, gait=None)), 2,
                                 r"has status ok but no gait"),
    "an unknown status": (_replace(1, lambda lines: _point(lines, status="maybe")), 2,
                          r"has status 'maybe' \(not ok or failed\)"),
    "a gait field missing": (_replace(1, lambda lines: _gait_without(lines, "torque")), 2,
                             r"the gait record has fields \['torque'\] that do not match GaitResult"),
    "a torque that is a string": (_replace(1, lambda lines: _gait_changed(lines, torque="812")), 2,
                                  r"gait field torque has the wrong type \(str\)"),
    "a verification that is not a ModelCheck": (_replace(1, lambda lines: _gait_changed(lines, verification={})), 2,
                                                r"the gait's verification record is not a ModelCheck"),
    "a solve time that is not a time": (_replace(1, lambda lines: _point(lines, solve_time=-1)), 2,
                                        r"solve_time -1 is not a time"),
    "a duplicate": (_append(lambda lines: lines[2]), 5, r"point \d+ is journaled twice"),
    "a second header": (_append(lambda lines: lines[0]), 5, r"a record of type 'header' after the header"),
    "deeply nested JSON": (_append(_deep), 5, r"the line is not JSON"),
    "a point first": (lambda lines: [lines[1], *lines[1:]], 1, r"the first record is not a journal header"),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_a_corrupted_journal_is_refused_with_one_line(case, interrupted_journal, tmp_path, capsys):
    base, lines = interrupted_journal
    mutate, lineno, reason = CORRUPTIONS[case]
    out = tmp_path / "int"
    shutil.copytree(base, out)
    journal = journal_path(out)
    journal.write_bytes(b"\n".join(mutate(lines)) + b"\n")
    before = journal.read_bytes()
    assert main(_argv(TINY_GRID, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert re.search(rf"journal '{re.escape(str(journal))}' is corrupted \(line {lineno}: .*({reason})", err), err
    assert err.rstrip().endswith("delete its .partial folder to start over"), err
    assert journal.read_bytes() == before and not (out / "sweep.csv").exists()  # nothing published, untouched


@pytest.mark.parametrize("case, make, match", [
    ("outside the grid", lambda lines: _point(lines, id=99), r"has point 99 outside the grid"),
    ("other parameters", lambda lines: _gait_changed(lines, parameters={**_record(lines)["gait"]["parameters"],
                                                                        "mass": 70.0}),
     r"point \d+ does not match the grid"),
    ("a residual above the tolerance", lambda lines: _gait_changed(lines, residual=1e-6),
     r"point \d+ has residual 1e-06, above 1e-09"),
])
def test_a_sealed_record_that_does_not_belong_to_the_grid_is_refused(case, make, match, interrupted_journal,
                                                                     tmp_path, capsys):
    base, lines = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    journal_path(out).write_bytes(b"\n".join([*lines[:1], make(lines), *lines[2:]]) + b"\n")
    assert main(_argv(TINY_GRID, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err
    assert "delete" in err and not (out / "sweep.csv").exists()


# --------------------------------------------------------------------------- a record edited and resealed (issue 18)


def _published(out):
    """The rows of ``out/sweep.csv`` without the wall time (all a resumed sweep may change)."""
    with open(out / "sweep.csv", newline="") as fh:
        return [{k: v for k, v in row.items() if k != "solve_time"} for row in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def fresh_tiny(tmp_path_factory):
    """The published rows of the 6-point sweep of :func:`interrupted_journal` run from start to end at once."""
    out = tmp_path_factory.mktemp("fresh") / "out"
    assert main(_argv(TINY_GRID, out)) == 0
    return _published(out)


def _verification_changed(gait, **changes):
    return {"verification": {**gait["verification"], **changes}}


# every edit the checksum cannot see: the line is sealed again exactly as the package seals it (record_line).
# (edit of the gait, journaled gaits that fail their verification again and are solved again)
RESEALED_EDITS = {
    "torque + 1 N m": (lambda g: {"torque": g["torque"] + 1.0}, 1),
    "a NaN torque": (lambda g: {"torque": float("nan")}, 1),
    "positive work doubled": (lambda g: {"positive_work": 2 * g["positive_work"]}, 0),
    "stable flipped": (lambda g: {"stable": not g["stable"], "regulated_stable": not g["regulated_stable"]}, 0),
    "model residual 0.5": (lambda g: _verification_changed(g, model_residual=0.5), 0),
    "a stance time of 0": (lambda g: {"stance_time": 0.0}, 1),
}


@pytest.mark.parametrize("case", list(RESEALED_EDITS))
def test_a_resealed_edit_of_a_journaled_gait_is_never_published(case, interrupted_journal, fresh_tiny, tmp_path,
                                                                capsys):
    """The checksum is no signature: anyone can seal an edited record again. A resumed sweep verifies every
    journaled gait again at its own parameters and publishes what the verification builds (or solves the point
    again when the candidate does not pass): the published rows are those of a sweep that was never
    interrupted, never the edit."""
    base, lines = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    edit, rejected = RESEALED_EDITS[case]
    rec = _record(lines)
    rec["gait"] = {**rec["gait"], **edit(rec["gait"])}
    journal_path(out).write_bytes(b"\n".join([lines[0], record_line(rec).rstrip(b"\n"), *lines[2:]]) + b"\n")
    assert main(_argv(TINY_GRID, out)) == 0
    note = " (1 journaled gait failed its verification again and was solved again)" if rejected else ""
    assert f"{3 - rejected} resumed from the journal, {3 + rejected} computed{note}, " in capsys.readouterr().out
    assert _published(out) == fresh_tiny


def test_an_edited_failure_record_is_solved_again(interrupted_journal, fresh_tiny, tmp_path, capsys):
    """A journaled failure proves nothing that can be checked: it is solved again, so a gait edited into a
    failure (and sealed again) is not published as one."""
    base, lines = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    rec = {**_record(lines), "status": "failed", "failure_type": "NonConvergenceError", "failure_reason": "edited",
           "gait": None}
    journal_path(out).write_bytes(b"\n".join([lines[0], record_line(rec).rstrip(b"\n"), *lines[2:]]) + b"\n")
    assert main(_argv(TINY_GRID, out)) == 0
    assert "6 verified gaits, 0 without a gait; 2 resumed from the journal, 4 computed, " in capsys.readouterr().out
    assert _published(out) == fresh_tiny


def test_journal_format_is_checked(interrupted_journal, tmp_path, capsys):
    base, lines = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    journal = journal_path(out)
    header = _record(lines, 0)
    old = {k: v for k, v in header.items()}
    old["format"] = 1  # the format before checksums: plain JSON lines
    journal.write_bytes(json.dumps(old).encode() + b"\n")
    assert main(_argv(TINY_GRID, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has format 1 (an older hipslip_casadi, without checksums)" in err, err
    journal.write_bytes(record_line({**header, "format": 3}))
    assert main(_argv(TINY_GRID, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has format 3, this version reads format 2" in err, err


def test_a_torn_header_alone_starts_the_journal_afresh(tmp_path):
    out = tmp_path / "torn"
    journal = journal_path(out)
    journal.parent.mkdir(parents=True)
    journal.write_bytes(b'{"type":"header","form')  # killed by a power cut during the very first write
    res = run_sweep(_spec(TINY_GRID), out)
    assert (res.resumed, res.computed) == (0, 6) and not journal.exists()


def test_record_lines_are_sealed():
    line = record_line({"type": "point", "id": 3})
    assert line.endswith(b'"}\n') and b',"sha256":"' in line
    assert parse_record_line(line) == {"type": "point", "id": 3}
    for bad in (line.replace(b'"id":3', b'"id":4'), line[:-5] + b'0"}\n', b'{"type":"point","id":3}\n'):
        with pytest.raises(ValueError):
            parse_record_line(bad)
    with pytest.raises(ValueError):
        record_line({"sha256": "x"})


_MUTATION = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1, exclude_max=True), st.integers(0, 7)),
    st.tuples(st.just("cut"), st.floats(0, 1, exclude_max=True), st.integers(1, 3000)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.binary(min_size=1, max_size=40)),
    st.tuples(st.just("overwrite"), st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=40)),
)


def _mutate(data, mutation):
    kind, where, what = mutation
    i = int(where * len(data))
    if kind == "flip":
        return data[:i] + bytes([data[i] ^ (1 << what)]) + data[i + 1:]
    if kind == "cut":
        return data[:i] + data[i + what:]
    if kind == "insert":
        return data[:i] + what + data[i:]
    return data[:i] + what + data[i + len(what):]


@settings(max_examples=300, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations=st.lists(_MUTATION, min_size=1, max_size=3))
def test_no_damage_to_a_journal_is_ever_read_back_as_data(mutations, interrupted_journal, tmp_path):
    """Random bit flips, cuts, insertions and overwrites: the journal is refused (ParameterError, never another
    exception) or reads back records identical to the ones written, minus at most a dropped torn last line."""
    base, lines = interrupted_journal
    original = read_journal(journal_path(base))
    data = b"\n".join(lines) + b"\n"
    for m in mutations:
        data = _mutate(data, m)
    path = tmp_path / "journal.jsonl"
    path.write_bytes(data)
    try:
        header, records = read_journal(path)
    except ParameterError as err:
        reason = re.search(r"\(line \d+: (.*)\); delete", str(err))
        event("refused: " + (re.sub(r"\d+", "N", reason.group(1))[:50] if reason else str(err).split(":")[0][-50:]))
        return
    event("read back")
    assert header == original[0]
    for pid, rec in records.items():
        assert rec == original[1][pid]
    assert len(records) >= len(original[1]) - 1 or data.count(b"\n") < len(lines)  # only a torn line is dropped


# --------------------------------------------------------------------------- a full disk


_LIMITED = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write beyond the limit fails (EFBIG / a short write)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1])))
from hipslip_casadi.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_a_full_disk_leaves_whole_lines_and_the_sweep_resumes(tmp_path, capsys):
    pytest.importorskip("resource")  # POSIX resource limits
    out = tmp_path / "full"
    limit = 9000  # the header and two or three points (about 2.5 kB each)
    proc = subprocess.run([sys.executable, "-c", _LIMITED, str(limit), *_argv(TINY_GRID, out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert re.fullmatch(r"hipslip: error: cannot write the journal '.*journal\.jsonl' \((File too large|No space "
                        r"left on device \(wrote \d+ of \d+ bytes\))\); the finished points before this one are "
                        r"kept\n", proc.stderr), proc.stderr
    journal = journal_path(out)
    data = journal.read_bytes()
    assert data.endswith(b"\n") and len(data) <= limit  # whole lines only: the short write was cut back
    _, done = read_journal(journal)
    assert 1 <= len(done) < 6
    assert main(_argv(TINY_GRID, out)) == 0  # the same command, with space again, resumes
    assert f"{len(done)} resumed from the journal, {6 - len(done)} computed" in capsys.readouterr().out


# --------------------------------------------------------------------------- a scheduler that is not Dask (item 7)


class _Silent:
    """A TCP listener that accepts connections and never says anything."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.conns = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                self.conns.append(self.sock.accept()[0])
            except OSError:
                return

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


class _Http:
    """An HTTP server (it answers the Dask handshake with "400 Bad request")."""

    def __init__(self):
        class Quiet(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

        self.server = http.server.HTTPServer(("127.0.0.1", 0), Quiet)
        self.address = f"tcp://127.0.0.1:{self.server.server_port}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.mark.parametrize("server", [_Silent, _Http])
def test_a_scheduler_address_that_is_not_dask_does_not_hang(server, monkeypatch, capsys):
    pytest.importorskip("distributed")
    import gc

    from hipslip_casadi.sweep import executors

    monkeypatch.setattr(executors, "SCHEDULER_TIMEOUT", 0.3)
    srv = server()
    codes = []
    try:  # in a thread, so that a hang fails this test instead of stopping the suite
        t0 = time.monotonic()
        thread = threading.Thread(target=lambda: codes.append(
            main(["sweep", "--grid", "mass=60", "--scheduler", srv.address])), daemon=True)
        thread.start()
        thread.join(60.0)
        elapsed = time.monotonic() - t0
    finally:
        srv.close()
    assert not thread.is_alive(), "the sweep hung on a scheduler address that is not Dask"
    assert codes == [2]
    gc.collect()
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert re.fullmatch(rf"hipslip: invalid input: scheduler: '{re.escape(srv.address)}' accepted the connection "
                        r"but does not answer as a Dask scheduler \((no handshake within 0\.6 s|it closed the "
                        r"connection)\): is it the scheduler's address\?\n", err), err
    assert elapsed < 5.0
    assert not Path("results").exists()  # no journal, no .partial folder


# --------------------------------------------------------------------------- bad TOML (item 9)


@pytest.mark.parametrize("data, match", [
    (b"[grid]\nmass = '\xff60:70:2'\n", r"is not valid TOML: not UTF-8 text \(byte 15: invalid start byte\)"),
    (b"[grid]\nmass = " + b"[" * 5000 + b"]" * 5000 + b"\n", r"nested too deeply to read"),
    (b"[grid]\nmass = {a = " * 3000 + b"\n", r"is not valid TOML|nested too deeply"),
])
def test_undecodable_or_deeply_nested_toml_is_one_line_exit_2(data, match, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_bytes(data)
    assert main(["sweep", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err


# --------------------------------------------------------------------------- the output folder (item 6)


@pytest.mark.parametrize("out, match", [
    ("", r"output folder must not be empty"),
    ("afile/sub", r"output folder 'afile/sub' cannot be written \(Not a directory\)"),
    ("afile", r"output folder 'afile' exists and is not a directory"),
    (".", r"output folder '\.' is the current folder"),
])
def test_an_unusable_output_folder_is_refused_before_any_work(out, match, monkeypatch, capsys):
    from hipslip_casadi.sweep import runner

    Path("afile").write_text("a regular file\n")
    monkeypatch.setattr(runner, "prepare_backend", lambda spec: pytest.fail("work started before the check"))
    assert main(["sweep", "--grid", "speed=3", "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err
    assert sorted(os.listdir()) == ["afile"]


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root may write into read-only folders")
def test_a_read_only_output_folder_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    from hipslip_casadi.sweep import runner

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    monkeypatch.setattr(runner, "prepare_backend", lambda spec: pytest.fail("work started before the check"))
    try:
        assert main(["sweep", "--grid", "speed=3", "--out", str(ro / "out")]) == 2
    finally:
        ro.chmod(0o755)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot be written (Permission denied)" in err, err


class _Trap(str):
    """A file's text whose encoding is interrupted (Ctrl-C in the middle of writing the result set)."""

    def encode(self, *args, **kwargs):
        raise KeyboardInterrupt


def test_interrupted_while_writing_leaves_no_debris_and_resumes(tmp_path, monkeypatch):
    from hipslip_casadi.sweep import runner

    real_render = runner.render

    def trapped(*args, **kwargs):
        files = real_render(*args, **kwargs)
        return {**files, "summary.json": _Trap(files["summary.json"])}

    parent = tmp_path / "results"
    out = parent / "sweep"
    with monkeypatch.context() as m:
        m.setattr(runner, "render", trapped)
        with pytest.raises(KeyboardInterrupt):
            run_sweep(_spec(TINY_GRID), out)
    assert os.listdir(parent) == ["sweep"]  # no staging folder left beside it
    assert os.listdir(out) == [".partial"] and len(read_journal(journal_path(out))[1]) == 6
    res = run_sweep(_spec(TINY_GRID), out)
    assert (res.resumed, res.computed) == (6, 0)
    assert os.listdir(parent) == ["sweep"]
    assert sorted(os.listdir(out)) == ["report.md", "summary.json", "sweep.csv"]  # no journal, no probe, no .tmp


# --------------------------------------------------------------------------- exit codes (item 11)


def test_a_sweep_without_any_verified_gait_exits_1(tmp_path, capsys):
    out = tmp_path / "none"
    # no flight phase at 1.2 g0 with Krel = 10: no gait
    assert main(["sweep", "--grid", "gravity=1.2g0", "--relative-stiffness", "10", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1, captured.err
    assert re.fullmatch(r"hipslip: no gait found: the sweep's only point has no verified gait \(\w+Error: 1\); "
                        r"the reasons are in .*sweep\.csv\n", captured.err), captured.err
    assert "1 points: 0 verified gaits, 1 without a gait" in captured.out
    assert (out / "sweep.csv").exists() and not journal_path(out).exists()  # the failure reasons are the result


def test_a_sweep_with_some_failed_points_exits_0_and_says_how_many(tmp_path, capsys):
    out = tmp_path / "some"
    assert main(["sweep", "--grid", "gravity=1.2g0,1g0", "--relative-stiffness", "10", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert "2 points: 1 verified gaits, 1 without a gait" in captured.out

