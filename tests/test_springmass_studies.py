"""The classic spring-mass studies (issue 23): seyfarth2002, slip-presets and geyer2006, checked against the independent
reference (tests/springmass_reference.py: numpy, no code of the package) and against the committed results."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from hipslip_studies import geyer2006, seyfarth2002, slip_presets

from springmass_reference import (Slip, Walker, apex_map, slip_fixed_point_near, slip_map_slope, walking_step,
                                  walking_symmetric_fixed_point)

RESULTS = Path(__file__).resolve().parents[1] / "results"
#: The reference's window ends at 20 kN/m (tests/test_springmass_reference.py FOLD and FLIP), in degrees.
FOLD_DEG, FLIP_DEG = math.degrees(1.1572492039679596), math.degrees(1.2017220007023859)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def seyfarth(tmp_path_factory):
    """The study at 20 kN/m only, on six apex heights of the map."""
    out = tmp_path_factory.mktemp("seyfarth2002")
    mp = pytest.MonkeyPatch()
    mp.setattr(seyfarth2002, "STIFFNESSES", (20e3,))
    mp.setattr(seyfarth2002, "MAP_HEIGHTS", np.linspace(0.93, 1.5, 6))
    try:
        seyfarth2002.run(out)
    finally:
        mp.undo()
    return out


def test_seyfarth_map_and_fixed_points_are_the_reference(seyfarth):
    """The simulated return map, both fixed points and their slopes at 68 deg, as the independent integration."""
    for r in _rows(seyfarth / "return_map.csv"):
        assert float(r["next_apex_height"]) == pytest.approx(apex_map(Slip(), float(r["apex_height"])), abs=1e-8)
    fixed = {r["fixed_point"]: r for r in _rows(seyfarth / "fixed_points.csv")}
    for name, bracket, h in (("lower", (0.93, 1.0), 2e-5), ("upper", (1.2, 1.5), 1e-4)):
        y = slip_fixed_point_near(Slip(), *bracket)
        assert float(fixed[name]["apex_height"]) == pytest.approx(y, abs=1e-8)
        assert float(fixed[name]["apex_map_slope"]) == pytest.approx(slip_map_slope(Slip(), y, h=h)[0], abs=1e-6)
    assert fixed["lower"]["self_stable"] == "True" and fixed["upper"]["self_stable"] == "False"
    (row,) = _rows(seyfarth / "window.csv")
    assert float(row["fold_angle_deg"]) == pytest.approx(FOLD_DEG, abs=1e-4)
    assert float(row["period_doubling_angle_deg"]) == pytest.approx(FLIP_DEG, abs=1e-4)
    report = (seyfarth / "report.md").read_text()
    assert "**Verdict: agrees.**" in report and "66.3055° to 68.8536°" in report


def test_the_committed_seyfarth_results_are_the_study_s(seyfarth):
    """The committed tables hold what the study computes now (its 20 kN/m window, its fixed points)."""
    committed = {float(r["stiffness"]): r for r in _rows(RESULTS / "seyfarth2002" / "window.csv")}
    (now,) = _rows(seyfarth / "window.csv")
    for key in ("fold_angle_deg", "period_doubling_angle_deg"):
        assert float(committed[20e3][key]) == pytest.approx(float(now[key]), abs=1e-7)
    assert len(committed) == len(seyfarth2002.STIFFNESSES)
    widths = [float(committed[k]["window_width_deg"]) for k in sorted(committed)]
    assert all(w > 0 for w in widths)
    for old, new in zip(_rows(RESULTS / "seyfarth2002" / "fixed_points.csv"), _rows(seyfarth / "fixed_points.csv")):
        assert float(old["apex_map_slope"]) == pytest.approx(float(new["apex_map_slope"]), abs=1e-9)


def test_slip_presets_agree_with_the_published_and_the_committed(tmp_path):
    """Each HybridDynamics preset within the study's tolerances of the published one (the published peak force
    a sampled maximum: never above the located one); the committed table is this run's."""
    slip_presets.run(tmp_path / "presets")
    rows = _rows(tmp_path / "presets" / "presets.csv")
    assert len(rows) == 3 and all(r["agrees"] == "True" for r in rows)
    assert all(0 <= float(r["difference_peak_vertical_force_bw"]) < 2e-6 for r in rows)
    for old, new in zip(_rows(RESULTS / "slip-presets" / "presets.csv"), rows):
        for q in slip_presets.QUANTITIES:
            assert float(old[q]) == pytest.approx(float(new[q]), abs=slip_presets.TOLERANCES[q] / 100)


@pytest.fixture(scope="module")
def geyer(tmp_path_factory):
    """The walking study on a 3 x 3 corner of its grid around Geyer et al.'s point."""
    out = tmp_path_factory.mktemp("geyer2006")
    mp = pytest.MonkeyPatch()
    mp.setattr(geyer2006, "STIFFNESSES", (13e3, 14e3, 15e3))
    mp.setattr(geyer2006, "ANGLES_DEG", (68.0, 69.0, 70.0))
    try:
        geyer2006.run(out)
    finally:
        mp.undo()
    return out


def test_geyer_fixed_point_is_the_reference_and_the_committed(geyer):
    """The study's symmetric gait as the independent walking reference (from the single-support apex), its verdict,
    and the committed table's cells within 1e-9 of this run's."""
    y = walking_symmetric_fixed_point(Walker(), 0.9695, 0.972)
    step = walking_step(Walker(), 0.0, y)
    (row,) = _rows(geyer / "fixed_point.csv")
    assert float(row["apex_height"]) == pytest.approx(y, abs=1e-7)
    assert float(row["average_speed"]) == pytest.approx(step.mean_speed, abs=1e-7)
    assert float(row["step_time"]) == pytest.approx(step.step_time, abs=1e-7)
    assert float(row["double_support_time"]) == pytest.approx(step.double_support_time, abs=1e-7)
    assert float(row["foot_spacing"]) == pytest.approx(step.next_foot, abs=1e-7)
    assert row["stable"] == "True"
    assert "**Verdict: agrees.**" in (geyer / "report.md").read_text()
    (old,) = _rows(RESULTS / "geyer2006" / "fixed_point.csv")
    for key in geyer2006.FIXED_COLUMNS[:-1]:
        assert float(old[key]) == pytest.approx(float(row[key]), abs=1e-9), key
    # the region around the point: every gait symmetric and verified, its stability as the committed region's
    committed = {(float(r["stiffness"]), float(r["landing_angle_deg"])): r
                 for r in _rows(RESULTS / "geyer2006" / "region.csv")}
    rows = _rows(geyer / "region.csv")
    assert len(rows) == 9 and all(r["status"] == "verified" and r["symmetry"] == "symmetric" for r in rows)
    for r in rows:
        c = committed[(float(r["stiffness"]), float(r["landing_angle_deg"]))]
        assert c["stability"] == r["stability"]
        assert float(c["eigenvalue_modulus"]) == pytest.approx(float(r["eigenvalue_modulus"]), abs=1e-7)
