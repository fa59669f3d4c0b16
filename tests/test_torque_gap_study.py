"""The torque-gap study (``hipslip study torque-gap``): registered, its tables typed, and the Teunissen report's
summary of it true of its tables (the committed ones here; a fresh run in the slow test)."""

import csv
from pathlib import Path

import pytest

import hipslip_studies
from hipslip_casadi import schema
from hipslip_casadi.loaders import load_study
from hipslip_studies import teunissen2007, torque_gap

RESULTS = Path(__file__).resolve().parents[1] / "results"
TABLES = {"speed_measures.csv": torque_gap.MEASURE_COLUMNS, "regulation.csv": torque_gap.REGULATION_COLUMNS,
          "paper_torque_gaits.csv": torque_gap.PAPER_TORQUE_COLUMNS}


def test_registered_with_its_tables():
    assert hipslip_studies.STUDIES["torque-gap"] == "torque_gap"
    assert hipslip_studies.load("torque-gap") is torque_gap
    registered = {n for n in schema.all_schemas() if n.startswith("study:torque-gap/")}
    assert registered == {f"study:torque-gap/{f}" for f in TABLES}
    for f, columns in TABLES.items():
        assert schema.schema(f"study:torque-gap/{f}").keys == columns


def assert_summary_holds(tables, table2):
    """Each claim of teunissen2007.TORQUE_GAP_SUMMARY, read off the torque-gap study's tables (``tables``:
    file -> typed rows) and the Teunissen study's Table 2 rows (``table2``, the 3 m/s fixed points)."""
    measures, regulation, at_paper = (tables[f] for f in TABLES)
    keys = {(r["condition"], r["setting"]) for r in table2}
    assert len(keys) == 40
    # the study starts from the Teunissen study's gaits: its fixed-point line is Table 2's
    fixed = {(r["condition"], r["setting"]): r for r in measures if r["speed_measure"] == "stride"}
    assert set(fixed) == keys
    for r in table2:
        assert fixed[(r["condition"], r["setting"])]["torque"] == pytest.approx(float(r["torque"]), rel=1e-9)
    # every gait of every measure verified; a case is missing only where the measure's solution is no gait
    for name in torque_gap.DEFINITIONS:
        rows = [r for r in measures if r["speed_measure"] == name]
        assert len(rows) >= 36, name
        assert max(r["residual"] for r in rows) <= 1e-9, name
    # "the paper's regulator, run exactly, converges to our fixed points"
    assert {(r["condition"], r["setting"]) for r in regulation} == keys
    first, last = (max(abs(r[f"regulated_torque_deviation_after_{n}"]) for r in regulation)
                   for n in (torque_gap.TRANSIENT_STRIDES[0], torque_gap.TRANSIENT_STRIDES[-1]))
    assert last < 0.05 * first and last < 0.01
    # "no other per-stride speed measure held at 3 m/s reproduces the paper's torques case by case": each
    # misses some case by more than the paper's rounding to 1 N m
    for name in torque_gap.DEFINITIONS:
        if name != "stride":
            assert max(abs(r["torque"] - r["paper_torque"]) for r in measures if r["speed_measure"] == name) > 0.5
    # "open loop at the paper's torques, our model reproduces the paper's % work more closely than our 3 m/s
    # gaits do, at speeds a few percent off 3 m/s and above it on average"
    paper_work = {(r["condition"], r["setting"]): float(r["paper_percent_positive_work"]) for r in table2}
    ours = max(abs(float(r["percent_work_deviation"])) for r in table2)
    at = max(abs(r["percent_work_at_paper_torque"] - paper_work[(r["condition"], r["setting"])]) for r in at_paper)
    assert at < ours
    speeds = [r["speed_at_paper_torque"] for r in at_paper]
    assert sum(speeds) / len(speeds) > torque_gap.SPEED
    assert 0.005 < max(abs(v / torque_gap.SPEED - 1) for v in speeds) < 0.05


