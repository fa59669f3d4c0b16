"""The results of a sweep: tidy CSV rows, ``summary.json`` and ``report.md``, with the figures its caller draws.

The figures (heatmaps or line plots) are the presentation's
(:func:`hipslip_casadi.presentation.sweep_figures`): :func:`render` takes them as a callable, so that this
analysis imports nothing above it.
"""

from __future__ import annotations

import itertools
import math
import os

import numpy as np

from ..exceptions import ParameterError
from ..gait.options import GaitOptions
from ..parameters import NOMINAL_GRAVITY, NOMINAL_MASS
from ..gait.walking import WALKING_GAIT_COLUMNS, WALKING_GAIT_FIELDS, walking_gait_columns
from ..schema import FAILED, VERIFIED, Schema, parameter_key, register, schema, use
from .journal import RETRY_FIELD, gait_from_record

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
_POINT_COLUMNS = ["status", "failure_type", "failure_reason", "warm_start", "retries", "recovered"]
#: CSV columns after the per-axis index columns ``i_<axis>``. No timing: a rerun of a sweep gives the same table
#: (the run's wall time is in the summary's ``run``).
CSV_COLUMNS = ["point", "line", *_PARAM_COLUMNS, *_POINT_COLUMNS, *_GAIT_COLUMNS]
#: The parameters of a walking sweep's rows: no damping (0), no speed among them (the gait's mean speed is measured:
#: a gait column); the energy each gait is solved at.
_WALKING_PARAM_COLUMNS = [*(c for c in _PARAM_COLUMNS if c not in ("damping", "damping_model", "speed")), "energy"]
#: CSV columns of a walking sweep (schema ``"walking_sweep_row"``) after the per-axis index columns ``i_<axis>``:
#: the gait columns those of a walking family (:data:`~hipslip_casadi.gait.walking.WALKING_GAIT_COLUMNS`).
WALKING_CSV_COLUMNS = ["point", "line", *_WALKING_PARAM_COLUMNS, *_POINT_COLUMNS, *WALKING_GAIT_COLUMNS]
register(Schema(
    "walking_sweep_row", "sweep.csv of hipslip sweep --model spring-mass-walking",
    "One grid point of a walking sweep: its parameters, its status and, when it has a verified walking step, the "
    "step. Gait columns are empty for a point without a gait.",
    use("i_{axis}", "point", "line", *_WALKING_PARAM_COLUMNS, "{extra_parameter}", *_POINT_COLUMNS,
        *WALKING_GAIT_FIELDS), table=True))
register(Schema(
    "walking_sweep", "hipslip sweep --json (with rows), summary.json of hipslip sweep --model spring-mass-walking",
    "A walking sweep's summary; its points are in sweep.csv (and in rows with --json, schema walking_sweep_row).",
    schema("sweep").fields))



def csv_columns(spec):
    """:data:`CSV_COLUMNS`, with the model's own parameters after the speed (a walking sweep's
    :data:`WALKING_CSV_COLUMNS`, with them after the energy).

    Parameters
    ----------
    spec : SweepSpec
        Whose model's extra parameters are added.
    """
    extra = [sp.name for sp in spec.model.extra_parameters]
    if spec.walking:  # a walking step's columns, the model's own parameters after the energy
        i = WALKING_CSV_COLUMNS.index("energy") + 1
        return WALKING_CSV_COLUMNS[:i] + extra + WALKING_CSV_COLUMNS[i:]
    i = CSV_COLUMNS.index("speed") + 1
    columns = CSV_COLUMNS[:i] + extra + CSV_COLUMNS[i:]
    if spec.given == "energy":  # the target energy after the (measured) speed, the slope at fixed energy after stable
        columns.insert(columns.index("speed") + 1, "energy")
        columns.insert(columns.index("regulated_stable") + 1, "apex_map_slope")
    return columns


