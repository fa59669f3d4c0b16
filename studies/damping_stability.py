"""The lowest leg damping that keeps the Teunissen gaits stable (paper section 2.1: c = 14,000 Ns/m^2).

For each of the 40 cases (10 conditions x 4 stiffness settings, 3 m/s, bilinear
damping) the gait family is continued downward in c from 20,000 Ns/m^2 and the
loss of stability (max |Floquet multiplier| = 1) is bisected, for the open-loop
map (torque held) and for the paper's stride-to-stride torque regulation.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D

from hipslip_casadi.presentation import (
    figure_files,
    LIMIT_MARKERS,
    PAPER_LINE,
    PRINT_WIDTH,
    UNIT_CIRCLE_LINE,
    condition_style,
    setting_label,
    styled,
)
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.stability import scan_stability
from hipslip_casadi.study import provenance, provenance_markdown, solve_cases
from hipslip_studies import teunissen_cases  # the cases (not the study, which draws on this one)

PAPER_LOWEST_STABLE = 14_000.0  # Ns/m^2, paper section 2.1
FLOOR = 500.0  # Ns/m^2, lowest damping scanned
RATIO = 0.93  # geometric continuation step in c
TOLERANCE = 1.0  # Ns/m^2, bisection tolerance

COLUMNS = ["condition", "setting", "stiffness", "torque_at_20000", "max_multiplier_at_20000",
           "lowest_stable_damping_open_loop", "open_loop_limited_by",
           "lowest_stable_damping_regulated", "regulated_limited_by", "lowest_damping_with_gait"]
define(
    Field("torque_at_20000", "N m", "float", "Torque at the study's damping 20,000 Ns/m^2."),
    Field("max_multiplier_at_20000", "1", "float", "Open-loop max |multiplier| at 20,000 Ns/m^2."),
    Field("lowest_stable_damping_open_loop", "Ns/m^2", "float?", "Lowest damping at which the gait is open-loop "
                                                                 "stable."),
    Field("open_loop_limited_by", "", "str", "What ends stability there (multiplier through +1 or -1, or the gait "
                                             "ceasing to exist)."),
    Field("lowest_stable_damping_regulated", "Ns/m^2", "float?", "Lowest damping at which the regulated gait is "
                                                                 "stable."),
    Field("regulated_limited_by", "", "str", "What ends regulated stability there."),
    Field("lowest_damping_with_gait", "Ns/m^2", "float?", "Lowest damping at which the gait exists."),
)
study_table("damping-stability", "damping_stability.csv", "The lowest stable damping of each gait.", *COLUMNS)


def scans(*, cases=None, options=None, progress=None):
    """Stability scans of the Teunissen cases (default all 40), keyed as in the Teunissen study."""
    gaits = solve_cases(teunissen_cases.cases() if cases is None else cases, options=options)
    out = {}
    for i, (key, gait) in enumerate(gaits.items()):
        out[key] = (gait, scan_stability(gait, "damping", floor=FLOOR, ratio=RATIO, tolerance=TOLERANCE,
                                            options=options))
        if progress is not None:
            progress(i + 1, len(gaits), CaseKey(key), gait)
    return out


class CaseKey:  # what the CLI's progress printer reads
    def __init__(self, key):
        self.key = key


def why(reason):
    if reason.startswith("gait ends"):
        return "running gait ends (" + reason.split(": ", 1)[1].split(";")[0] + ")"
    return {"stability": "a multiplier leaves the unit circle", "floor": f"still stable at {FLOOR:g}"}.get(reason, reason)


def table_rows(results):
    rows = []
    for (cond, setting), (gait, s) in results.items():
        rows.append({
            "condition": cond, "setting": setting, "stiffness": gait.parameters.stiffness,
            "torque_at_20000": gait.torque, "max_multiplier_at_20000": gait.max_multiplier,
            "lowest_stable_damping_open_loop": s.open_loop_limit, "open_loop_limited_by": why(s.open_loop_reason),
            "lowest_stable_damping_regulated": s.regulated_limit, "regulated_limited_by": why(s.regulated_reason),
            "lowest_damping_with_gait": s.gait_limit,
        })
    return rows


#: The figure's two rows: (title, multiplier attribute, limit attribute, reason attribute) of a StabilityScan.
ROWS = (("open loop (torque held)", "max_multiplier", "open_loop_limit", "open_loop_reason"),
        ("regulated (torque per stride)", "regulated_max_multiplier", "regulated_limit",
         "regulated_reason"))


@styled
def figure(results):
    """max |Floquet multiplier| against the damping, open loop (top) and regulated (bottom), one column per
    setting and one line per condition, each curve's lowest stable damping marked by what ends it."""
    settings = [s for s in teunissen_cases.SETTINGS if any(name == s for _, name in results)]
    fig = Figure(figsize=(PRINT_WIDTH, 5.4), layout="constrained")
    axes = np.asarray(fig.subplots(2, len(settings), sharex=True, sharey="row")).reshape(2, len(settings))
    conditions = []
    for i, (row, (title, attr, limit_attr, reason_attr)) in enumerate(zip(axes, ROWS)):
        for ax, setting in zip(row, settings):
            for (cond, s_name), (_, s) in results.items():
                if s_name != setting:
                    continue
                if cond not in conditions:
                    conditions.append(cond)
                st = condition_style(cond)
                c = 1e-3 * np.asarray(s.values)
                mu = np.asarray(getattr(s, attr))
                order = np.argsort(c)
                ax.plot(c[order], mu[order], color=st.color, ls=st.ls, lw=1.0, marker=st.marker, ms=3.2,
                        mfc="white", mew=0.8, markevery=(0.015 * (conditions.index(cond) % 5), 0.09))
                reason = getattr(s, reason_attr)
                kind = "gait ends" if reason.startswith("gait ends") else reason
                if kind == "stability":
                    point = (1e-3 * getattr(s, limit_attr), 1.0)
                else:  # the lowest gait of the scan: where it ends, or the scan's floor
                    point = (c[order][0], mu[order][0])
                ax.plot(*point, color=st.color, **{"mfc": st.color, **LIMIT_MARKERS.get(kind, LIMIT_MARKERS["floor"])})
            ax.axhline(1.0, **UNIT_CIRCLE_LINE)
            ax.axvline(1e-3 * PAPER_LOWEST_STABLE, **PAPER_LINE)
            ax.set_yscale("log")
            ax.grid(True, which="major")
            if i == 0:
                ax.set_title(setting_label(setting))
        row[0].set_ylabel(f"{title}\n" + r"max $|\mu|$ (dimensionless)")
    for ax in axes[-1]:
        ax.set_xlabel("damping c (10³ N s/m²)")
    ticks = [0.05, 0.1, 0.2, 0.5, 1, 2, 5]
    for ax, lim in zip(axes[:, 0], ((0.4, 6.0), (0.04, 1.4))):
        ax.set_yticks(ticks, [f"{t:g}" for t in ticks])
        ax.set_yticks([], minor=True)
        ax.set_ylim(*lim)
    axes[0, 0].set_xlim(0.0, 1e-3 * teunissen_cases.DAMPING * 1.03)
    handles = [Line2D([], [], color=condition_style(c).color, ls=condition_style(c).ls, lw=1.0,
                      marker=condition_style(c).marker, ms=3.2, mfc="white", mew=0.8)
               for c in conditions]
    labels = [condition_style(c).label for c in conditions]
    shown = conditions[:3]  # a limit marker is filled in its curve's colour: the legend shows three of them

    def limit(kind):
        return tuple(Line2D([], [], color=condition_style(c).color,
                            **{"mfc": condition_style(c).color, **LIMIT_MARKERS[kind]}) for c in shown)

    handles += [limit("stability"), limit("gait ends"), limit("floor"), Line2D([], [], **PAPER_LINE)]
    labels += ["lowest stable damping: a multiplier leaves the unit circle (in the curve's colour)",
               "the running gait ends first (no flight phase below)",
               f"still stable at the scan's lowest damping ({FLOOR:g} N s/m²)",
               f"paper: lowest stable damping {PAPER_LOWEST_STABLE:,.0f} N s/m²"]
    fig.legend(handles, labels, loc="outside lower center", ncol=2,
               handler_map={tuple: HandlerTuple(ndivide=None, pad=0.3)})
    return fig


