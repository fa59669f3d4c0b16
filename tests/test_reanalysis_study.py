"""The re-analysis study (hipslip_studies.reanalysis).

The pieces are tested on constructed inputs where their answer is known; the study itself runs once at a
coarse configuration (one normalisation, Krel alone, few samples); the full study is ``hipslip study
reanalysis``.
"""

import csv
import math
from dataclasses import replace

import numpy as np
import pytest

from hipslip_studies import reanalysis, teunissen2007
from hipslip_studies.teunissen2007 import SETTINGS, body_weight_share, paper_table


def test_quadratic_share_beside_the_linear_one():
    x = {c: 100.0 * f["mass_factor"] * f["gravity_factor"] for c, f in
         ((r["condition"], r) for r in paper_table()) if c in teunissen2007.REDUCED_WEIGHT_CONDITIONS}
    line = {c: 30.0 + 0.7 * v for c, v in x.items()}
    assert reanalysis.quadratic_body_weight_share(line) == pytest.approx(body_weight_share(line), abs=1e-9)
    curve = {c: 20.0 + 0.3 * v + 0.005 * v * v for c, v in x.items()}
    assert reanalysis.quadratic_body_weight_share(curve) == pytest.approx(100 * (1 - 20.0 / curve["100/100"]))
    assert reanalysis.quadratic_body_weight_share({"100/100": 1.0}) != reanalysis.quadratic_body_weight_share(
        {"100/100": 1.0})  # NaN without the four conditions


def _rows(krel_offset, k_value, krel_sems=0.0):
    """Normalisation rows whose % work is the metabolic mean + offset + krel_sems s.e.m. (Krel) or a constant (k),
    every normalisation."""
    rows = []
    for c in paper_table():
        for s in SETTINGS:
            v = 100.0 if c["condition"] == "100/100" else (
                c["experimental_mean"] + krel_offset + krel_sems * c["experimental_sem"] if s.startswith("Krel")
                else k_value)
            rows.append({"condition": c["condition"], "setting": s, "torque_model": "constant",
                         "metabolic_mean_percent": c["experimental_mean"], "metabolic_sem_percent": c["experimental_sem"],
                         "per_stride_percent": v, "per_second_percent": v, "per_metre_percent": v})
    return rows


def test_summary_and_conclusions_on_constructed_data():
    """Krel exactly on the data, k flat at 95%: the paper's conclusions all hold except Fig. 5 for k (too far);
    with Krel 15 points off everywhere, the Krel conclusions fail."""
    summary = reanalysis.normalisation_summary(_rows(0.0, 95.0), ("per-stride",))
    by = {(r["figure"], r["setting"]): r for r in summary}
    assert by[("fig3", "Krel=20")]["rms_difference_percent"] == 0.0 and by[("fig3", "Krel=20")]["follows"] == "holds"
    assert by[("fig3", "Krel=25")]["within_1_sem_count"] == 3
    assert by[("fig3", "Krel=20")]["body_weight_share_linear_percent"] == pytest.approx(
        body_weight_share({c["condition"]: c["experimental_mean"] for c in paper_table()}))
    assert by[("fig3", "k=10kN/m")]["largest_difference_condition"] == "100/25"
    assert by[("fig3", "k=10kN/m")]["largest_difference_percent"] == pytest.approx(50.0)
    assert by[("fig3", "k=10kN/m")]["slope"] == pytest.approx(np.polyfit([25, 50, 75, 100], [95, 95, 95, 100], 1)[0])
    conc = {r["conclusion"]: r for r in reanalysis.paper_conclusions(summary)}
    assert conc["fig3_k"]["status"] == "holds" and conc["fig3_krel"]["status"] == "holds"
    assert conc["fig5"]["status"] == "partly" and conc["fig5"]["true_for"] == "Krel=20, Krel=25"
    assert conc["overall"]["status"] == "holds" and conc["overall"]["true_for"] == "Krel=20, Krel=25"
    off = reanalysis.paper_conclusions(reanalysis.normalisation_summary(_rows(15.0, 95.0), ("per-stride",)))
    assert {r["conclusion"]: r["status"] for r in off}["overall"] == "fails"


