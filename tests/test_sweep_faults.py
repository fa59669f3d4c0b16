"""hipslip sweep under faults: real signals, a killed parent, corrupted journals, a scheduler that is not Dask,
bad TOML, unwritable output, a full disk, and the exit codes.

Every test that needs a running sweep starts a real subprocess (``python -m hipslip_casadi.cli``) and sends it
real signals; the journals are damaged on disk the way an editor, a bad disk or a power cut would.
"""

import csv
import http.server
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
    pack_record,
    parse_axis,
    read_journal,
    run_sweep,
)
from hipslip_casadi.sweep.journal import journaled_points, replacement, unpack_record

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
        if journaled_points(journal) >= n:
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

        def submit(self, fn, arg, helped=False):
            Breaks.submitted += 1
            if Breaks.submitted == 3:
                raise BrokenProcessPool("A child process terminated abruptly")
            fut = Future()
            fut.set_result(fn(arg))
            return fut

        def started(self):
            return True

        def ready(self):
            pass

        def release(self):
            pass

        def close(self, cancel=False):
            pass

    monkeypatch.setattr(runner, "make_executor", lambda *args: Breaks())
    out = tmp_path / "broken"
    with pytest.raises(SweepError, match=r"a worker process of the sweep was lost \(killed or crashed: A child "
                                         r"process terminated abruptly\); no point failed: the 1 points the workers "
                                         r"held \(point \d+\) are solved when the same command is run again, and the "
                                         r"2 finished points are kept in '.*journal\.bin'"):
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
        r"again, and the \d+ finished points are kept in '.*journal\.bin'\n", err), err
    _, done = read_journal(journal_path(out))
    assert done and all(rec["status"] == "ok" for rec in done.values())  # nothing journaled as a failure
    assert main(_argv(grid, out)) == 0
    assert f"20 points: 20 verified gaits, 0 without a gait; {len(done)} resumed from the journal, " \
        f"{20 - len(done)} computed" in capsys.readouterr().out


# --------------------------------------------------------------------------- corrupted journals (item 4)


@pytest.fixture(scope="module")
def interrupted_journal(tmp_path_factory):
    """An unfinished 6-point sweep: header and 3 journaled points, one block each (stopped by Ctrl-C after the
    third); (its folder, its header, its records in the order written, its bytes)."""
    from hipslip_casadi.commands import sweep as sweep_command

    out = tmp_path_factory.mktemp("base") / "int"

    def stop(done, total, failed, elapsed):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.MonkeyPatch.context() as m:  # the command is interrupted (Ctrl-C) after its third point
        m.setattr(sweep_command, "progress_bar", lambda stream: stop)
        assert main(_argv(TINY_GRID, out)) == 130
    header, records = read_journal(journal_path(out))
    assert len(records) == 3
    return out, header, list(records.values()), journal_path(out).read_bytes()


def _resealed(journal_bytes, header, recs, *extra_blocks, **seal):
    """The journal of ``header`` and ``recs`` (one block each, packed by the package) and ``extra_blocks``
    (lists of packed records), sealed again from the documented layout."""
    return journal_bytes.seal(header, [[pack_record(r)] for r in recs] + list(extra_blocks), **seal)


def _gait_changed(rec, **changes):
    return {**rec, "gait": {**rec["gait"], **changes}}


def _with_block(make):
    """A mutation that appends the block of packed records ``make(records)`` to the resealed journal."""
    return lambda jb, header, recs, data: _resealed(jb, header, recs, make(recs))


def _with_record(k, **changes):
    """A mutation that reseals the journal with record ``k`` changed (``gait_fields``: its gait's fields)."""
    def mutate(jb, header, recs, data):
        rec = {**recs[k], **{f: v for f, v in changes.items() if f != "gait_fields"}}
        if "gait_fields" in changes:
            rec = _gait_changed(rec, **changes["gait_fields"](rec["gait"]))
        return _resealed(jb, header, [*recs[:k], rec, *recs[k + 1:]])
    return mutate


def _in_block(k, edit):
    """A mutation of block ``k``'s bytes (not sealed again)."""
    def mutate(jb, header, recs, data):
        start, end = jb.blocks(data)[k]
        return data[:start] + edit(data[start:end]) + data[end:]
    return mutate


