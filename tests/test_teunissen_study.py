"""The Teunissen (2007) study: Table 2 reproduction and the study's outputs."""

import csv
import os

import pytest

import hipslip_casadi.gait_solver as gait_solver
from hipslip_casadi import NonConvergenceError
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
    assert names == ["fig3.png", "fig4.png", "fig5.png", "report.md", "table2.csv", "table2.md"]
    for png in ("fig3.png", "fig4.png", "fig5.png"):
        assert (study_dir / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_table_has_40_rows_and_columns(rows):
    assert len(rows) == 40
    required = {"condition", "setting", "mass", "gravity", "stiffness", "torque", "positive_work",
                "percent_positive_work", "paper_torque", "paper_percent_positive_work",
                "experimental_metabolic_mean", "experimental_metabolic_sd"}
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
    ours = teunissen2007.zero_weight_extrapolation([{k: _num(v) for k, v in r.items()} for r in rows])
    # paper section 4.2: supporting body weight is about 66-71% of the positive work for Krel 20-25
    assert 64.0 < ours["Krel=20"][1] < 69.0
    assert 69.0 < ours["Krel=25"][1] < 74.0
    md = (study_dir / "table2.md").read_text()
    assert md.count("\n| 1") == 10  # ten condition rows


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
