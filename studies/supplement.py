"""Supplementary studies (paper sections 2.1 and 4.3): the Teunissen study under other damping.

The 40 Teunissen cases are repeated with bilinear damping c = 14,000, 20,000
and 30,000 Ns/m^2 and with the linear damping model, and the ground-force
shapes of bilinear and linear damping are compared. The question: are the
% positive work trends as insensitive to the damping model as the paper says?
"""

from __future__ import annotations

import math

from matplotlib.figure import Figure

from hipslip_casadi import GaitNotFoundError
from hipslip_casadi.model import HipSlip
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.presentation import figure_files, PRINT_WIDTH, percent_work_figure, series_kwargs, setting_label, styled
from hipslip_casadi.schema import FAILED, VERIFIED, Field, define, study_table
from hipslip_casadi.simulation import stance_forces
from hipslip_casadi.study import provenance, provenance_markdown, solve_cases
from hipslip_studies import teunissen2007

#: Linear damping coefficient (Ns/m): the lowest round value at which all 40
#: open-loop gaits are stable is 1,500 (1,000 leaves one case at |mu| = 1.003);
#: 2,000 keeps a margin.
LINEAR_DAMPING = 2000.0
#: The variants: name -> (damping model, c).
VARIANTS = {
    "bilinear c=14000": ("bilinear", 14000.0),
    "bilinear c=20000": ("bilinear", 20000.0),
    "bilinear c=30000": ("bilinear", 30000.0),
    f"linear c={LINEAR_DAMPING:.0f}": ("linear", LINEAR_DAMPING),
}
BASELINE = "bilinear c=20000"
COLUMNS = ["variant", "damping_model", "damping", "condition", "setting", "status", "torque", "positive_work",
           "percent_positive_work", "paper_percent_positive_work", "experimental_metabolic_mean",
           "peak_vertical_force", "stance_time", "max_multiplier", "stable", "failure"]
define(
    Field("variant", "", "str", "Name of the damping variant."),
    Field("failure", "", "str", "Why the case has no gait (empty when it has one)."),
)
study_table("supplement", "supplement_table.csv", "The Teunissen study under other damping.", *COLUMNS)


def solve_variants(*, options=None, progress=None):
    """{variant: {(condition, setting): GaitResult or GaitNotFoundError}}."""
    out = {}
    for name, (model, c) in VARIANTS.items():
        out[name] = solve_cases(teunissen2007.cases(damping=c), options=options, progress=progress,
                                failures="record", model=HipSlip(damping_model=model))
    return out


def table_rows(variants):
    paper = {r["condition"]: r for r in teunissen2007.paper_table()}
    rows = []
    for name, gaits in variants.items():
        model, c = VARIANTS[name]
        for (cond, setting), g in gaits.items():
            col = teunissen2007.SETTINGS[setting][2]
            ref = gaits[("100/100", setting)]
            row = {"variant": name, "damping_model": model, "damping": c, "condition": cond, "setting": setting,
                   "paper_percent_positive_work": paper[cond][f"paper_work_{col}"],
                   "experimental_metabolic_mean": paper[cond]["experimental_mean"]}
            if isinstance(g, GaitNotFoundError) or isinstance(ref, GaitNotFoundError):
                row.update(status=FAILED, failure=str(g if isinstance(g, GaitNotFoundError) else ref)[:300])
                for k in ("torque", "positive_work", "percent_positive_work", "peak_vertical_force", "stance_time",
                          "max_multiplier"):
                    row[k] = math.nan
                row["stable"] = ""
            else:
                row.update(status=VERIFIED, failure="", torque=g.torque, positive_work=g.positive_work,
                           percent_positive_work=100.0 * g.positive_work / ref.positive_work,
                           peak_vertical_force=g.peak_vertical_force, stance_time=g.stance_time,
                           max_multiplier=g.max_multiplier, stable=g.stable)
            rows.append(row)
    return rows


def variant_label(name):
    """The legend text of a variant: ``"bilinear c=14000"`` -> ``bilinear damping, c = 14,000 N s/m²``."""
    model, c = VARIANTS[name]
    return f"{model} damping, c = {c:,.0f} " + ("N s/m²" if model == "bilinear" else "N s/m")


