"""Why the paper's Table 2 torques differ from the fixed-point torques: ``hipslip study torque-gap``.

Its own study (results in ``results/torque-gap/``), apart from the Teunissen study, whose report points to
it: the Teunissen study (the main job) then solves its 40 gaits without the investigation's 400 regulated
torque solves on top.

What is computed, for the 40 Table 2 cases (10 conditions x 4 stiffness settings):

1. **Alternative per-stride speed measures.** For each definition the gait
   equations are solved with the speed equation replaced (touchdown velocity
   repeats, liftoff at the first zero of eq 11, *definition* = 3 m/s); every
   gait is verified (the core stride map's periodicity and liftoff residuals
   <= 1e-9, the speed equation <= 1e-9, the vertical force positive through
   stance, a flight that clears the ground), then torque and % positive work
   (relative to 100/100 of the same setting and definition) are compared with
   the paper. Measures that are identical on a periodic gait (liftoff to
   liftoff, mid-stance to mid-stance, apex to apex, foot placement to foot
   placement; vx at liftoff or averaged over touchdown and liftoff, which
   equals vx at touchdown because flight keeps vx) are not solved separately.
2. **Regulation.** The paper's regulator (torque re-solved each stride for
   3 m/s touchdown to touchdown, :func:`hipslip_casadi.simulation.simulate`
   with ``regulator="solve"``) is run for every case from its fixed point with
   the torque and touchdown vy 5% higher, and the torque read off after N
   strides is compared with the fixed point.
3. **Equivalent parameters.** The open-loop periodic gait at the paper's
   torque: its stride-average speed, and the landing angle that would give the
   paper's torque at 3 m/s.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np

from hipslip_casadi import (
    GaitEquations,
    LiftoffRule,
    SpeedMeasure,
    get_stride_map,
    solve_gait,
)
from hipslip_casadi.exceptions import GaitNotFoundError, ResidualToleranceError
from hipslip_casadi.gait import STRIDE_AVERAGE
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.loaders import read_table
from hipslip_casadi.presentation import figure_files, PAPER_LINE, PRINT_WIDTH, setting_style, styled
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.simulation import simulate
from hipslip_casadi.study import provenance, provenance_markdown, solve_cases

from . import teunissen_cases as T

__all__ = ["DEFINITIONS", "EQUATIONS", "MEASURE_COLUMNS", "REGULATION_COLUMNS", "PAPER_TORQUE_COLUMNS",
           "torque_gap_results", "table_rows", "report", "run"]

SPEED = T.SPEED
TOLERANCE = 1e-9
#: Strides after which the regulated simulation's torque is read off.
TRANSIENT_STRIDES = (1, 2, 3, 5, 10)
#: Relative perturbation of the torque and touchdown vy at the start of the regulated simulations.
PERTURB = 0.05

#: name -> (label, equation text); "stride" is the paper's stated definition (our fixed point).
DEFINITIONS = {
    "stride": ("touchdown to touchdown (paper's definition, our fixed point)", "step length / stride time"),
    "stance_mean_vx": ("mean horizontal velocity over stance", "(x_lo - x_td) / T_s"),
    "stance_mean_speed": ("mean speed over stance", "∫ ‖v‖ dt / T_s over stance"),
    "stride_mean_speed": ("mean speed over the stride", "∫ ‖v‖ dt / stride time"),
    "touchdown_vx": ("horizontal touchdown velocity (= flight vx = mean of vx at touchdown and liftoff)", "vx_td"),
    "touchdown_speed": ("touchdown speed v0", "‖v_td‖"),
    "liftoff_leg_force": ("stride average, liftoff read as leg force F_L = 0 instead of eq (11)",
                          "step length / stride time"),
}

#: The measures evaluated on the gaits at the paper's torques (the leg-force reading is a liftoff rule, not a measure).
MEASURES = [name for name in DEFINITIONS if name != "liftoff_leg_force"]

define(
    Field("speed_measure", "", "str", "The per-stride speed measure held at 3 m/s (a key of the torque-gap "
                                      "study's DEFINITIONS; 'stride' is the paper's own, our fixed point)."),
    Field("percent_work_this_measure", "%", "float", "Positive work relative to 100/100 of the same setting, "
                                                     "under the same speed measure."),
    *(Field(f"regulated_torque_deviation_after_{n}", "%", "float",
            f"Torque of the regulated simulation after {n} stride{'s' if n > 1 else ''} (started with the "
            f"torque and touchdown vy {100 * PERTURB:g}% higher) relative to the fixed point."
            ) for n in TRANSIENT_STRIDES),
    Field("speed_at_paper_torque", "m/s", "float", "Stride-average speed of the open-loop periodic gait at the "
                                                   "paper's torque."),
    Field("percent_work_at_paper_torque", "%", "float", "Its positive work relative to 100/100 of the same "
                                                        "setting (same construction)."),
    Field("landing_angle_at_paper_torque_deg", "deg", "float", "The landing angle whose 3 m/s gait has the "
                                                               "paper's torque."),
    Field("percent_work_at_paper_torque_beta", "%", "float", "That gait's positive work relative to "
                                                                      "100/100 of the same setting (same "
                                                                      "construction)."),
    *(Field(f"{name}_at_paper_torque", "m/s", "float", f"Speed measure '{name}' on the open-loop gait at the "
                                                       "paper's torque.") for name in MEASURES if name != "stride"),
)
#: speed_measures.csv: one row per speed measure and case with a gait under it.
MEASURE_COLUMNS = ["speed_measure", "condition", "setting", "torque", "paper_torque", "torque_deviation_percent",
                   "percent_work_this_measure", "percent_work_deviation", "residual"]
#: regulation.csv: one row per case, the regulated torque after 1, 2, 3, 5, 10 strides.
REGULATION_COLUMNS = ["condition", "setting", "torque",
                      *(f"regulated_torque_deviation_after_{n}" for n in TRANSIENT_STRIDES)]
#: paper_torque_gaits.csv: one row per case, the model's gaits at the paper's torque.
PAPER_TORQUE_COLUMNS = ["condition", "setting", "paper_torque", "speed_at_paper_torque",
                        "percent_work_at_paper_torque", "landing_angle_at_paper_torque_deg",
                        "percent_work_at_paper_torque_beta",
                        *(f"{n}_at_paper_torque" for n in MEASURES if n != "stride")]  # stride: the speed
NAME = "torque-gap"
study_table(NAME, "speed_measures.csv", "The 40 cases solved with each per-stride speed measure held at 3 m/s.",
            *MEASURE_COLUMNS)
study_table(NAME, "regulation.csv", f"The paper's regulator run from each fixed point, {100 * PERTURB:g}% off.",
            *REGULATION_COLUMNS)
study_table(NAME, "paper_torque_gaits.csv", "The model's gaits at the paper's torques: speed, landing angle, "
                                            "% work.", *PAPER_TORQUE_COLUMNS)


# the speed measures and the liftoff rule, as hooks of the library's gait equations (module-level functions)
def _speed_integrand(z, tau, P, q):
    return ca.sqrt(z[2] ** 2 + z[3] ** 2)


def _stance_mean_vx(stride, P):
    return (stride["liftoff_state"][0] - stride["touchdown_state"][0]) / stride["stance_time"]


def _stance_mean_speed(stride, P):
    return stride["speed_quadrature"] / stride["stance_time"]


def _stride_mean_speed(stride, P):
    """(∫‖v‖ over stance + ∫|v| over the ballistic flight) / stride time."""
    a, b = stride["liftoff_state"][2], stride["liftoff_state"][3]
    g, tf = P.gravity, stride["flight"]["flight_time"]

    def prim(u):  # ∫ sqrt(a^2 + u^2) du
        return (u * ca.sqrt(a**2 + u**2) + a**2 * ca.asinh(u / a)) / 2

    return (stride["speed_quadrature"] + (prim(b) - prim(b - g * tf)) / g) / stride["stride_time"]


def _touchdown_vx(stride, P):
    return stride["touchdown_velocity"][0]


def _touchdown_speed(stride, P):
    vx, vy = stride["touchdown_velocity"]
    return ca.sqrt(vx**2 + vy**2)


def _leg_force(q):
    return q["F_L"]


#: The gait equations of each definition: the library's, with the speed measure or the liftoff rule replaced.
EQUATIONS = {
    "stride": GaitEquations(),
    "stance_mean_vx": GaitEquations(speed_measure=SpeedMeasure("stance_mean_vx", "mean vx over stance (m/s)",
                                                               _stance_mean_vx)),
    "stance_mean_speed": GaitEquations(speed_measure=SpeedMeasure(
        "stance_mean_speed", "mean speed over stance (m/s)", _stance_mean_speed, _speed_integrand)),
    "stride_mean_speed": GaitEquations(speed_measure=SpeedMeasure(
        "stride_mean_speed", "mean speed over the stride (m/s)", _stride_mean_speed, _speed_integrand)),
    "touchdown_vx": GaitEquations(speed_measure=SpeedMeasure("touchdown_vx", "touchdown vx (m/s)", _touchdown_vx)),
    "touchdown_speed": GaitEquations(speed_measure=SpeedMeasure("touchdown_speed", "touchdown speed (m/s)",
                                                                _touchdown_speed)),
    "liftoff_leg_force": GaitEquations(liftoff_rule=LiftoffRule("leg_force", "leg force at liftoff (body weights)",
                                                                _leg_force)),
}
assert EQUATIONS["liftoff_leg_force"].speed_measure is STRIDE_AVERAGE


def _solve_definition(name, gait):
    """The gait of one case under definition ``name``, solved from the case's fixed point and verified."""
    return solve_gait(gait.parameters, SPEED, initial_guess=gait.guess(), equations=EQUATIONS[name])