#: The report's two maps: (label, limit column, limited-by column).
KINDS = (("open loop", "lowest_stable_damping_open_loop", "open_loop_limited_by"),
         ("regulated", "lowest_stable_damping_regulated", "regulated_limited_by"))


def _kind(limited_by):
    """What a row's "limited by" text (:func:`why`) says ends its stable range: ``"stability"``, ``"gait ends"``
    or ``"floor"`` (None for another reason)."""
    if limited_by.startswith("running gait ends"):
        return "gait ends"
    return {why("stability"): "stability", why("floor"): "floor"}.get(limited_by)


def _limits(rows, limit, why_col):
    """The rows split by what ends their stable range: (loss of stability, end of the gait, the scan's floor)."""
    return tuple([r for r in rows if _kind(r[why_col]) == kind] for kind in ("stability", "gait ends", "floor"))


#: The paper's section 2.1 gives c = 14,000 Ns/m^2 as "the lowest damping that kept all simulations stable", a
#: value to this precision (Ns/m^2). The claim holds for a stiffness setting and map when every condition of the
#: setting is stable at 14,000 and the lowest damping that keeps them all stable rounds to 14,000 at it.
CLAIM_PRECISION = 1_000.0


def damping_claim(rows):
    """The paper's c = 14,000 claim per stiffness setting and map (open loop, regulated), from the table rows.

    Returns rows with ``setting``, ``map`` (``"open loop"`` or ``"regulated"``), ``lowest`` (the lowest damping
    keeping every condition of the setting stable: the largest of their limits; the scan's floor if all are
    still stable there), ``condition`` (whose limit it is), ``kind`` (``"stability"``, ``"gait ends"`` or
    ``"floor"``: what ends that condition's stable range), ``stable_at_claim`` (every condition stable at
    14,000) and ``holds`` (also the lowest, to :data:`CLAIM_PRECISION`).
    """
    out = []
    for setting in [s for s in teunissen_cases.SETTINGS if any(r["setting"] == s for r in rows)]:
        per = [r for r in rows if r["setting"] == setting]
        for label, limit, why_col in KINDS:
            top = max(per, key=lambda r: r[limit])
            lowest = top[limit]
            stable = lowest <= PAPER_LOWEST_STABLE
            out.append({"setting": setting, "map": label, "lowest": lowest, "condition": top["condition"],
                        "kind": _kind(top[why_col]), "stable_at_claim": stable,
                        "holds": stable and PAPER_LOWEST_STABLE - lowest < CLAIM_PRECISION / 2})
    return out


