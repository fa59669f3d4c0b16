"""Supplementary damping studies: outputs, recorded failures and the force shapes."""

import csv
import math
import os

import pytest

from hipslip_casadi import GaitNotFoundError, Parameters
from hipslip_casadi.study import Case, solve_cases
from hipslip_studies import supplement, teunissen2007


pytestmark = pytest.mark.slow  # runs a whole study


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("supplement")
    supplement.run(d, command="pytest")
    return d


@pytest.fixture(scope="module")
def rows(out):
    with open(out / "supplement_table.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_files(out):
    assert sorted(os.listdir(out)) == ["force_shapes.pdf", "force_shapes.png", "report.md", "supplement_fig3.pdf",
                                       "supplement_fig3.png", "supplement_fig4.pdf", "supplement_fig4.png",
                                       "supplement_fig5.pdf", "supplement_fig5.png", "supplement_table.csv"]


def test_rows_are_gaits_or_explicit_failures(rows):
    assert len(rows) == 4 * 40
    for r in rows:
        if r["status"] == "verified":
            assert r["failure"] == ""
            assert float(r["positive_work"]) > 0
        else:
            assert r["status"] == "failed" and r["failure"] and r["torque"] == ""


def test_baseline_matches_teunissen_study(rows):
    base = [r for r in rows if r["variant"] == supplement.BASELINE]
    for r in base:
        assert r["status"] == "verified"
        assert abs(float(r["percent_positive_work"]) - float(r["paper_percent_positive_work"])) <= 1.5


def test_linear_damping_variant_is_stable(rows):
    lin = [r for r in rows if r["damping_model"] == "linear"]
    assert len(lin) == 40 and all(r["status"] == "verified" and r["stable"] == "True" for r in lin)


def test_more_damping_more_work(rows):
    """Nominal positive work per stride rises with the bilinear damping coefficient."""
    w = {float(r["damping"]): float(r["positive_work"]) for r in rows
         if r["damping_model"] == "bilinear" and r["condition"] == "100/100" and r["setting"] == "Krel=20"}
    assert w[14000.0] < w[20000.0] < w[30000.0]


def test_report_answers_the_question(out, rows):
    text = (out / "report.md").read_text()
    assert "Are the % work trends insensitive to the damping model?" in text
    assert "percentage points" in text and "CasADi" in text
    # the body-weight share cells are teunissen2007.body_weight_share of the CSV's % work
    shares = {}
    for v in supplement.VARIANTS:
        shares[v] = [teunissen2007.body_weight_share({r["condition"]: float(r["percent_positive_work"]) for r in rows
                                                      if r["variant"] == v and r["setting"] == s
                                                      and r["status"] == "verified"})
                     for s in ("Krel=20", "Krel=25")]
        assert f"| {shares[v][0]:.1f}% | {shares[v][1]:.1f}% |" in text, v
    low = min(x[0] for x in shares.values())
    high = max(x[0] for x in shares.values())
    assert f"the body-weight share of §4.2 moves from {low:.0f}% to {high:.0f}% (Krel = 20)" in text
    table = {c["condition"]: c for c in teunissen2007.paper_table()}
    assert (f"| metabolic cost ({teunissen2007.METABOLIC_UNCERTAINTY}) | {table['100/25']['experimental_mean']:g} ± "
            f"{table['100/25']['experimental_sem']:g} |") in text


def test_recorded_failure_and_neighbours_restart():
    heavy = Parameters(mass=1.3 * 63.3, damping=14000.0)
    cases = [Case("a", Parameters(damping=14000.0)), Case("b", heavy, warm_from="a"),
             Case("c", Parameters(damping=14500.0), warm_from="b")]
    res = solve_cases(cases, failures="record")
    assert isinstance(res["b"], GaitNotFoundError) and "case 'b'" in str(res["b"])
    assert res["c"].residual <= 1e-9  # started from the reference gait, not from the failure
    assert math.isfinite(res["a"].torque)
    with pytest.raises(GaitNotFoundError, match="case 'b'"):
        solve_cases(cases)
