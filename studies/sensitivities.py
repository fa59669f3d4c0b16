"""Exact parameter sensitivities of the Teunissen gaits: what the elasticities say about the paper's mechanism.

For each of the 40 Teunissen cases (10 mass/gravity conditions x 4 stiffness
settings, 3 m/s, c = 20,000 Ns/m^2 bilinear) the derivatives of positive work,
torque, stride time and the Floquet multipliers with respect to every
parameter, from :func:`hipslip_casadi.sensitivities.gait_sensitivities`
(implicit function theorem through the CasADi solve; exact CVODES
sensitivities). The nominal gait (Table 1, k = 10 kN/m) is the case
100/100, k = 10 kN/m.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from hipslip_casadi.presentation import figure_files, KREL, MIN_FONT_SIZE, PRINT_WIDTH, series_kwargs, setting_label, styled
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.sensitivities import DIRECTIONS, OUTPUT_NAMES, OUTPUT_UNITS, PARAMETER_NAMES, gait_sensitivities
from hipslip_casadi.study import provenance, provenance_markdown, solve_cases
from hipslip_studies import teunissen2007

NOMINAL = ("100/100", "k=10kN/m")
#: Outputs written to the tidy CSV (the report's nominal table has all of them).
CSV_OUTPUTS = ("positive_work", "positive_work_per_metre", "torque", "stride_time", "max_multiplier",
               "regulated_max_multiplier")
COLUMNS = ["condition", "setting", "nominal", "output", "output_unit", "output_value", "parameter", "parameter_unit",
           "parameter_value", "derivative", "elasticity", "defined"]
define(
    Field("nominal", "", "bool", "The row is the nominal case (100/100, k=10kN/m)."),
    Field("output", "", "str", "The output differentiated."),
    Field("output_unit", "", "str", "Its unit."),
    Field("output_value", "", "float", "Its value, in output_unit."),
    Field("parameter_unit", "", "str", "Unit of the parameter."),
    Field("derivative", "", "float", "d output / d parameter (output_unit per parameter_unit)."),
    Field("elasticity", "1", "float?", "d ln output / d ln parameter (null where not defined)."),
    Field("defined", "", "bool", "The elasticity is defined (output and parameter non-zero)."),
    Field("manipulation", "", "str", "The paper's manipulation (reduced body weight, added mass, ...)."),
    Field("direction", "", "str", "The parameter direction of the manipulation."),
    Field("elasticity_at_100", "1", "float", "Elasticity at the 100/100 condition."),
    Field("linear_fit_elasticity_at_100", "1", "float", "Elasticity of a linear fit through the conditions."),
    Field("elasticity_far_end", "1", "float", "Elasticity at the far end of the manipulation."),
    Field("far_condition", "", "str", "The far-end condition."),
    Field("experimental_elasticity_at_100", "1", "float?", "The same from the experimental metabolic data."),
    Field("integrated_log_change", "1", "float", "ln change of positive work integrated from the elasticities."),
    Field("actual_log_change", "1", "float", "ln change of positive work from the solved gaits."),
    Field("percent_work_far_end", "%", "float", "% positive work at the far end."),
    Field("percent_work_far_end_from_elasticities", "%", "float", "The same from the integrated elasticities."),
)
study_table("sensitivities", "sensitivities.csv", "Derivatives and elasticities, one row per output and parameter.",
            *COLUMNS)
LABELS = {
    "mass": "m", "gravity": "g", "stiffness": "k", "damping": "c", "leg_length": "l0", "landing_angle": "beta",
    "speed": "v", "gravity_at_constant_Krel": "g (Krel fixed)", "mass_at_constant_Krel": "m (Krel fixed)",
    "mass_at_constant_weight": "m (m g fixed)",
}
#: The paper's three manipulations: (title, conditions in order of the factor, factor column,
#: direction at constant k, direction at constant Krel).
MANIPULATIONS = [
    ("reduced body weight", list(teunissen2007.REDUCED_WEIGHT_CONDITIONS), "gravity_factor", "gravity",
     "gravity_at_constant_Krel"),
    ("added body weight and mass", ["100/100", "110/110", "120/120", "130/130"], "mass_factor", "mass",
     "mass_at_constant_Krel"),
    ("added mass alone", ["100/100", "110/100", "120/100", "130/100"], "mass_factor", "mass_at_constant_weight",
     "mass_at_constant_weight"),
]
#: Dimensions (M, L, T) of the parameters and outputs: every elasticity row must satisfy
#: sum_j dim_j e_j = dim_y (Euler's theorem for the model's scaling symmetries).
PARAMETER_DIMENSIONS = {
    "mass": (1, 0, 0), "gravity": (0, 1, -2), "stiffness": (1, 0, -2), "damping": (1, -1, -1),
    "leg_length": (0, 1, 0), "landing_angle": (0, 0, 0), "speed": (0, 1, -1),
}
OUTPUT_DIMENSIONS = {
    "torque": (1, 2, -2), "touchdown_vx": (0, 1, -1), "touchdown_vy": (0, 1, -1), "stance_time": (0, 0, 1),
    "flight_time": (0, 0, 1), "stride_time": (0, 0, 1), "step_length": (0, 1, 0), "positive_work": (1, 2, -2),
    "positive_work_per_second": (1, 2, -3), "positive_work_per_metre": (1, 1, -2), "max_multiplier": (0, 0, 0),
    "regulated_max_multiplier": (0, 0, 0),
}


def compute(cases=None, *, options=None, progress=None):
    """Solve the cases (default the 40 Teunissen cases) and differentiate every gait.

    Returns
    -------
    dict
        ``{case key: Sensitivities}`` in case order.
    """
    gaits = solve_cases(teunissen2007.cases() if cases is None else cases, options=options, progress=progress)
    return {key: gait_sensitivities(g) for key, g in gaits.items()}


def tidy_rows(sens, outputs=CSV_OUTPUTS):
    """One row per case x output x parameter (the seven parameters and the three DIRECTIONS)."""
    rows = []
    for (cond, setting), s in sens.items():
        for r in s.rows():
            if r["output"] in outputs:
                rows.append({"condition": cond, "setting": setting, "nominal": (cond, setting) == NOMINAL, **r})
    return rows


def dimension_check(s):
    """Largest violation of the dimensional identities sum_j dim_j e_j = dim_y over defined outputs."""
    worst = 0.0
    for i, y in enumerate(s.output_names):
        e = s.elasticities[i]
        if not np.all(np.isfinite(e)):
            continue
        for b in range(3):
            lhs = sum(PARAMETER_DIMENSIONS[q][b] * e[j] for j, q in enumerate(s.parameter_names))
            worst = max(worst, abs(lhs - OUTPUT_DIMENSIONS[y][b]))
    return worst


def _fit_elasticity(x, y):
    """Elasticity at x = 1 of the least-squares line y = a + b x through (x, y): b / (a + b).

    Not the body-weight share of the paper's section 4.2
    (:func:`hipslip_studies.teunissen2007.body_weight_share`, 1 - a / y(1)): this
    divides the same intercept by the line's value a + b at x = 1 instead of y(1).
    """
    slope, intercept = np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)
    return float(slope / (slope + intercept))


def _direction_for(setting, manipulation):
    _, _, _, at_k, at_krel = manipulation
    return at_k if teunissen2007.SETTINGS[setting][0] == "stiffness" else at_krel


def mechanism_rows(sens):
    """Per setting and manipulation: the local elasticity of W at 100/100, and how well the
    elasticities integrated along the conditions (trapezoid in the log of the factor)
    reproduce the finite change of W from 100/100 to the far end."""
    table = teunissen2007.paper_table()
    by = {r["condition"]: r for r in table}
    out = []
    for man in MANIPULATIONS:
        title, conds, factor = man[0], man[1], man[2]
        x = [by[c][factor] for c in conds]
        exp = _fit_elasticity(x, [by[c]["experimental_mean"] for c in conds])
        for setting in teunissen2007.SETTINGS:
            if not all((c, setting) in sens for c in conds):
                continue
            d = _direction_for(setting, man)
            e = [sens[(c, setting)].elasticity("positive_work", d) for c in conds]
            lnf = [math.log(by[c][factor]) for c in conds]
            W = [sens[(c, setting)].value("positive_work") for c in conds]
            integrated = sum(0.5 * (e[i] + e[i + 1]) * (lnf[i + 1] - lnf[i]) for i in range(len(conds) - 1))
            far = 0 if conds[-1] == "100/100" else -1
            near = -1 if far == 0 else 0
            actual = math.log(W[-1] / W[0])
            out.append({
                "manipulation": title, "setting": setting, "direction": d,
                "elasticity_at_100": e[conds.index("100/100")],
                "linear_fit_elasticity_at_100": _fit_elasticity(x, W),
                "elasticity_far_end": e[far], "far_condition": conds[far],
                "experimental_elasticity_at_100": exp,
                "integrated_log_change": integrated, "actual_log_change": actual,
                "percent_work_far_end": 100.0 * W[far] / W[near],
                "percent_work_far_end_from_elasticities": 100.0 * math.exp(integrated if far == -1 else -integrated),
            })
    return out


def _relation(values, reference, close=0.15):
    """'close to', 'below' or 'above' for a range of values against a reference."""
    lo, hi = min(values), max(values)
    if abs(lo - reference) <= close * abs(reference) and abs(hi - reference) <= close * abs(reference):
        return "within 15% of"
    if hi < reference:
        return "below"
    if lo > reference:
        return "above"
    return "spanning"


def _span(values, digits=2):
    """'lo-hi' of the values, or one number when both round alike."""
    lo, hi = f"{min(values):.{digits}f}", f"{max(values):.{digits}f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _fmt(v, digits=3):
    return "n/a" if not math.isfinite(v) else f"{v:+.{digits}f}"


def nominal_table(s):
    """Markdown table of the nominal elasticities: outputs x (parameters, directions)."""
    cols = list(PARAMETER_NAMES) + list(DIRECTIONS)
    lines = ["| output (value) | " + " | ".join(LABELS[c] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    for i, y in enumerate(OUTPUT_NAMES):
        val = s.output_values[i]
        cells = [f"{y} ({val:.4g} {OUTPUT_UNITS[y]})".replace(" 1)", ")")]
        cells += [_fmt(s.elasticity(y, c)) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: The figure's labels of :data:`LABELS` (mathtext symbols).
FIGURE_LABELS = {
    "mass": "$m$", "gravity": "$g$", "stiffness": "$k$", "damping": "$c$", "leg_length": "$l_0$",
    "landing_angle": r"$\beta$", "speed": "$v$", "gravity_at_constant_Krel": f"$g$ ({KREL} fixed)",
    "mass_at_constant_Krel": f"$m$ ({KREL} fixed)", "mass_at_constant_weight": "$m$ ($m g$ fixed)",
}


@styled
def figure(sens, mech):
    """(A) nominal elasticities of W; (B) elasticity of W w.r.t. body weight along the reduced-weight conditions."""
    s = sens[NOMINAL]
    cols = list(PARAMETER_NAMES) + list(DIRECTIONS)
    e = [s.elasticity("positive_work", c) for c in cols]
    fig = Figure(figsize=(PRINT_WIDTH, 3.6), layout="constrained")
    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.25, 1]})
    colors = ["0.45"] * len(PARAMETER_NAMES) + ["0.78"] * len(DIRECTIONS)
    rows = np.arange(len(cols))[::-1]  # the first parameter on top
    # horizontal bars on a symmetric-log axis (linear within +/- 1): beta's large elasticity does not
    # flatten the others, and every bar carries its value
    ax.barh(rows, e, color=colors, edgecolor="0.2", linewidth=0.5, height=0.7)
    ax.set_xscale("symlog", linthresh=1.0, linscale=1.0)
    ax.set_yticks(rows, [FIGURE_LABELS[c] for c in cols])
    ax.axvline(0, color="k", lw=0.8)
    span = max(abs(v) for v in e)
    for y, v in zip(rows, e):
        inside = abs(v) >= 2.0  # a long bar carries its value inside its end, a short one beside it
        ax.text(v, y, f" {v:.2f} ", ha="left" if (v >= 0) != inside else "right", va="center",
                fontsize=MIN_FONT_SIZE, color="white" if inside else "k")
    limit = 2.5 * max(span, 1.0)  # room for the value beside a bar near the longest
    ax.set_xlim(-limit, limit)
    ticks = [t for t in (-10, -1, 0, 1, 10) if abs(t) < limit]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xlabel(r"elasticity $\partial \ln W / \partial \ln p$ (dimensionless; log beyond ±1)")
    ax.set_ylabel("parameter p (dark) or direction (light)")
    ax.set_title("(A) nominal gait: elasticities of positive work W")
    ax.grid(True, axis="x")
    man = MANIPULATIONS[0]
    by = {r["condition"]: r for r in teunissen2007.paper_table()}
    for setting in teunissen2007.SETTINGS:
        if not all((c, setting) in sens for c in man[1]):
            continue
        d = _direction_for(setting, man)
        x = [100 * by[c]["gravity_factor"] for c in man[1]]
        y = [sens[(c, setting)].elasticity("positive_work", d) for c in man[1]]
        bx.plot(x, y, label=f"{setting_label(setting)} (along {FIGURE_LABELS[d]})", **series_kwargs(setting))
    exp = [r for r in mech if r["manipulation"] == man[0]]
    if exp:
        bx.axhline(exp[0]["experimental_elasticity_at_100"], color="k", ls=":",
                   label="metabolic cost (Teunissen et al. 2007):\nlinear fit, elasticity at 100 %")
    bx.set_xlabel("body weight (% of normal; body mass 100 %)")
    bx.set_ylabel(r"$\partial \ln W / \partial \ln$(body weight) (dimensionless)")
    bx.set_title("(B) reduced body weight: elasticity of W")
    bx.grid(True)
    fig.legend(*bx.get_legend_handles_labels(), loc="outside lower center", ncol=3)
    return fig


def report(sens, mech, prov):
    """The Markdown report."""
    s = sens[NOMINAL]
    n = len(sens)
    worst_dim = max(dimension_check(x) for x in sens.values())
    worst_res = max(x.residual for x in sens.values())
    worst_cond = max(x.jacobian_condition for x in sens.values())
    undefined = [k for k, x in sens.items() if not (x.multipliers_simple and x.regulated_multipliers_simple)]
    eW = {c: s.elasticity("positive_work", c) for c in list(PARAMETER_NAMES) + list(DIRECTIONS)}
    ranked = sorted(PARAMETER_NAMES, key=lambda c: -abs(eW[c]))
    emu = {c: s.elasticity("max_multiplier", c) for c in PARAMETER_NAMES}
    lines = [
        "# Exact parameter sensitivities of the Teunissen gaits",
        "",
        f"{n} gaits (the Teunissen conditions x stiffness settings at 3 m/s, c = 20,000 Ns/m^2 bilinear), each "
        "differentiated with respect to mass m, gravity g, stiffness k, damping c, leg length l0, landing angle "
        "beta and target speed v by the implicit function theorem through the CasADi solve: dw/dp = "
        "-(dR/dw)^-1 dR/dp with R the four gait equations and w = (torque, touchdown vx, vy, stance time); "
        "outputs by dy/dp = dy/dp|_w + dy/dw dw/dp; multipliers by dmu/dp = u^H (dM/dp) v / (u^H v) with "
        "dM/dp from second-order CVODES sensitivities. Elasticities are d ln y / d ln p = (p / y) dy/dp "
        "(for beta in rad). Directions: g (Krel fixed) moves k = m g Krel / l0 with g (eq 6), so its "
        "elasticity is e_g + e_k; m (Krel fixed) is e_m + e_k; m (m g fixed) is e_m - e_g (the paper's "
        "'added mass alone').",
        "",
        "## Verification",
        "",
        "- The tests (`tests/test_sensitivities.py`) compare torque, positive work, stride time, stance "
        "time, touchdown velocity, work per metre and both multipliers (open loop and regulated) against "
        "central finite differences of re-solved gaits (relative steps 1e-4, CVODES at 1e-13) for every "
        "parameter, for the nominal gait and Krel = 25 at 100/25, and assert agreement within 1e-5 relative "
        "(relative to max(|fd|, 0.01 |y/p|): below an elasticity of 0.01 the difference quotient's noise "
        "dominates).",
        f"- Dimensional identities (scaling symmetries of the model, e.g. e_m + e_k + e_c = 1 for torque and "
        f"work, 0 for times and multipliers): largest violation over all {n} gaits and "
        f"{len(OUTPUT_NAMES)} outputs {worst_dim:.1e}.",
        f"- Gait equations at the sensitivity integrator settings: largest residual {worst_res:.1e}; scaled "
        f"condition number of dR/dw at most {worst_cond:.3g} (no gait is near a fold).",
        "- Multipliers simple (derivatives defined) in every case." if not undefined else
        f"- Repeated multipliers (derivatives undefined, NaN in the CSV) in: {undefined}.",
        "",
        "## Nominal gait (100/100, k = 10 kN/m): elasticities d ln y / d ln p",
        "",
        nominal_table(s),
        "## What the elasticities say about the paper's mechanism",
        "",
        "Positive work per stride at the nominal gait is most sensitive to "
        + ", ".join(f"{LABELS[c]} ({eW[c]:+.2f})" for c in ranked[:3])
        + f". Its elasticity to gravity at constant k is {eW['gravity']:+.3f}; with the leg stiffness "
        f"following body weight (constant Krel, eq 6) it is {eW['gravity_at_constant_Krel']:+.3f}, of which "
        f"{eW['stiffness']:+.3f} comes through k. "
        + ("So the model's work rises with body weight mainly through the stiffness that follows it, more "
           "than through gravity itself: the mechanism of the paper's section 4.1 (stiffness regulation) "
           "in one number."
           if abs(eW["stiffness"]) > abs(eW["gravity"]) else
           "So at this gait gravity itself matters more than the stiffness that follows it."),
        "",
        "The table gives, for the paper's three manipulations, the local elasticity of W at 100/100 and at the "
        "far condition; the elasticity at 100/100 of a straight line a + b x fitted to W over the four conditions, "
        "b / (a + b) (x the factor); and the same linear-fit elasticity for Teunissen's % metabolic cost (four "
        "mean values: no local elasticity). The last two columns check the local values against the finite "
        "changes of the study: integrating the elasticities over the four conditions (trapezoid in the log of "
        "the factor, 3 intervals) predicts the % work at the far condition.",
        "",
        "| manipulation | setting | direction | e_W at 100/100 | e_W at far end | e of linear fit of W | "
        "e of linear fit of metabolic cost | % W at far end (solved) | % W from integrated e |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in mech:
        lines.append(
            f"| {r['manipulation']} | {r['setting']} | {LABELS[r['direction']]} | {r['elasticity_at_100']:+.3f} | "
            f"{r['elasticity_far_end']:+.3f} ({r['far_condition']}) | {r['linear_fit_elasticity_at_100']:+.3f} | "
            f"{r['experimental_elasticity_at_100']:+.3f} | "
            f"{r['percent_work_far_end']:.2f} | {r['percent_work_far_end_from_elasticities']:.2f} |"
        )
    worst_int = max((abs(r["percent_work_far_end"] - r["percent_work_far_end_from_elasticities"]) for r in mech),
                    default=math.nan)
    lines += ["", f"Integrated elasticities and solved gaits agree within {worst_int:.2f} percentage points "
              "(the trapezoid's error where the elasticity changes fastest).", ""]
    for title in [m[0] for m in MANIPULATIONS]:
        rows = [r for r in mech if r["manipulation"] == title]
        if not rows:
            continue
        exp = rows[0]["experimental_elasticity_at_100"]
        parts = []
        for label, sel in (("constant k", lambda r: r["setting"].startswith("k=")),
                           ("constant Krel", lambda r: r["setting"].startswith("Krel="))):
            e = [r["elasticity_at_100"] for r in rows if sel(r)]
            f = [r["linear_fit_elasticity_at_100"] for r in rows if sel(r)]
            if e:
                parts.append(f"at {label} the linear-fit elasticity of W is {_span(f)}, {_relation(f, exp)} the "
                             f"metabolic cost's (also a linear fit) {exp:.2f} (local e_W(100/100) {_span(e)})")
        lines.append(f"- {title.capitalize()}: " + "; ".join(parts) + ".")
    reduced = MANIPULATIONS[0]
    krel = [r for r in mech if r["manipulation"] == reduced[0] and r["setting"].startswith("Krel=")]
    if krel:
        share = [teunissen2007.body_weight_share({c: sens[(c, r["setting"])].value("positive_work")
                                                  for c in reduced[1]}) for r in krel]
        fit = [r["linear_fit_elasticity_at_100"] for r in krel]
        local = [r["elasticity_at_100"] for r in krel]
        lines += ["", f"Reduced body weight at constant Krel: the body-weight share of the paper's section 4.2 "
                  f"(`hipslip_studies.teunissen2007.body_weight_share`: 100 (1 - a / W(100/100)), as in the "
                  f"Teunissen report) is {_span(share, 1)}% of W (the paper: about 66-71%); the "
                  f"linear-fit elasticity b / (a + b) is {_span(fit, 3)}, a different number because "
                  "it divides the intercept by the line's value at 100/100 instead of the solved W; the local "
                  f"elasticity at 100/100 is {_span(local, 3)}"
                  + (", higher because W is not linear in body weight (its elasticity falls towards 25% body "
                     "weight, figure panel B)." if min(local) > max(fit) else ".")]
    lines += [
        "",
        f"Stability: the elasticity of the open-loop max |multiplier| at the nominal gait is "
        f"{emu['damping']:+.3f} to damping ({'more' if emu['damping'] < 0 else 'less'} damping, more stable), "
        f"{emu['stiffness']:+.3f} to stiffness, "
        f"{emu['landing_angle']:+.2f} to the landing angle and {emu['speed']:+.2f} to speed.",
        "",
        "## Files",
        "",
        f"- `sensitivities.csv`: tidy, one row per case x output x parameter ({', '.join(CSV_OUTPUTS)}; the seven "
        "parameters and the three directions), with the derivative in SI units (output unit per parameter unit; "
        "for a direction, per unit of its first parameter) and the elasticity; `defined` is false where the "
        "derivative does not exist (repeated multipliers).",
        "- `mechanism.csv`: the manipulation table above.",
        "- `elasticities.png`: (A) nominal elasticities of W; (B) elasticity of W with respect to body weight "
        "along the reduced-weight conditions.",
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
    ]
    return "\n".join(lines) + "\n"


MECHANISM_COLUMNS = ["manipulation", "setting", "direction", "elasticity_at_100", "linear_fit_elasticity_at_100", "elasticity_far_end",
                     "far_condition", "experimental_elasticity_at_100", "integrated_log_change", "actual_log_change",
                     "percent_work_far_end", "percent_work_far_end_from_elasticities"]
study_table("sensitivities", "mechanism.csv", "The paper's manipulations explained by the elasticities.",
            *MECHANISM_COLUMNS)


def run(out_dir="results/sensitivities", *, options=None, progress=None, command=None, figure_output=None):
    """Differentiate the 40 Teunissen gaits and write the CSVs, the figure and the report into ``out_dir``.

    Nothing is written unless every gait is solved, verified and differentiated;
    each file is written atomically.

    Returns
    -------
    list of pathlib.Path
    """
    sens = compute(options=options, progress=progress)
    mech = mechanism_rows(sens)
    files = {
        "sensitivities.csv": csv_text(tidy_rows(sens), COLUMNS),
        "mechanism.csv": csv_text(mech, MECHANISM_COLUMNS),
        **figure_files({"elasticities": figure(sens, mech)}, figure_output),
        "report.md": report(sens, mech, provenance(command)),
    }
    return write_files(out_dir, files)