def _measure(name, gait):
    """The value of speed measure ``name`` on a gait of the paper's equations (m/s)."""
    sm = get_stride_map(equations=EQUATIONS[name])
    return float(sm.evaluate(gait.unknowns(), gait.model.vector(gait.parameters), 0.0)["residual"][2])


def _at_torque(gait, name, target, lo, hi):
    """The gait of the family through ``gait`` along parameter ``name`` ("speed" or "landing_angle") whose torque
    is ``target``: a secant iteration on the parameter, each gait solved (and verified) from the last."""
    def solve(x, start):
        if name == "speed":
            return solve_gait(gait.parameters, x, initial_guess=start)
        return solve_gait(gait.parameters.replace(landing_angle=x), gait.speed, initial_guess=start)

    x0 = gait.speed if name == "speed" else gait.parameters.landing_angle
    g0 = gait
    x1 = x0 + (hi - lo) * 1e-3
    g1 = solve(x1, g0)
    for _ in range(40):
        f0, f1 = g0.torque - target, g1.torque - target
        if abs(f1) <= 1e-9 * abs(target):
            return x1, g1
        x2 = x1 - f1 * (x1 - x0) / (f1 - f0)
        x2 = min(max(x2, lo), hi)
        x0, g0, x1, g1 = x1, g1, x2, solve(x2, g1)
    raise ResidualToleranceError(f"no gait at the torque {target:g} N m along {name}",
                                 best_residual=abs(g1.torque - target))


