"""The results of a sweep: tidy CSV rows, ``summary.json`` and ``report.md``, with the figures its caller draws.

The figures (heatmaps or line plots) are the presentation's
(:func:`hipslip_casadi.presentation.sweep_figures`): :func:`render` takes them as a callable, so that this
analysis imports nothing above it.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..exceptions import ParameterError
from ..gait.options import GaitOptions
from ..parameters import NOMINAL_GRAVITY, NOMINAL_MASS
from ..schema import FAILED, VERIFIED, parameter_key
from .journal import RETRY_FIELD

_PARAM_COLUMNS = ["mass", "mass_factor", "gravity", "gravity_factor", "stiffness", "relative_stiffness",
                  "damping", "damping_model", "leg_length", "landing_angle_deg", "speed"]
_GAIT_COLUMNS = [
    "torque", "touchdown_vx", "touchdown_vy", "touchdown_speed", "touchdown_angle_deg",
    "stance_time", "flight_time", "stride_time", "step_length", "peak_vertical_force",
    "positive_work", "percent_positive_work", "positive_work_per_second", "positive_work_per_metre",
    "net_work", "damper_dissipation", "spring_energy_at_liftoff",
    "max_multiplier", "multiplier_1_re", "multiplier_1_im", "multiplier_2_re", "multiplier_2_im", "stable",
    "regulated_max_multiplier", "regulated_multiplier_1_re", "regulated_multiplier_1_im",
    "regulated_multiplier_2_re", "regulated_multiplier_2_im", "regulated_stable",
    "residual", "continuation_steps",
]
#: CSV columns after the per-axis index columns ``i_<axis>``. No timing: a rerun of a sweep gives the same table
#: (the run's wall time is in the summary's ``run``).
CSV_COLUMNS = ["point", "line", *_PARAM_COLUMNS, "status", "failure_type", "failure_reason", "warm_start",
               "retries", "recovered", *_GAIT_COLUMNS]



def csv_columns(spec):
    """:data:`CSV_COLUMNS`, with the model's own parameters after the speed.

    Parameters
    ----------
    spec : SweepSpec
        Whose model's extra parameters are added.
    """
    extra = [sp.name for sp in spec.model.extra_parameters]
    i = CSV_COLUMNS.index("speed") + 1
    columns = CSV_COLUMNS[:i] + extra + CSV_COLUMNS[i:]
    if spec.given == "energy":  # the target energy after the (measured) speed, the slope at fixed energy after stable
        columns.insert(columns.index("speed") + 1, "energy")
        columns.insert(columns.index("regulated_stable") + 1, "apex_map_slope")
    return columns


def sweep_rows(spec, plan, records, ref_index, inputs=None, retries=None):
    """Tidy CSV rows, one per point by id (see :data:`CSV_COLUMNS`); ``inputs`` caches ``spec.point_inputs``.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    plan
        Its continuation plan (the runner's): each point id's per-axis ``index`` and ``line``.
    records : dict
        ``{point id: journal record}`` (:func:`~hipslip_casadi.sweep.read_journal`); one row each.
    ref_index : tuple of int
        Per-axis index of the reference point (:meth:`SweepSpec.reference_index`): percent_positive_work
        is 100 W / W_ref with its positive work (NaN if it has no gait).
    inputs : dict, optional
        ``{point id: (Parameters, speed)}``; default None: computed from ``spec``.
    retries : dict, optional
        ``{point id: starts tried}`` of the points retried after the continuation (the column ``retries``; a
        recovered point's record says how many itself); default None: none retried.
    """
    ref_id = int(np.ravel_multi_index(ref_index, spec.shape))
    ref = records.get(ref_id)
    w_ref = ref["gait"]["positive_work"] if ref is not None and ref["status"] == "ok" else float("nan")
    if ref is not None and ref["status"] == "ok" and ref["gait"]["apex_map_slope"] is not None:
        w_ref = float("nan")  # a conservative reference does no work: no percentage of it
    energy_given = spec.given == "energy"
    rows = []
    for pid in sorted(records):
        rec = records[pid]
        params, speed = inputs[pid] if inputs is not None else spec.point_inputs(plan.index[pid])
        row = {f"i_{a.name}": i for a, i in zip(spec.axes, plan.index[pid])}
        row.update({
            "point": pid, "line": plan.line[pid],
            "mass": params.mass, "mass_factor": params.mass / NOMINAL_MASS,
            "gravity": params.gravity, "gravity_factor": params.gravity / NOMINAL_GRAVITY,
            "stiffness": params.stiffness, "relative_stiffness": params.relative_stiffness,
            "damping": params.damping, "damping_model": spec.damping_model, "leg_length": params.leg_length,
            "landing_angle_deg": params.landing_angle_deg, "speed": math.nan if energy_given else speed,
            **({"energy": speed} if energy_given else {}),
            **{sp.name: spec.model.value(params, sp.name) for sp in spec.model.extra_parameters},
            "status": VERIFIED if rec["status"] == "ok" else FAILED, "failure_type": rec["failure_type"], "failure_reason": rec["failure_reason"],
            "warm_start": "reference" if rec.get("warm_start") is None else rec["warm_start"],
            "retries": rec[RETRY_FIELD]["attempts"] if RETRY_FIELD in rec else (retries or {}).get(pid, 0),
            "recovered": RETRY_FIELD in rec,
        })
        g = rec["gait"]
        if g is not None:
            mu, mr = g["floquet_multipliers"], g["regulated_multipliers"]
            row.update({
                "torque": g["torque"], "touchdown_vx": g["touchdown_velocity"][0],
                "touchdown_vy": g["touchdown_velocity"][1], "touchdown_speed": g["touchdown_speed"],
                "touchdown_angle_deg": math.degrees(g["touchdown_angle"]),
                "percent_positive_work": 100.0 * (g["positive_work"] / w_ref),  # exactly 100 at the reference
                "max_multiplier": math.hypot(*mu[0]), "regulated_max_multiplier": math.hypot(*mr[0]),
                "multiplier_1_re": mu[0][0], "multiplier_1_im": mu[0][1],
                "multiplier_2_re": mu[1][0], "multiplier_2_im": mu[1][1],
                "regulated_multiplier_1_re": mr[0][0], "regulated_multiplier_1_im": mr[0][1],
                "regulated_multiplier_2_re": mr[1][0], "regulated_multiplier_2_im": mr[1][1],
            })
            for k in ("stance_time", "flight_time", "stride_time", "step_length", "peak_vertical_force",
                      "positive_work", "positive_work_per_second", "positive_work_per_metre", "net_work",
                      "damper_dissipation", "spring_energy_at_liftoff", "stable", "regulated_stable", "residual",
                      "continuation_steps"):
                row[k] = g[k]
            if energy_given:
                row["speed"], row["apex_map_slope"] = g["speed"], g["apex_map_slope"]
        rows.append(row)
    return rows


def heatmap_axes(spec, heatmap):
    """The (x, y) axis names of the figures (default the first two axes; None for one axis); ParameterError.

    Parameters
    ----------
    spec : SweepSpec
        The sweep whose axes are named.
    heatmap : sequence of 2 str or None
        Two different axes of ``spec`` (any accepted spelling); None: the default above.
    """
    if heatmap is None:
        if len(spec.axes) < 2:
            return None
        return spec.axes[0].name, spec.axes[1].name
    hm = [str(h) for h in heatmap]
    if len(hm) != 2:
        raise ParameterError(f"heatmap must name two axes X,Y, got {','.join(hm)!r}")
    x, y = spec.axis(hm[0]).name, spec.axis(hm[1]).name
    if x == y:
        raise ParameterError(f"heatmap needs two different axes, got {x} twice")
    return x, y


def render(spec, rows, ref_index, hm, prov, resumed, computed, wall, figures=None):
    """The result set of a sweep, ``{file name: text or figure bytes}``, rendered in memory (nothing written).

    ``sweep.csv``, ``summary.json``, ``report.md`` and the figures that ``figures`` draws (the report
    shows them).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    rows : list of dict
        Its CSV rows (:func:`sweep_rows`), every point.
    ref_index : tuple of int
        Per-axis index of the reference point.
    hm : (str, str) or None
        The heatmap axes (:func:`heatmap_axes`); None for a one-axis sweep.
    prov : dict
        The provenance record (:func:`hipslip_casadi.provenance.provenance`).
    resumed, computed : int
        Points taken from the journal and solved in this run (recorded in the summary).
    wall : float
        Wall time of the run (s), recorded in the summary.
    figures : callable, optional
        ``figures(spec, rows, ref_index, hm)`` returns ``{file name: figure bytes}``, written with the rest
        (:func:`hipslip_casadi.presentation.sweep_figures` draws those of ``hipslip sweep``); default None:
        no figure. The analysis draws nothing itself: the drawing belongs to the presentation above it.
    """
    from ..io import csv_text, json_text

    columns = [f"i_{n}" for n in spec.names] + csv_columns(spec)
    files = {"sweep.csv": csv_text(rows, columns)}
    ok = [r for r in rows if r["status"] == VERIFIED]
    ref_id = int(np.ravel_multi_index(ref_index, spec.shape))
    ref_row = next(r for r in rows if r["point"] == ref_id)
    tolerance = GaitOptions().residual_tolerance  # every backend's (the verification's): made once, not a row
    reasons = {}
    for r in rows:
        if r["status"] != VERIFIED:
            reasons[r["failure_type"]] = reasons.get(r["failure_type"], 0) + 1
    summary = {
        "kind": "sweep",
        "spec": spec.to_dict(),
        "spec_hash": spec.spec_hash(),
        "points": len(rows),
        "verified_gaits": len(ok),
        "failed": len(rows) - len(ok),
        "failures_by_type": reasons,
        "retried_points": sum(1 for r in rows if r["retries"]),
        "retry_attempts": sum(r["retries"] for r in rows),
        "recovered_points": sum(1 for r in rows if r["recovered"]),
        "max_residual": max((r["residual"] for r in ok), default=None),
        # a row is ok only with a verified gait; re-checked here on what the table holds
        "all_gaits_verified": all(r["residual"] is not None and math.isfinite(r["residual"])
                                  and r["residual"] <= tolerance for r in ok),
        "reference_point": {
            "index": {parameter_key(n): i for n, i in zip(spec.names, ref_index)},
            "values": {parameter_key(a.name): a.values[i] for a, i in zip(spec.axes, ref_index)},
            "status": ref_row["status"],
            "positive_work": ref_row.get("positive_work"),
            "definition": "percent_positive_work = 100 W / W_ref; reference: the grid point nearest the fixed "
                          "parameters unless chosen with reference",
        },
        "heatmap_axes": [parameter_key(n) for n in hm] if hm else None,
        "continuation": "lines along the last axis, each continued from its first point; first points continued "
                        "from the first point of the previous line (snake order); after a failure from the last "
                        "success on the chain, else the reference gait; then each point without a gait retried "
                        "from each of its verified grid neighbours and from the reference gait, in rounds (the "
                        "neighbours recovered in a round are the next round's starts), the first verified gait "
                        "kept",
        "run": {"resumed_points": resumed, "computed_points": computed, "wall_time": wall},
        "provenance": prov,
    }
    files["summary.json"] = json_text(summary)
    drawn = dict(figures(spec, rows, ref_index, hm)) if figures is not None else {}
    files.update(drawn)
    files["report.md"] = _report(spec, summary, rows, drawn)
    return files


#: How the report names a figure of the sweep by its file stem (others by their file name).
_FIGURE_TITLES = {"percent_positive_work": "% positive work", "max_multiplier": "max multiplier"}
#: Figure files a Markdown viewer shows in the page (the others, e.g. PDF, are listed).
_SHOWN = (".png", ".svg")


def _report(spec, summary, rows, figures):
    from ..provenance import provenance_markdown

    lines = [
        "# Parameter sweep", "",
        f"Backend {spec.backend}; spec hash `{summary['spec_hash'][:16]}`.", "",
        "## Provenance", "", *provenance_markdown(summary["provenance"]), "",
        "## Grid", "",
        "| axis | values | from | to |", "| --- | --- | --- | --- |",
    ]
    for a in spec.axes:
        vals = a.display_values
        lines.append(f"| {a.label} | {len(vals)} | {vals[0]:g} | {vals[-1]:g} |")
    fixed = ", ".join(f"landing_angle_deg = {math.degrees(v):g}" if k == "landing_angle" else f"{k} = {v:g}"
                      for k, v in spec.fixed) or "the defaults of Parameters (Table 1) and 3 m/s"
    lines += ["", f"Fixed: {fixed}; damping model {spec.damping_model}. Lines of the continuation run along "
              f"{spec.axes[-1].name}.", "", "## Results", ""]
    text = f"{summary['points']} points: {summary['verified_gaits']} verified gaits"
    if summary["max_residual"] is not None:
        text += f" (max residual {summary['max_residual']:.2g})"
    text += f", {summary['failed']} without a gait"
    if summary["failures_by_type"]:
        text += " (" + ", ".join(f"{k}: {v}" for k, v in summary["failures_by_type"].items()) + ")"
    text += (f"; {summary['retried_points']} points without a gait on their continuation chain retried "
             f"({summary['retry_attempts']} solves from their verified neighbours and the reference gait), "
             f"{summary['recovered_points']} recovered")
    lines += [text + ".", ""]
    ref = summary["reference_point"]
    vals = ", ".join(f"{a.label} = {a.display_values[ref['index'][parameter_key(a.name)]]:g}" for a in spec.axes)
    if ref["positive_work"] is not None:
        lines += [f"% positive work is relative to the reference point {vals} "
                  f"(W_ref = {ref['positive_work']:.6g} J per stride).", ""]
    else:
        lines += [f"The reference point {vals} has no gait, so % positive work is empty.", ""]
    ok = [r for r in rows if r["status"] == VERIFIED]
    if ok and ref["positive_work"] is not None:
        lo = min(ok, key=lambda r: r["percent_positive_work"])
        hi = max(ok, key=lambda r: r["percent_positive_work"])

        def where(r):
            return ", ".join(f"{a.label} = {a.display_values[r[f'i_{a.name}']]:g}" for a in spec.axes)

        lines += [f"* lowest % positive work {lo['percent_positive_work']:.1f} at {where(lo)}",
                  f"* highest {hi['percent_positive_work']:.1f} at {where(hi)}"]
    if ok:
        lines += [f"* open-loop stable (max |mu| < 1): {sum(1 for r in ok if r['stable'])} of {len(ok)}; "
                  f"regulated stable: {sum(1 for r in ok if r['regulated_stable'])} of {len(ok)}", ""]
    shown = set()
    for name in figures:
        stem, ext = os.path.splitext(name)
        if ext in _SHOWN and stem not in shown:
            shown.add(stem)
            lines += [f"![{_FIGURE_TITLES.get(stem, name)}]({name})", ""]
    listed = ", ".join(f"`{name}`" for name in figures)
    lines += ["Files: `sweep.csv` (one row per point), `summary.json` (spec, reference point, provenance)"
              + (f"; figures {listed}" if listed else "") + ".", ""]
    return "\n".join(lines)
