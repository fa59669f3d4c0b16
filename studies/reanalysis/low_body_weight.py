"""Section 2, low body weight: the model solved down to 1% body weight, each setting continued from its 100/25 gait;
the share of the work for supporting body weight from the solved curve beside the paper's linear and a
quadratic extrapolation of the four conditions 25-100% body weight.
"""

from __future__ import annotations

from hipslip_casadi.body_weight import solve_body_weight_curve, solved_body_weight_share
from hipslip_studies import teunissen2007
from hipslip_studies.teunissen2007 import REDUCED_WEIGHT_CONDITIONS, SETTINGS, SPEED, body_weight_share

from .config import LOW_BODY_WEIGHTS
from .normalisation import body_weight_and_mass, percent_key, quadratic_body_weight_share
from .tables import table

LOW_COLUMNS = ["setting", "body_weight_percent", "gravity", "stiffness", "positive_work", "per_stride_percent",
               "per_second_percent", "stride_time", "flight_time", "residual"]
table("low_body_weight.csv", "Gaits solved down in body weight (continued from 25 %).", *LOW_COLUMNS)


def low_body_weight_rows(gaits, body_weights=LOW_BODY_WEIGHTS):
    """Each setting continued from its 100/25 gait down in body weight (body mass m0) while gaits exist.

    Returns (rows, ends): the rows of every solved body weight (with the four reduced-weight conditions),
    and ``{setting: (lowest % body weight solved, why the next one failed or "")}``.
    """
    rows, ends = [], {}
    for setting in SETTINGS:
        ref = gaits[("100/100", setting)]
        chain = [(body_weight_and_mass(c)[0], gaits[(c, setting)]) for c in REDUCED_WEIGHT_CONDITIONS]

        def parameters_at(bw, setting=setting):
            return teunissen2007.parameters({"mass_factor": 1.0, "gravity_factor": bw / 100.0}, setting)

        curve = solve_body_weight_curve(parameters_at, body_weights, chain[0][1], speed=SPEED)  # from 100/25
        chain += zip(curve.body_weights, curve.gaits)
        ends[setting] = (min(bw for bw, _ in chain), curve.reason)
        for bw, g in sorted(chain, key=lambda p: p[0]):
            rows.append({"setting": setting, "body_weight_percent": bw, "gravity": g.parameters.gravity,
                         "stiffness": g.parameters.stiffness, "positive_work": g.positive_work,
                         "per_stride_percent": 100.0 * g.positive_work / ref.positive_work,
                         "per_second_percent": 100.0 * g.positive_work_per_second / ref.positive_work_per_second,
                         "stride_time": g.stride_time, "flight_time": g.flight_time, "residual": g.residual})
    return rows, ends


LOW_SUMMARY_COLUMNS = ["setting", "normalisation", "lowest_body_weight_percent", "at_lowest_percent",
                       "body_weight_share_solved_percent", "body_weight_share_solved_extended_percent",
                       "body_weight_share_linear_percent", "body_weight_share_quadratic_percent"]
table("low_body_weight_summary.csv", "The share for supporting body weight: solved against extrapolated.",
      *LOW_SUMMARY_COLUMNS)


def low_body_weight_summary(rows, normalisations=("per-stride", "per-second")):
    """The body-weight share from the solved curve (100 minus its value at the lowest body weight solved,
    and extended to 0% by the line through its two lowest points) beside the linear and quadratic ones."""
    out = []
    for setting in SETTINGS:
        rs = sorted([r for r in rows if r["setting"] == setting], key=lambda r: r["body_weight_percent"])
        for n in normalisations:
            key = percent_key(n)
            four = {c: next(r[key] for r in rs if abs(r["body_weight_percent"] - body_weight_and_mass(c)[0]) < 1e-9)
                    for c in REDUCED_WEIGHT_CONDITIONS}
            solved = solved_body_weight_share([r["body_weight_percent"] for r in rs], [r[key] for r in rs])
            out.append({"setting": setting, "normalisation": n, "lowest_body_weight_percent": solved.lowest_body_weight,
                        "at_lowest_percent": solved.at_lowest, "body_weight_share_solved_percent": solved.share,
                        "body_weight_share_solved_extended_percent": solved.share_extended,
                        "body_weight_share_linear_percent": body_weight_share(four),
                        "body_weight_share_quadratic_percent": quadratic_body_weight_share(four)})
    return out