def _stats(values):
    a = np.asarray(values, float)
    return float(a.mean()), float(a[np.argmax(np.abs(a))])


def torque_gap_results(gaits=None):
    """Every number of the study, as a dict (see :func:`report` and :func:`table_rows`).

    Parameters
    ----------
    gaits : dict, optional
        The 40 fixed-point gaits of the Teunissen study, ``{(condition, setting): GaitResult}``
        (:func:`hipslip_casadi.study.solve_cases` of :func:`hipslip_studies.teunissen2007.cases`).
        Solved when omitted. Some of them (each setting with its 100/100 case, the reference of its
        % work) give the investigation of those cases alone, case for case the same numbers; the
        report's words assume all 40.
    """
    gaits = solve_cases(T.cases()) if gaits is None else gaits
    rows = T.table_rows(gaits)
    conds = {c["condition"]: c for c in T.paper_table()}
    by = {(r["condition"], r["setting"]): r for r in rows}
    keys = [(c, s) for s in T.SETTINGS for c in conds if (c, s) in by]
    settings = [s for s in T.SETTINGS if any(k[1] == s for k in keys)]
    results = {"definitions": {}, "transient": {}, "equivalent": {}}
    failed = results["failed"] = {}
    # 1. speed measures
    for name in DEFINITIONS:
        sol = {}
        for key in keys:
            r = by[key]
            if name == "stride":
                w, res, W = gaits[key].unknowns(), float(r["residual"]), float(r["positive_work"])
            else:
                try:
                    g = _solve_definition(name, gaits[key])
                except GaitNotFoundError as err:  # no physical gait under this measure
                    failed.setdefault(name, []).append((key, str(err)))
                    continue
                w, res, W = g.unknowns(), g.residual, g.positive_work
            sol[key] = (w, res, W)
        per_case = []
        for key in keys:
            if key not in sol or ("100/100", key[1]) not in sol:
                continue
            w, res, W = sol[key]
            col = T.SETTINGS[key[1]][2]
            paper_tau = conds[key[0]][f"paper_torque_{col}"]
            paper_pct = conds[key[0]][f"paper_work_{col}"]
            pct = 100.0 * W / sol[("100/100", key[1])][2]
            per_case.append({"condition": key[0], "setting": key[1], "torque": float(w[0]), "paper_torque": paper_tau,
                             "torque_deviation_percent": 100.0 * (w[0] - paper_tau) / paper_tau,
                             "percent_work": pct, "percent_work_deviation": pct - paper_pct, "residual": res})
        td = [c["torque_deviation_percent"] for c in per_case]
        wd = [c["percent_work_deviation"] for c in per_case]
        results["definitions"][name] = {
            "cases": per_case,
            "torque_mean": _stats(td)[0], "torque_max": _stats(td)[1],
            "torque_mean_abs": float(np.mean(np.abs(td))),
            "work_mean": _stats(wd)[0], "work_max": _stats(wd)[1],
            "residual_max": max(c["residual"] for c in per_case),
            "n_cases": len(per_case),
        }
    # 2. regulation transients: every case from its fixed point with torque and touchdown vy PERTURB higher
    worst = {n: 0.0 for n in TRANSIENT_STRIDES}
    signed = {n: [] for n in TRANSIENT_STRIDES}
    transient_cases = []
    for key in keys:
        r = by[key]
        params = T.parameters(conds[key[0]], key[1])
        sim = simulate(params, max(TRANSIENT_STRIDES), (r["touchdown_vx"], r["touchdown_vy"] * (1 + PERTURB)),
                       r["torque"] * (1 + PERTURB), regulator="solve", speed=SPEED)
        case = {"condition": key[0], "setting": key[1], "torque": r["torque"]}
        for n in TRANSIENT_STRIDES:
            dev = 100.0 * (sim.strides[n - 1].torque / r["torque"] - 1.0)
            signed[n].append(dev)
            worst[n] = max(worst[n], abs(dev))
            case[f"regulated_torque_deviation_after_{n}"] = dev
        transient_cases.append(case)
    # the dominant multiplier of the regulated map, which sets the transient's sign pattern and decay
    mu = [complex(by[k]["regulated_multiplier_1_re"], by[k]["regulated_multiplier_1_im"]) for k in keys]
    results["regulated_multiplier"] = {
        "min_modulus": min(abs(z) for z in mu), "max_modulus": max(abs(z) for z in mu),
        "n_negative_real": sum(1 for z in mu if z.real < 0), "n_real": sum(1 for z in mu if z.imag == 0.0),
        "max_angle_from_negative_axis_deg": max(math.degrees(math.atan2(abs(z.imag), -z.real)) for z in mu),
        "n_cases": len(mu)}
    results["transient"] = {"max_abs_percent": worst,
                            "mean_percent": {n: float(np.mean(v)) for n, v in signed.items()},
                            "n_higher": {n: int(sum(1 for d in v if d > 0)) for n, v in signed.items()},
                            "cases": transient_cases}
    # 3. the open-loop gait at the paper's torque: its speed, % work, and the equivalent landing angle
    eq = {"speed": {}, "landing_angle": {}}
    measures_at_paper = {}
    for key in keys:
        col = T.SETTINGS[key[1]][2]
        paper_tau = conds[key[0]][f"paper_torque_{col}"]
        for what, lo, hi in (("speed", 1.0, 6.0), ("landing_angle", 0.5, 1.5)):
            x, gait = _at_torque(gaits[key], what, paper_tau, lo, hi)
            eq[what][key] = (float(x), gait.positive_work)
            if what == "speed":
                # every speed measure on the gait at the paper's torque, and the band the torque's
                # rounding to 1 N m leaves (slope between our 3 m/s gait and this one)
                meas = {name: _measure(name, gait) for name in MEASURES}
                slope = (x - SPEED) / (paper_tau - gaits[key].torque)
                measures_at_paper[key] = (meas, 0.5 * abs(slope))
    paper_cases = {k: {"condition": k[0], "setting": k[1],
                       "paper_torque": conds[k[0]][f"paper_torque_{T.SETTINGS[k[1]][2]}"]} for k in keys}
    for what in eq:
        vals = eq[what]
        pct = {k: 100.0 * vals[k][1] / vals[("100/100", k[1])][1] for k in keys}
        for k in keys:
            if what == "speed":
                paper_cases[k].update(speed_at_paper_torque=vals[k][0], percent_work_at_paper_torque=pct[k])
            else:
                paper_cases[k].update(landing_angle_at_paper_torque_deg=math.degrees(vals[k][0]),
                                      percent_work_at_paper_torque_beta=pct[k])
        paper_pct = {k: conds[k[0]][f"paper_work_{T.SETTINGS[k[1]][2]}"] for k in keys}
        wd = [pct[k] - paper_pct[k] for k in keys]
        xs = [vals[k][0] for k in keys]
        if what == "landing_angle":
            xs = [math.degrees(x) for x in xs]
        results["equivalent"][what] = {"min": min(xs), "max": max(xs), "mean": float(np.mean(xs)),
                                       "per_setting": {s: (min(x for k, x in zip(keys, xs) if k[1] == s),
                                                           max(x for k, x in zip(keys, xs) if k[1] == s))
                                                       for s in settings},
                                       "work_mean": _stats(wd)[0], "work_max": _stats(wd)[1]}
    for k in keys:
        paper_cases[k].update({f"{name}_at_paper_torque": v for name, v in measures_at_paper[k][0].items()
                               if name != "stride"})
    results["paper_torque_cases"] = [paper_cases[k] for k in keys]
    results["measures_at_paper_torque"] = {
        name: (min(measures_at_paper[k][0][name] for k in keys), max(measures_at_paper[k][0][name] for k in keys))
        for name in MEASURES}
    results["rounding_band"] = max(v[1] for v in measures_at_paper.values())
    return results


