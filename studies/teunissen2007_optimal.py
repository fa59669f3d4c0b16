"""The Teunissen et al. (2007) conditions under an optimal hip-torque profile.

For each of the 40 cases of :mod:`hipslip_studies.teunissen2007` (10 mass/
gravity conditions x 4 stiffness settings, 3 m/s) the constant-torque gait is
solved (each continued from its neighbour) and then the hip-torque profile
that minimises the positive torque work per stride (N = 40 piecewise-constant
intervals, |tau| <= 1000 N m, F_y >= 1e-3 body weights at the check points
inside stance), started from that constant-torque gait (which is feasible, so
the optimum cannot do more work). Every optimum is re-simulated independently
with the liftoff located at the first zero of eq (11). The nominal case is also
solved on N = 10-160 intervals (mesh convergence, Richardson extrapolation with
the observed order). The question: does the paper's conclusion, that a constant
relative stiffness Krel explains the metabolic trends, survive when the torque
is optimal instead of constant (paper section 4.3)?
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.presentation import figure_files, PRINT_WIDTH, setting_label, setting_style, styled
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.optimal_control import (
    NO_FLIGHT_TIME,
    OptimalGaitProblem,
    OptimizerOptions,
    OptimumLiftoffError,
    simulate_stride,
    solve_optimal_gait,
)
from hipslip_casadi.study import provenance, provenance_markdown, solve_cases
from hipslip_casadi.verdicts import FOLLOW_LIMIT, Z95, round_half_even
from hipslip_studies import teunissen2007
from hipslip_studies.reanalysis.normalisation import normalisation_summary, paper_conclusions
from hipslip_studies.teunissen2007 import SETTINGS, SPEED, cases, paper_table

INTERVALS = 40
FORCE_MARGIN = OptimalGaitProblem.vertical_force_margin  # body weights, the problem's default
PROFILE = "piecewise-constant"
OBJECTIVE = "positive-work"
TORQUE_BOUND = 1000.0  # N m
MESH = (10, 20, 40, 80, 160)  # doubling, so the finest three give an observed order and a Richardson limit
BOUNDS = (500.0, 2000.0)  # N m, sensitivity of the nominal optimum to the torque bound
COLUMNS = [
    "condition", "setting", "mass", "gravity", "stiffness", "relative_stiffness",
    "constant_torque", "constant_positive_work", "optimal_positive_work", "optimal_nlp_positive_work",
    "work_saving_percent", "percent_positive_work_constant", "percent_positive_work_optimal",
    "experimental_metabolic_mean", "experimental_metabolic_sem",
    "optimal_peak_torque", "optimal_min_torque", "optimal_bound_active_fraction", "optimal_late_burst",
    "constant_stance_time", "optimal_stance_time", "constant_flight_time", "optimal_flight_time",
    "constant_max_multiplier", "constant_stable", "constant_regulated_max_multiplier", "constant_regulated_stable",
    "optimal_touchdown_vx", "optimal_touchdown_vy", "optimal_damper_dissipation",
    "optimal_spring_energy_at_liftoff", "optimal_negative_work",
    "periodicity_error", "speed_error", "liftoff_force_error", "liftoff_time_error", "min_vertical_force",
    "solver_status", "ipopt_iterations",
]  # no timing (the report states IPOPT's wall time): a rerun gives the same table
MESH_COLUMNS = ["intervals", "positive_work", "nlp_positive_work", "change_from_previous", "observed_order",
                "richardson_limit", "error_to_limit_percent", "stance_time", "flight_time",
                "bound_active_fraction", "periodicity_error", "ipopt_iterations"]
define(
    Field("constant_positive_work", "J", "float", "Positive work of the constant-torque gait."),
    Field("optimal_positive_work", "J", "float", "Positive work of the optimal profile (re-simulated)."),
    Field("optimal_nlp_positive_work", "J", "float?", "The NLP's positive work."),
    Field("work_saving_percent", "%", "float", "100 (1 - optimal / constant positive work)."),
    Field("percent_positive_work_constant", "%", "float", "% positive work of 100/100, constant torque."),
    Field("percent_positive_work_optimal", "%", "float", "% positive work of 100/100, optimal torque."),
    Field("optimal_peak_torque", "N m", "float", "Largest torque of the optimal profile."),
    Field("optimal_min_torque", "N m", "float", "Smallest torque of the optimal profile."),
    Field("optimal_bound_active_fraction", "1", "float", "Share of the intervals at the torque bound."),
    Field("optimal_late_burst", "", "bool", "The profile reaches half the bound in the second half of stance."),
    Field("constant_stance_time", "s", "float", "Stance time, constant torque."),
    Field("optimal_stance_time", "s", "float", "Stance time, optimal torque."),
    Field("constant_flight_time", "s", "float", "Flight time, constant torque."),
    Field("optimal_flight_time", "s", "float", "Flight time, optimal torque."),
    Field("constant_max_multiplier", "1", "float", "Open-loop max |multiplier|, constant torque."),
    Field("constant_stable", "", "bool", "Open-loop stable, constant torque."),
    Field("constant_regulated_max_multiplier", "1", "float", "Regulated max |multiplier|, constant torque."),
    Field("constant_regulated_stable", "", "bool", "Regulated stable, constant torque."),
    Field("optimal_touchdown_vx", "m/s", "float", "Touchdown vx of the optimum."),
    Field("optimal_touchdown_vy", "m/s", "float", "Touchdown vy of the optimum."),
    Field("optimal_damper_dissipation", "J", "float", "Damper dissipation of the optimum."),
    Field("optimal_spring_energy_at_liftoff", "J", "float", "Spring energy at liftoff of the optimum."),
    Field("optimal_negative_work", "J", "float", "Negative torque work of the optimum."),
    Field("ipopt_iterations", "", "int", "IPOPT iterations."),
    Field("change_from_previous", "J", "float?", "positive_work minus that of the previous mesh."),
    Field("observed_order", "1", "float?", "Observed order of convergence of the last three meshes."),
    Field("richardson_limit", "J", "float?", "Richardson-extrapolated limit of positive_work."),
    Field("error_to_limit_percent", "%", "float", "100 (positive_work - limit) / limit."),
    Field("bound_active_fraction", "1", "float", "Share of the intervals at the torque bound."),
)
study_table("teunissen2007-optimal", "table.csv", "The 40 cases under the optimal hip-torque profile.", *COLUMNS)
study_table("teunissen2007-optimal", "mesh_convergence.csv", "Positive work of the optimum against the mesh.",
            *MESH_COLUMNS)


def _problem(params, **kw):
    base = dict(params=params, speed=SPEED, intervals=INTERVALS, profile=PROFILE, objective=OBJECTIVE,
                torque_bound=TORQUE_BOUND)
    base.update(kw)
    return OptimalGaitProblem(**base)


def _active_fraction(opt):
    """Share of stance time with |tau| within 0.1% of the bound."""
    tau = np.abs(np.asarray(opt.torque_profile.torque))
    return float(np.mean(tau >= 0.999 * opt.problem.torque_bound))


def force_noise(opt, options=None):
    """The largest change of F_y (N) that the solver's tolerance can produce: the torque of an optimum is
    determined to about sqrt(IPOPT's tol) of its scale (the bound; an objective converged to tol leaves the
    variables uncertain by its square root), and a torque change dtau moves F_y by at most dtau / l (the
    leg's tangential force), l >= the shortest leg in stance (bounded below by half the rest length).
    Far above the re-simulation's own noise (CVODES at 1e-12 relative)."""
    options = OptimizerOptions() if options is None else options
    return math.sqrt(options.tolerance) * opt.problem.torque_bound / (0.5 * opt.parameters.leg_length)


def stance_force_minima(opt, noise):
    """The local minima of F_y strictly inside stance (N) that exceed the solver's noise: the optimum
    re-simulated interval by interval (:func:`~hipslip_casadi.optimal_control.simulate_stride`, liftoff at
    the first zero of eq (11)); a minimum of the fine grid counts when its prominence (the smaller rise to
    the highest point on either side before the force falls below it again, touchdown and liftoff being
    the lowest) exceeds ``noise`` (:func:`force_noise`). A torque step of IPOPT's noise on a falling force
    makes a step of that size, which the re-simulation's jump rule reads as a minimum; it does not count here.

    Returns
    -------
    list of (float, float)
        (F_y at the minimum, its prominence), N, in stance order.
    """
    sim = simulate_stride(opt.parameters, opt.torque_profile, opt.touchdown_velocity)
    F = np.asarray(sim["F_y"], float)
    out = []
    for i in range(1, len(F) - 1):
        if not (F[i] <= F[i - 1] and F[i] <= F[i + 1] and (F[i] < F[i - 1] or F[i] < F[i + 1])):
            continue
        rise = []
        for side in (F[i - 1::-1], F[i + 1:]):
            lower = np.flatnonzero(side < F[i])
            seg = side[:lower[0]] if lower.size else side
            rise.append(float(seg.max()) - float(F[i]))
        if min(rise) > noise:
            out.append((float(F[i]), min(rise)))
    return out


def solve_all(options=None, progress=None):
    """Constant-torque gaits and optimal gaits of the 40 cases, keyed like :func:`teunissen2007.cases`."""
    cs = cases()
    gaits = solve_cases(cs, progress=None)
    optimal = {}
    for i, case in enumerate(cs):
        g = gaits[case.key]
        opt = solve_optimal_gait(_problem(case.params), warm_start=g, options=options)
        optimal[case.key] = opt
        if progress is not None:
            progress(i + 1, len(cs), case, g)
    return gaits, optimal


def table_rows(gaits, optimal):
    rows = []
    for cond in paper_table():
        name = cond["condition"]
        for setting in SETTINGS:
            g, o = gaits[(name, setting)], optimal[(name, setting)]
            g0, o0 = gaits[("100/100", setting)], optimal[("100/100", setting)]
            p = g.parameters
            tau = o.torque_profile.torque
            rows.append({
                "condition": name, "setting": setting, "mass": p.mass, "gravity": p.gravity,
                "stiffness": p.stiffness, "relative_stiffness": p.relative_stiffness,
                "constant_torque": g.torque, "constant_positive_work": g.positive_work,
                "optimal_positive_work": o.positive_work, "optimal_nlp_positive_work": o.nlp_positive_work,
                "work_saving_percent": 100.0 * (1.0 - o.positive_work / g.positive_work),
                "percent_positive_work_constant": 100.0 * g.positive_work / g0.positive_work,
                "percent_positive_work_optimal": 100.0 * o.positive_work / o0.positive_work,
                "experimental_metabolic_mean": cond["experimental_mean"],
                "experimental_metabolic_sem": cond["experimental_sem"],
                "optimal_peak_torque": max(tau), "optimal_min_torque": min(tau),
                "optimal_bound_active_fraction": _active_fraction(o),
                "optimal_late_burst": bool(max(tau[len(tau) // 2:]) >= 0.5 * o.problem.torque_bound),
                "constant_stance_time": g.stance_time, "optimal_stance_time": o.stance_time,
                "constant_flight_time": g.flight_time, "optimal_flight_time": o.flight_time,
                "constant_max_multiplier": g.max_multiplier, "constant_stable": g.stable,
                "constant_regulated_max_multiplier": g.regulated_max_multiplier,
                "constant_regulated_stable": g.regulated_stable,
                "optimal_touchdown_vx": o.touchdown_velocity[0], "optimal_touchdown_vy": o.touchdown_velocity[1],
                "optimal_damper_dissipation": o.damper_dissipation,
                "optimal_spring_energy_at_liftoff": o.spring_energy_at_liftoff,
                "optimal_negative_work": o.negative_work,
                "periodicity_error": o.periodicity_error, "speed_error": o.speed_error,
                "liftoff_force_error": o.liftoff_force_error, "liftoff_time_error": o.liftoff_time_error,
                "min_vertical_force": o.min_vertical_force,
                "solver_status": o.status, "ipopt_iterations": o.iterations, "ipopt_wall_time": o.ipopt_time,
            })
    return rows


def figures(rows):
    """Figures 3-5 with both torque models and the paper's values, keyed by file stem (one panel per setting)."""
    def both(by, s, conds):
        return [{"setting": s, "variant": "constant torque (the paper's model)",
                 "y": [by[(c, s)]["percent_positive_work_constant"] for c in conds]},
                {"setting": s, "variant": "optimal torque",
                 "y": [by[(c, s)]["percent_positive_work_optimal"] for c in conds]}]

    return teunissen2007.figures(rows, series=both)


@styled
def profiles_figure(optimal, gaits):
    """The optimal torque over stance of every case beside the constant torque: one panel per case.

    Small multiples, a row per condition and a column per setting, on one torque axis
    (N m, from 0 to the torque bound) and one time axis (ms from touchdown): the optimal
    torque filled in the setting's colour, the constant torque of the same case (``gaits``)
    dashed over its own stance, and both liftoffs marked.
    """
    from matplotlib.legend_handler import HandlerTuple

    conds = [c["condition"] for c in paper_table()]
    settings = list(SETTINGS)
    fig = Figure(figsize=(PRINT_WIDTH, 8.6), layout="constrained")
    axes = fig.subplots(len(conds), len(settings), sharex=True, sharey=True, squeeze=False)
    for j, setting in enumerate(settings):
        color = setting_style(setting).color
        for i, name in enumerate(conds):
            ax = axes[i, j]
            o, g = optimal[(name, setting)], gaits[(name, setting)]
            t = 1e3 * np.asarray(o.torque_profile.time)
            tau = np.asarray(o.torque_profile.torque)
            y = np.r_[tau, tau[-1]]
            ax.fill_between(t, 0.0, y, step="post", color=color, alpha=0.3, lw=0)
            ax.step(t, y, where="post", color=color, lw=1.0)
            ax.plot([t[-1]], [0.0], ls="none", marker="|", ms=6, mew=1.4, color=color, zorder=4, clip_on=False)
            ax.plot([0.0, 1e3 * g.stance_time], [g.torque, g.torque], color="k", ls="--", lw=0.9, zorder=3)
            ax.plot([1e3 * g.stance_time], [g.torque], ls="none", marker="|", ms=6, mew=1.4, color="k", zorder=4)
            ax.grid(True)
            if i == 0:
                ax.set_title(setting_label(setting))
            if j == len(settings) - 1:  # the row's condition (%BM/%BW)
                ax.text(1.04, 0.5, name, transform=ax.transAxes, rotation=-90, ha="left", va="center")
    bound = max(o.problem.torque_bound for o in optimal.values())
    axes[0, 0].set_ylim(-0.06 * bound, 1.1 * bound)
    axes[0, 0].set_yticks([0.0, bound], [f"{0:g}", f"{bound:g}"])
    axes[0, 0].set_xlim(0.0, 1.04e3 * max(max(o.torque_profile.time[-1] for o in optimal.values()),
                                          max(g.stance_time for g in gaits.values())))
    for ax in axes[:, 0]:
        ax.set_ylabel(r"$\tau$ (N m)")
    for ax in axes[-1]:
        ax.set_xlabel("time from\ntouchdown (ms)")
    swatches = tuple(Patch(facecolor=setting_style(s).color, alpha=0.45, edgecolor=setting_style(s).color)
                     for s in settings)
    handles = [swatches,
               Line2D([], [], color="k", ls="--", lw=0.9),
               Line2D([], [], color="0.3", ls="none", marker="|", ms=6, mew=1.4)]
    labels = [f"optimal hip torque (least positive work; {INTERVALS} intervals, |τ| ≤ {TORQUE_BOUND:g} N m), "
              "in the column's colour; rows: the conditions (%BM/%BW)",
              "constant torque of the same case (the paper's model)",
              "liftoff (each curve ends there)"]
    fig.legend(handles, labels, loc="outside lower center", ncol=1,
               handler_map={tuple: HandlerTuple(ndivide=None, pad=0.0)})
    return fig


def _rms(rows, setting, key):
    """RMS of % work minus % metabolic cost over the informative conditions (100/100 is 100% in both by
    definition and is left out, as in :func:`hipslip_casadi.verdicts.follow_verdict`)."""
    d = [r[key] - r["experimental_metabolic_mean"] for r in rows if r["setting"] == setting
         and r["condition"] != "100/100"]
    return float(np.sqrt(np.mean(np.square(d))))


def verdict_rows(rows):
    """The table's % work as rows of the re-analysis' normalisation table (per stride, both torque models),
    so that its summary and the paper's conclusions come from the same functions and the same rule
    (:func:`hipslip_studies.reanalysis.normalisation.normalisation_summary`, ``paper_conclusions``)."""
    out = []
    for r in rows:
        for model in ("constant", "optimal"):
            out.append({"condition": r["condition"], "setting": r["setting"], "torque_model": model,
                        "metabolic_mean_percent": r["experimental_metabolic_mean"],
                        "metabolic_sem_percent": r["experimental_metabolic_sem"],
                        "per_stride_percent": r[f"percent_positive_work_{model}"]})
    return out


def _zero_weight(rows, setting, key):
    return teunissen2007.body_weight_share({r["condition"]: r[key] for r in rows if r["setting"] == setting})


def richardson(coarse, medium, fine, ratio=2.0):
    """Observed order and Richardson limit of three values on meshes refined by ``ratio`` each time.

    With e(N) ~ C N^-p: p = log((coarse - medium) / (medium - fine)) / log(ratio) and the limit is
    fine - (medium - fine) / (ratio^p - 1). Returns (p, limit); (nan, nan) if the differences do not
    shrink monotonically (no asymptotic order to extrapolate with).
    """
    d1, d2 = coarse - medium, medium - fine
    if not (d1 * d2 > 0 and abs(d2) < abs(d1)):
        return math.nan, math.nan
    p = math.log(d1 / d2) / math.log(ratio)
    return p, fine - d2 / (ratio**p - 1.0)


def mesh_rows(params, gait, options):
    """The nominal optimum on the meshes of MESH, with the observed order and Richardson limit of each
    row and its two coarser neighbours, and every row's error against the finest three's limit."""
    out = []
    for n in MESH:
        o = solve_optimal_gait(_problem(params, intervals=n), warm_start=gait, options=options)
        out.append({"intervals": n, "positive_work": o.positive_work, "nlp_positive_work": o.nlp_positive_work,
                    "stance_time": o.stance_time, "flight_time": o.flight_time,
                    "bound_active_fraction": _active_fraction(o), "periodicity_error": o.periodicity_error,
                    "ipopt_iterations": o.iterations, "ipopt_wall_time": o.ipopt_time})
    w = [m["positive_work"] for m in out]
    for i, m in enumerate(out):
        m["change_from_previous"] = w[i] - w[i - 1] if i else math.nan
        m["observed_order"], m["richardson_limit"] = richardson(*w[i - 2:i + 1]) if i >= 2 else (math.nan,) * 2
    limit = out[-1]["richardson_limit"]
    for m in out:
        m["error_to_limit_percent"] = 100.0 * (m["positive_work"] - limit) / limit
    return out


def _status_phrase(status):
    return "is borderline" if status == "borderline" else status


def _minima_sentence(rows, minima):
    """The count of stance-force minima above the solver's noise (:func:`stance_force_minima`), beside the
    re-simulation's jump rule (``min_vertical_force``), with the cases the rule counts and this does not."""
    noise = {k: n for k, (n, _) in minima.items()}
    real = {k: [(f, p) for f, p in ms if p > noise[k]] for k, (_, ms) in minima.items()}
    rejected = [p for k, (_, ms) in minima.items() for f, p in ms if p <= noise[k]]
    counted = [p for ms in real.values() for _, p in ms]
    by = {(r["condition"], r["setting"]): r for r in rows}
    jump = [k for k, r in by.items() if r["min_vertical_force"] == r["min_vertical_force"]]
    lowest = min(((f / (by[k]["mass"] * by[k]["gravity"]), k) for k, ms in real.items() for f, _ in ms),
                 default=(math.nan, None))
    only_jump = [k for k in jump if not real[k]]
    named = ", ".join(f"{c} {s} ({by[(c, s)]['min_vertical_force']:.4g} N)" for c, s in only_jump)
    return (f"In {sum(bool(v) for v in real.values())} of {len(rows)} optima the vertical force has a local minimum "
            "inside stance that stands out of the solver's noise (re-simulated interval by interval, its rise to "
            f"either side larger than {max(noise.values()):.2g} N: sqrt(IPOPT tol) x the torque bound / (l0 / 2), the "
            "force a torque change at the optimum's precision can make); the lowest is "
            f"{lowest[0]:.4g} body weights"
            + (f" ({lowest[1][0]} {lowest[1][1]})" if lowest[1] else "")
            + f". The counted minima rise by at least {min(counted, default=math.nan):.2g} N, the node steps left out "
            f"by at most {max(rejected, default=math.nan):.2g} N. The re-simulation's jump rule "
            f"(`min_vertical_force` in `table.csv`) counts {len(jump)}: in "
            f"{len(only_jump)} of them ({named or 'none'}) its minimum is a step of the torque's node-to-node noise "
            "on a falling force, and the force is monotone from its peak to liftoff.")


def report(rows, mesh, sens, prov, minima=None):
    """The report. ``minima``: {case key: (force noise N, [(F_y, prominence) of every local minimum])}, from
    :func:`force_noise` and :func:`stance_force_minima` with no threshold; None: the jump rule's count only."""
    nominal = next(r for r in rows if r["condition"] == "100/100" and r["setting"] == "k=10kN/m")
    savings = [r["work_saving_percent"] for r in rows]
    dips = [r["min_vertical_force"] / (r["mass"] * r["gravity"]) for r in rows if r["min_vertical_force"] == r["min_vertical_force"]]
    lines = [
        "# Teunissen (2007) conditions under optimal hip torque",
        "",
        f"40 cases (10 mass/gravity conditions x 4 stiffness settings), {SPEED:g} m/s, bilinear damping "
        f"c = 20,000 Ns/m^2. Torque model B: the hip torque over stance that minimises the positive torque work "
        f"per stride, {INTERVALS} {PROFILE} intervals, |tau| <= {TORQUE_BOUND:g} N m, free stance time and "
        f"touchdown velocity, periodic, on speed, liftoff by eq (11) at the first zero of F_y (F_y >= "
        f"{FORCE_MARGIN:g} body weights imposed at the check points inside stance), flight time >= 0. Torque model A: "
        "the paper's constant torque. Each optimum started from its case's constant-torque gait (itself "
        "continued from the neighbouring condition), which is a feasible point of the NLP.",
        "",
        "## Verification",
        "",
        "- Every optimum was re-simulated independently of the NLP (BDF, tolerance 1e-12, interval by interval) "
        "with the liftoff located at the FIRST zero of eq (11) (sign changes of F_y and of dF_y/dt on a grid of "
        "400+ points, Newton refinement on the exact force), then the closed-form flight from that liftoff. In all "
        f"{len(rows)} the located liftoff is the optimum's: it precedes the optimum's stance time by at most "
        f"{max(r['liftoff_time_error'] for r in rows):.1e} s (required <= 1e-7 s). At the located liftoff: largest "
        f"periodicity error {max(r['periodicity_error'] for r in rows):.1e} m/s, speed error "
        f"{max(r['speed_error'] for r in rows):.1e} m/s, liftoff force {max(r['liftoff_force_error'] for r in rows):.1e} "
        f"body weights (all required <= 1e-7). "
        + (_minima_sentence(rows, minima) if minima is not None else
           f"In {len(dips)} of {len(rows)} optima the vertical force has a local minimum inside stance by the "
           f"re-simulation's jump rule; the lowest is {min(dips, default=math.nan):.5g} body weights.")
        + f" (The NLP imposes F_y >= {FORCE_MARGIN:g} body weights at its check points; between them the force can "
        "be slightly lower.)",
        f"- Re-simulated vs NLP positive work: largest difference "
        f"{max(abs(r['optimal_positive_work'] - r['optimal_nlp_positive_work']) for r in rows):.2e} J.",
        f"- Optimal <= constant-torque positive work in every case: "
        f"{all(r['optimal_positive_work'] <= r['constant_positive_work'] + 1e-6 for r in rows)}; savings "
        f"{min(savings):.2f}% to {max(savings):.2f}% (mean {np.mean(savings):.2f}%).",
        f"- IPOPT: {sum(r['solver_status'] == 'Solve_Succeeded' for r in rows)} of 40 Solve_Succeeded, "
        f"{min(r['ipopt_iterations'] for r in rows)}-{max(r['ipopt_iterations'] for r in rows)} iterations, "
        f"{sum(r['ipopt_wall_time'] for r in rows):.1f} s in all.",
        "",
        "## What the optimum looks like",
        "",
        f"Nominal case (100/100, k = 10 kN/m): {nominal['optimal_positive_work']:.3f} J per stride against "
        f"{nominal['constant_positive_work']:.3f} J with the constant torque {nominal['constant_torque']:.1f} N m "
        f"({nominal['work_saving_percent']:.2f}% less). The optimal torque is bang-bang: at the bound "
        f"({nominal['optimal_bound_active_fraction'] * 100:.0f}% of the intervals) right after touchdown, then "
        "about zero (a small step before liftoff); the stance lengthens "
        f"({nominal['constant_stance_time']:.4f} -> {nominal['optimal_stance_time']:.4f} s) and the flight phase "
        f"disappears ({nominal['constant_flight_time']:.4f} -> {nominal['optimal_flight_time']:.2e} s): with the "
        "constraints as stated, a grounded-running stride (liftoff at touchdown height) is cheaper here. "
        f"Over all 40 optima, {sum(r['optimal_flight_time'] < NO_FLIGHT_TIME for r in rows)} have no flight "
        f"phase (flight time < {NO_FLIGHT_TIME * 1e6:g} us) and {sum(r['optimal_late_burst'] for r in rows)} add a second burst of torque late "
        "in stance, a push-off before liftoff (mostly the stiffer legs, which keep a flight phase); flight times "
        f"range from {min(r['optimal_flight_time'] for r in rows):.2e} to "
        f"{max(r['optimal_flight_time'] for r in rows):.2e} s. See `profiles.png`. The optimum sits on the torque "
        "bound, so its work depends on that bound (table below): the comparison across conditions uses one bound.",
        "",
        "Sensitivity of the nominal optimum:",
        "",
        "| variant | positive work (J) | stance (s) | flight (s) |",
        "|---|---|---|---|",
    ]
    for label, o in sens:
        if isinstance(o, OptimumLiftoffError):
            lines.append(f"| {label} | rejected: under eq (11) the stance ends early | | |")
        else:
            lines.append(f"| {label} | {o.positive_work:.4f} | {o.stance_time:.4f} | {o.flight_time:.4f} |")
    lines += [
        "",
        "## Does constant Krel still explain the metabolic trends?",
        "",
        "RMS difference between % positive work (relative to 100/100 of the same setting and torque model) and "
        "the % metabolic cost of Teunissen et al. over the 9 informative conditions (100/100 is 100% in both by "
        "definition), the verdict per figure by the package's one rule (`hipslip_casadi.verdicts.follow_verdict`, "
        "the re-analysis' too: RMS of (model − mean) / s.e.m. over the figure's three informative conditions, "
        f"its 95% interval ± {Z95 / math.sqrt(3):.2f}, holds / fails / borderline against {FOLLOW_LIMIT:g}), and the "
        "share of positive work for supporting body weight (linear fit over 100/25-100/100 extrapolated to 0% "
        "body weight; the experiment gives 73.8 ± 6.1%):",
        "",
        "| setting | RMS constant torque (points) | RMS optimal torque (points) | Figs 3 / 4 / 5, constant torque | "
        "Figs 3 / 4 / 5, optimal torque | BW share constant | BW share optimal |",
        "|---|---|---|---|---|---|---|",
    ]
    summary = normalisation_summary(verdict_rows(rows), ("per-stride",))
    by = {(v["figure"], v["setting"], v["torque_model"]): v for v in summary}

    def figs(s, model):
        return " / ".join(f"{by[(f, s, model)]['follows']} ({by[(f, s, model)]['rms_normalised_difference']:.2f})"
                          for f in ("fig3", "fig4", "fig5"))

    for s in SETTINGS:
        rc, ro = _rms(rows, s, "percent_positive_work_constant"), _rms(rows, s, "percent_positive_work_optimal")
        bc, bo = _zero_weight(rows, s, "percent_positive_work_constant"), _zero_weight(rows, s, "percent_positive_work_optimal")
        lines.append(f"| {s} | {rc:.1f} | {ro:.1f} | {figs(s, 'constant')} | {figs(s, 'optimal')} | "
                     f"{round_half_even(bc)}% | {round_half_even(bo)}% |")
    conclusions = paper_conclusions(summary)
    lines += ["", "The paper's conclusions (section 4.3 asks whether they survive the optimal torque), each with the "
              "verdicts it rests on:", ""]
    for model in ("constant", "optimal"):
        for c in conclusions:
            if c["torque_model"] == model and c["conclusion"] != "share":
                lines.append(f"- {model} torque, {c['statement']}: **{c['status']}**"
                             + (f" (true for {c['true_for']})" if c["true_for"] and c["status"] != "holds" else "")
                             + f". {c['evidence']}.")
    overall = {c["torque_model"]: c for c in conclusions if c["conclusion"] == "overall"}
    o = overall["optimal"]
    answer = {"holds": "**Yes.**", "fails": "**No.**", "borderline": "**Borderline.**"}[o["status"]]
    lines += [
        "",
        f"{answer} Under the optimal torque the overall conclusion {_status_phrase(o['status'])} (with the constant "
        f"torque it {_status_phrase(overall['constant']['status'])}); {o['evidence']}. The optimal torque lowers the work in every condition "
        "by a similar fraction, so the % changes move little (figures `fig3.png`-`fig5.png`, both torque models). "
        "The re-analysis (`results/reanalysis/report.md`, per stride) states the same verdicts: both are drawn from "
        "these numbers by the same functions.",
        "",
        "## Mesh convergence of the nominal optimum (100/100, k = 10 kN/m)",
        "",
        "| N | positive work (J) | NLP positive work (J) | above the limit | stance (s) | flight (s) | "
        "intervals at the bound | periodicity error (m/s) | IPOPT iterations | IPOPT time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in mesh:
        lines.append(f"| {m['intervals']} | {m['positive_work']:.4f} | {m['nlp_positive_work']:.4f} | "
                     f"{m['error_to_limit_percent']:.2f}% | {m['stance_time']:.5f} | {m['flight_time']:.2e} | {100 * m['bound_active_fraction']:.1f}% | "
                     f"{m['periodicity_error']:.1e} | {m['ipopt_iterations']} | {m['ipopt_wall_time']:.2f} |")
    fine = mesh[-1]
    err = {m["intervals"]: m["error_to_limit_percent"] for m in mesh}
    lines += [
        "",
        f"The work decreases with N ({mesh[0]['positive_work']:.3f} -> {fine['positive_work']:.3f} J) as the switch "
        f"from the bound to zero is resolved more finely. From N = {mesh[-3]['intervals']}, {mesh[-2]['intervals']}, "
        f"{fine['intervals']} the observed order is p = {fine['observed_order']:.2f}"
        f"{' (first order)' if 0.8 < fine['observed_order'] < 1.25 else ''} and the Richardson-extrapolated limit is "
        f"{fine['richardson_limit']:.3f} J. The study's N = {INTERVALS} is {err[INTERVALS]:.2f}% above that limit "
        f"(N = {mesh[-2]['intervals']}: {err[mesh[-2]['intervals']]:.2f}%, N = {fine['intervals']}: "
        f"{err[fine['intervals']]:.2f}%): at first order the change from N to 2N "
        f"({-mesh[-2]['change_from_previous']:.3f} J from N = {INTERVALS} to {2 * INTERVALS}) is only half of N's "
        "error. That error is far below the differences between conditions that the study compares (several "
        "percent).",
        "",
        "## Method notes",
        "",
        "- Positive work is exact by slacks: tau = tau+ - tau-, both >= 0; with theta' >= 0 (imposed) the interval's "
        "positive work is tau+ (theta_end - theta_start), exactly, for piecewise-constant torque.",
        f"- F_y >= {FORCE_MARGIN:g} body weights (0 at touchdown, falling linearly to 0 over the last interval) and "
        "theta' >= 0 are imposed at the nodes and 2 interior points of every interval. The margin keeps the force "
        "off zero inside stance: in an earlier run of this study with F_y >= 0 only, 2 of the 40 optima (100/25 "
        "k=15kN/m and 130/130 Krel=25) let the force reach zero at a node inside stance, just before the torque "
        "changed and raised it again (the re-simulated force there was about -2e-6 N). Under eq (11) that is the "
        "liftoff, 5% and 17% before the optimum's; the re-simulation, which ends stance at the first zero, now "
        "rejects such an optimum. theta' > 0 is checked on the re-simulation grid.",
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
        "",
        "Files: `table.csv` (all columns), `table.md`, `fig3.png`-`fig5.png` (% work, both torque models), "
        "`profiles.png` (optimal torques), `mesh_convergence.csv`.",
    ]
    return "\n".join(lines) + "\n"


def markdown_table(rows):
    head = ["%BM/%BW", "setting", "W constant (J)", "W optimal (J)", "saving %", "% work constant",
            "% work optimal", "% metabolic (exp.)", "flight optimal (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append(
            f"| {r['condition']} | {r['setting']} | {r['constant_positive_work']:.2f} | "
            f"{r['optimal_positive_work']:.2f} | {r['work_saving_percent']:.2f} | "
            f"{r['percent_positive_work_constant']:.1f} | {r['percent_positive_work_optimal']:.1f} | "
            f"{r['experimental_metabolic_mean']:g} | {r['optimal_flight_time']:.2e} |")
    return "\n".join(lines) + "\n"


def run(out_dir="results/teunissen2007-optimal", *, options=None, progress=None, command=None,
        figure_output=None):
    """Solve the 40 constant-torque and optimal gaits, the mesh study, and write everything into ``out_dir``.

    Nothing is written unless every optimum is found and verified.
    """
    gaits, optimal = solve_all(options=options, progress=progress)
    rows = table_rows(gaits, optimal)
    nominal_key = ("100/100", "k=10kN/m")
    g0 = gaits[nominal_key]
    mesh = mesh_rows(g0.parameters, g0, options)
    sens = [(f"as in the study (|tau| <= {TORQUE_BOUND:g} N m)", optimal[nominal_key])]
    for b in BOUNDS:
        sens.append((f"|tau| <= {b:g} N m",
                     solve_optimal_gait(_problem(g0.parameters, torque_bound=b), warm_start=g0, options=options)))
    sens.append((f"flight time >= {g0.flight_time:.4f} s (the constant-torque gait's)",
                 solve_optimal_gait(_problem(g0.parameters, min_flight_time=g0.flight_time), warm_start=g0,
                                    options=options)))
    try:  # the margin's cost; without it an optimum may graze F_y = 0 and be rejected
        sens.append(("F_y >= 0 only (no margin)", solve_optimal_gait(
            _problem(g0.parameters, vertical_force_margin=0.0), warm_start=g0, options=options)))
    except OptimumLiftoffError as err:
        sens.append(("F_y >= 0 only (no margin)", err))
    files = {"table.csv": csv_text(rows, COLUMNS),
             "table.md": "# Positive work per stride: constant vs optimal hip torque\n\n" + markdown_table(rows),
             "mesh_convergence.csv": csv_text(mesh, MESH_COLUMNS)}
    files.update(figure_files({**figures(rows), "profiles": profiles_figure(optimal, gaits)}, figure_output))
    minima = {k: (force_noise(o, options), stance_force_minima(o, 0.0)) for k, o in optimal.items()}
    files["report.md"] = report(rows, mesh, sens, provenance(command), minima)
    return write_files(out_dir, files)
