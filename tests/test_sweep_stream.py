"""A sweep's rows streamed to disk: the same sweep.csv as before, the parent holding a bounded share of them.

The rows of a sweep are read back from its journal and written to sweep.csv in point order, a chunk at a time
(:func:`hipslip_casadi.sweep.outputs.write_rows`); the parent keeps a few bytes a point, the warm starts of the
chains waiting to start and the rows its figures show, not every record. 24 points (3 axes, 2 without a gait,
retried), the CVODES backend, in this process: about 5 s.
"""

import csv
import math
from pathlib import Path

import pytest

from hipslip_casadi import io as hio
from hipslip_casadi.presentation import sweep_figures
from hipslip_casadi.presentation.output import FigureOutput
from hipslip_casadi.sweep import SweepSpec, journal_path, outputs, parse_axis, read_journal, run_sweep, runner

GRID = ("gravity=0.5g0:1.2g0:4", "relative_stiffness=10:30:3", "speed=2.9,3.1")
#: sweep.csv of GRID as the code before the streamed rows wrote it (in-memory rows; commit 84aacf5, CVODES,
#: one process): the streamed rows must give the same table.
REFERENCE = Path(__file__).resolve().parent / "data" / "sweep_stream_reference.csv"
CHUNK = 5  # rows a chunk here (ROWS_CHUNK is 4096): 24 rows are written in 5 chunks


def _spec():
    return SweepSpec(tuple(parse_axis(g) for g in GRID))


def _cells(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def _number(text):
    try:
        return float(text)
    except ValueError:
        return None


def test_streamed_rows_are_the_reference_table_and_are_not_all_held(tmp_path, monkeypatch):
    """sweep.csv as the code before wrote it, its rows written a chunk at a time, none kept in the result, the
    warm starts held at most one a line, and the figures drawn from their slice as from every row."""
    written, warm_sizes = [], []
    real_csv_text, real_hand_on = hio.csv_text, runner._Tasks.hand_on

    def counting_csv_text(rows, columns):
        rows = list(rows)
        written.append(len(rows))
        return real_csv_text(rows, columns)

    def counting_hand_on(self, q, warm, successors):
        real_hand_on(self, q, warm, successors)
        warm_sizes.append(len(self.warm))

    monkeypatch.setattr(outputs, "ROWS_CHUNK", CHUNK)
    monkeypatch.setattr(hio, "csv_text", counting_csv_text)
    monkeypatch.setattr(runner._Tasks, "hand_on", counting_hand_on)
    spec, out = _spec(), tmp_path / "streamed"
    figures, output = {}, FigureOutput(formats="png", dpi=50)
    real_write_rows = runner.write_rows

    def capture(path, spec_, plan, read, ref_index, hm, retries=None, keep=False):
        # every row, built in memory as before the streaming (for the figures compared below)
        figures["every"] = outputs.sweep_rows(spec_, plan, {pid: read(pid) for pid in range(spec_.size)},
                                              ref_index, retries=retries)
        return real_write_rows(path, spec_, plan, read, ref_index, hm, retries, keep)

    def draw(spec_, rows, ref_index, hm):  # the rows the figures get: the heatmap's slice, not every row
        figures["rows"] = list(rows)
        return sweep_figures(spec_, rows, ref_index, hm, output)

    monkeypatch.setattr(runner, "write_rows", capture)
    res = run_sweep(spec, out, keep_rows=False, figures=draw)
    assert res.rows == () and res.records == ()  # not kept
    assert written == [5, 5, 5, 5, 4]  # every row written once, a chunk at a time (no chunk holds more)
    # warm starts held: the spine runs ahead by at most WAITING_LINES_PER_SLOT lines (in this process: 1 slot),
    # each waiting with its warm start, and the line being solved hands on one more; not one for each of the 12
    assert spec.size // spec.shape[-1] == 12 and warm_sizes
    assert max(warm_sizes) <= runner.WAITING_LINES_PER_SLOT + 1
    # the figures' slice: the heatmap axes (gravity, relative_stiffness) at the reference speed index
    ref_speed = res.reference[2]
    assert len(figures["rows"]) == 4 * 3 and all(r["i_speed"] == ref_speed for r in figures["rows"])
    drawn = sweep_figures(spec, figures["every"], res.reference, ("gravity", "relative_stiffness"), output)
    assert sorted(drawn) == ["max_multiplier.png", "percent_positive_work.png"]
    for name, data in drawn.items():  # drawn from every row: the same bytes as those drawn from the slice
        assert (out / name).read_bytes() == data

    got, want = _cells(out / "sweep.csv"), _cells(REFERENCE)
    assert got[0] == want[0] and len(got) == len(want) == 1 + spec.size
    assert sum(r[got[0].index("status")] == "failed" for r in got[1:]) == res.failed == 2
    for g_row, w_row in zip(got[1:], want[1:]):
        for name, g, w in zip(got[0], g_row, w_row):
            gv, wv = _number(g), _number(w)
            if gv is None or wv is None or name in ("point", "line", "warm_start", "retries", "continuation_steps"):
                assert g == w, (name, g, w)
            else:  # the same solves: equal on this machine; 1e-9 relative leaves room for another libm
                assert gv == pytest.approx(wv, rel=1e-9, abs=1e-12) or (math.isnan(gv) and math.isnan(wv)), name


def test_the_streamed_csv_is_the_in_memory_rows_text_and_a_resume_appends_nothing(tmp_path, monkeypatch):
    """A resumed sweep: its streamed sweep.csv is the text of every row built in memory (sweep_rows, csv_text),
    and re-verifying its journaled gaits journals nothing new (the rows are read back from the journal: it must
    hold what is published)."""
    spec, out = _spec(), tmp_path / "resumed"

    def stop_when_done(done, total, failed, elapsed):
        if done == total:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # stopped once every point is done, before the retries
        run_sweep(spec, out, progress=stop_when_done)
    journal = journal_path(out)
    size = journal.stat().st_size
    _, records = read_journal(journal)
    assert sorted(records) == list(range(spec.size))

    # resumed: every journaled gait verified again; what the verification rebuilds is what the journal holds,
    # so nothing is appended (a record is journaled again only where it differs)
    seen = {}
    real_write_rows = runner.write_rows

    def capture(path, spec_, plan, read, ref_index, hm, retries=None, keep=False):
        seen["before"] = journal.stat().st_size
        # the rows as they were built before: every record in memory, sweep_rows, csv_text
        rows = outputs.sweep_rows(spec_, plan, {pid: read(pid) for pid in range(spec_.size)}, ref_index,
                                  retries=retries)
        seen["text"] = hio.csv_text(rows, [f"i_{n}" for n in spec_.names] + outputs.csv_columns(spec_))
        return real_write_rows(path, spec_, plan, read, ref_index, hm, retries, keep)

    monkeypatch.setattr(runner, "write_rows", capture)
    monkeypatch.setattr(outputs, "ROWS_CHUNK", CHUNK)
    res = run_sweep(spec, out, keep_rows=True)
    assert seen["before"] == size  # the chain pass verified 22 gaits again and journaled nothing new
    assert (res.resumed, res.rejected) == (22, 0)
    assert (out / "sweep.csv").read_text() == seen["text"]
    assert len(res.rows) == spec.size and [r["point"] for r in res.rows] == list(range(spec.size))
    want = _cells(REFERENCE)
    assert [r["status"] for r in res.rows] == [row[want[0].index("status")] for row in want[1:]]
    assert not journal.exists() and sorted(p.name for p in out.iterdir()) == ["report.md", "summary.json",
                                                                              "sweep.csv"]