def table_rows(results):
    """The study's tables from :func:`torque_gap_results`: ``{file name: rows}``."""
    return {
        "speed_measures.csv": [{"speed_measure": name, **{k: c[k] for k in MEASURE_COLUMNS[1:] if k in c},
                                "percent_work_this_measure": c["percent_work"]}
                               for name, d in results["definitions"].items() for c in d["cases"]],
        "regulation.csv": results["transient"]["cases"],
        "paper_torque_gaits.csv": results["paper_torque_cases"],
    }


#: The speed measures' short names on the figure's axis.
SHORT_LABELS = {"stride": "stride\n(paper's)", "stance_mean_vx": "stance\nmean vx",
                "stance_mean_speed": "stance\nmean |v|", "stride_mean_speed": "stride\nmean |v|",
                "touchdown_vx": "touch-\ndown vx", "touchdown_speed": "touch-\ndown |v|",
                "liftoff_leg_force": "liftoff\nat $F_L$ = 0"}


@styled
def figure(tables):
    """The study's three findings from its tables (:func:`table_rows`), one panel each: the torque against the
    paper's under each speed measure, the regulated torque's deviation from the fixed point stride by stride
    (filled: above it, open: below; a line through each setting's median case), and the speed of the open-loop
    gait at the paper's torque."""
    fig = Figure(figsize=(PRINT_WIDTH, 6.0), layout="constrained")
    ax1, ax2, ax3 = fig.subplot_mosaic([["measure", "measure"], ["regulation", "open loop"]]).values()
    settings = list(T.SETTINGS)
    offset = {s: 0.12 * (i - (len(settings) - 1) / 2) for i, s in enumerate(settings)}
    names = list(DEFINITIONS)
    for r in tables["speed_measures.csv"]:
        st = setting_style(r["setting"])
        ax1.plot(names.index(r["speed_measure"]) + offset[r["setting"]], r["torque_deviation_percent"],
                 st.marker, color=st.color, ms=3, mfc="none", mew=0.7)
    ax1.axhline(0.0, **PAPER_LINE)
    ax1.set_xticks(range(len(names)), [SHORT_LABELS[n] for n in names])
    ax1.set_xlabel("per-stride speed measure (held at 3 m/s)")
    ax1.set_ylabel("torque − paper's (% of the paper's)")
    ax1.set_title("1. the speed measure")
    by_setting = {s: [] for s in settings}
    for r in tables["regulation.csv"]:
        st = setting_style(r["setting"])
        dev = np.array([r[f"regulated_torque_deviation_after_{n}"] for n in TRANSIENT_STRIDES])
        by_setting[r["setting"]].append(np.abs(dev))
        for n, d in zip(TRANSIENT_STRIDES, dev):  # each setting beside the others at every stride count
            ax2.plot(n + offset[r["setting"]], abs(d), st.marker, color=st.color, ms=3, mew=0.7,
                     mfc=st.color if d > 0 else "none")
    for s, devs in by_setting.items():  # the setting's median case, stride by stride
        if devs:
            ax2.plot(np.array(TRANSIENT_STRIDES) + offset[s], np.median(np.array(devs), axis=0), "-",
                     color=setting_style(s).color, lw=1.0)
    ax2.set_yscale("log")
    ax2.set_xticks(TRANSIENT_STRIDES)
    ax2.set_xlabel(f"strides simulated ({TRANSIENT_STRIDES[0]} to {TRANSIENT_STRIDES[-1]})")
    ax2.set_ylabel("|torque − fixed point| (%)")
    ax2.set_title("2. the paper's regulator")
    conds = [c["condition"] for c in T.paper_table()]
    for r in tables["paper_torque_gaits.csv"]:
        st = setting_style(r["setting"])
        ax3.plot(conds.index(r["condition"]) + offset[r["setting"]], r["speed_at_paper_torque"], st.marker,
                 color=st.color, ms=3, mfc="none", mew=0.7)
    ax3.axhline(SPEED, **PAPER_LINE)
    ax3.set_xticks(range(len(conds)), conds, rotation=90)
    ax3.set_xlabel("condition (% body mass / % body weight)")
    ax3.set_ylabel("stride-average speed (m/s)")
    ax3.set_title("3. open loop at the paper's torque")
    for ax in (ax1, ax2, ax3):
        ax.grid(True, which="major", axis="y")
    handles = [Line2D([], [], ls="none", marker=setting_style(s).marker, color=setting_style(s).color, mfc="none",
                      label=setting_style(s).label) for s in settings]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(settings), frameon=False)
    return fig


