"""The retraction study (hipslip study retraction) on a few cases: its table, figure and report."""

import csv
import math

import pytest

from hipslip_studies import retraction, teunissen2007

CASES = [c for c in teunissen2007.cases() if c.key[1] == "k=10kN/m" and c.key[0] in ("100/100", "100/75")]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("retraction") / "out"
    files = retraction.run(out, cases=CASES, rates=(0.0, 30.0))
    return out, files


def test_files_and_rows(run):
    out, files = run
    assert sorted(p.name for p in files) == ["report.md", "retraction.csv", "retraction.pdf", "retraction.png"]
    rows = list(csv.DictReader((out / "retraction.csv").read_text().splitlines()))
    assert len(rows) == len(CASES) * 2
    for r in rows:
        rate = float(r["retraction_rate_deg_per_s"])
        if rate == 0:  # the paper's model: no change, lands at 65 deg
            assert float(r["positive_work_change_percent"]) == 0.0
            assert float(r["touchdown_angle_deg"]) == pytest.approx(65.0, abs=1e-12)
        else:  # retraction lands steeper (vy < 0 at touchdown)
            assert float(r["touchdown_angle_deg"]) > 65.0
        assert r["open_loop_limited_by"] and math.isfinite(float(r["lowest_stable_damping_open_loop"]))


def test_report_states_the_numbers_of_the_table(run):
    out, _ = run
    rows = list(csv.DictReader((out / "retraction.csv").read_text().splitlines()))
    text = (out / "report.md").read_text()
    at30 = [float(r["positive_work_change_percent"]) for r in rows if float(r["retraction_rate_deg_per_s"]) == 30]
    assert f"{min(at30):+.1f}% to {max(at30):+.1f}%" in text
    worst = max(float(r["lowest_stable_damping_open_loop"]) for r in rows if float(r["retraction_rate_deg_per_s"]) == 0)
    assert f"c ≥ {worst:,.0f} Ns/m² without retraction" in text
