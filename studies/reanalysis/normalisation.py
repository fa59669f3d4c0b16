"""Section 1, normalisation: the paper's comparison of % positive work with % metabolic cost, per stride (Table 2),
per second and per metre, with constant and optimal hip torque, figure by figure (Figs 3-5); and which of
the paper's conclusions survive each.

Table 2's % work is work per stride; the metabolic cost is a rate. Each normalisation is compared over a
figure's three conditions other than 100/100 (which is 100% by definition) with the measured mean and
s.e.m.; whether a setting *follows* a figure's data is the package's one rule,
:func:`hipslip_casadi.verdicts.follow_verdict` (holds, fails or borderline: the RMS of (model - mean) / s.e.m.
against :data:`~hipslip_casadi.verdicts.FOLLOW_LIMIT`, with the statistic's own 95% interval).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from hipslip_casadi.body_weight import body_weight_share as polynomial_body_weight_share
from hipslip_casadi.calibration import NORMALISATIONS
from hipslip_casadi.schema import Field
from hipslip_casadi.verdicts import (
    BORDERLINE,
    FAILS,
    FOLLOW_LIMIT,
    HOLDS,
    combine_all,
    combine_any,
    follow_verdict,
    round_half_even,
)
from hipslip_studies.teunissen2007 import (
    EXPERIMENTAL_BODY_WEIGHT_SHARE,
    FIGURES,
    REDUCED_WEIGHT_CONDITIONS,
    SETTINGS,
    body_weight_share,
    paper_table,
)

from .tables import table

#: The hip torque of the gaits compared: the paper's constant torque, and the optimal torque profile
#: (``hipslip_studies.teunissen2007_optimal``), in this order in every table.
TORQUE_MODELS = ("constant", "optimal")


def body_weight_and_mass(name):
    """(% body weight, % body mass) of a condition."""
    c = next(c for c in paper_table() if c["condition"] == name)
    return 100.0 * c["mass_factor"] * c["gravity_factor"], 100.0 * c["mass_factor"]


def _work(obj, normalisation):
    """The positive work of a gait or optimum by a normalisation (J, W or J/m)."""
    w = obj.positive_work
    return {"per-stride": w, "per-second": w / obj.stride_time, "per-metre": w / obj.step_length}[normalisation]


NORMALISATION_COLUMNS = ["condition", "setting", "torque_model", "body_weight_percent", "body_mass_percent",
                         "positive_work", "positive_work_per_second", "positive_work_per_metre", "stride_time",
                         "step_length", "per_stride_percent", "per_second_percent", "per_metre_percent",
                         "metabolic_mean_percent", "metabolic_sem_percent"]
table("normalisation.csv", "Positive work under three normalisations against the metabolic data, both torque "
      "models.", *NORMALISATION_COLUMNS)


def percent_key(normalisation):
    """The column of the % of 100/100 by a normalisation (``"per-stride"`` -> ``"per_stride_percent"``)."""
    return normalisation.replace("-", "_") + "_percent"


def normalisation_rows(gaits, optimal=None):
    """% of 100/100 by each normalisation, per condition, setting and torque model."""
    rows = []
    models = {"constant": gaits, **({"optimal": optimal} if optimal else {})}
    for cond in paper_table():
        name = cond["condition"]
        bw, bm = body_weight_and_mass(name)
        for setting in SETTINGS:
            for model, results in models.items():
                o, ref = results[(name, setting)], results[("100/100", setting)]
                row = {"condition": name, "setting": setting, "torque_model": model, "body_weight_percent": bw,
                       "body_mass_percent": bm, "positive_work": o.positive_work,
                       "positive_work_per_second": _work(o, "per-second"),
                       "positive_work_per_metre": _work(o, "per-metre"), "stride_time": o.stride_time,
                       "step_length": o.step_length, "metabolic_mean_percent": cond["experimental_mean"],
                       "metabolic_sem_percent": cond["experimental_sem"]}
                for n in NORMALISATIONS:
                    row[percent_key(n)] = 100.0 * _work(o, n) / _work(ref, n)
                rows.append(row)
    return rows


def quadratic_body_weight_share(values: Mapping[str, float]) -> float:
    """The body-weight share (%) as :func:`teunissen2007.body_weight_share`, but from a least-squares
    quadratic in % body weight through the four reduced-weight conditions instead of a line
    (:func:`hipslip_casadi.body_weight.body_weight_share` of degree 2); NaN without all four."""
    if not all(c in values for c in REDUCED_WEIGHT_CONDITIONS):
        return math.nan
    return polynomial_body_weight_share([body_weight_and_mass(c)[0] for c in REDUCED_WEIGHT_CONDITIONS],
                                        [values[c] for c in REDUCED_WEIGHT_CONDITIONS], degree=2)


SUMMARY_COLUMNS = ["figure", "setting", "torque_model", "normalisation", "rms_difference_percent",
                   "largest_difference_percent", "largest_difference_condition", "within_1_sem_count",
                   "within_2_sem_count", "compared_count", "rms_normalised_difference", "rms_normalised_low",
                   "rms_normalised_high", "slope", "metabolic_slope", "body_weight_share_linear_percent",
                   "body_weight_share_quadratic_percent", "follows"]
table("normalisation_summary.csv", "How closely each normalisation follows the data, per figure, setting and "
      "torque model.", *SUMMARY_COLUMNS)


def slope(x, y):
    """The least-squares slope of y against x."""
    return float(np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)[0])


def normalisation_summary(rows, normalisations=tuple(NORMALISATIONS)):
    """Per figure (3, 4, 5), setting, torque model and normalisation: how the % work meets the metabolic data.

    Compared over the figure's three conditions other than 100/100 (100% by definition): RMS and largest
    difference (percentage points), conditions within 1 and 2 s.e.m., the RMS of the differences in
    s.e.m. with its 95% interval and the verdict (``follows``: holds, fails or borderline, by
    :func:`~hipslip_casadi.verdicts.follow_verdict` against :data:`FOLLOW_LIMIT`), the slope against the figure's x axis (% body weight for Figs 3-4,
    % body mass for Fig 5, all four conditions) beside the metabolic data's, and for Fig 3 the
    body-weight shares (linear: :func:`teunissen2007.body_weight_share`; quadratic).
    """
    by = {(r["condition"], r["setting"], r["torque_model"]): r for r in rows}
    out = []
    models = sorted({r["torque_model"] for r in rows}, key=TORQUE_MODELS.index)
    for fname, _, _, conds, xs in FIGURES:
        compared = [c for c in conds if c != "100/100"]
        for setting in SETTINGS:
            for model in models:
                for n in normalisations:
                    key = percent_key(n)
                    y = {c: by[(c, setting, model)][key] for c in conds}
                    exp = {c: by[(c, setting, model)]["metabolic_mean_percent"] for c in conds}
                    sem = {c: by[(c, setting, model)]["metabolic_sem_percent"] for c in conds}
                    d = {c: y[c] - exp[c] for c in compared}
                    z = np.array([d[c] / sem[c] for c in compared])
                    v = follow_verdict(y, exp, sem, conds)
                    worst = max(compared, key=lambda c: abs(d[c]))
                    fig3 = fname == "fig3"
                    out.append({
                        "figure": fname, "setting": setting, "torque_model": model, "normalisation": n,
                        "rms_difference_percent": v.rms_points,
                        "largest_difference_percent": d[worst], "largest_difference_condition": worst,
                        "within_1_sem_count": int(np.sum(np.abs(z) <= 1.0)),
                        "within_2_sem_count": int(np.sum(np.abs(z) <= 2.0)), "compared_count": len(compared),
                        "rms_normalised_difference": v.statistic, "rms_normalised_low": v.low,
                        "rms_normalised_high": v.high,
                        "slope": slope(xs, [y[c] for c in conds]),
                        "metabolic_slope": slope(xs, [exp[c] for c in conds]),
                        "body_weight_share_linear_percent": body_weight_share(y) if fig3 else math.nan,
                        "body_weight_share_quadratic_percent": quadratic_body_weight_share(y) if fig3 else math.nan,
                        "follows": v.outcome,
                    })
    return out


#: The paper's conclusions, each tested on the summary: (key, statement, figure, settings, whether the
#: paper says they follow the data). A conclusion *holds* when it is true of every setting it names,
#: *partly* when of some (named), and *fails* when of none.
K_SETTINGS = ("k=10kN/m", "k=15kN/m")
KREL_SETTINGS = ("Krel=20", "Krel=25")
CONCLUSIONS = (
    ("fig3_k", "Fig. 3A: with constant k the % work does not follow the reduced-weight data", "fig3", K_SETTINGS,
     False),
    ("fig3_krel", "Fig. 3B: with constant Krel it closely follows them", "fig3", KREL_SETTINGS, True),
    ("fig4_k", "Fig. 4A: with constant k it does not follow the added weight-and-mass data", "fig4", K_SETTINGS,
     False),
    ("fig4_krel", "Fig. 4B: with constant Krel it follows them", "fig4", KREL_SETTINGS, True),
    ("fig5", "Fig. 5: with added mass alone both follow the data", "fig5", K_SETTINGS + KREL_SETTINGS, True),
)
CONCLUSION_COLUMNS = ["normalisation", "torque_model", "conclusion", "statement", "status", "true_for", "evidence"]
table("conclusions.csv", "The paper's conclusions, re-tested under each normalisation and torque model.",
      *CONCLUSION_COLUMNS, fields=(Field("status", "", "str", "The conclusion's verdict, not a computation's status: "
                                         "holds, fails or borderline (hipslip_casadi.verdicts)."),))


def _status(agree):
    """A conclusion's status from its settings' three-valued agreement (True, False, None = borderline)."""
    if all(a is True for a in agree):
        return HOLDS
    if all(a is False for a in agree):
        return FAILS
    return BORDERLINE if not any(a is False for a in agree) else "partly"


def _negate(v):
    return None if v is None else not v


def _evidence(r):
    """A summary row's verdict as the reports state it: statistic, interval, limit, outcome, points."""
    return (f"RMS {r['rms_normalised_difference']:.2f} s.e.m. (95%: {r['rms_normalised_low']:.2f}-"
            f"{r['rms_normalised_high']:.2f}) against {FOLLOW_LIMIT:g}: {r['follows']} "
            f"({r['rms_difference_percent']:.1f} points)")


