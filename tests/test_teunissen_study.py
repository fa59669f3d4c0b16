"""The Teunissen (2007) study: Table 2 reproduction and the study's outputs."""

import csv
import math
import os

import numpy as np
import pytest

import hipslip_casadi.backends.cvodes as gait_solver
from hipslip_casadi import NonConvergenceError
from hipslip_casadi.verdicts import round_half_even
from hipslip_studies import teunissen2007


pytestmark = pytest.mark.slow  # runs a whole study


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("teunissen2007")
    teunissen2007.run(out, command="pytest")
    return out


@pytest.fixture(scope="module")
def rows(study_dir):
    with open(study_dir / "table2.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_all_files_written(study_dir):
    names = sorted(os.listdir(study_dir))
    assert names == ["fig3.pdf", "fig3.png", "fig4.pdf", "fig4.png", "fig5.pdf", "fig5.png", "report.md",
                     "table2.csv", "table2.md"]
    for name in ("fig3", "fig4", "fig5"):
        assert (study_dir / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (study_dir / f"{name}.pdf").read_bytes()[:5] == b"%PDF-"


def test_table_has_40_rows_and_columns(rows):
    assert len(rows) == 40
    required = {"condition", "setting", "mass", "gravity", "stiffness", "torque", "positive_work",
                "percent_positive_work", "paper_torque", "paper_percent_positive_work",
                "experimental_metabolic_mean", "experimental_metabolic_sem"}
    assert required <= set(rows[0])
    assert {r["setting"] for r in rows} == {"k=10kN/m", "k=15kN/m", "Krel=20", "Krel=25"}
    assert "100/75" in {r["condition"] for r in rows}


def test_table2_reproduced(rows):
    """Issue figures: every % work within 1.5 points of the paper, every torque within 5%."""
    for r in rows:
        pct, paper_pct = float(r["percent_positive_work"]), float(r["paper_percent_positive_work"])
        tau, paper_tau = float(r["torque"]), float(r["paper_torque"])
        assert abs(pct - paper_pct) <= 1.5, (r["condition"], r["setting"], pct, paper_pct)
        assert abs(tau - paper_tau) <= 0.05 * paper_tau, (r["condition"], r["setting"], tau, paper_tau)
        assert float(r["residual"]) <= 1e-9


def test_stiffness_settings(rows):
    by = {(r["condition"], r["setting"]): r for r in rows}
    assert float(by[("100/50", "k=15kN/m")]["stiffness"]) == 15000.0
    # Table 2: Krel = 20 at 100/50 is 6.2 kN/m, Krel = 25 at 130/130 is 20.2 kN/m
    assert round(float(by[("100/50", "Krel=20")]["stiffness"]) / 1000, 1) == 6.2
    assert round(float(by[("130/130", "Krel=25")]["stiffness"]) / 1000, 1) == 20.2
    for s in ("k=10kN/m", "Krel=25"):
        assert float(by[("100/100", s)]["percent_positive_work"]) == 100.0


def test_paper_trends(rows):
    """The paper's findings: with constant Krel, % work falls with body weight like the metabolic cost."""
    by = {(r["condition"], r["setting"]): float(r["percent_positive_work"]) for r in rows}
    for s in ("Krel=20", "Krel=25"):
        assert by[("100/25", s)] < by[("100/50", s)] < by[("100/75", s)] < 100.0
        assert 100.0 < by[("110/110", s)] < by[("120/120", s)] < by[("130/130", s)]
    # constant k: reducing weight to 25% leaves > 80% of the work, far above the metabolic 45%
    assert by[("100/25", "k=10kN/m")] > 80.0


def test_report_gives_deviations_and_extrapolation(study_dir, rows):
    text = (study_dir / "report.md").read_text()
    worst_pp = max(abs(float(r["percent_work_deviation"])) for r in rows)
    assert "Largest deviations" in text
    assert f"{worst_pp:.2f} percentage points" in text
    assert "0% body weight" in text and "66-71%" in text
    assert "CasADi" in text and "command: `pytest`" in text
    data = [{k: _num(v) for k, v in r.items()} for r in rows]
    ours = teunissen2007.body_weight_shares(data)
    paper = teunissen2007.body_weight_shares(data, "paper_percent_positive_work")
    # paper section 4.2: supporting body weight is about 66-71% of the positive work for Krel 20-25
    assert 64.0 < ours["Krel=20"] < 69.0
    assert 69.0 < ours["Krel=25"] < 74.0
    r1 = round_half_even
    for s in teunissen2007.SETTINGS:  # the table quotes the function's output, rounded once, half-even
        assert f"| {s} | {r1(100 - ours[s])}% | {r1(ours[s])}% | {r1(paper[s])}% |" in text
    # Table 2's own k = 15 share is 20.85 exactly: a tie at the printed digit, half-even 20.8 in every run
    assert paper["k=15kN/m"] == 20.85 and "| 20.8% |\n| Krel=20" in text
    assert f"we find {r1(ours['Krel=20'])}% and {r1(ours['Krel=25'])}%" in text
    metabolic = teunissen2007.body_weight_share({r["condition"]: r["experimental_metabolic_mean"] for r in data})
    assert f"mean metabolic cost gives {r1(metabolic)}%" in text
    md = (study_dir / "table2.md").read_text()
    assert md.count("\n| 1") == 10  # ten condition rows


def test_report_points_to_the_torque_gap_study_and_does_not_run_it(study_dir):
    """The torque gap is its own study (tests/test_torque_gap_study.py checks the summary's claims)."""
    text = (study_dir / "report.md").read_text()
    assert teunissen2007.TORQUE_GAP_SUMMARY in text and "../torque-gap/report.md" in text
    assert "Per-stride speed measure" not in text and "regulated multiplier" not in text


def test_body_weight_share_is_the_intercept_not_the_fit_elasticity():
    """Section 4.2's share: 100 (1 - intercept / value at 100/100), whatever the unit of the values."""
    conds = teunissen2007.REDUCED_WEIGHT_CONDITIONS
    linear = dict(zip(conds, [30 + 0.7 * x for x in (25, 50, 75, 100)]))  # intercept 30 at 0% body weight
    assert teunissen2007.body_weight_share(linear) == pytest.approx(70.0, abs=1e-10)
    curved = dict(zip(conds, [51.0, 65.5, 82.0, 100.0]))  # the paper's Krel = 20 column of Table 2
    share = teunissen2007.body_weight_share(curved)
    in_joules = {c: 1.28 * v for c, v in curved.items()}
    assert teunissen2007.body_weight_share(in_joules) == pytest.approx(share, rel=1e-12)
    slope, intercept = np.polyfit([25, 50, 75, 100], list(curved.values()), 1)
    assert share == pytest.approx(100.0 - intercept, rel=1e-12)
    fit_elasticity = 100 * slope * 100 / (intercept + slope * 100)
    assert abs(share - fit_elasticity) > 0.2  # a different quantity on data that are not on a line
    assert round(share) == 66  # the paper: "approximately 66-71%"
    assert math.isnan(teunissen2007.body_weight_share({c: v for c, v in curved.items() if c != "100/50"}))
    assert math.isnan(teunissen2007.body_weight_share({**curved, "100/25": math.nan}))


def _num(v):
    try:
        return float(v)
    except ValueError:
        return v


def test_failure_writes_nothing_and_keeps_old_files(tmp_path, monkeypatch):
    out = tmp_path / "study"
    out.mkdir()
    (out / "table2.csv").write_text("previous complete table\n")
    real = gait_solver.solve_gait
    calls = {"n": 0}

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 25:
            raise NonConvergenceError("injected failure")
        return real(*args, **kwargs)

    monkeypatch.setattr("hipslip_casadi.study.solve_gait", failing)
    with pytest.raises(NonConvergenceError, match=r"case \('100/100', 'Krel=25'\)|injected failure"):
        teunissen2007.run(out)
    assert sorted(os.listdir(out)) == ["table2.csv"]
    assert (out / "table2.csv").read_text() == "previous complete table\n"


def test_report_points_to_the_damping_stability_study(study_dir):
    """The c = 14,000 claim is the damping-stability study's (tests/test_damping_stability_study.py checks the
    pointer's claims against its table): the report says where, and quotes no number of a damping scan."""
    text = (study_dir / "report.md").read_text()
    assert teunissen2007.DAMPING_CLAIM_SUMMARY in text
    section = text.split("## The paper's c = 14,000")[1].split("## Provenance")[0]
    assert "hipslip study damping-stability" in section and "| setting |" not in section
    assert "13,000" not in text and "16,373" not in text and "13,55" not in text
    assert "mean ± s.e.m., n = 10 runners" in text