def damping_claim_markdown(claim):
    """The report's section on the paper's claim per stiffness setting (every number from :func:`damping_claim`)."""
    def limit(r):
        if r["kind"] == "floor":
            return f"{r['lowest']:,.0f} Ns/m² or less (every condition still stable at the scan's floor)"
        cause = "a multiplier leaves the unit circle" if r["kind"] == "stability" else "its running gait ends"
        return f"{r['lowest']:,.0f} Ns/m² ({r['condition']}: {cause})"

    def listed(rows, number=False):
        return "; ".join(f"{r['setting']} ({r['map']}" + (f", {r['lowest']:,.0f})" if number else ")")
                         for r in rows) or "no setting"

    holds = [r for r in claim if r["holds"]]
    not_lowest = [r for r in claim if r["stable_at_claim"] and not r["holds"]]
    fails = [r for r in claim if not r["stable_at_claim"]]
    lines = [
        f"## The paper's c = {PAPER_LOWEST_STABLE:,.0f} Ns/m² per stiffness setting (section 2.1)",
        "",
        f"The paper took c = {PAPER_LOWEST_STABLE:,.0f} Ns/m² as \"the lowest damping that kept all simulations "
        f"stable\" and ran at {teunissen_cases.DAMPING:,.0f}. Per setting, the lowest damping that keeps every "
        "condition stable is the highest of the conditions' limits in the table below:",
        "",
        "| setting | open loop: lowest c keeping every condition stable | regulated |",
        "|---|---|---|",
    ]
    by = {(r["setting"], r["map"]): r for r in claim}
    for s in dict.fromkeys(r["setting"] for r in claim):
        lines.append(f"| {s} | {limit(by[(s, 'open loop')])} | {limit(by[(s, 'regulated')])} |")
    lines += [
        "",
        f"The claim holds, as the lowest stable damping to the paper's {CLAIM_PRECISION:,.0f} Ns/m², for "
        f"{listed(holds, number=True)}. c = {PAPER_LOWEST_STABLE:,.0f} keeps every condition stable but is not the "
        f"lowest that does for {listed(not_lowest)}; it does not keep every condition stable (or running) for "
        f"{listed(fails)}.",
    ]
    return "\n".join(lines) + "\n"


def _case(r):
    return f"{r['condition']} {r['setting']}"


def _cases(n):
    return f"{n} case" + ("" if n == 1 else "s")


def _headline(rows, label, limit, why):
    """One bullet: where the map loses stability, where the gait ends first, and the bound for every case."""
    stab, ends, floor = _limits(rows, limit, why)
    worst = max(rows, key=lambda r: r[limit])
    parts = []
    if stab:
        top = max(stab, key=lambda r: r[limit])
        parts.append(f"stability limit (a multiplier leaves the unit circle) in {len(stab)} of {len(rows)} cases, "
                     + (f"the highest **{top[limit]:,.0f} Ns/m²** ({_case(top)})" if len(stab) > 1 else
                        f"at **{top[limit]:,.0f} Ns/m²** ({_case(top)})"))
    if floor:
        parts.append(f"{_cases(len(floor))} still stable at {FLOOR:g} Ns/m²")
    if ends:
        parts.append(f"existence limit (the running gait ends before it loses stability) in {_cases(len(ends))}: "
                     + "; ".join(f"**{r['lowest_damping_with_gait']:,.0f} Ns/m²** ({_case(r)})" for r in ends))
    bound = ("existence" if worst in ends else "stability" if worst in stab else "the scan's floor")
    return (f"- {label.capitalize()}: " + "; ".join(parts) + f". So every case has a stable {label.replace(' ', '-')} "
            f"gait for c from {worst[limit]:,.0f} to {teunissen_cases.DAMPING:,.0f} Ns/m², a bound set by {bound} "
            f"({_case(worst)}).")


