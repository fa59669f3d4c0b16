"""The verdict rule (hipslip_casadi.verdicts): follows / fails / borderline with the statistic's interval, the
rounding of reported values, and the published reports' verdicts against each other. (The profile-likelihood
edges by root-finding are tested in test_calibration.py, on its fit.)"""

import math
from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest

from hipslip_casadi.datasets import REDUCED_WEIGHT_CONDITIONS, paper_table
from hipslip_casadi.verdicts import (
    BORDERLINE,
    FAILS,
    FOLLOW_LIMIT,
    HOLDS,
    Z95,
    combine_all,
    combine_any,
    follow_verdict,
    round_half_even,
)

CONDS = ("100/100", "110/100", "120/100", "130/100")
MEAN = {"100/100": 100.0, "110/100": 103.0, "120/100": 101.0, "130/100": 104.0}
SEM = {"100/100": 1.0, "110/100": 2.0, "120/100": 1.0, "130/100": 4.0}


def _model(z):
    """A model curve whose standardised differences over the three informative conditions are z."""
    return {"100/100": 100.0, **{c: MEAN[c] + v * SEM[c] for c, v in zip(CONDS[1:], z)}}


def test_statistic_is_over_the_informative_conditions_and_its_interval_is_the_propagated_sem():
    """RMS of z over the three conditions other than the reference; 95% interval R ± 1.96 / sqrt(3)
    (the first-order propagation of one s.e.m. per mean), whatever the differences."""
    v = follow_verdict(_model([1.0, -2.0, 2.0]), MEAN, SEM, CONDS)
    assert v.conditions == CONDS[1:]
    assert v.statistic == pytest.approx(math.sqrt(3.0))
    assert (v.low, v.high) == pytest.approx((math.sqrt(3) - Z95 / math.sqrt(3), math.sqrt(3) + Z95 / math.sqrt(3)))
    assert v.rms_points == pytest.approx(math.sqrt((4.0 + 4.0 + 64.0) / 3))
    # the propagated s.d. is what the statistic scatters by when the means scatter by their s.e.m.
    rng = np.random.default_rng(1)
    z0 = np.array([3.0, -4.0, 5.0])
    r = np.sqrt(np.mean((z0 + rng.standard_normal((20000, 3))) ** 2, axis=1))
    assert np.std(r) == pytest.approx(1 / math.sqrt(3), rel=0.05)
    # keeping the reference adds a zero and shrinks the statistic (the optimal study's old 10-condition RMS)
    w = follow_verdict(_model([1.0, -2.0, 2.0]), MEAN, SEM, CONDS, reference=None)
    assert w.statistic == pytest.approx(math.sqrt(9 / 4)) and len(w.conditions) == 4


@pytest.mark.parametrize("z, outcome", [
    ([0.1, -0.2, 0.3], HOLDS),            # interval entirely below 2
    ([2.0, -2.0, 2.0], BORDERLINE),       # exactly at the limit
    ([1.998, -1.998, 1.998], BORDERLINE),  # the 1.998 of "Fig. 4B holds with optimal torque"
    ([4.0, 4.0, -4.0], FAILS),            # interval entirely above 2
])
def test_three_outcomes(z, outcome):
    v = follow_verdict(_model(z), MEAN, SEM, CONDS)
    assert v.outcome == outcome
    assert v.follows is {HOLDS: True, FAILS: False, BORDERLINE: None}[outcome]
    assert (v.high <= FOLLOW_LIMIT) == (outcome == HOLDS) and (v.low > FOLLOW_LIMIT) == (outcome == FAILS)
    assert f"{v.statistic:.2f}" in v.text() and outcome in v.text()


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="no informative condition"):
        follow_verdict(_model([0, 0, 0]), MEAN, SEM, ["100/100"])
    with pytest.raises(ValueError, match="sem must be"):
        follow_verdict(_model([0, 0, 0]), MEAN, {**SEM, "110/100": 0.0}, CONDS)
    with pytest.raises(ValueError, match="limit must be"):
        follow_verdict(_model([0, 0, 0]), MEAN, SEM, CONDS, limit=-1.0)


def test_three_valued_combination():
    assert combine_all([True, True]) is True and combine_all([True, None]) is None
    assert combine_all([None, False]) is False
    assert combine_any([False, None]) is None and combine_any([False, True]) is True
    assert combine_any([False, False]) is False