def test_a_verdict_at_the_limit_is_borderline_and_so_is_the_conclusion_resting_on_it():
    """Krel 2 s.e.m. above the data at every condition: RMS 2.00 against 2, its 95% interval 0.87-3.13 contains
    the limit: the Krel verdicts are borderline, the Krel conclusions and the overall one too (the k verdicts
    fail, as before); the evidence carries the statistic, its interval and the outcome."""
    summary = reanalysis.normalisation_summary(_rows(0.0, 95.0, krel_sems=2.0), ("per-stride",))
    by = {(r["figure"], r["setting"]): r for r in summary}
    r = by[("fig4", "Krel=20")]
    assert r["rms_normalised_difference"] == pytest.approx(2.0) and r["follows"] == "borderline"
    assert r["rms_normalised_low"] == pytest.approx(2 - 1.96 / math.sqrt(3), abs=1e-3)
    assert by[("fig3", "k=10kN/m")]["follows"] == "fails"
    conc = {c["conclusion"]: c for c in reanalysis.paper_conclusions(summary)}
    assert conc["fig4_krel"]["status"] == "borderline" and conc["fig4_krel"]["true_for"] == ""
    assert conc["fig3_k"]["status"] == "holds"
    assert conc["overall"]["status"] == "borderline"
    assert "RMS 2.00 s.e.m. (95%: 0.87-3.13) against 2: borderline" in conc["fig4_krel"]["evidence"]


#: The study at its coarsest: per stride only, Krel alone from one start, two low body weights, 3 samples.
TEST_CONFIG = replace(reanalysis.COARSE, normalisations=("per-stride",), low_body_weights=(5.0,))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("reanalysis")
    reanalysis.run(out, config=TEST_CONFIG, command="pytest")
    return out


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_study_files_and_report_numbers(study):
    names = {p.name for p in study.iterdir()}
    assert {"report.md", "normalisation.csv", "normalisation_summary.csv", "mechanics.csv", "calibration.csv",
            "bands.csv", "normalisation_per-stride.png", "mechanics_timing.png", "bands.png",
            "normalisation_per-stride.pdf", "mechanics_timing.pdf", "bands.pdf"} <= names
    for png in (p for p in study.iterdir() if p.suffix == ".png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
    text = (study / "report.md").read_text()
    assert "mean ± s.e.m., n = 10 runners" in text
    # each table row of the report is the CSV's numbers
    for r in _csv(study / "normalisation_summary.csv"):
        assert (f"| {r['figure']} | {r['setting']} | {r['torque_model']} | {r['normalisation']} | "
                f"{float(r['rms_difference_percent']):.1f} | {float(r['largest_difference_percent']):+.1f} ") in text
    fit = next(r for r in _csv(study / "calibration.csv") if r["fit"] == "Krel")
    assert fit["status"] == "verified" and not fit["failure_type"]
    assert f"Krel = {float(fit['relative_stiffness']):.2f} (95%:" in text
    assert 20.0 < float(fit["relative_stiffness"]) < 40.0
    for c in _csv(study / "conclusions.csv"):
        assert c["statement"] in text
    low = _csv(study / "low_body_weight_summary.csv")
    assert {float(r["lowest_body_weight_percent"]) for r in low} == {5.0}
    mech = {(r["condition"], r["setting"]): r for r in _csv(study / "mechanics.csv")}
    assert float(mech[("100/100", "Krel=20")]["contact_time_percent"]) == 100.0
    d = float(mech[("130/100", "k=10kN/m")]["contact_time_percent"]) - 100.0
    assert f"contact time is {d:+.1f}%" in text


def test_study_bands_are_linearised_sensitivities(study):
    """The band of a condition is |d pred / d Krel| times the standard error (one free parameter)."""
    fit = next(r for r in _csv(study / "calibration.csv") if r["fit"] == "Krel")
    se = float(fit["relative_stiffness_se"])
    k = float(fit["relative_stiffness"])
    for b in _csv(study / "bands.csv"):
        ratio = float(b["spread_sd_percent"]) / float(b["calibration_se_percent"])
        assert ratio == pytest.approx(reanalysis.STIFFNESS_SPREAD * k / se, rel=1e-9)
    assert all(math.isfinite(float(c["linearised_sd_percent"])) for c in _csv(study / "band_check.csv"))


def test_report_says_of_the_band_check_what_its_table_shows(study):
    """The sentence on the bands' curvature is decided by band_check.csv's numbers (not stated whatever they are)."""
    from hipslip_studies.reanalysis.report_calibration import CURVED_STEP_ASYMMETRY

    text = (study / "report.md").read_text()
    checks = _csv(study / "band_check.csv")
    if not checks:
        pytest.skip("no band check in this configuration")

    def lopsided(c):
        m, p, lin = (float(c[k]) for k in ("minus_one_sd_percent", "plus_one_sd_percent", "linear_step_percent"))
        return abs(abs(m) - abs(p)) / abs(lin)

    worst = max(checks, key=lopsided)
    curved = "the response is curved, most at " in text
    assert curved == (lopsided(worst) > CURVED_STEP_ASYMMETRY)
    assert curved != ("the response is close to linear" in text)
    assert f"{float(worst['minus_one_sd_percent']):+.2f} / {float(worst['plus_one_sd_percent']):+.2f} points" in text