def report(rows, prov):
    open_lim = [r["lowest_stable_damping_open_loop"] for r in rows]
    n = len(rows)
    at_paper = {}
    for label, limit, why in KINDS:
        stab, ends, _ = _limits(rows, limit, why)
        at_paper[label] = ([_case(r) for r in stab if r[limit] > PAPER_LOWEST_STABLE],
                           [_case(r) for r in ends if r["lowest_damping_with_gait"] > PAPER_LOWEST_STABLE])
    lines = [
        "# Lowest leg damping that keeps the Teunissen gaits stable",
        "",
        f"Each of the {len(rows)} cases (3 m/s, bilinear damping) continued downward in c from "
        f"{teunissen_cases.DAMPING:,.0f} Ns/m² (steps of {100 * (1 - RATIO):.0f}%, bisection to {TOLERANCE:g} Ns/m²) "
        f"down to {FLOOR:g} Ns/m². "
        "A gait is stable when every Floquet multiplier of its touchdown-to-touchdown map has modulus < 1 "
        "(exact CasADi sensitivities). 'Open loop' holds the torque; 'regulated' re-solves the torque every "
        "stride for an average speed of 3 m/s, as the paper did. Two limits are told apart: the stability limit "
        "(a multiplier leaves the unit circle) and the existence limit, below which this family has no running "
        "gait at all (the flight phase shrinks to zero and the body would lift off below touchdown height), so "
        "there is nothing to be stable.",
        "",
        "## Result beside the paper's 14,000 Ns/m²",
        "",
    ]
    lines += [_headline(rows, label, limit, why) for label, limit, why in KINDS]
    lines += [
        f"- The median of the {n} open-loop limits is {np.median(open_lim):,.0f} Ns/m².",
        f"- The paper: c = {PAPER_LOWEST_STABLE:,.0f} Ns/m² was the lowest damping that kept all its simulations stable.",
    ]
    for label, _, _ in KINDS:
        unstable, gone = at_paper[label]
        lines.append(f"- At c = {PAPER_LOWEST_STABLE:,.0f} Ns/m², {label}: {len(unstable)} of {n} cases have an "
                     "unstable gait" + (f" ({', '.join(unstable)})" if unstable else "")
                     + f" and {len(gone)} no running gait on this family"
                     + (f" ({', '.join(gone)})" if gone else "") + ".")
    lines += ["", damping_claim_markdown(damping_claim(rows)).rstrip(), ""]
    lines += [
        "## All cases",
        "",
        "| condition | setting | max abs(mu) at 20,000 | lowest stable c, open loop | limited by | lowest stable c, regulated "
        "| limited by |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['condition']} | {r['setting']} | {r['max_multiplier_at_20000']:.3f} | "
            f"{r['lowest_stable_damping_open_loop']:,.0f} | {r['open_loop_limited_by']} | "
            f"{r['lowest_stable_damping_regulated']:,.0f} | {r['regulated_limited_by']} |"
        )
    lines += ["", "## Provenance", "",
              *provenance_markdown(prov), "",
              "Files: `damping_stability.csv`, `max_multiplier_vs_damping.png`, `report.md`."]
    return "\n".join(lines) + "\n"


def run(out_dir="results/damping-stability", *, cases=None, options=None, progress=None, command=None,
        figure_output=None):
    """Scan the cases (default the 40 of the Teunissen study) and write the table, plot and report.

    Nothing is written unless every scan completes; each file is written atomically.
    """
    results = scans(cases=cases, options=options, progress=progress)
    rows = table_rows(results)
    files = {
        "damping_stability.csv": csv_text(rows, COLUMNS),
        **figure_files({"max_multiplier_vs_damping": figure(results)}, figure_output),
        "report.md": report(rows, provenance(command)),
    }
    if any(math.isnan(r["lowest_stable_damping_open_loop"]) for r in rows):  # pragma: no cover - start unstable
        raise RuntimeError("a Teunissen gait is unstable at c = 20,000")
    return write_files(out_dir, files)
