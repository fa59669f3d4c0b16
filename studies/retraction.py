"""Swing-leg retraction and the Teunissen gaits: positive work and the lowest stable damping.

The 40 Teunissen cases (10 conditions x 4 stiffness settings, 3 m/s, c = 20,000
Ns/m^2 bilinear) are solved with :class:`hipslip_casadi.SwingLegRetraction`
(Seyfarth, Geyer & Herr 2003): the leg rotates backwards in flight from the apex
at a rate omega of 0 (the paper's model) to 60 deg/s, so it lands steeper the
later touchdown comes. For each rate every gait is continued from the previous
rate's, and the damping is lowered from 20,000 Ns/m^2 until stability is lost
(:func:`hipslip_casadi.stability.scan_stability`), beside the paper's 14,000.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from hipslip_casadi import GaitNotFoundError, SwingLegRetraction, solve_gait
from hipslip_casadi.interrupts import check_interrupted
from hipslip_casadi.presentation import (LIMIT_MARKERS, PAPER_LINE, PRINT_WIDTH, condition_style, figure_files,
                                         setting_label, styled)
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.loaders import read_table
from hipslip_casadi.stability import scan_stability
from hipslip_casadi.study import provenance, provenance_markdown, solve_cases
from hipslip_studies import damping_stability, teunissen2007

#: Retraction rates (deg/s); 0 is the paper's model.
RATES_DEG = (0.0, 20.0, 40.0, 60.0)
MODEL = SwingLegRetraction()

COLUMNS = ["condition", "setting", "retraction_rate_deg_per_s", "torque", "positive_work",
           "percent_positive_work", "positive_work_change_percent", "touchdown_angle_deg", "stance_time",
           "flight_time", "max_multiplier", "lowest_stable_damping_open_loop", "open_loop_limited_by",
           "lowest_stable_damping_regulated", "regulated_limited_by", "no_gait"]
define(
    Field("retraction_rate_deg_per_s", "deg/s", "float", "Swing-leg retraction rate."),
    Field("positive_work_change_percent", "%", "float", "100 (positive_work / positive_work without retraction - 1)."),
    Field("no_gait", "", "str", "Why the case has no gait (empty when it has one)."),
)
study_table("retraction", "retraction.csv", "The 40 cases with swing-leg retraction.", *COLUMNS)


def touchdown_angle(gait):
    """The leg angle at touchdown (rad): beta0 - omega vy / g (the time since the apex is -vy/g)."""
    omega = gait.model.value(gait.parameters, "retraction_rate")
    return gait.parameters.landing_angle - omega * gait.touchdown_velocity[1] / gait.parameters.gravity


def gaits(*, cases=None, rates=RATES_DEG, options=None, progress=None):
    """``{(condition, setting, rate_deg): GaitResult or GaitNotFoundError}``: each case continued in the rate from 0.

    Where a case's running gait ends before the highest rate (its flight phase vanishes), the
    remaining rates record the error, never a gait.
    """
    base = solve_cases(teunissen2007.cases() if cases is None else cases, options=options)
    out = {}
    for i, (key, g0) in enumerate(base.items()):
        prev = g0.guess()  # a gait of the paper's model: a direct solve of the retraction model at omega = 0
        for rate in rates:
            if isinstance(prev, GaitNotFoundError):
                out[(*key, rate)] = prev
                continue
            params = g0.parameters.with_extra("retraction_rate", math.radians(rate))
            try:
                prev = solve_gait(params, g0.speed, initial_guess=prev, options=options, model=MODEL)
            except GaitNotFoundError as err:
                check_interrupted(str(err))  # an interrupt is not where the gait ends
                prev = err
            out[(*key, rate)] = prev
        if progress is not None:
            progress(i + 1, len(base), damping_stability.CaseKey(key), prev)
    return out


def scans(results, *, options=None):
    """The lowest stable damping of every gait (see :mod:`hipslip_studies.damping_stability`)."""
    return {key: scan_stability(g, "damping", floor=damping_stability.FLOOR, ratio=damping_stability.RATIO,
                                tolerance=damping_stability.TOLERANCE, options=options)
            for key, g in results.items() if not isinstance(g, GaitNotFoundError)}


def table_rows(results, limits):
    rows = []
    for (cond, setting, rate), g in results.items():
        ref = results[("100/100", setting, rate)]
        zero = results[(cond, setting, 0.0)]
        if isinstance(g, GaitNotFoundError) or isinstance(ref, GaitNotFoundError):
            rows.append({"condition": cond, "setting": setting, "retraction_rate_deg_per_s": rate,
                         "no_gait": str(g) if isinstance(g, GaitNotFoundError) else "no gait at 100/100"})
            continue
        s = limits[(cond, setting, rate)]
        rows.append({
            "condition": cond, "setting": setting, "retraction_rate_deg_per_s": rate, "torque": g.torque,
            "positive_work": g.positive_work, "percent_positive_work": 100.0 * g.positive_work / ref.positive_work,
            "positive_work_change_percent": 100.0 * (g.positive_work / zero.positive_work - 1.0),
            "touchdown_angle_deg": math.degrees(touchdown_angle(g)), "stance_time": g.stance_time,
            "flight_time": g.flight_time, "max_multiplier": g.max_multiplier,
            "lowest_stable_damping_open_loop": s.open_loop_limit,
            "open_loop_limited_by": damping_stability.why(s.open_loop_reason),
            "lowest_stable_damping_regulated": s.regulated_limit,
            "regulated_limited_by": damping_stability.why(s.regulated_reason), "no_gait": "",
        })
    return rows


@styled
def figure(rows):
    """Positive work change and lowest stable damping against the retraction rate: small multiples.

    A column per stiffness setting, so that the 40 cases are not drawn on one panel: in
    each, a line per condition in its colour, line style and marker
    (:func:`~hipslip_casadi.presentation.condition_style`, as in the damping-stability
    figure). A lowest damping set by the end of the running gait (not by a multiplier
    leaving the unit circle) is a cross, one still stable at the scan's floor a triangle.
    """
    rows = [r for r in rows if not r["no_gait"]]
    settings = [s for s in teunissen2007.SETTINGS if any(r["setting"] == s for r in rows)]
    fig = Figure(figsize=(PRINT_WIDTH, 5.6), layout="constrained")
    axes = np.asarray(fig.subplots(2, len(settings), sharex=True, sharey="row")).reshape(2, len(settings))
    conditions = [c["condition"] for c in teunissen2007.paper_table()
                  if any(r["condition"] == c["condition"] for r in rows)]
    for (ax_w, ax_c), setting in zip(axes.T, settings):
        for cond in conditions:
            rr = sorted((r for r in rows if r["setting"] == setting and r["condition"] == cond),
                        key=lambda r: r["retraction_rate_deg_per_s"])
            if not rr:
                continue
            st = condition_style(cond)
            x = np.array([r["retraction_rate_deg_per_s"] for r in rr])
            line = dict(color=st.color, ls=st.ls, lw=0.9)
            ax_w.plot(x, [r["positive_work_change_percent"] for r in rr], marker=st.marker, ms=3.2, mfc="white",
                      mew=0.8, **line)
            c = np.array([1e-3 * r["lowest_stable_damping_open_loop"] for r in rr])
            why = np.array([r["open_loop_limited_by"] for r in rr])
            ends = np.char.startswith(why.astype(str), "running gait ends")
            floor = why == damping_stability.why("floor")
            ax_c.plot(x, c, **line)
            lost = ~(ends | floor)
            ax_c.plot(x[lost], c[lost], ls="none", marker=st.marker, ms=3.2, color=st.color, mfc="white", mew=0.8)
            ax_c.plot(x[ends], c[ends], color=st.color, **{**LIMIT_MARKERS["gait ends"], "ms": 5})
            ax_c.plot(x[floor], c[floor], color=st.color, **LIMIT_MARKERS["floor"])
        ax_w.axhline(0.0, color="0.5", lw=0.8)
        ax_c.axhline(1e-3 * damping_stability.PAPER_LOWEST_STABLE, **PAPER_LINE)
        ax_w.set_title(setting_label(setting))
        ax_c.set_xlabel("retraction rate ω\n(deg/s)")
        for ax in (ax_w, ax_c):
            ax.set_xticks(sorted({r["retraction_rate_deg_per_s"] for r in rows}))
            ax.grid(True)
    axes[0, 0].set_ylabel("(A) positive work per stride,\nchange from ω = 0 (%)")
    axes[1, 0].set_ylabel("(B) lowest stable damping,\nopen loop (10³ N s/m²)")
    handles = [Line2D([], [], color=condition_style(c).color, ls=condition_style(c).ls, lw=0.9,
                      marker=condition_style(c).marker, ms=3.2, mfc="white", mew=0.8) for c in conditions]
    labels = [condition_style(c).label for c in conditions]
    handles += [Line2D([], [], color="0.3", **LIMIT_MARKERS["gait ends"]),
                Line2D([], [], color="0.3", **LIMIT_MARKERS["floor"]), Line2D([], [], **PAPER_LINE)]
    labels += ["(B) limit set by the end of the running gait (no flight phase below; in the line's colour)",
               f"(B) still stable at the scan's lowest damping ({damping_stability.FLOOR:g} N s/m²)",
               f"(B) paper: lowest stable damping {damping_stability.PAPER_LOWEST_STABLE:,.0f} N s/m²"]
    fig.legend(handles, labels, loc="outside lower center", ncol=2)
    return fig


def summary(rows):
    """Per rate: the work change, and the lowest damping for every case, told by what sets it.

    ``stability`` is the highest damping at which a case's gait loses stability (a multiplier
    leaves the unit circle) and ``existence`` the highest at which a case's running gait ends
    (the flight phase vanishes) before it does: every case has a stable gait above the larger.
    """
    out = []
    for rate in sorted({r["retraction_rate_deg_per_s"] for r in rows}):
        lost = [r for r in rows if r["retraction_rate_deg_per_s"] == rate and r["no_gait"]]
        rr = [r for r in rows if r["retraction_rate_deg_per_s"] == rate and not r["no_gait"]]
        change = [r["positive_work_change_percent"] for r in rr]
        entry = {"rate": rate, "n": len(rr), "no_gait": [f"{r['condition']} {r['setting']}" for r in lost],
                 "change_min": min(change), "change_max": max(change),
                 "change_mean": float(np.mean(change)),
                 "touchdown_angle_min": min(r["touchdown_angle_deg"] for r in rr),
                 "touchdown_angle_max": max(r["touchdown_angle_deg"] for r in rr)}
        for loop in ("open_loop", "regulated"):
            limit, why_col = f"lowest_stable_damping_{loop}", f"{loop}_limited_by"
            ends = [r[limit] for r in rr if r[why_col].startswith("running gait ends")]
            lost = [r[limit] for r in rr if r[why_col] == damping_stability.why("stability")]
            entry[loop] = {"all": max(r[limit] for r in rr), "stability": max(lost, default=math.nan),
                           "n_stability": len(lost), "existence": max(ends, default=math.nan), "n_existence": len(ends),
                           "stable_at_paper": sum(1 for r in rr if r[limit] <= damping_stability.PAPER_LOWEST_STABLE)}
        out.append(entry)
    return out


def _cases(n):
    return f"{n} case" + ("" if n == 1 else "s")


def _limit_text(e):
    parts = []
    if e["n_stability"]:
        parts.append(f"stability lost at up to {e['stability']:,.0f} ({_cases(e['n_stability'])})")
    if e["n_existence"]:
        parts.append(f"gait ends at up to {e['existence']:,.0f} ({_cases(e['n_existence'])})")
    return "; ".join(parts) or "stable down to the scan's floor"


def report(rows, prov):
    s = summary(rows)
    lines = [
        "# Swing-leg retraction and the Teunissen gaits",
        "",
        "The paper's model with swing-leg retraction (`hipslip_casadi.SwingLegRetraction`, Seyfarth, Geyer & "
        "Herr 2003): in flight the leg rotates backwards from the apex at ω, so it lands at "
        "β0 − ω vy/g instead of β0 = 65°. Each of the Teunissen gaits (3 m/s, c = 20,000 Ns/m² bilinear) is "
        "continued in ω from the paper's model (ω = 0), and for every gait the damping is lowered until "
        "stability is lost or the running gait ends (open loop, and with the paper's regulation), beside the "
        "paper's 14,000 Ns/m². A limit is either a *stability* limit (a Floquet multiplier leaves the unit "
        "circle) or an *existence* limit (below it there is no running gait: the flight phase vanishes).",
        "",
        "| ω (deg/s) | touchdown angle (deg) | positive work vs ω = 0 (mean) | open loop: limits (Ns/m²) "
        "| open loop: cases stable at 14,000 | regulated: limits (Ns/m²) |",
        "|---|---|---|---|---|---|",
    ]
    for r in s:
        lines.append(f"| {r['rate']:g} ({r['n']} cases) | {r['touchdown_angle_min']:.1f}-{r['touchdown_angle_max']:.1f} | "
                     f"{r['change_min']:+.1f}% to {r['change_max']:+.1f}% ({r['change_mean']:+.1f}%) | "
                     f"{_limit_text(r['open_loop'])} | {r['open_loop']['stable_at_paper']} of {r['n']} | "
                     f"{_limit_text(r['regulated'])} |")
    first, last = s[0], s[-1]
    fo, lo = first["open_loop"], last["open_loop"]
    lines += [
        "",
        "## Findings",
        "",
        f"- Retraction lowers the positive work: at ω = {last['rate']:g} deg/s it changes by "
        f"{last['change_min']:+.1f}% to {last['change_max']:+.1f}% (mean {last['change_mean']:+.1f}%) over the "
        f"{last['n']} cases that still have a gait, against the paper's model, the leg landing at "
        f"{last['touchdown_angle_min']:.1f}-{last['touchdown_angle_max']:.1f}° instead of 65°.",
        f"- Open loop, every case has a stable gait for c ≥ {fo['all']:,.0f} Ns/m² without retraction "
        f"({_limit_text(fo)}) and for c ≥ {lo['all']:,.0f} Ns/m² at {last['rate']:g} deg/s ({_limit_text(lo)}); "
        f"at the paper's 14,000 Ns/m² {fo['stable_at_paper']} of {first['n']} and {lo['stable_at_paper']} of "
        f"{last['n']} cases are stable"
        + (f" ({len(last['no_gait'])} cases have no gait at all at {last['rate']:g} deg/s)." if last["no_gait"]
           else "."),
        *[f"- At ω = {r['rate']:g} deg/s there is no running gait at c = 20,000 Ns/m² for "
          f"{', '.join(r['no_gait'])} (the flight phase vanishes as the rate rises), so the table's columns "
          f"for that rate cover {r['n']} cases." for r in s if r["no_gait"]],
        "- Each case's limit and what sets it is in `retraction.csv` (`open_loop_limited_by`, "
        "`regulated_limited_by`); ω = 0 reproduces the paper's model's gaits to 1e-9 (tested).",
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
        "",
        "Files: `retraction.csv`, `retraction.png`.",
    ]
    return "\n".join(lines) + "\n"


def redraw(out_dir="results/retraction", *, figure_output=None):
    """The figure drawn again from ``retraction.csv`` in ``out_dir`` (nothing is solved): ``{file name: bytes}``
    in the formats and dpi of ``figure_output`` (``hipslip study retraction --redraw`` writes them)."""
    rows = read_table(Path(out_dir) / "retraction.csv", "study:retraction/retraction.csv")
    return figure_files({"retraction": figure(rows)}, figure_output)


def run(out_dir="results/retraction", *, cases=None, rates=RATES_DEG, options=None, progress=None, command=None,
        figure_output=None):
    """Solve the gaits with retraction, scan their damping and write table, figure and report into ``out_dir``."""
    results = gaits(cases=cases, rates=rates, options=options, progress=progress)
    rows = table_rows(results, scans(results, options=options))
    files = {
        "retraction.csv": csv_text(rows, COLUMNS),
        **figure_files({"retraction": figure(rows)}, figure_output),
        "report.md": report(rows, provenance(command)),
    }
    return write_files(out_dir, files)