def _reference_work(ref):
    """W_ref of ``percent_positive_work``: the positive work of the reference point's record ``ref`` (NaN without
    a gait, or for a conservative gait: it does no work)."""
    if ref is not None and ref["status"] == "ok" and "positive_work" not in ref["gait"]:
        return float("nan")  # a walking step: no work either
    w_ref = ref["gait"]["positive_work"] if ref is not None and ref["status"] == "ok" else float("nan")
    if ref is not None and ref["status"] == "ok" and ref["gait"]["apex_map_slope"] is not None:
        w_ref = float("nan")  # a conservative reference does no work: no percentage of it
    return w_ref


def _status_columns(pid, rec, retries):
    """The columns of a row that say what became of point ``pid`` (status ... recovered), from its record."""
    return {
        "status": VERIFIED if rec["status"] == "ok" else FAILED, "failure_type": rec["failure_type"],
        "failure_reason": rec["failure_reason"],
        "warm_start": "reference" if rec.get("warm_start") is None else rec["warm_start"],
        "retries": rec[RETRY_FIELD]["attempts"] if RETRY_FIELD in rec else (retries or {}).get(pid, 0),
        "recovered": RETRY_FIELD in rec,
    }


def _point_columns(spec, plan, pid, params, damping_model):
    """The first columns of point ``pid``'s row: its grid indices, id, line and parameters (the damping and
    ``damping_model`` only where given: a walking sweep's legs are springs)."""
    row = {f"i_{a.name}": i for a, i in zip(spec.axes, plan.index(pid))}
    row.update({"point": pid, "line": plan.line(pid), "mass": params.mass, "mass_factor": params.mass / NOMINAL_MASS,
                "gravity": params.gravity, "gravity_factor": params.gravity / NOMINAL_GRAVITY,
                "stiffness": params.stiffness, "relative_stiffness": params.relative_stiffness})
    if damping_model is not None:
        row.update({"damping": params.damping, "damping_model": damping_model})
    row.update({"leg_length": params.leg_length, "landing_angle_deg": params.landing_angle_deg})
    return row


def _walking_row(spec, plan, pid, rec, params, energy, retries):
    """The CSV row of point ``pid`` of a walking sweep (see :data:`WALKING_CSV_COLUMNS`): the step's columns are
    those of the WalkingGait its record rebuilds (:func:`~hipslip_casadi.gait.walking.walking_gait_columns`)."""
    row = _point_columns(spec, plan, pid, params, None)
    row.update({"energy": energy, **{sp.name: spec.model.value(params, sp.name) for sp in spec.model.extra_parameters},
                **_status_columns(pid, rec, retries)})
    if rec["gait"] is not None:
        row.update(walking_gait_columns(gait_from_record(rec["gait"], spec.equations)))
    return row


