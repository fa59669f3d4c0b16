"""The damping-stability study on a subset of the Teunissen cases (the full run is `hipslip study damping-stability`)."""

import csv
import os

import pytest

from hipslip_casadi.cli import main
from hipslip_studies import damping_stability, teunissen2007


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
    assert sorted(os.listdir(out)) == ["damping_stability.csv", "max_multiplier_vs_damping.png", "report.md"]
    with open(out / "damping_stability.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3
    for r in rows:
        open_lim, reg_lim = float(r["lowest_stable_damping_open_loop"]), float(r["lowest_stable_damping_regulated"])
        assert damping_stability.FLOOR <= open_lim < 20000.0
        assert damping_stability.FLOOR <= reg_lim <= open_lim  # the regulation never makes it worse here
        assert float(r["max_multiplier_at_20000"]) < 1.0


def test_report_compares_with_paper(out):
    text = (out / "report.md").read_text()
    assert "14,000" in text and "Open loop" in text and "Regulated" in text
    assert "command: `pytest`" in text


def test_unknown_study_name_lists_the_studies(capsys):
    assert main(["study", "damping"]) == 2
    err = capsys.readouterr().err
    assert "damping-stability" in err and "teunissen2007" in err and err.count("\n") == 1