def report(results, prov):
    """The Markdown report: every number from ``results`` (:func:`torque_gap_results`), then the provenance
    ``prov`` (:func:`hipslip_casadi.study.provenance`)."""
    res = results
    d = res["definitions"]
    base = d["stride"]
    lines = [
        "# Why the paper's Table 2 torques are higher than our fixed points",
        "",
        "The 40 cases of the Teunissen study (`hipslip study teunissen2007`, results/teunissen2007/: 10 "
        f"mass/gravity conditions x 4 stiffness settings, {SPEED:g} m/s, c = {T.DAMPING:,.0f} Ns/m^2 bilinear "
        "damping), solved again here as the start of every computation below.",
        "",
        f"Our fixed-point torques are {-base['torque_mean']:.2f}% below the paper's Table 2 on average "
        f"(largest {base['torque_max']:+.2f}%), while % positive work agrees within "
        f"{abs(base['work_max']):.2f} points. We tested whether the way the per-stride speed is measured, or the "
        "stride-to-stride regulation itself, explains the gap (all 40 cases, computed by "
        "`hipslip_studies.torque_gap`, `hipslip study torque-gap`).",
        "",
        "## 1. Per-stride speed measure",
        "",
        "For each measure the gait equations were solved with the speed equation replaced by *measure* = 3 m/s "
        "(`hipslip_casadi.GaitEquations` with another `SpeedMeasure`, or `LiftoffRule` for the leg-force reading; "
        "touchdown velocity repeats, liftoff at the first zero of eq 11); every gait verified like every other "
        "(residuals ≤ 1e-9, an event-located re-simulation with liftoff at the first zero, a flight that clears "
        "the ground). Deviations are ours − paper; % work is relative to 100/100 of the same setting and measure.",
        "",
        "| speed measure = 3 m/s | formula | torque: mean dev. | torque: largest dev. | % work: mean dev. (points) "
        "| % work: largest dev. (points) | cases with a gait | max residual |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, (label, formula) in DEFINITIONS.items():
        s = d[name]
        lines.append(f"| {label} | {formula} | {s['torque_mean']:+.2f}% | {s['torque_max']:+.2f}% | "
                     f"{s['work_mean']:+.2f} | {s['work_max']:+.2f} | {s['n_cases']} | {s['residual_max']:.0e} |")
    best = min((n for n in DEFINITIONS if n != "stride"), key=lambda n: d[n]["torque_mean_abs"])
    es, ea = res["equivalent"]["speed"], res["equivalent"]["landing_angle"]
    mp, band = res["measures_at_paper_torque"], res["rounding_band"]
    tr, rm = res["transient"], res["regulated_multiplier"]
    odd = [n for n in TRANSIENT_STRIDES if n % 2]
    even = [n for n in TRANSIENT_STRIDES if not n % 2]
    offset = 100.0 * max(abs(es["min"] - SPEED), abs(es["max"] - SPEED)) / SPEED
    n_paper_higher = sum(1 for c in base["cases"] if c["torque_deviation_percent"] < 0)
    lines += [
        "",
        "Averaging touchdown to touchdown, liftoff to liftoff, mid-stance to mid-stance or apex to apex gives the "
        "same number on a periodic gait (each spans exactly one period), as does the distance between "
        "consecutive foot placements over the stride time; the horizontal velocity at liftoff, in flight, or "
        "averaged over touchdown and liftoff equals vx at touchdown (flight keeps vx, and the gait is periodic). "
        "Where a measure has fewer than 40 cases, its solution there is not a gait (it lifts off below touchdown "
        "height, or for the leg-force reading the force reaches zero before the imposed liftoff), and a setting "
        "whose 100/100 case has none drops out of the comparison.",
        "",
        f"The closest measure is *{DEFINITIONS[best][0]}*: mean |torque deviation| "
        f"{d[best]['torque_mean_abs']:.2f}% against {base['torque_mean_abs']:.2f}% for the paper's own definition, "
        f"but still {d[best]['torque_max']:+.2f}% at worst. No measure reproduces the torques case by case.",
        "",
        "## 2. The regulation itself",
        "",
        "With the paper's regulator (`simulate(..., regulator=\"solve\")`: the torque re-solved before every "
        "stride so that the stride's touchdown-to-touchdown average is 3 m/s) every case was simulated from its "
        f"fixed point with the torque and the touchdown vy {100 * PERTURB:g}% higher. The regulated simulation "
        "converges to the solver's fixed point (tests/test_simulation.py: torque within 1e-6 relative). "
        f"The dominant multiplier of the regulated map (largest modulus) has modulus {rm['min_modulus']:.2f}-"
        f"{rm['max_modulus']:.2f} over the {rm['n_cases']} cases and a negative real part in "
        f"{rm['n_negative_real']} of them ({rm['n_real']} real, the others complex pairs within "
        f"{rm['max_angle_from_negative_axis_deg']:.0f} deg of the negative real axis), "
        + ("so the transient's dominant part alternates in sign" if rm["n_negative_real"] == rm["n_cases"] else
           "so in most cases the transient's dominant part alternates in sign")
        + f" and, once only the dominant mode is left, shrinks per stride by its modulus (at most "
        f"{rm['max_modulus']:.2f}):",
        "",
        "| strides simulated | " + " | ".join(str(n) for n in TRANSIENT_STRIDES) + " |",
        "|---|" + "---|" * len(TRANSIENT_STRIDES),
        "| largest torque deviation from the fixed point | "
        + " | ".join(f"{tr['max_abs_percent'][n]:.2g}%" for n in TRANSIENT_STRIDES) + " |",
        "| cases whose torque is above the fixed point (of 40) | "
        + " | ".join(str(tr["n_higher"][n]) for n in TRANSIENT_STRIDES) + " |",
        "",
        "A torque read off after an odd number of strides is above the fixed point in "
        + ", ".join(f"{tr['n_higher'][n]}" for n in odd) + f" of the {rm['n_cases']} cases (after "
        + ", ".join(str(n) for n in odd) + " strides), after an even number in "
        + ", ".join(f"{tr['n_higher'][n]}" for n in even) + f" of {rm['n_cases']} (after "
        + ", ".join(str(n) for n in even)
        + f" strides), and within {tr['max_abs_percent'][5]:.2g}% after five strides: a finite "
        f"transient cannot make the paper's torques higher than ours in {n_paper_higher} of the 40 cases, by up to "
        f"{-base['torque_max']:.1f}%. The regulation itself does not explain the gap.",
        "",
        "## 3. What the paper's torques are in our model",
        "",
        f"Run open loop at the paper's torque, our model settles on periodic gaits whose % positive work deviates "
        f"from the paper's by {es['work_mean']:+.2f} points on average and {es['work_max']:+.2f} at worst (our 3 m/s "
        f"gaits: {base['work_mean']:+.2f} and {base['work_max']:+.2f}). The paper's (torque, % work) pairs are thus "
        "reproduced by our model's gaits at the paper's torques, but those gaits run at "
        f"{es['min']:.3f}-{es['max']:.3f} m/s (mean {es['mean']:.3f}) touchdown to touchdown; rounding the torques "
        f"to 1 N m accounts for at most ±{band:.4f} m/s. Each speed measure, evaluated on these gaits, spans:",
        "",
        "| speed measure on the gaits at the paper's torques | lowest (m/s) | highest (m/s) |",
        "|---|---|---|",
    ]
    for name, (lo, hi) in mp.items():
        lines.append(f"| {DEFINITIONS[name][0]} | {lo:.3f} | {hi:.3f} |")
    lines += [
        "",
        f"If the paper had held one of these measures at 3 m/s, its row would read 3.000 to within ±{band:.3f}; "
        f"none does: the narrowest spans {min(hi - lo for lo, hi in mp.values()):.3f} m/s. "
        "A landing angle other than 65 deg is no "
        f"better: the paper's torques at 3 m/s would need {ea['min']:.2f}-{ea['max']:.2f} deg and would then "
        f"miss its % work by up to {abs(ea['work_max']):.2f} points.",
        "",
        "## Conclusion",
        "",
        "Neither the speed measure nor the regulation explains the gap. The paper's regulator, run exactly, "
        "converges to our fixed point; no alternative per-stride speed measure held at 3 m/s reproduces the "
        "paper's torques; yet the paper's torques, run in our model, reproduce its % positive work to within "
        f"{max(abs(es['work_max']), abs(es['work_mean'])):.2f} points. The paper's gaits therefore look like gaits "
        f"of the same model whose average speed was {es['min']:.2f}-{es['max']:.2f} m/s rather than exactly 3 m/s, "
        f"i.e. the speed was held only to within {offset:.1f}% (for example a loose tolerance of the "
        "stride-to-stride solver or of the integration), which the paper does not report. The % positive work "
        f"agrees within {abs(base['work_max']):.2f} points regardless because it is a ratio within one stiffness "
        "setting and hardly depends on such an offset.",
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
        "",
        "Files: `speed_measures.csv` (section 1, case by case), `regulation.csv` (section 2), "
        "`paper_torque_gaits.csv` (section 3); their columns are in the output schema "
        f"(`study:{NAME}/FILE.csv`). `torque_gap.png`: the three sections' findings case by case "
        "(section 2: a filled marker above the fixed point, an open one below).",
    ]
    return "\n".join(lines) + "\n"


def redraw(out_dir=f"results/{NAME}", *, figure_output=None):
    """The figure drawn again from the tables in ``out_dir`` (nothing is solved): ``{file name: bytes}`` in the
    formats and dpi of ``figure_output`` (``hipslip study torque-gap --redraw`` writes them)."""
    tables = {name: read_table(Path(out_dir) / name, f"study:{NAME}/{name}")
              for name in ("speed_measures.csv", "regulation.csv", "paper_torque_gaits.csv")}
    return figure_files({"torque_gap": figure(tables)}, figure_output)


def run(out_dir=f"results/{NAME}", *, options=None, progress=None, command=None, figure_output=None):
    """Solve the 40 Teunissen gaits, run the investigation and write its tables, figure and report into
    ``out_dir``.

    Nothing is written unless every computation completes (a case without a gait under another speed
    measure is counted in the report, not an error); each file is written atomically.

    Parameters
    ----------
    out_dir : str or path
        The results folder.
    options : SolverOptions, optional
        Options of the 40 fixed-point solves.
    progress : callable, optional
        ``progress(i, n, case, gait)`` after each of the 40 solves.
    command : str, optional
        The command line, for the provenance.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    results = torque_gap_results(solve_cases(T.cases(), options=options, progress=progress))
    columns = {"speed_measures.csv": MEASURE_COLUMNS, "regulation.csv": REGULATION_COLUMNS,
               "paper_torque_gaits.csv": PAPER_TORQUE_COLUMNS}
    tables = table_rows(results)
    files = {name: csv_text(rows, columns[name]) for name, rows in tables.items()}
    files.update(figure_files({"torque_gap": figure(tables)}, figure_output))
    files["report.md"] = report(results, provenance(command))
    return write_files(out_dir, files)