def percent_work_figures(rows):
    """Figures 3-5 with every variant (panel A constant k: k = 10 kN/m; panel B constant Krel: Krel = 20),
    the baseline first (the paper's damping, with the paper's values)."""
    by = {(r["variant"], r["condition"], r["setting"]): r for r in rows}
    table = {c["condition"]: c for c in teunissen2007.paper_table()}
    order = [BASELINE] + [v for v in VARIANTS if v != BASELINE]
    figs = {}
    for fname, _, xlabel, conds, x in teunissen2007.FIGURES:
        reduced = set(conds) == set(teunissen2007.REDUCED_WEIGHT_CONDITIONS)
        mean = [table[c]["experimental_mean"] for c in conds]
        exp = {"mean": mean, "error": [table[c]["experimental_sem"] for c in conds],
               "fit": teunissen2007.body_weight_fit(dict(zip(conds, mean))) if reduced else None}
        panels = []
        for setting in ("k=10kN/m", "Krel=20"):
            ptitle = teunissen2007.setting_panel_title(setting)
            series = []
            for v in order:
                y = [by[(v, c, setting)]["percent_positive_work"] for c in conds]
                series.append({"setting": setting, "variant": variant_label(v), "y": y,
                               "fit": teunissen2007.body_weight_fit(dict(zip(conds, y))) if reduced else None})
            col = teunissen2007.SETTINGS[setting][2]
            panels.append({"title": ptitle, "x": x, "experiment": exp, "series": series,
                           "paper": {setting: [table[c][f"paper_work_{col}"] for c in conds]},
                           "extrapolate_to": 0.0 if reduced else None})
        figs["supplement_" + fname] = percent_work_figure(panels, xlabel=xlabel)
    return figs


@styled
def force_shape_figure(variants):
    """Vertical and horizontal ground force over stance, bilinear (c = 20,000) vs linear damping, nominal 100/100.

    Parameters
    ----------
    variants : dict
        :func:`solve_variants`' gaits (their 100/100 gaits are drawn; a variant without one raises its error).
    """
    fig = Figure(figsize=(PRINT_WIDTH, 3.2), layout="constrained")
    ax_y, ax_x = fig.subplots(1, 2, sharex=True)
    for setting in ("k=10kN/m", "Krel=20"):
        for i, name in enumerate((BASELINE, f"linear c={LINEAR_DAMPING:.0f}")):
            g = variants[name][("100/100", setting)]
            if isinstance(g, GaitNotFoundError):
                raise g
            params = g.parameters
            traj = stance_forces(params, g, 300)
            bw = params.mass * params.gravity
            s = traj["t"] / g.stance_time
            kw = {**series_kwargs(setting, i), "marker": None}
            label = f"{setting_label(setting)}, {variant_label(name)}"
            ax_y.plot(s, traj["F_y"] / bw, label=label, **kw)
            ax_x.plot(s, traj["F_x"] / bw, **kw)
    ax_y.set_title("(A) vertical ground force")
    ax_x.set_title("(B) horizontal ground force")
    for ax in (ax_y, ax_x):
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_xlabel("time / stance time (dimensionless)")
        ax.set_ylabel("ground force (body weights)")
        ax.grid(True)
    fig.legend(*ax_y.get_legend_handles_labels(), loc="outside lower center", ncol=2)
    return fig


def _cell(v):
    return "–" if v != v else f"{v:.1f}"


def _share(rows, variant, setting):
    """The body-weight share of paper section 4.2 (:func:`teunissen2007.body_weight_share`); NaN without all
    four reduced-weight gaits."""
    return teunissen2007.body_weight_share({r["condition"]: r["percent_positive_work"] for r in rows
                                            if r["variant"] == variant and r["setting"] == setting
                                            and r["status"] == VERIFIED})