def _flip(i):
    return lambda block: block[:i] + bytes([block[i] ^ 0x04]) + block[i + 1:]


def _edited_torque(block):
    """A block with its record's torque (the first float64 after the parameters) changed, not sealed again."""
    import struct

    return block[:-32 - 8] + struct.pack("<d", 812.4) + block[-32:]


def _fewer_numbers(rec):
    """``rec`` packed, its last number cut (and its count of numbers one less)."""
    packed = pack_record(rec)
    n, n_texts = int.from_bytes(packed[1:3], "little"), int.from_bytes(packed[3:5], "little")
    last = 5 + 4 * n_texts + 8 * (n - 1)
    return packed[:1] + (n - 1).to_bytes(2, "little") + packed[3:last] + packed[last + 8:]


def _not_utf8(rec):
    failure = {**rec, "status": "failed", "failure_type": "NonConvergenceError", "failure_reason": "ab", "gait": None}
    packed = pack_record(failure)
    return packed[:-2] + b"\xff\xfe"


def _swapped(jb, header, recs, data):
    (s1, e1), (s2, e2) = jb.blocks(data)[1:3]
    return data[:s1] + data[s2:e2] + data[s1:e1] + data[e2:]


def _foreign_block(jb, header, recs, data):
    """Block 3 of another journal (another header) in place of this one's."""
    other = _resealed(jb, {**header, "command": "another"}, recs)
    s, e = jb.blocks(data)[3]
    so, eo = jb.blocks(other)[3]
    return data[:s] + other[so:eo] + data[e:]


def _unknown_flags(rec):
    packed = pack_record(rec)
    return bytes([packed[0] | 0x10]) + packed[1:]


