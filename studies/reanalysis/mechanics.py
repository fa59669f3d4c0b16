"""Section 3, mechanics against measured running: contact and aerial time, duty factor, step frequency, peak
vertical force, braking and propulsive impulses and the resultant force's angle of every gait
(:func:`hipslip_casadi.mechanics.gait_mechanics`), read against the qualitative findings of Teunissen et
al. (2007) and Chang et al. (2000) with the thresholds stated here.
"""

from __future__ import annotations

from hipslip_casadi.mechanics import MECHANICS_QUANTITIES, gait_mechanics
from hipslip_studies.teunissen2007 import FIGURES, SETTINGS, paper_table

from .normalisation import body_weight_and_mass, slope
from .tables import table

#: A change of at most this (% of 100/100) counts as "no change" when the model is read against the
#: experiments' "not significantly different"; twice it, as "substantially more".
NO_CHANGE_PERCENT = 5.0
SUBSTANTIALLY = 2.0


#: The mechanics quantities: key -> (label, unit) (:data:`hipslip_casadi.mechanics.MECHANICS_QUANTITIES`).
MECHANICS = MECHANICS_QUANTITIES


def percent_name(key):
    """The column of a quantity's % of 100/100 (an angle's ``_deg`` dropped)."""
    return (key[:-4] if key.endswith("_deg") else key) + "_percent"


MECHANICS_COLUMNS = (["condition", "setting", "body_weight_percent", "body_mass_percent"] + list(MECHANICS)
                     + ["peak_vertical_force_bw", "vertical_impulse"] + [percent_name(k) for k in MECHANICS])
table("mechanics.csv", "Ground-reaction measures of every gait, as running experiments report them.",
      *MECHANICS_COLUMNS)


def mechanics_rows(gaits):
    """Every quantity of :data:`MECHANICS` per condition and setting, absolute and as % of 100/100."""
    values = {key: gait_mechanics(g).to_dict() for key, g in gaits.items()}
    rows = []
    for cond in paper_table():
        name = cond["condition"]
        bw, bm = body_weight_and_mass(name)
        for setting in SETTINGS:
            v, ref = values[(name, setting)], values[("100/100", setting)]
            row = {"condition": name, "setting": setting, "body_weight_percent": bw, "body_mass_percent": bm, **v}
            row.update({percent_name(k): 100.0 * v[k] / ref[k] for k in MECHANICS})
            rows.append(row)
    return rows


FINDING_COLUMNS = ["setting", "finding", "source", "reproduced", "evidence"]
table("mechanics_findings.csv", "Experimental findings on reduced weight and added mass, tested on the model.",
      *FINDING_COLUMNS)


def mechanics_findings(rows):
    """The experiments' qualitative findings, read on the model per setting (thresholds stated)."""
    by = {(r["condition"], r["setting"]): r for r in rows}
    mass_alone = [c for c in FIGURES[2][3] if c != "100/100"]
    weight = [c for c in FIGURES[0][3] if c != "100/100"] + [c for c in FIGURES[1][3] if c != "100/100"]
    out = []

    def change(setting, conds, key):
        c = max(conds, key=lambda c: abs(by[(c, setting)][percent_name(key)] - 100.0))
        return c, by[(c, setting)][percent_name(key)] - 100.0

    for setting in SETTINGS:
        for key, src in (("contact_time", "Teunissen 2007"), ("aerial_time", "Teunissen 2007"),
                         ("duty_factor", "Teunissen 2007"), ("peak_vertical_force", "Teunissen 2007; Chang 2000")):
            c, d = change(setting, mass_alone, key)
            out.append({"setting": setting, "finding": f"{MECHANICS[key][0]} unchanged with added mass alone",
                        "source": src, "reproduced": abs(d) <= NO_CHANGE_PERCENT,
                        "evidence": f"largest change {d:+.1f}% at {c}"})
        lo, hi = by[("100/25", setting)]["peak_vertical_force_percent"], \
            by[("130/130", setting)]["peak_vertical_force_percent"]
        out.append({"setting": setting, "finding": "peak vertical force changes with weight", "source": "Chang 2000",
                    "reproduced": lo < 100.0 - NO_CHANGE_PERCENT and hi > 100.0 + NO_CHANGE_PERCENT,
                    "evidence": f"{lo:.1f}% at 100/25, {hi:.1f}% at 130/130"})
        key = "braking_impulse"  # = the propulsive impulse on a periodic gait (net horizontal impulse 0)
        sw = slope([body_weight_and_mass(c)[0] for c in FIGURES[0][3]],
                   [by[(c, setting)][percent_name(key)] for c in FIGURES[0][3]])
        sm = slope([body_weight_and_mass(c)[1] for c in FIGURES[2][3]],
                   [by[(c, setting)][percent_name(key)] for c in FIGURES[2][3]])
        out.append({"setting": setting, "finding": "horizontal (braking = propulsive) impulses change more with "
                                                   "weight than with mass",
                    "source": "Chang 2000", "reproduced": abs(sw) > SUBSTANTIALLY * abs(sm),
                    "evidence": f"slope {sw:.2f} %/%BW at body mass m0 (Fig. 3 conditions) vs {sm:.2f} %/%BM at "
                                "100% body weight (Fig. 5)"})
        worst = []
        for key in ("braking_force_angle_deg", "propulsive_force_angle_deg"):
            c, d = change(setting, weight + mass_alone, key)
            worst.append((abs(d), d, c, key))
        a, d, c, key = max(worst)
        out.append({"setting": setting, "finding": "resultant force orientation maintained", "source": "Chang 2000",
                    "reproduced": a <= NO_CHANGE_PERCENT,
                    "evidence": f"largest change {d:+.1f}% ({MECHANICS[key][0]}) at {c}"})
    return out
