"""Every gait found: a point its continuation chain leaves without a gait is retried from its verified grid
neighbours and from the reference gait before it is recorded as a failure (issue 22, item 3).

The grid is a corner of the benchmark grid of benchmarks/bench_sweep.py (Krel 15-15.8, gravity 1.23-1.29 g0,
mass 1.06-1.5 m0) where the chains cross the end of the running region: there the continuation misses gaits
that a direct solve from the reference gait finds.
"""

import json

import pytest

from hipslip_casadi.backends import solve_gait
from hipslip_casadi.exceptions import GaitNotFoundError
from hipslip_casadi.sweep import SweepSpec, journal_path, parse_axis, read_journal, run_sweep

HARD = ("relative_stiffness=15:15.833333333333334:2", "gravity=1.2263157894736842g0:1.2947368421052632g0:2",
        "mass=1.0578947368421052m0:1.5m0:3")


def _spec():
    return SweepSpec(tuple(parse_axis(g) for g in HARD), backend="compiled")


def _comparable(rows):
    """The rows as they are: a table has no timing column, so a rerun gives the same rows."""
    assert not any("time" in k and k not in ("stance_time", "flight_time", "stride_time") for r in rows for k in r)
    return rows


@pytest.fixture(scope="module")
def hard(tmp_path_factory, c_compiler):
    out = tmp_path_factory.mktemp("hard")
    return run_sweep(_spec(), out), out


def _direct(spec, row):
    """The gait a direct solve from the reference gait finds at ``row``'s point (None: no gait)."""
    params, speed = spec.point_inputs(tuple(row[f"i_{n}"] for n in spec.names))
    try:
        return solve_gait(params, speed, backend="compiled")
    except GaitNotFoundError:
        return None


def test_the_sweep_finds_every_gait_a_direct_solve_finds(hard):
    res, out = hard
    spec = res.spec
    direct = {r["point"]: _direct(spec, r) for r in res.rows}
    found = {r["point"] for r in res.rows if r["status"] == "verified"}
    assert {p for p, g in direct.items() if g is not None} <= found
    for r in res.rows:  # the same gaits: the retries' verification is the sweep's
        g = direct[r["point"]]
        if g is not None:
            assert r["torque"] == pytest.approx(g.torque, rel=1e-7)
            assert r["residual"] <= 1e-9
    recovered = [r for r in res.rows if r["recovered"]]
    assert recovered, "the hard neighbourhood lost no gait on its chains: the test does not test the retries"
    neighbours = {r["point"]: {q["point"] for q in res.rows
                               if sum(abs(q[f"i_{n}"] - r[f"i_{n}"]) for n in spec.names) == 1} for r in recovered}
    for r in recovered:
        assert r["status"] == "verified" and r["retries"] >= 1
        assert r["warm_start"] == "reference" or r["warm_start"] in neighbours[r["point"]]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["recovered_points"] == res.recovered == len(recovered)
    assert summary["retried_points"] == res.retried == sum(1 for r in res.rows if r["retries"])
    assert summary["retry_attempts"] == res.retry_attempts == sum(r["retries"] for r in res.rows)
    assert res.retried == res.recovered + sum(1 for r in res.rows if r["status"] != "verified")
    assert f"{res.recovered} recovered" in (out / "report.md").read_text()


def test_retries_are_the_same_on_two_workers(hard, tmp_path):
    res, _ = hard
    two = run_sweep(res.spec, tmp_path / "two", workers=2, parent_helps=False)  # the workers solve and retry
    assert _comparable(two.rows) == _comparable(res.rows)
    assert (two.retried, two.retry_attempts, two.recovered) == (res.retried, res.retry_attempts, res.recovered)


def test_a_sweep_stopped_after_a_recovery_resumes_to_the_same_rows(hard, tmp_path):
    """The recovered gait is journaled (its record replaces the failure's) and verified again on resume."""
    res, _ = hard
    out = tmp_path / "stopped"
    seen = []

    def stop(done, total, failed, elapsed):
        seen.append(failed)
        if failed < max(seen):  # a retry recovered a point
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(res.spec, out, progress=stop)
    _, records = read_journal(journal_path(out))
    assert any("retry" in rec for rec in records.values())
    again = run_sweep(res.spec, out)
    assert _comparable(again.rows) == _comparable(res.rows)
    assert again.recovered == res.recovered and again.rejected == 0
    assert again.resumed == sum(1 for rec in records.values() if rec["status"] == "ok")