# (mutation(journal_bytes, header, records, data), block, byte offset or None, reason)
CORRUPTIONS = {
    "a flipped bit in a record": (_in_block(2, _flip(200)), 2, r"it fails its checksum \(edited or damaged on disk\)"),
    "a flipped bit in a block head": (_in_block(2, _flip(13)), 2, r"its head fails its checksum"),
    "an edited torque": (_in_block(1, _edited_torque), 1, r"it fails its checksum \(edited or damaged on disk\)"),
    "a block repeated": (lambda jb, h, recs, data: data + data[slice(*jb.blocks(data)[1])], 4,
                         r"its head fails its checksum"),
    "two blocks swapped": (_swapped, 1, r"its head fails its checksum"),
    "another journal's block": (_foreign_block, 3, r"its head fails its checksum"),
    "garbage appended": (lambda jb, h, recs, data: data + b"\x01" * 40, 4, r"its head fails its checksum"),
    "a fractional id": (_with_record(0, id=1.5), 1, r"point id 1\.5 is not a non-negative integer"),
    "a negative id": (_with_record(0, id=-1), 1, r"point id -1 is not"),
    "a fractional warm start": (_with_record(1, warm_start=0.5), 2, r"warm_start 0\.5 is not a point id"),
    "a solve time that is not a time": (_with_record(0, solve_time=-1.0), 1, r"solve_time -1\.0 is not a time"),
    "a failure without its type": (_with_record(0, status="failed", failure_type="", gait=None), 1,
                                   r"has status failed but no failure type"),
    "a stability that is not a bool": (_with_record(0, gait_fields=lambda g: {"stable": 2.0}), 1,
                                       r"gait field stable has the wrong type \(float\)"),
    "a fractional step count": (_with_record(0, gait_fields=lambda g: {"continuation_steps": 1.5}), 1,
                                r"gait field continuation_steps has the wrong type \(float\)"),
    "invalid parameters": (_with_record(0, gait_fields=lambda g: {"parameters": {**g["parameters"], "mass": -1.0}}),
                           1, r"the gait's parameters are invalid"),
    "a duplicate": (_with_block(lambda recs: [pack_record(recs[1])]), 4, r"point \d+ is journaled twice"),
    "a replacement of nothing": (_with_block(lambda recs: [replacement(pack_record({**recs[1], "id": 5}))]), 4,
                                 r"point 5 replaces a record the journal does not hold"),
    "unknown flags": (_with_block(lambda recs: [_unknown_flags({**recs[1], "id": 5})]), 4, r"unknown flags 0x11"),
    "numbers missing": (_with_block(lambda recs: [_fewer_numbers({**recs[1], "id": 5})]), 4,
                        r"fewer numbers than its layout needs"),
    "text that is not UTF-8": (_with_block(lambda recs: [_not_utf8({**recs[1], "id": 5})]), 4, r"is not UTF-8"),
    "bytes after the records": (_with_block(lambda recs: [pack_record({**recs[1], "id": 5}), b"\0\0"]), 4,
                                r"runs past the end of its block|bytes after its"),
    "a point first": (lambda jb, h, recs, data: jb.seal(pack_record(recs[0]), [[pack_record(r)] for r in recs]), 0,
                      r"the first block is not a journal header"),
    "a header of another format": (lambda jb, h, recs, data: _resealed(jb, {**h, "format": 2}, recs), 0,
                                   r"its header says format 2, its file head 3"),
    "not a journal": (lambda jb, h, recs, data: b"PK\x03\x04" + data[4:], 0,
                      r"the file does not start as a hipslip_casadi journal"),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_a_corrupted_journal_is_refused_with_one_line(case, interrupted_journal, journal_bytes, tmp_path, capsys):
    base, header, recs, data = interrupted_journal
    assert _resealed(journal_bytes, header, recs) == data  # the documented layout, exactly
    mutate, block, reason = CORRUPTIONS[case]
    out = tmp_path / "int"
    shutil.copytree(base, out)
    journal = journal_path(out)
    journal.write_bytes(mutate(journal_bytes, header, recs, data))
    before = journal.read_bytes()
    assert main(_argv(TINY_GRID, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert re.search(rf"journal '{re.escape(str(journal))}' is corrupted \(block {block} at byte \d+: .*({reason})",
                     err), err
    assert err.rstrip().endswith("delete its .partial folder to start over"), err
    assert journal.read_bytes() == before and not (out / "sweep.csv").exists()  # nothing published, untouched


@pytest.mark.parametrize("case, change, match", [
    ("outside the grid", {"id": 99}, r"has point 99 outside the grid"),
    ("other parameters", {"gait": {"mass": 70.0}}, r"point \d+ does not match the grid"),
    ("a residual above the tolerance", {"gait": {"residual": 1e-6}}, r"point \d+ has residual 1e-06, above 1e-09"),
])
def test_a_sealed_record_that_does_not_belong_to_the_grid_is_refused(case, change, match, interrupted_journal,
                                                                     journal_bytes, tmp_path, capsys):
    base, header, recs, _ = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    rec = {**recs[0], **{k: v for k, v in change.items() if k != "gait"}}
    if "mass" in change.get("gait", {}):
        rec = _gait_changed(rec, parameters={**rec["gait"]["parameters"], "mass": 70.0})
    elif "gait" in change:
        rec = _gait_changed(rec, **change["gait"])
    journal_path(out).write_bytes(_resealed(journal_bytes, header, [rec, *recs[1:]]))
    assert main(_argv(TINY_GRID, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err
    assert "delete" in err and not (out / "sweep.csv").exists()


# --------------------------------------------------------------------------- a record edited and resealed (issue 18)


def _published(out):
    """The rows of ``out/sweep.csv`` (no timing in it: a resumed sweep publishes the same table)."""
    with open(out / "sweep.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def fresh_tiny(tmp_path_factory):
    """The published rows of the 6-point sweep of :func:`interrupted_journal` run from start to end at once."""
    out = tmp_path_factory.mktemp("fresh") / "out"
    assert main(_argv(TINY_GRID, out)) == 0
    return _published(out)


def _verification_changed(gait, **changes):
    return {"verification": {**gait["verification"], **changes}}


# every edit the checksum cannot see: the journal is sealed again exactly as the package seals it.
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
def test_a_resealed_edit_of_a_journaled_gait_is_never_published(case, interrupted_journal, fresh_tiny,
                                                                journal_bytes, tmp_path, capsys):
    """The checksum is no signature: anyone can seal an edited record again. A resumed sweep verifies every
    journaled gait again at its own parameters and publishes what the verification builds (or solves the point
    again when the candidate does not pass): the published rows are those of a sweep that was never
    interrupted, never the edit."""
    base, header, recs, _ = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    edit, rejected = RESEALED_EDITS[case]
    rec = _gait_changed(recs[0], **edit(recs[0]["gait"]))
    journal_path(out).write_bytes(_resealed(journal_bytes, header, [rec, *recs[1:]]))
    assert main(_argv(TINY_GRID, out)) == 0
    note = " (1 journaled gait failed its verification again and was solved again)" if rejected else ""
    assert f"{3 - rejected} resumed from the journal, {3 + rejected} computed{note}, " in capsys.readouterr().out
    assert _published(out) == fresh_tiny


def test_an_edited_failure_record_is_solved_again(interrupted_journal, fresh_tiny, journal_bytes, tmp_path, capsys):
    """A journaled failure proves nothing that can be checked: it is solved again, so a gait edited into a
    failure (and sealed again) is not published as one."""
    base, header, recs, _ = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    rec = {**recs[0], "status": "failed", "failure_type": "NonConvergenceError", "failure_reason": "edited",
           "gait": None}
    journal_path(out).write_bytes(_resealed(journal_bytes, header, [rec, *recs[1:]]))
    assert main(_argv(TINY_GRID, out)) == 0
    assert "6 verified gaits, 0 without a gait; 2 resumed from the journal, 4 computed, " in capsys.readouterr().out
    assert _published(out) == fresh_tiny


def test_journal_format_is_checked(interrupted_journal, journal_bytes, tmp_path, capsys):
    """A journal of another format, and the JSON-lines journal of an earlier version (in its own file, or in
    the binary journal's), is refused with one line saying what to do; nothing is written."""
    base, header, recs, data = interrupted_journal
    out = tmp_path / "int"
    shutil.copytree(base, out)
    journal = journal_path(out)
    journal.write_bytes(_resealed(journal_bytes, header, recs, version=4))
    assert main(_argv(TINY_GRID, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has format 4, this version reads format 3: delete its .partial" in err, err
    legacy = b'{"type":"header","format":2,"spec_hash":"x","sha256":"0"}\n'
    for path, other in ((journal, None), (journal.with_name("journal.jsonl"), journal)):
        path.write_bytes(legacy)
        if other is not None:
            other.unlink()
        assert main(_argv(TINY_GRID, out)) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and re.search(
            rf"journal '{re.escape(str(path))}' is a JSON-lines journal of an earlier hipslip_casadi \(this version "
            r"writes a binary journal, format 3\): finish that sweep with the version that wrote it, or delete its "
            r"\.partial folder to start over", err), err
        assert path.read_bytes() == legacy and not journal.exists() or other is None
    assert sorted(os.listdir(out / ".partial")) == ["journal.jsonl"]  # no binary journal was started beside it


def test_torn_tails_are_dropped_and_the_sweep_resumes(interrupted_journal, journal_bytes, tmp_path, capsys):
    """A power cut during a write leaves a torn last block: a part of a block, fewer bytes than a block head, or
    zeros where the size was written and the data not. Each is dropped (its point is solved again) and cut
    before the next block is written; a torn header alone starts the journal afresh."""
    base, header, recs, data = interrupted_journal
    nxt = _resealed(journal_bytes, header, recs, [pack_record({**recs[1], "id": 1})])
    for k, tail in enumerate((nxt[len(data):-1], nxt[len(data):len(data) + 10], b"\0" * 700)):
        out = tmp_path / f"torn{k}"
        shutil.copytree(base, out)
        journal_path(out).write_bytes(data + tail)
        _, records = read_journal(journal_path(out))
        assert list(records.values()) == recs
        assert main(_argv(TINY_GRID, out)) == 0
        assert "3 resumed from the journal, 3 computed, " in capsys.readouterr().out
    out = tmp_path / "torn-header"
    journal = journal_path(out)
    journal.parent.mkdir(parents=True)
    for torn in (data[:30], b"\0" * 4096):  # a power cut during the very first write
        journal.write_bytes(torn)
        res = run_sweep(_spec(TINY_GRID), out)
        assert (res.resumed, res.computed) == (0, 6) and not journal.exists()
        journal.parent.mkdir()


def test_records_round_trip_exactly(interrupted_journal):
    """A packed record reads back as the dict it was packed from, types and key order included (a success, a
    failure, a retry's recovery, a replacement); its bytes are refused when cut or followed by more."""
    _, _, recs, _ = interrupted_journal
    failure = {**recs[0], "status": "failed", "failure_type": "NonConvergenceError",
               "failure_reason": "no root — 1e-3 (ünïcode)", "gait": None, "warm_start": None}
    recovered = {**recs[1], "retry": {"round": 2, "attempts": 3}}
    for rec in (*recs, failure, recovered):
        back = unpack_record(pack_record(rec))
        assert back == rec and list(back) == list(rec)
        assert unpack_record(replacement(pack_record(rec))) == rec
        for bad in (pack_record(rec)[:-1], pack_record(rec) + b"\0"):
            with pytest.raises(ValueError):
                unpack_record(bad)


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
    exception) or reads back the header and the records of its first blocks, identical to the ones written:
    damage loses at most a torn tail, never a record in the middle or a changed one."""
    base, header, recs, data = interrupted_journal
    for m in mutations:
        data = _mutate(data, m)
    path = tmp_path / "journal.bin"
    path.write_bytes(data)
    try:
        got_header, records = read_journal(path)
    except ParameterError as err:
        reason = re.search(r"\(block \d+ at byte \d+: (.*)\); delete", str(err))
        event("refused: " + (re.sub(r"\d+", "N", reason.group(1))[:50] if reason else str(err).split(":")[0][-50:]))
        return
    event(f"read back {len(records)} of {len(recs)}")
    assert got_header == header
    assert list(records.values()) == recs[:len(records)]


# --------------------------------------------------------------------------- a full disk


_LIMITED = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write beyond the limit fails (EFBIG / a short write)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1])))
from hipslip_casadi.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_a_full_disk_leaves_whole_blocks_and_the_sweep_resumes(tmp_path, capsys, journal_bytes):
    pytest.importorskip("resource")  # POSIX resource limits
    out = tmp_path / "full"
    limit = 2500  # the header (about 640 bytes) and two points (about 750 bytes each), not the third
    proc = subprocess.run([sys.executable, "-c", _LIMITED, str(limit), *_argv(TINY_GRID, out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert re.fullmatch(r"hipslip: error: cannot write the journal '.*journal\.bin' \((File too large|No space "
                        r"left on device \(wrote \d+ of \d+ bytes\))\); the finished points before this one are "
                        r"kept\n", proc.stderr), proc.stderr
    journal = journal_path(out)
    data = journal.read_bytes()
    assert journal_bytes.blocks(data)[-1][1] == len(data) <= limit  # whole blocks only: the short write was cut back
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



def test_a_workers_warm_up_that_fails_is_left_to_its_first_task():
    """A pool's worker loads the sweep's backend as it starts (executors.WarmUp); where that fails (here a backend
    name no lookup knows), the warm-up returns and the first task's own call is the one that reports it."""
    from hipslip_casadi.backends import backend_for
    from hipslip_casadi.sweep.executors import WarmUp

    spec = _spec(TINY_GRID)
    assert WarmUp("no-such-backend", spec.equations)() is None
    with pytest.raises(ParameterError, match="no-such-backend"):
        backend_for("no-such-backend", equations=spec.equations)


@pytest.mark.skipif(not LINUX_PROC, reason="asks /proc/self which process ran a task")
def test_the_parent_solves_the_first_tasks_while_no_worker_is_warm():
    """A pool's workers take about a second to start (the forkserver's imports, the backend's warm-up), in which
    the parent runs the tasks a sweep lets it run itself (``helped``); once a worker is warm, they go to the
    workers. Here the workers' warm-up waits for the test's word, so which process runs each task is certain."""
    import multiprocessing

    from hipslip_casadi.sweep.executors import make_executor

    go = multiprocessing.get_context("forkserver").Event()
    ex = make_executor(2, None, warm=go.wait)  # each worker's warm-up waits for the test's word
    here = str(os.getpid())
    try:
        assert ex.submit(os.readlink, "/proc/self", helped=True).result() == here  # no worker started yet
        ex.ready()
        assert ex.started()
        assert ex.submit(os.readlink, "/proc/self", helped=True).result() == here  # started, but none warm
        unhelped = ex.submit(os.readlink, "/proc/self")  # not the parent's to run: waits for a warm worker
        go.set()
        assert unhelped.result(timeout=60) != here
        assert ex.submit(os.readlink, "/proc/self", helped=True).result(timeout=60) != here  # a worker is warm
    finally:
        go.set()  # no worker left waiting (the pool's close waits for them)
        ex.close()
