"""The damping-stability study on a subset of the Teunissen cases (the full run is `hipslip study damping-stability`),
its reading of the paper's c = 14,000 claim per setting, and the Teunissen report's pointer to it true of the
committed table."""

import csv
import os
from pathlib import Path

import pytest

from hipslip_casadi.cli import main
from hipslip_casadi.loaders import load_study
from hipslip_studies import damping_stability, teunissen2007

RESULTS = Path(__file__).resolve().parents[1] / "results"
PROV = {"hipslip_casadi": "0", "casadi": "0", "python": "0", "command": "t"}


@pytest.fixture(scope="module")
def subset():
    keep = {("100/100", "k=10kN/m"), ("100/75", "k=10kN/m"), ("100/100", "Krel=25")}
    return [c for c in teunissen2007.cases() if c.key in keep]


@pytest.fixture(scope="module")
def out(tmp_path_factory, subset):
    d = tmp_path_factory.mktemp("ds")
    damping_stability.run(d, cases=subset, command="pytest")
    return d


def test_files_and_table(out):
    assert sorted(os.listdir(out)) == ["damping_stability.csv", "max_multiplier_vs_damping.pdf",
                                       "max_multiplier_vs_damping.png", "report.md"]
    with open(out / "damping_stability.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3
    for r in rows:
        open_lim, reg_lim = float(r["lowest_stable_damping_open_loop"]), float(r["lowest_stable_damping_regulated"])
        assert damping_stability.FLOOR <= open_lim < 20000.0
        assert damping_stability.FLOOR <= reg_lim <= open_lim  # the regulation never makes it worse here
        assert float(r["max_multiplier_at_20000"]) < 1.0


def _rows(out):
    with open(out / "damping_stability.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k in ("stiffness", "torque_at_20000", "max_multiplier_at_20000", "lowest_stable_damping_open_loop",
                  "lowest_stable_damping_regulated", "lowest_damping_with_gait"):
            r[k] = float(r[k])
    return rows


def test_report_compares_with_paper(out):
    text = (out / "report.md").read_text()
    assert "14,000" in text and "Open loop" in text and "Regulated" in text
    assert "command: `pytest`" in text
    rows = _rows(out)
    top = max(rows, key=lambda r: r["lowest_stable_damping_open_loop"])
    assert top["open_loop_limited_by"] == "a multiplier leaves the unit circle"
    lim = top["lowest_stable_damping_open_loop"]
    assert (f"stability limit (a multiplier leaves the unit circle) in 3 of 3 cases, the highest **{lim:,.0f} Ns/m²** "
            f"({top['condition']} {top['setting']})") in text
    assert f"stable open-loop gait for c from {lim:,.0f} to 20,000 Ns/m², a bound set by stability" in text
    assert "existence limit (the running gait" not in text  # no case of the subset loses its gait
    # the paper's claim per setting of the subset, the highest limit of the setting's conditions
    assert damping_stability.damping_claim_markdown(damping_stability.damping_claim(rows)) in text
    k10 = max((r for r in rows if r["setting"] == "k=10kN/m"), key=lambda r: r["lowest_stable_damping_open_loop"])
    assert (f"| k=10kN/m | {k10['lowest_stable_damping_open_loop']:,.0f} Ns/m² ({k10['condition']}: a multiplier "
            "leaves the unit circle) | ") in text


def test_report_tells_existence_from_stability(out):
    """A case whose gait ends (the flight phase vanishes) is reported as an existence limit, not a stability one."""
    rows = _rows(out)
    gone = rows[0]
    gone.update(lowest_stable_damping_open_loop=16373.0, lowest_stable_damping_regulated=16373.0,
                lowest_damping_with_gait=16373.0,
                open_loop_limited_by="running gait ends (flight time -0.00186 s is not positive)",
                regulated_limited_by="running gait ends (flight time -0.00186 s is not positive)")
    stab = max(rows[1:], key=lambda r: r["lowest_stable_damping_open_loop"])
    text = damping_stability.report(rows, PROV)
    case = f"{gone['condition']} {gone['setting']}"
    assert (f"the highest **{stab['lowest_stable_damping_open_loop']:,.0f} Ns/m²** "
            f"({stab['condition']} {stab['setting']})") in text
    assert f"existence limit (the running gait ends before it loses stability) in 1 case: **16,373 Ns/m²** ({case})" in text
    assert f"stable open-loop gait for c from 16,373 to 20,000 Ns/m², a bound set by existence ({case})" in text
    assert f"stable regulated gait for c from 16,373 to 20,000 Ns/m², a bound set by existence ({case})" in text
    assert "every case is stable for c ≥" not in text


def _row(condition, setting, open_loop, regulated, open_why="stability", regulated_why="floor"):
    """A table row with the limits and what ends them (:func:`damping_stability.why` of the scan's reason)."""
    return {"condition": condition, "setting": setting, "lowest_stable_damping_open_loop": open_loop,
            "open_loop_limited_by": damping_stability.why(open_why), "lowest_stable_damping_regulated": regulated,
            "regulated_limited_by": damping_stability.why(regulated_why)}


def test_damping_claim_per_setting():
    """The c = 14,000 claim: holds where the lowest stable damping of every condition rounds to 14,000 (the highest
    of their limits), else says why; the section's numbers are the rows'."""
    ends = "gait ends: flight time -0.002 s is not positive; gait at 16,000"
    highest = {"k=10kN/m": (16_373.0, 16_373.0, ends, ends), "k=15kN/m": (13_100.0, 500.0, "stability", "floor"),
               "Krel=20": (13_600.0, 13_600.0, "stability", "stability"),
               "Krel=25": (500.0, 500.0, "floor", "floor")}
    rows = [_row("130/130", s, *highest[s]) for s in teunissen2007.SETTINGS]
    rows += [_row(c, s, 11_000.0 if s != "Krel=25" else 500.0, 500.0, "stability" if s != "Krel=25" else "floor")
             for c in ("100/100", "100/25") for s in teunissen2007.SETTINGS]
    claim = damping_stability.damping_claim(rows)
    by = {(r["setting"], r["map"]): r for r in claim}
    assert len(by) == 8
    assert by[("Krel=20", "open loop")]["holds"] and by[("Krel=20", "open loop")]["condition"] == "130/130"
    assert by[("Krel=20", "regulated")]["holds"]
    assert not by[("k=15kN/m", "open loop")]["holds"] and by[("k=15kN/m", "open loop")]["stable_at_claim"]
    assert by[("k=15kN/m", "open loop")]["lowest"] == 13_100.0 and by[("k=15kN/m", "open loop")]["kind"] == "stability"
    assert not by[("k=10kN/m", "regulated")]["stable_at_claim"] and by[("k=10kN/m", "regulated")]["kind"] == "gait ends"
    assert by[("Krel=25", "open loop")]["kind"] == "floor" and not by[("Krel=25", "open loop")]["holds"]
    text = damping_stability.damping_claim_markdown(claim)
    assert "for Krel=20 (open loop, 13,600); Krel=20 (regulated, 13,600)." in text
    assert "| k=10kN/m | 16,373 Ns/m² (130/130: its running gait ends) | 16,373 Ns/m² (130/130: its running" in text
    assert "| k=15kN/m | 13,100 Ns/m² (130/130: a multiplier leaves the unit circle) | 500 Ns/m² or less" in text
    assert "not the lowest that does for k=15kN/m (open loop); k=15kN/m (regulated); Krel=25 (open loop); " in text
    assert "does not keep every condition stable (or running) for k=10kN/m (open loop); k=10kN/m (regulated)." in text
    assert text in damping_stability.report([{**r, "stiffness": 1.0, "max_multiplier_at_20000": 0.5,
                                              "lowest_damping_with_gait": 500.0} for r in rows], PROV)


def test_the_teunissen_pointer_holds_for_the_committed_scans():
    """Each claim of teunissen2007.DAMPING_CLAIM_SUMMARY, read off the committed damping-stability table (the
    full scans of the 40 gaits); the committed reports carry the pointer and the per-setting section."""
    st = load_study(RESULTS / "damping-stability", "damping-stability")
    rows = st.tables["damping_stability.csv"]
    assert {(r["condition"], r["setting"]) for r in rows} == {c.key for c in teunissen2007.cases()}
    claim = damping_stability.damping_claim(rows)
    by = {(r["setting"], r["map"]): r for r in claim}
    both = ("open loop", "regulated")
    # "the claim holds for Krel=20 open loop alone"
    assert {k for k, r in by.items() if r["holds"]} == {("Krel=20", "open loop")}
    # "keeps all ten conditions stable, but so does a lower damping, for k=15kN/m (open loop and regulated) and
    # for Krel=20 and Krel=25 regulated"
    assert {k for k, r in by.items() if r["stable_at_claim"] and not r["holds"]} == {
        *(("k=15kN/m", m) for m in both), ("Krel=20", "regulated"), ("Krel=25", "regulated")}
    # "at k=10kN/m, where the 130/130 running gait ends above it (open loop and regulated), nor for Krel=25 open
    # loop, where the 130/130 gait loses stability above it"
    assert {k for k, r in by.items() if not r["stable_at_claim"]} == {
        *(("k=10kN/m", m) for m in both), ("Krel=25", "open loop")}
    for key, kind in [*((("k=10kN/m", m), "gait ends") for m in both), (("Krel=25", "open loop"), "stability")]:
        assert by[key]["condition"] == "130/130" and by[key]["kind"] == kind
        assert by[key]["lowest"] > damping_stability.PAPER_LOWEST_STABLE


def test_the_committed_reports_carry_the_claim_and_the_pointer():
    """results/damping-stability/report.md has the per-setting section of its own table; the Teunissen report,
    the pointer instead of the scans."""
    st = load_study(RESULTS / "damping-stability", "damping-stability")
    claim = damping_stability.damping_claim(st.tables["damping_stability.csv"])
    assert damping_stability.damping_claim_markdown(claim) in st.report
    assert teunissen2007.DAMPING_CLAIM_SUMMARY in (RESULTS / "teunissen2007" / "report.md").read_text()


def test_unknown_study_name_lists_the_studies(capsys):
    assert main(["study", "damping"]) == 2
    err = capsys.readouterr().err
    assert "damping-stability" in err and "teunissen2007" in err and err.count("\n") == 1