def report(rows, prov):
    ok = [r for r in rows if r["status"] == VERIFIED]
    base = {(r["condition"], r["setting"]): r for r in ok if r["variant"] == BASELINE}
    lines = [
        "# Supplementary studies: the Teunissen study under other damping (paper §2.1, §4.3)",
        "",
        "The 40 cases (10 conditions x 4 stiffness settings, 3 m/s) with bilinear damping c = 14,000, 20,000 and "
        f"30,000 Ns/m² and with linear damping c = {LINEAR_DAMPING:,.0f} Ns/m (the lowest round value at which all "
        "40 open-loop gaits are stable is 1,500 Ns/m). % positive work is relative to the 100/100 condition of "
        "the same variant and setting. Every number is from a verified gait.",
        "",
        "## Are the % work trends insensitive to the damping model?",
        "",
        "| variant | gaits found | stable (open loop) | largest difference from bilinear c=20000 (points) | "
        "body-weight share, Krel=20 | body-weight share, Krel=25 |",
        "|---|---|---|---|---|---|",
    ]
    verdict = []
    for v in VARIANTS:
        vr = [r for r in rows if r["variant"] == v]
        vok = [r for r in vr if r["status"] == VERIFIED]
        diffs = [(abs(r["percent_positive_work"] - base[(r["condition"], r["setting"])]["percent_positive_work"]), r)
                 for r in vok if (r["condition"], r["setting"]) in base]
        dmax, rmax = max(diffs, key=lambda t: t[0]) if diffs else (math.nan, None)
        where = f" ({rmax['condition']}, {rmax['setting']})" if rmax is not None and dmax > 0 else ""
        lines.append(f"| {v} | {len(vok)}/{len(vr)} | {sum(bool(r['stable']) for r in vok)} | {dmax:.2f}{where} | "
                     f"{_share(rows, v, 'Krel=20'):.1f}% | {_share(rows, v, 'Krel=25'):.1f}% |")
        if v != BASELINE:
            verdict.append((v, dmax))
    worst = max(verdict, key=lambda t: t[1])
    cell = {(r["variant"], r["condition"], r["setting"]): r["percent_positive_work"] for r in rows}
    lines += [
        "",
        "% positive work at the extreme conditions, beside the metabolic cost (Teunissen 2007):",
        "",
        "| variant | 100/25 k=10 | 100/25 Krel=20 | 100/25 Krel=25 | 130/130 k=10 | 130/130 Krel=25 |",
        "|---|---|---|---|---|---|",
    ]
    extremes = (("100/25", "k=10kN/m"), ("100/25", "Krel=20"), ("100/25", "Krel=25"),
                ("130/130", "k=10kN/m"), ("130/130", "Krel=25"))
    for v in VARIANTS:
        lines.append(f"| {v} | " + " | ".join(_cell(cell[(v, c, s)]) for c, s in extremes) + " |")
    metabolic = {c["condition"]: (c["experimental_mean"], c["experimental_sem"]) for c in teunissen2007.paper_table()}
    lines.append(f"| metabolic cost ({teunissen2007.METABOLIC_UNCERTAINTY}) | " + " | ".join(f"{metabolic[c][0]:g} ± {metabolic[c][1]:g}" for c, _ in extremes)
                 + " |")
    low = metabolic["100/25"][0]
    contrast = {v: cell[(v, "100/25", "k=10kN/m")] - cell[(v, "100/25", "Krel=20")] for v in VARIANTS}
    # closer to the metabolic cost at 100/25 with Krel = 20 than with k = 10 kN/m, in every variant?
    keeps = all(abs(cell[(v, "100/25", "Krel=20")] - low) < abs(cell[(v, "100/25", "k=10kN/m")] - low)
                for v in VARIANTS)
    gap = max(VARIANTS, key=lambda v: abs(cell[(v, "100/25", "Krel=20")] - low))
    shares = [x for x in (_share(rows, v, "Krel=20") for v in VARIANTS) if not math.isnan(x)]
    lines += [
        "",
        f"The largest change of any % work cell against the baseline is {worst[1]:.1f} percentage points "
        f"({worst[0]}). The contrast the paper rests on, constant k minus constant Krel at 100/25 "
        "(k = 10 kN/m minus Krel = 20), is " + ", ".join(f"{d:.1f}" for d in contrast.values())
        + f" points for the {len(VARIANTS)} variants. "
        + ("The trends are insensitive to the damping model in the paper's sense: every cell moves by less than "
           "5 points." if worst[1] < 5.0 else
           "So the % work values depend on the damping model and coefficient by more than the paper's "
           "'relatively insensitive' suggests: the body-weight share of §4.2 moves from "
           f"{min(shares):.0f}% to {max(shares):.0f}% (Krel = 20"
           + (")" if len(shares) == len(VARIANTS) else
              f"; {len(shares)} of {len(VARIANTS)} variants have all four reduced-weight gaits)")
           + ("; the qualitative finding survives in every variant: at 100/25 constant Krel (Krel = 20) is closer "
              f"to the metabolic {low:g}% than constant k (k = 10 kN/m), although with " + gap
              + " constant Krel still leaves "
              f"{cell[(gap, '100/25', 'Krel=20')]:.0f}%." if keeps else
              "; and the constant-k vs constant-Krel contrast is not robust across variants.")),
        "",
    ]
    missing = [r for r in rows if r["status"] != VERIFIED]
    if missing:
        lines += ["## Cases without a running gait", "",
                  f"These rows of `supplement_table.csv` have status '{FAILED}' (and no numbers): the solver found no "
                  "verified running gait on the family continued from its neighbour.", ""]
        for r in missing:
            lines.append(f"- {r['variant']}, {r['condition']}, {r['setting']}: {r['failure'][:160]}")
        lines.append("")
    lines += ["## Ground-force shapes", "",
              "`force_shapes.png`: with linear damping the vertical force jumps at touchdown (the damper acts on the "
              "landing velocity at full leg length), while bilinear damping starts from the torque term alone and "
              "rises smoothly, closer to human force traces (Abraham et al. 2015).", "",
              "## Provenance", "",
              *provenance_markdown(prov), ""]
    return "\n".join(lines) + "\n"


def run(out_dir="results/supplement", *, options=None, progress=None, command=None, figure_output=None):
    """Solve the four variants and write tables, figures and the report (atomically, all or nothing)."""
    variants = solve_variants(options=options, progress=progress)
    rows = table_rows(variants)
    files = {"supplement_table.csv": csv_text(rows, COLUMNS)}
    files.update(figure_files({**percent_work_figures(rows), "force_shapes": force_shape_figure(variants)},
                              figure_output))
    files["report.md"] = report(rows, provenance(command))
    return write_files(out_dir, files)