def paper_conclusions(summary):
    """Each of the paper's conclusions, per normalisation and torque model, with the numbers behind it.

    A setting agrees with a conclusion when the verdict of :func:`~hipslip_casadi.verdicts.follow_verdict`
    (holds / fails) is what the conclusion says; a borderline verdict neither agrees nor disagrees. A
    conclusion *holds* when every setting it names agrees, *fails* when every one disagrees, is
    *borderline* when none disagrees but some are borderline, and holds *partly* otherwise; ``true_for``
    names the settings that agree. The overall conclusion ("constant Krel explains the metabolic data,
    constant k does not") holds when some Krel setting follows the data of all three figures while neither k
    setting follows Fig. 3 or 4, fails when that is excluded, and is borderline otherwise (three-valued logic
    over the verdicts); its ``true_for`` names the Krel settings that follow all three.
    """
    by = {(r["figure"], r["setting"], r["torque_model"], r["normalisation"]): r for r in summary}
    out = []
    combos = sorted({(r["normalisation"], r["torque_model"]) for r in summary},
                    key=lambda p: (list(NORMALISATIONS).index(p[0]), TORQUE_MODELS.index(p[1])))
    lo, hi = EXPERIMENTAL_BODY_WEIGHT_SHARE[0] - EXPERIMENTAL_BODY_WEIGHT_SHARE[1], sum(EXPERIMENTAL_BODY_WEIGHT_SHARE)
    for n, model in combos:
        def follows(fig, s):
            return {HOLDS: True, FAILS: False}.get(by[(fig, s, model, n)]["follows"])

        for key, statement, fig, settings, expect in CONCLUSIONS:
            agree = [follows(fig, s) if expect else _negate(follows(fig, s)) for s in settings]
            out.append({"normalisation": n, "torque_model": model, "conclusion": key, "statement": statement,
                        "status": _status(agree), "true_for": ", ".join(s for s, a in zip(settings, agree) if a),
                        "evidence": "; ".join(f"{s}: {_evidence(by[(fig, s, model, n)])}" for s in settings)})
        shares = {s: by[("fig3", s, model, n)]["body_weight_share_linear_percent"] for s in KREL_SETTINGS}
        agree = [lo <= v <= hi for v in shares.values()]
        out.append({"normalisation": n, "torque_model": model, "conclusion": "share",
                    "statement": f"§4.2: the body-weight share with constant Krel (paper: 66-71%) lies within "
                                 f"Teunissen et al.'s {EXPERIMENTAL_BODY_WEIGHT_SHARE[0]:g} ± "
                                 f"{EXPERIMENTAL_BODY_WEIGHT_SHARE[1]:g}%",
                    "status": _status(agree), "true_for": ", ".join(s for s, a in zip(shares, agree) if a),
                    "evidence": "; ".join(f"{s}: {round_half_even(v)}%" for s, v in shares.items())})
        k_fail = combine_all([_negate(follows(f, s)) for f in ("fig3", "fig4") for s in K_SETTINGS])
        krel = {s: combine_all([follows(f, s) for f in ("fig3", "fig4", "fig5")]) for s in KREL_SETTINGS}
        overall = combine_all([k_fail, combine_any(list(krel.values()))])
        krel_ok = [s for s, v in krel.items() if v]
        maybe = [s for s, v in krel.items() if v is None]
        k_text = {True: "both k settings fail Figs 3-4", False: "a k setting follows Fig. 3 or 4",
                  None: "the k settings' verdicts on Figs 3-4 include a borderline one"}[k_fail]
        out.append({"normalisation": n, "torque_model": model, "conclusion": "overall",
                    "statement": "The conclusion: constant Krel explains the metabolic data (Figs 3-5), "
                                 "constant k does not",
                    "status": {True: HOLDS, False: FAILS, None: BORDERLINE}[overall], "true_for": ", ".join(krel_ok),
                    "evidence": f"Krel settings following Figs 3-5: {', '.join(krel_ok) or 'none'}"
                                + (f" (borderline: {', '.join(maybe)})" if maybe else "") + f"; {k_text}"})
    return out