def test_rounding_of_a_tie_is_half_even_and_from_the_stored_number():
    """20.85 is a tie at one decimal: half-even gives 20.8 (the float nearest 20.85 is below it, 20.850000000000023
    is above: rounding the stored number, not the binary expansion nor an accident of summation order)."""
    assert round_half_even(20.85) == "20.8"
    assert round_half_even(20.75) == "20.8"
    assert round_half_even(0.125, 2) == "0.12"
    assert round_half_even(20.850000000000023) == "20.9"
    assert round_half_even(Fraction(2085, 100)) == "20.8"
    assert round_half_even(Fraction(1, 3), 3) == "0.333"
    assert round_half_even(Decimal("2.5"), 0) == "2"
    assert round_half_even(-0.04) == "0.0"
    assert round_half_even(math.nan) == "nan"
    with pytest.raises(ValueError, match="digits"):
        round_half_even(1.0, -1)


def test_the_k15_share_of_table_2_is_computed_exactly():
    """The paper's Table 2 share at k = 15 kN/m is 20.85% exactly (a tie at the printed digit): the study
    computes it exactly from the table's decimals, so it prints 20.8 in every run."""
    from hipslip_studies.teunissen2007 import body_weight_share

    rows = {c["condition"]: c for c in paper_table()}
    share = body_weight_share({c: rows[c]["paper_work_k15"] for c in REDUCED_WEIGHT_CONDITIONS})
    assert repr(share) == "20.85"
    assert round_half_even(share) == "20.8"


def test_the_published_reports_state_the_same_verdicts():
    """results/reanalysis (per stride) and results/teunissen2007-optimal state each of the paper's conclusions,
    for both torque models, with the same status and the same evidence (statistic, interval, outcome): both are
    drawn by the same rule from the same optima, and neither report contradicts the other."""
    import csv
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "results"
    conclusions, optimal = root / "reanalysis" / "conclusions.csv", root / "teunissen2007-optimal" / "report.md"
    if not (conclusions.exists() and optimal.exists()):
        pytest.skip("the published results are not in this checkout")
    text = optimal.read_text()
    with open(conclusions, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["normalisation"] == "per-stride" and r["conclusion"] != "share"]
    assert {r["torque_model"] for r in rows} == {"constant", "optimal"}
    for r in rows:
        assert f"- {r['torque_model']} torque, {r['statement']}: **{r['status']}**" in text, r["conclusion"]
        assert r["evidence"] in text, r["conclusion"]
    reanalysis = (root / "reanalysis" / "report.md").read_text()
    for r in rows:
        assert r["statement"] in reanalysis and r["evidence"] in reanalysis


def test_stance_force_minima_above_the_solver_noise():
    """The nominal optimum on 12 intervals: the re-simulation's jump rule reports a minimum of F_y at a node where
    the torque steps by IPOPT's noise (tens of N, on a falling force); re-simulated interval by interval, that
    step rises by less than 1e-5 N, four decades under the noise bound, and is not counted, while the dip in
    mid-stance (a rise of tens of N to either side) is."""
    from hipslip_casadi import solve_gait
    from hipslip_casadi.optimal_control import solve_optimal_gait
    from hipslip_studies import teunissen2007_optimal as opt_study
    from hipslip_studies.teunissen2007 import cases

    case = next(c for c in cases() if c.key == ("100/100", "k=10kN/m"))
    gait = solve_gait(case.params, speed=case.speed)
    o = solve_optimal_gait(opt_study._problem(case.params, intervals=12), warm_start=gait)
    noise = opt_study.force_noise(o)
    assert 0.01 < noise < 0.1  # sqrt(1e-9) x 1000 N m / 0.5 m
    every = opt_study.stance_force_minima(o, 0.0)
    counted = opt_study.stance_force_minima(o, noise)
    assert counted and all(p > 10.0 for _, p in counted)
    assert max(p for _, p in every if p <= noise) < 1e-5
    assert o.min_vertical_force not in [f for f, _ in counted]  # the jump rule's minimum is a noise step
    assert any(abs(f - o.min_vertical_force) < 1e-6 for f, _ in every)
