"""A resumed sweep journals what it solves again and counts what it did (issue 22, item 4).

A journal is a cache of candidates: on resume every journaled gait is verified again, and a point whose
journaled record does not stand (a gait that fails its verification, a recovery its chain now solves) is
solved again. What that solve finds replaces the journaled record, so the next resume verifies it instead of
solving the point once more, and the counts say what happened (a gait rejected only when its verification
failed). The journals are made by the sweep itself, with one record edited (or one solve failed) on the way in.
"""

import shutil

import pytest

from hipslip_casadi.exceptions import NonConvergenceError
from hipslip_casadi.sweep import SweepSpec, journal_path, parse_axis, read_journal, run_sweep
from hipslip_casadi.sweep import executors

# 6 points (speed x damping, every one a gait), lines along damping: 0-1, 2-3, 4-5, the spine 0, 2, 4 first
TINY_GRID = ("speed=2.9:3.1:3", "damping=19000,21000")


def _spec():
    return SweepSpec(tuple(parse_axis(g) for g in TINY_GRID))


def _comparable(rows):
    """The rows as they are: a table has no timing column, so a rerun gives the same rows."""
    assert not any("time" in k and k not in ("stance_time", "flight_time", "stride_time") for r in rows for k in r)
    return rows


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The 6-point sweep run from start to end at once."""
    return run_sweep(_spec(), tmp_path_factory.mktemp("fresh") / "out")


def _stop_when(condition):
    def progress(done, total, failed, elapsed):
        if condition(done, total, failed):
            raise KeyboardInterrupt
    return progress


def test_a_rejected_journaled_gait_is_journaled_again_once_solved(fresh, tmp_path, monkeypatch):
    """Point 2's gait is journaled with its torque off by 1 N m (as an edit sealed again would be): the resumed
    run rejects it and solves it again, and journals that solve, so the run after it verifies the new record
    and rejects nothing (before, the bad record stayed and was rejected, and solved, on every resume)."""
    spec, out = _spec(), tmp_path / "out"
    edited_inputs = spec.point_inputs((1, 0))  # point 2
    real = executors.gait_record

    def edited(g):
        d = real(g)
        if (g.parameters, g.speed) == edited_inputs:
            d["torque"] += 1.0
        return d

    monkeypatch.setattr(executors, "gait_record", edited)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, progress=_stop_when(lambda done, total, failed: done == 3))
    monkeypatch.undo()
    _, records = read_journal(journal_path(out))
    assert sorted(records) == [0, 2, 4] and records[2]["gait"]["torque"] == fresh.records[2]["gait"]["torque"] + 1

    # resumed, and stopped once every point is done (before the results are written): the journal stays
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, progress=_stop_when(lambda done, total, failed: done == total))
    _, records = read_journal(journal_path(out))
    assert sorted(records) == list(range(6))
    assert records[2]["gait"]["torque"] == pytest.approx(fresh.records[2]["gait"]["torque"], rel=1e-12, abs=0)

    again = run_sweep(spec, out)
    assert (again.resumed, again.computed, again.rejected) == (6, 0, 0)
    assert _comparable(again.rows) == _comparable(fresh.rows)


def test_a_recovery_that_its_chain_now_solves_is_not_counted_as_rejected(fresh, tmp_path, monkeypatch):
    """Point 1 fails when continued from its chain predecessor (point 0) in the first run and is recovered by
    a retry from point 3; the run is stopped after the recovery. Resumed without the failure, its chain solves
    it: it is computed, not a journaled gait that failed its verification (before, the count said 1), and
    the solve replaces the journaled recovery."""
    spec, out = _spec(), tmp_path / "out"
    target, pred = spec.point_inputs((0, 1)), spec.point_inputs((0, 0))
    real = executors._solver

    def failing_from_its_predecessor(backend):
        solve = real(backend)

        def run(params, speed, initial_guess=None, **kwargs):
            if (params, speed) == target and initial_guess is not None and (
                    initial_guess.parameters, initial_guess.speed) == pred:
                raise NonConvergenceError("failed on purpose from its chain predecessor")
            return solve(params, speed, initial_guess=initial_guess, **kwargs)
        return run

    seen = []

    def stop_after_the_recovery(done, total, failed, elapsed):
        seen.append(failed)
        if failed < max(seen):
            raise KeyboardInterrupt

    monkeypatch.setattr(executors, "_solver", failing_from_its_predecessor)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, progress=stop_after_the_recovery)
    monkeypatch.undo()
    _, records = read_journal(journal_path(out))
    assert len(records) == 6 and records[1]["retry"] == {"round": 1, "attempts": 1} and records[1]["warm_start"] == 3

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    again = run_sweep(spec, copy)
    assert (again.resumed, again.computed, again.rejected, again.retried) == (5, 1, 0, 0)
    assert _comparable(again.rows) == _comparable(fresh.rows)

    with pytest.raises(KeyboardInterrupt):  # the same resume, stopped once every point is done: the journal stays
        run_sweep(spec, out, progress=_stop_when(lambda done, total, failed: done == total))
    _, records = read_journal(journal_path(out))
    assert "retry" not in records[1] and records[1]["warm_start"] == 0  # the chain's solve replaced the recovery
    again = run_sweep(spec, out)
    assert (again.resumed, again.computed, again.rejected, again.retried) == (6, 0, 0, 0)
