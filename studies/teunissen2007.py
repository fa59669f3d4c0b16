"""The Teunissen et al. (2007) conditions: Table 2 and Figures 3-5 of Ackerman & Seipel (2016).

Ten mass/gravity conditions x four leg-stiffness settings at 3 m/s with
c = 20,000 Ns/m^2 bilinear damping. "% positive mechanical work" is the
positive torque work per stride relative to the 100/100 condition of the same
setting. The paper's table and the measured data are the package's
(:func:`hipslip_casadi.datasets.paper_table`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path

import numpy as np

from hipslip_casadi.datasets import (  # the measured data (re-exported: the studies read them from here)
    ADDED_MASS_CONDITIONS,
    ADDED_WEIGHT_AND_MASS_CONDITIONS,
    EXPERIMENTAL_BODY_WEIGHT_SHARE,
    METABOLIC_UNCERTAINTY,
    REDUCED_WEIGHT_CONDITIONS,
    paper_table,
)
from hipslip_casadi.body_weight import body_weight_polynomial
from hipslip_casadi.verdicts import round_half_even
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.loaders import read_table
from hipslip_casadi.presentation import KREL, figure_files, percent_work_figure, setting_label
from hipslip_casadi.study import provenance, provenance_markdown, solve_cases
from hipslip_studies.damping_stability import CLAIM_PRECISION, PAPER_LOWEST_STABLE  # studies on the cases
from hipslip_studies.teunissen_cases import (  # the cases (re-exported: the studies read them from here)
    COLUMNS,
    DAMPING,
    SETTINGS,
    SPEED,
    WARM_FROM,
    cases,
    parameters,
    table_rows,
)

#: The report's pointer to the damping-stability study (``hipslip study damping-stability``), which the main job
#: does not run: the paper's c = 14,000 claim per stiffness setting in words, no number of its scans
#: (tests/test_damping_stability_study.py checks each claim against that study's table).
DAMPING_CLAIM_SUMMARY = (
    f"## The paper's c = {PAPER_LOWEST_STABLE:,.0f} Ns/m² (section 2.1)\n\n"
    "The damping-stability study (`hipslip study damping-stability`, "
    "[results/damping-stability/report.md](../damping-stability/report.md)) lowers the damping of these 40 gaits "
    f"from {DAMPING:,.0f} Ns/m² and reads, per stiffness setting, the paper's claim that c = "
    f"{PAPER_LOWEST_STABLE:,.0f} Ns/m² was \"the lowest damping that kept all simulations stable\", open loop "
    "(torque held) and regulated (torque re-solved every stride, as the paper did). To the paper's "
    f"{CLAIM_PRECISION:,.0f} Ns/m² the claim holds for Krel=20 open loop alone. c = {PAPER_LOWEST_STABLE:,.0f} "
    "keeps all ten conditions stable, but so does a lower damping, for k=15kN/m (open loop and regulated) and for "
    "Krel=20 and Krel=25 regulated. It does not keep them all stable or running at k=10kN/m, where the 130/130 "
    "running gait ends above it (open loop and regulated), nor for Krel=25 open loop, where the 130/130 gait "
    "loses stability above it.")
#: The report's pointer to the torque-gap study (``hipslip study torque-gap``), which the main job does not run:
#: its conclusion in words, no number of it (tests/test_torque_gap_study.py checks each claim against that
#: study's tables).
TORQUE_GAP_SUMMARY = (
    "## Why the paper's torques are higher\n\n"
    "The torque-gap study (`hipslip study torque-gap`, [results/torque-gap/report.md](../torque-gap/report.md)) "
    "tests on these 40 cases whether the way the per-stride speed is measured, or the stride-to-stride regulation "
    "itself, explains the gap. Neither does: the paper's regulator, run exactly, converges to our fixed points, and "
    "no other per-stride speed measure held at 3 m/s reproduces the paper's torques case by case. Run open loop at "
    "the paper's torques, our model reproduces the paper's % positive work more closely than our 3 m/s gaits do, "
    "at touchdown-to-touchdown speeds a few percent off 3 m/s and above it on average: the paper's gaits look like "
    "gaits of the same model whose speed was held only approximately.")
#: Figure groups: (file stem, title, x label, conditions, x values).
FIGURES = [
    ("fig3", "Reduced body weight", "body weight (% of normal; body mass 100 %)", list(REDUCED_WEIGHT_CONDITIONS),
     [25, 50, 75, 100]),
    ("fig4", "Added body weight and mass", "body mass and weight (% of normal)",
     list(ADDED_WEIGHT_AND_MASS_CONDITIONS), [100, 110, 120, 130]),
    ("fig5", "Added mass alone", "body mass (% of normal; body weight 100 %)",
     list(ADDED_MASS_CONDITIONS), [100, 110, 120, 130]),
]
def body_weight_share(values: Mapping[str, float]) -> float:
    """The share (%) of positive work for supporting body weight, as in the paper's section 4.2.

    A least-squares line through the value against % body weight over the four
    reduced-weight conditions (:data:`REDUCED_WEIGHT_CONDITIONS`, body mass m0) is
    extrapolated to 0% body weight; the share is the part of the value at 100/100
    that the line does not keep at 0%: ``100 * (1 - intercept / value at 100/100)``.
    For % values relative to 100/100 (Table 2's % positive work, the metabolic
    cost) this is 100 minus the intercept. Every report that quotes "the
    body-weight share" computes it here.

    It is not the elasticity at 100/100 of the fitted line
    (``slope / (slope + intercept)``, in the sensitivities study), which divides the
    same intercept by the line's value at 100/100 instead of the value itself.

    Parameters
    ----------
    values : mapping of str to float
        ``{condition: value}`` with the four reduced-weight conditions (other keys
        are ignored), in any unit (J per stride, % of 100/100, ...).

    Returns
    -------
    float
        The share in %, or NaN if a reduced-weight condition is missing or not
        finite (a case without a gait): a share from fewer points is a different fit.
    """
    points = _reduced_weight_points(values)
    return math.nan if points is None else _exact_line_share(*points)


def _exact_line_share(x, y):
    """:func:`hipslip_casadi.body_weight.body_weight_share` of degree 1, in exact rational arithmetic on the
    stored numbers (each float read as its shortest decimal): the share of decimal inputs (Table 2's one-decimal
    % work) is then their exact share, the float nearest it, in every run, so rounding it for a report cannot
    depend on a summation order (Table 2's k = 15 kN/m share is 20.85 exactly, a tie at the printed digit)."""
    xs, ys = [Fraction(repr(float(v))) for v in x], [Fraction(repr(float(v))) for v in y]
    xm, ym = sum(xs) / len(xs), sum(ys) / len(ys)
    slope = sum((a - xm) * (b - ym) for a, b in zip(xs, ys)) / sum((a - xm) ** 2 for a in xs)
    intercept = ym - slope * xm
    return float(100 * (1 - intercept / ys[xs.index(100)]))


def _reduced_weight_points(values):
    """(% body weight, value) of the four reduced-weight conditions, or None if one is missing or not finite."""
    try:
        y = [float(values[c]) for c in REDUCED_WEIGHT_CONDITIONS]
    except KeyError:
        return None
    if not all(math.isfinite(v) for v in y):
        return None
    conds = {c["condition"]: c for c in paper_table()}
    return [100.0 * conds[c]["mass_factor"] * conds[c]["gravity_factor"] for c in REDUCED_WEIGHT_CONDITIONS], y


def body_weight_fit(values: Mapping[str, float]) -> tuple[float, float]:
    """The least-squares line of :func:`body_weight_share`: (slope per % body weight, value at 0% body weight).

    ``values`` as in :func:`body_weight_share`; (NaN, NaN) if a reduced-weight
    condition is missing or not finite. Figure 3 draws this line.
    """
    points = _reduced_weight_points(values)
    if points is None:
        return math.nan, math.nan
    slope, intercept = body_weight_polynomial(*points, degree=1)
    return float(slope), float(intercept)


def body_weight_shares(rows, value="percent_positive_work"):
    """:func:`body_weight_share` of ``value`` for each stiffness setting of the rows, ``{setting: share %}``."""
    return {s: body_weight_share({r["condition"]: r[value] for r in rows if r["setting"] == s}) for s in SETTINGS}


def markdown_table(rows):
    """Table 2's layout: per condition, torque and % work for each setting, ours vs the paper's."""
    head = ["%BM/%BW"]
    for s in SETTINGS:
        head += [f"{s} k (kN/m)", f"{s} torque (N m) ours / paper", f"{s} % work ours / paper"]
    head += [f"% metabolic (exp., {METABOLIC_UNCERTAINTY})"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    by = {(r["condition"], r["setting"]): r for r in rows}
    for cond in paper_table():
        name = cond["condition"]
        cells = [name]
        for s in SETTINGS:
            r = by[(name, s)]
            cells += [f"{r['stiffness'] / 1000:.1f}", f"{r['torque']:.1f} / {r['paper_torque']:.0f}",
                      f"{r['percent_positive_work']:.1f} / {r['paper_percent_positive_work']:g}"]
        sem = cond["experimental_sem"]
        cells.append(f"{cond['experimental_mean']:g}" + (f" ± {sem:g}" if sem else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: The two groups of settings of Figures 3-5 in the paper (one panel each there): (title, settings).
PANELS = (("constant leg stiffness $k$", ["k=10kN/m", "k=15kN/m"]),
          ("constant relative leg stiffness " + KREL, ["Krel=20", "Krel=25"]))


def setting_panel_title(setting):
    """The title of a setting's panel in Figures 3-5: what is held constant and at which value."""
    return f"constant {setting_label(setting)}"


def figures(rows, *, series=None, paper=True, title=None):
    """Figures 3-5 as matplotlib Figures keyed by file stem (``fig3``, ...): one panel per stiffness setting.

    ``series(by, setting, conds)`` returns the series of one setting, a list of
    ``{"setting", "y", "variant"}`` (default: this study's % positive work, no
    variant); ``by`` maps (condition, setting) to a row. The paper's values and the
    experimental metabolic cost come from :func:`paper_table`; Figure 3 also draws
    the least-squares lines of section 4.2 (:func:`body_weight_fit`) to 0% body weight.
    ``title`` (e.g. "% positive work, 3 m/s") is put after each figure's own name over its
    panels; default none (the report is the caption).
    """
    if series is None:
        def series(by, s, conds):
            return [{"setting": s, "y": [by[(c, s)]["percent_positive_work"] for c in conds], "variant": None}]
    by = {(r["condition"], r["setting"]): r for r in rows}
    table = {c["condition"]: c for c in paper_table()}
    figs = {}
    for fname, ftitle, xlabel, conds, x in FIGURES:
        reduced = set(conds) == set(REDUCED_WEIGHT_CONDITIONS)
        mean = [table[c]["experimental_mean"] for c in conds]
        exp = {"mean": mean, "error": [table[c]["experimental_sem"] for c in conds],
               "fit": body_weight_fit(dict(zip(conds, mean))) if reduced else None}
        panels = []
        for s in SETTINGS:
            panel = {"title": setting_panel_title(s), "x": x, "experiment": exp, "series": [],
                     "extrapolate_to": 0.0 if reduced else None}
            for line in series(by, s, conds):
                line["fit"] = body_weight_fit(dict(zip(conds, line["y"]))) if reduced else None
                panel["series"].append(line)
            if paper:
                panel["paper"] = {s: [table[c][f"paper_work_{SETTINGS[s][2]}"] for c in conds]}
            panels.append(panel)
        figs[fname] = percent_work_figure(panels, xlabel=xlabel, title=f"{ftitle}: {title}" if title else None)
    return figs


def report(rows, gaits, prov):
    """The Markdown report: largest deviations, the 0%-body-weight extrapolation, the pointers to the torque-gap
    and damping-stability studies (:data:`TORQUE_GAP_SUMMARY`, :data:`DAMPING_CLAIM_SUMMARY`), provenance."""
    def worst(key):
        r = max(rows, key=lambda r: abs(r[key]))
        return r, r[key]

    rt, dt = worst("torque_deviation_percent")
    rw, dw = worst("percent_work_deviation")
    ours = body_weight_shares(rows)
    paper = body_weight_shares(rows, "paper_percent_positive_work")
    metabolic = body_weight_share({r["condition"]: r["experimental_metabolic_mean"] for r in rows})
    exp_share, exp_spread = EXPERIMENTAL_BODY_WEIGHT_SHARE
    ties = [s for s in SETTINGS if repr(paper[s]).split(".")[-1][1:] == "5"]  # x.y5: halfway at one decimal
    nominal = gaits[("100/100", "k=10kN/m")]
    lines = [
        "# Teunissen (2007) conditions: reproduction of Ackerman & Seipel (2016), Table 2 and Figures 3-5",
        "",
        f"40 periodic gaits (10 mass/gravity conditions x 4 stiffness settings), {SPEED:g} m/s, "
        f"c = {DAMPING:,.0f} Ns/m^2 bilinear damping, l0 = 1 m, beta = 65 deg. Every gait passed the residual "
        f"check (largest residual {max(r['residual'] for r in rows):.1e}; m/s and body weights), the "
        "first-zero liftoff check and the flight-clearance check.",
        "",
        "## Largest deviations from the paper",
        "",
        f"- Torque: {dt:+.2f}% at {rt['condition']}, {rt['setting']} "
        f"(ours {rt['torque']:.1f} N m, paper {rt['paper_torque']:.0f} N m). "
        f"Mean deviation {np.mean([r['torque_deviation_percent'] for r in rows]):+.2f}%.",
        f"- % positive mechanical work: {dw:+.2f} percentage points at {rw['condition']}, {rw['setting']} "
        f"(ours {rw['percent_positive_work']:.2f}, paper {rw['paper_percent_positive_work']:g}).",
        "",
        "Our torques are the exact fixed points of the stride map (touchdown state repeats, "
        "step length / stride time = 3 m/s); the paper adjusted the torque stride to stride in simulation, "
        "and its torques are mostly a few percent higher: see the section on why, below.",
        "",
        "## Supporting body weight (paper section 4.2)",
        "",
        "Least-squares line of % positive work (relative to 100/100) against % body weight over the "
        "100/25-100/100 conditions, extrapolated to 0% body weight; the body-weight share (the share of positive "
        "work for supporting body weight) is 100 minus the intercept "
        "(`hipslip_studies.teunissen2007.body_weight_share`, which every report quoting the share uses).",
        "",
        "| setting | intercept at 0% BW (ours) | body-weight share (ours) | body-weight share (paper's Table 2) |",
        "|---|---|---|---|",
    ]
    for s in SETTINGS:
        lines.append(f"| {s} | {round_half_even(100.0 - ours[s])}% | {round_half_even(ours[s])}% | "
                     f"{round_half_even(paper[s])}% |")
    lines += [
        "",
        f"The paper states about 66-71% for Krel = 20-25; we find {round_half_even(ours['Krel=20'])}% and "
        f"{round_half_even(ours['Krel=25'])}%. The same extrapolation of the mean metabolic cost gives "
        f"{round_half_even(metabolic)}% "
        f"(Teunissen et al.'s own estimate, quoted in the paper: {exp_share:g} ± {exp_spread:g}%). Every share is "
        "computed in exact arithmetic on the stored numbers and rounded once, half to even"
        + (f": from the paper's Table 2, {', '.join(f'{s} ({paper[s]:g})' for s in ties)} are exactly halfway at the "
           "printed digit" if ties else "") + ".",
        "",
        "## Nominal gait (100/100, k = 10 kN/m)",
        "",
        f"torque {nominal.torque:.3f} N m, touchdown velocity ({nominal.touchdown_velocity[0]:.4f}, "
        f"{nominal.touchdown_velocity[1]:.4f}) m/s, stance {nominal.stance_time:.4f} s, flight "
        f"{nominal.flight_time:.4f} s, positive work {nominal.positive_work:.3f} J per stride, energy balance "
        f"net work - (damper + spring at liftoff) = "
        f"{nominal.net_work - nominal.damper_dissipation - nominal.spring_energy_at_liftoff:.2e} J.",
        "",
        TORQUE_GAP_SUMMARY,
        "",
        DAMPING_CLAIM_SUMMARY,
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
        "",
        "Files: `table2.csv` (all columns), `table2.md` (Table 2 layout), `fig3.png`-`fig5.png`. The experimental "
        f"metabolic costs there are {METABOLIC_UNCERTAINTY} (Teunissen et al. 2007, Figs 2-3: \"Error bars are "
        "s.e.m.\"; column `experimental_metabolic_sem`).",
    ]
    return "\n".join(lines) + "\n"


def redraw(out_dir="results/teunissen2007", *, figure_output=None):
    """Figures 3-5 drawn again from ``table2.csv`` in ``out_dir`` (nothing is solved): ``{file name: bytes}``
    in the formats and dpi of ``figure_output`` (``hipslip study teunissen2007 --redraw`` writes them)."""
    rows = read_table(Path(out_dir) / "table2.csv", "study:teunissen2007/table2.csv")
    return figure_files(figures(rows), figure_output)


def run(out_dir="results/teunissen2007", *, options=None, progress=None, command=None, figure_output=None):
    """Solve the 40 gaits and write the tables, figures and report into ``out_dir``.

    Nothing is written unless every gait is found and verified; each file is
    written atomically. ``figure_output`` (a :class:`~hipslip_casadi.presentation.FigureOutput`) gives the
    figures' formats and dpi (default 300-dpi PNG and PDF).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    gaits = solve_cases(cases(), options=options, progress=progress)
    rows = table_rows(gaits)
    files = {
        "table2.csv": csv_text(rows, COLUMNS),
        "table2.md": "# Table 2: ours / paper\n\n" + markdown_table(rows),
    }
    files.update(figure_files(figures(rows), figure_output))
    files["report.md"] = report(rows, gaits, provenance(command))
    return write_files(out_dir, files)