def _row(spec, plan, pid, rec, params, speed, w_ref, retries):
    """The CSV row of point ``pid`` (see :data:`CSV_COLUMNS`) from its record and inputs."""
    if spec.walking:
        return _walking_row(spec, plan, pid, rec, params, speed, retries)
    energy_given = spec.given == "energy"
    row = _point_columns(spec, plan, pid, params, spec.damping_model)
    row.update({
        "speed": math.nan if energy_given else speed,
        **({"energy": speed} if energy_given else {}),
        **{sp.name: spec.model.value(params, sp.name) for sp in spec.model.extra_parameters},
        **_status_columns(pid, rec, retries),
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
    return row


def sweep_rows(spec, plan, records, ref_index, inputs=None, retries=None):
    """Tidy CSV rows, one per point by id (see :data:`CSV_COLUMNS`); ``inputs`` caches ``spec.point_inputs``.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    plan
        Its continuation plan (the runner's): each point id's per-axis ``index(id)`` and ``line(id)``.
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
    w_ref = _reference_work(records.get(ref_id))
    rows = []
    for pid in sorted(records):
        params, speed = inputs[pid] if inputs is not None else spec.point_inputs(plan.index(pid))
        rows.append(_row(spec, plan, pid, records[pid], params, speed, w_ref, retries))
    return rows


#: Rows turned into CSV text and written at a time by :func:`write_rows`.
ROWS_CHUNK = 4096


def figure_ids(spec, ref_index, hm):
    """The point ids of the rows the figures show, in point order: the slice of the grid through the reference
    point along the heatmap axes ``hm`` (every point of a one-axis sweep, or without heatmap axes).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    ref_index : tuple of int
        Per-axis index of the reference point.
    hm : (str, str) or None
        The heatmap axes (:func:`heatmap_axes`).
    """
    names = spec.names
    shown = range(len(names)) if hm is None else [names.index(spec.axis(n).name) for n in hm]
    ranges = [range(n) if k in shown else [ref_index[k]] for k, n in enumerate(spec.shape)]
    return [int(np.ravel_multi_index(index, spec.shape)) for index in itertools.product(*ranges)]


def figure_rows(spec, plan, read, ref_index, hm, retries=None):
    """The rows the figures show (:func:`figure_ids`), each the row :func:`write_rows` writes for its point:
    what a sweep's figures are drawn from while its CSV is written (:func:`hipslip_casadi.sweep.run_sweep`).

    Parameters
    ----------
    spec, plan, read, ref_index, hm, retries
        As in :func:`write_rows`.
    """
    ids = figure_ids(spec, ref_index, hm)
    w_ref = _reference_work(read(int(np.ravel_multi_index(ref_index, spec.shape))))
    return [_row(spec, plan, pid, read(pid), params, speed, w_ref, retries)
            for pid, (params, speed) in zip(ids, plan.inputs(ids))]


class Tally:
    """What the summary, the report and the figures need of a sweep's rows, gathered row by row
    (:func:`write_rows`): counts, extremes, the reference row and the rows the figures show, not every row.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    ref_index : tuple of int
        Per-axis index of the reference point.
    hm : (str, str) or None
        The heatmap axes (:func:`heatmap_axes`); their slice through the reference point is kept for the
        figures (every row of a one-axis sweep).
    keep : bool
        Keep every row for the figures (the caller keeps them all anyway).
    """

    def __init__(self, spec, ref_index, hm, keep=False):
        self.points = self.verified = self.retried = self.attempts = self.recovered = 0
        self.stable = self.regulated_stable = 0
        self.reasons = {}
        self.max_residual = None
        self.all_verified = True
        self.lowest = self.highest = None  # the rows of the lowest and highest % positive work
        self.reference_row = None
        self.figure_rows = []
        self._figure_ids = None if keep else frozenset(figure_ids(spec, ref_index, hm))  # None: every row
        self._tolerance = GaitOptions().residual_tolerance  # every backend's (the verification's): made once
        self._ref_id = int(np.ravel_multi_index(ref_index, spec.shape))

    def add(self, row):
        """Count ``row`` (a :func:`sweep_rows` row), in point order."""
        self.points += 1
        if row["point"] == self._ref_id:
            self.reference_row = row
        if self._figure_ids is None or row["point"] in self._figure_ids:
            self.figure_rows.append(row)
        self.retried += bool(row["retries"])
        self.attempts += row["retries"]
        self.recovered += bool(row["recovered"])
        if row["status"] != VERIFIED:
            self.reasons[row["failure_type"]] = self.reasons.get(row["failure_type"], 0) + 1
            return
        self.verified += 1
        res = row["residual"]
        if self.max_residual is None or res > self.max_residual:
            self.max_residual = res
        # a row is ok only with a verified gait; re-checked here on what the table holds
        self.all_verified = self.all_verified and (res is not None and math.isfinite(res) and res <= self._tolerance)
        self.stable += bool(row["stable"])
        if "percent_positive_work" not in row:  # a walking step: no work, no regulated map
            return
        p = row["percent_positive_work"]
        if self.lowest is None or p < self.lowest["percent_positive_work"]:
            self.lowest = row
        if self.highest is None or p > self.highest["percent_positive_work"]:
            self.highest = row
        self.regulated_stable += bool(row["regulated_stable"])


def write_rows(path, spec, plan, read, ref_index, hm, retries=None, keep=False):
    """Stream the CSV rows of every point, in point order, into the file ``path`` (the text of
    :func:`hipslip_casadi.io.csv_text`, written and fsynced a chunk of :data:`ROWS_CHUNK` rows at a time);
    return (:class:`Tally`, kept) with ``kept`` the (record, row) of every point if ``keep``, else empty.

    Parameters
    ----------
    path : Path
        The file written.
    spec : SweepSpec
        The sweep.
    plan
        Its continuation plan (the runner's): ``index(id)``, ``line(id)`` and ``inputs(ids)``.
    read : callable
        ``read(point id)``: the point's journal record (:meth:`~hipslip_casadi.sweep.journal.Journal.read`).
    ref_index : tuple of int
        Per-axis index of the reference point.
    hm : (str, str) or None
        The heatmap axes (:func:`heatmap_axes`).
    retries : dict, optional
        ``{point id: starts tried}`` (as :func:`sweep_rows`).
    keep : bool
        Return every record and row; default False.
    """
    from ..io import csv_text

    columns = [f"i_{n}" for n in spec.names] + csv_columns(spec)
    ref_id = int(np.ravel_multi_index(ref_index, spec.shape))
    w_ref = _reference_work(read(ref_id))
    tally, kept = Tally(spec, ref_index, hm, keep), []
    n = spec.size
    with open(path, "w", encoding="utf-8", newline="") as fh:
        for start in range(0, n, ROWS_CHUNK):
            ids = range(start, min(n, start + ROWS_CHUNK))
            rows = []
            for pid, (params, speed) in zip(ids, plan.inputs(ids)):
                rec = read(pid)
                row = _row(spec, plan, pid, rec, params, speed, w_ref, retries)
                tally.add(row)
                rows.append(row)
                if keep:
                    kept.append((rec, row))
            text = csv_text(rows, columns)
            fh.write(text if start == 0 else text[text.index("\n") + 1:])  # the header once (no newline in it)
        if n == 0:  # pragma: no cover - a sweep has a point
            fh.write(csv_text([], columns))
        fh.flush()
        os.fsync(fh.fileno())
    return tally, kept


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


def render(spec, tally, ref_index, hm, prov, resumed, computed, wall, figures=None, drawn=None):
    """The result set of a sweep, ``{file name: text or figure bytes}``, rendered in memory (nothing written):
    ``summary.json``, ``report.md`` and the figures that ``figures`` draws (the report shows them); given the
    rows themselves, ``sweep.csv`` too. A sweep's rows are streamed to disk by :func:`write_rows`, which
    gathers the ``tally`` instead.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    tally : Tally or list of dict
        What :func:`write_rows` gathered from the rows, every point; or the rows (:func:`sweep_rows`), every
        point, held in memory.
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
        (:func:`hipslip_casadi.presentation.sweep_figures` draws those of ``hipslip sweep``); ``rows`` are those
        the figures show (the ``figure_rows`` of the tally). Default None: no figure. The analysis draws nothing
        itself: the drawing belongs to the presentation above it.
    drawn : dict, optional
        The figures' files already drawn by ``figures`` (from :func:`figure_rows`, while the rows were
        written); default None: ``figures`` draws them here.
    """
    from ..io import csv_text, json_text

    files = {}
    if not isinstance(tally, Tally):  # the rows, in memory
        rows, tally = list(tally), Tally(spec, ref_index, hm, keep=True)
        for row in rows:
            tally.add(row)
        files["sweep.csv"] = csv_text(rows, [f"i_{n}" for n in spec.names] + csv_columns(spec))
    ref_row = tally.reference_row
    summary = {
        "kind": "walking_sweep" if spec.walking else "sweep",
        "spec": spec.to_dict(),
        "spec_hash": spec.spec_hash(),
        "points": tally.points,
        "verified_gaits": tally.verified,
        "failed": tally.points - tally.verified,
        "failures_by_type": tally.reasons,
        "retried_points": tally.retried,
        "retry_attempts": tally.attempts,
        "recovered_points": tally.recovered,
        "max_residual": tally.max_residual,
        # a row is ok only with a verified gait; re-checked here on what the table holds
        "all_gaits_verified": tally.all_verified,
        "reference_point": {
            "index": {parameter_key(n): i for n, i in zip(spec.names, ref_index)},
            "values": {parameter_key(a.name): a.values[i] for a, i in zip(spec.axes, ref_index)},
            "status": ref_row["status"],
            "positive_work": ref_row.get("positive_work"),
            "definition": ("a walking step does no work: no percent_positive_work; reference: the grid point "
                           "nearest the fixed parameters (the model's preset) unless chosen with reference")
            if spec.walking else "percent_positive_work = 100 W / W_ref; reference: the grid point nearest the fixed "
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
    if drawn is None:
        drawn = dict(figures(spec, tally.figure_rows, ref_index, hm)) if figures is not None else {}
    files.update(drawn)
    files["report.md"] = _report(spec, summary, tally, drawn)
    return files


#: How the report names a figure of the sweep by its file stem (others by their file name).
_FIGURE_TITLES = {"percent_positive_work": "% positive work", "max_multiplier": "max multiplier"}
#: Figure files a Markdown viewer shows in the page (the others, e.g. PDF, are listed).
_SHOWN = (".png", ".svg")


def _report(spec, summary, tally, figures):
    from ..provenance import provenance_markdown

    lines = [
        "# Parameter sweep" + (f" of walking gaits ({spec.model.name})" if spec.walking else ""), "",
        f"Backend {spec.backend}; spec hash `{summary['spec_hash'][:16]}`.", "",
        "## Provenance", "", *provenance_markdown(summary["provenance"]), "",
        "## Grid", "",
        "| axis | values | from | to |", "| --- | --- | --- | --- |",
    ]
    for a in spec.axes:
        vals = a.display_values
        lines.append(f"| {a.label} | {len(vals)} | {vals[0]:g} | {vals[-1]:g} |")
    fixed = ", ".join(f"landing_angle_deg = {math.degrees(v):g}" if k == "landing_angle" else f"{k} = {v:g}"
                      for k, v in spec.fixed) or ("the model's preset" if spec.walking
                                                  else "the defaults of Parameters (Table 1) and 3 m/s")
    law = "" if spec.walking else f"; damping model {spec.damping_model}"  # a walker's legs are springs
    lines += ["", f"Fixed: {fixed}{law}. Lines of the continuation run along {spec.axes[-1].name}.", "",
              "## Results", ""]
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
    if spec.walking:  # no work, no regulated map: the return map's eigenvalues on the energy surface
        if tally.verified:
            lines += [f"* self-stable (both eigenvalues of the return map on the energy surface inside the unit "
                      f"circle): {tally.stable} of {tally.verified}", ""]
        lines += ["Figures: the mean walking speed only; the eigenvalues' modulus (column max_eigenvalue_modulus) "
                  "has no figure yet." if figures else "No figures: the rows are in sweep.csv.", ""]
    elif ref["positive_work"] is not None:
        lines += [f"% positive work is relative to the reference point {vals} "
                  f"(W_ref = {ref['positive_work']:.6g} J per stride).", ""]
    else:
        lines += [f"The reference point {vals} has no gait, so % positive work is empty.", ""]
    n_ok = 0 if spec.walking else tally.verified
    if n_ok and ref["positive_work"] is not None:
        lo, hi = tally.lowest, tally.highest

        def where(r):
            return ", ".join(f"{a.label} = {a.display_values[r[f'i_{a.name}']]:g}" for a in spec.axes)

        lines += [f"* lowest % positive work {lo['percent_positive_work']:.1f} at {where(lo)}",
                  f"* highest {hi['percent_positive_work']:.1f} at {where(hi)}"]
    if n_ok:
        lines += [f"* open-loop stable (max |mu| < 1): {tally.stable} of {n_ok}; "
                  f"regulated stable: {tally.regulated_stable} of {n_ok}", ""]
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