def _table2(folder):
    with open(folder / "table2.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_teunissen_summary_holds_for_the_committed_investigation():
    st = load_study(RESULTS / "torque-gap")
    assert st.name == "torque-gap" and set(st.tables) == set(TABLES)
    assert_summary_holds(st.tables, _table2(RESULTS / "teunissen2007"))
    report = (RESULTS / "teunissen2007" / "report.md").read_text()
    assert teunissen2007.TORQUE_GAP_SUMMARY in report
    assert "## 1. Per-stride speed measure" in st.report and "## 1. Per-stride" not in report


def test_the_committed_report_quotes_its_tables():
    st = load_study(RESULTS / "torque-gap")
    table2 = _table2(RESULTS / "teunissen2007")
    text = st.report
    assert text.startswith("# Why the paper's Table 2 torques are higher") and "## Conclusion" in text
    dev = [float(r["torque_deviation_percent"]) for r in table2]
    assert f"(largest {max(dev, key=abs):+.2f}%)" in text  # the fixed-point line is Table 2's
    # the regulation section quotes the dominant regulated multipliers of the Teunissen gaits
    mu = [complex(float(r["regulated_multiplier_1_re"]), float(r["regulated_multiplier_1_im"])) for r in table2]
    lo, hi = min(abs(z) for z in mu), max(abs(z) for z in mu)
    n_neg = sum(z.real < 0 for z in mu)
    assert f"has modulus {lo:.2f}-{hi:.2f} over the 40 cases and a negative real part in {n_neg} of them" in text
    assert f"({sum(z.imag == 0 for z in mu)} real," in text
    worst = {n: max(abs(r[f"regulated_torque_deviation_after_{n}"]) for r in st.tables["regulation.csv"])
             for n in torque_gap.TRANSIENT_STRIDES}
    assert "| largest torque deviation from the fixed point | " + " | ".join(
        f"{worst[n]:.2g}%" for n in torque_gap.TRANSIENT_STRIDES) + " |" in text


#: Six of the 40 cases, each setting with its 100/100 reference and every case continued from 100/100.
SUBSET = [(c, s) for s in ("k=10kN/m", "Krel=25") for c in ("100/100", "100/75", "110/110")]


def _same_rows(fresh, committed, keys, table):
    """Every cell of the fresh rows equals the committed one: text exactly, numbers to 1e-7 relative (the
    solves converge to 1e-9 in the residual; the committed tables were computed on another machine)."""
    assert len(fresh) == len(keys), table
    by = {(r["condition"], r["setting"]): r for r in committed}
    for row in fresh:
        old = by[(row["condition"], row["setting"])]
        for col, value in row.items():
            if isinstance(value, str) or isinstance(old[col], str):
                assert value == old[col], (table, col)
            else:
                assert value == pytest.approx(old[col], rel=1e-7, abs=1e-9), (table, row["condition"], col)


def test_the_investigation_of_six_cases_is_the_committed_one_case_for_case(tmp_path):
    """The study's computation run afresh on six of its cases (the whole investigation costs about 30 s)
    gives the committed tables' rows for them, and its figure and report are drawn from its tables."""
    from hipslip_casadi.study import provenance, solve_cases
    from hipslip_studies import teunissen_cases

    cases = [c for c in teunissen_cases.cases() if c.key in SUBSET]
    results = torque_gap.torque_gap_results(solve_cases(cases))
    tables = torque_gap.table_rows(results)
    committed = load_study(RESULTS / "torque-gap").tables
    for name, rows in tables.items():
        n = len(SUBSET) * (len(torque_gap.DEFINITIONS) if name == "speed_measures.csv" else 1)
        if name == "speed_measures.csv":
            for measure in torque_gap.DEFINITIONS:
                mine = [r for r in rows if r["speed_measure"] == measure]
                theirs = [r for r in committed[name] if r["speed_measure"] == measure]
                keys = {(r["condition"], r["setting"]) for r in theirs} & set(SUBSET)
                _same_rows(mine, theirs, keys, f"{name} {measure}")
        else:
            _same_rows(rows, committed[name], SUBSET, name)
        assert len(rows) <= n
    text = torque_gap.report(results, provenance("pytest"))
    base = results["definitions"]["stride"]
    assert f"(largest {base['torque_max']:+.2f}%)" in text and "command: `pytest`" in text
    assert len(torque_gap.figure(tables).axes) >= 2
