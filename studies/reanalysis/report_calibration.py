"""Sections 4 and 5 of the report: the calibrations, their profiles and checks, and the uncertainty bands,
every number from the study's results (:class:`hipslip_studies.reanalysis.Results`).
"""

from __future__ import annotations

import math
from typing import List, Mapping

from hipslip_casadi import Parameters
from hipslip_casadi.calibration import (
    CHI2_95,
    FREE_PARAMETERS,
    MECHANICS_ASSUMED_SE,
    MIN_P_VALUE,
    VERIFY_TOLERANCE,
    Z95,
    CalibrationResult,
    metabolic_target,
)
from hipslip_casadi.datasets import RUNNERS
from hipslip_studies import teunissen2007

from .bands import BAND_CHECK_CONDITIONS, BOOTSTRAP_RESAMPLES, STIFFNESS_SPREAD, STIFFNESS_SPREADS
from .calibration import SYNTHETIC, best, start_agreement
from .config import Results


#: The report calls the band's response curved when its -1 and +1 s.d. steps differ by more than this fraction
#: of the linear step.
CURVED_STEP_ASYMMETRY = 0.05


def _fmt_values(values: Mapping[str, float]) -> str:
    out = []
    for n, v in values.items():
        out.append(f"beta = {math.degrees(v):.2f} deg" if n == "landing_angle" else
                   f"c = {v:,.0f} Ns/m²" if n == "damping" else f"k = {v / 1000:.2f} kN/m" if n == "stiffness" else
                   f"Krel = {v:.2f}")
    return ", ".join(out)


def _fmt_fit(r: CalibrationResult) -> str:
    parts = []
    ci = r.confidence_intervals
    for n in r.free:
        v, (lo, hi) = r.values[n], ci[n]
        if n == "landing_angle":
            parts.append(f"beta = {math.degrees(v):.2f} deg (95%: {math.degrees(lo):.2f}-{math.degrees(hi):.2f})")
        elif n == "damping":
            parts.append(f"c = {v:,.0f} Ns/m² (95%: {lo:,.0f}-{hi:,.0f})")
        elif n == "stiffness":
            parts.append(f"k = {v / 1000:.2f} kN/m (95%: {lo / 1000:.2f}-{hi / 1000:.2f})")
        else:
            parts.append(f"Krel = {v:.2f} (95%: {lo:.2f}-{hi:.2f})")
    return ", ".join(parts)


def _edge(v, sign, end):
    """An interval end, or "< end" / "> end" of the scanned range where the profile did not reach the level."""
    return f"{v:.2f}" if math.isfinite(v) else f"{sign} {end:.2f}"


def _search_box() -> str:
    """The calibration's search box as the report states it (from ``calibration.FREE_PARAMETERS``)."""
    k, c, b = (FREE_PARAMETERS[n] for n in ("relative_stiffness", "damping", "landing_angle"))
    return (f"Krel {k.low:g}-{k.high:g}, c {c.low:,.0f}-{c.high:,.0f} Ns/m², beta {math.degrees(b.low):.0f}-"
            f"{math.degrees(b.high):.0f} deg")


def calibration_section(res: Results) -> List[str]:
    lines = ["## 4. Calibration to the metabolic data (exact gradients)", "",
             "Weighted least squares, chi² = Σ ((model − mean) / s.e.m.)² over the nine conditions other than "
             "100/100 (`hipslip_casadi.calibration.calibrate`): the model's % work at shared parameters (Krel: "
             "k = m g Krel / l0 in every condition; or one k), gradients from the implicit-function-theorem "
             "sensitivities through every gait solve (no finite differences), Levenberg-Marquardt. Parameters not "
             f"fitted are the paper's (c = {teunissen2007.DAMPING:,.0f} Ns/m², beta = "
             f"{Parameters().landing_angle_deg:g} deg). Every optimum is re-solved by a continuation of its own and "
             f"must give the same predictions (to {f'{VERIFY_TOLERANCE:g}'.replace('e-0', 'e-')} points). The 95% intervals are ± {Z95:.2f} "
             "Gauss-Newton standard errors with the s.e.m. as the data's uncertainty.", ""]
    lines += [f"A best fit on the edge of the search box ({_search_box()}) or "
              f"one that misses the data by far more than their s.e.m. (chi² test p < {MIN_P_VALUE:g}) is not a fit: "
              "`calibrate` raises `TargetOutOfReachError`, and the table gives its best point (in italics) and "
              "why.", "",
              "| normalisation | fit | start | result | chi² (dof) | reduced chi² | p | iterations (s) |",
              "|---|---|---|---|---|---|---|---|"]
    n_points = len(metabolic_target().points)
    for f in res.fits:
        if f.result is not None:
            r = f.result
            lines.append(f"| {f.normalisation} | {f.label} | {f.start + 1} | {_fmt_fit(r)} | {r.chi_square:.2f} "
                         f"({r.degrees_of_freedom}) | {r.reduced_chi_square:.2f} | {r.p_value:.2g} | {r.iterations} "
                         f"({r.compute_time:.1f}) |")
        else:
            vals, chi2 = best(f)
            dof = n_points - len(f.free)
            lines.append(f"| {f.normalisation} | {f.label} | {f.start + 1} | **{type(f.error).__name__}**: "
                         f"{f.error.reason}; best point *{_fmt_values(vals)}* | *{chi2:.2f}* ({dof}) | "
                         f"*{chi2 / dof:.2f}* | | |")
    lines.append("")
    for (tg, n, label), (d, kind) in start_agreement(res.fits).items():
        if tg == "teunissen2007" and math.isfinite(d):
            what = "optimum" if kind == "fit" else f"best point ({kind})"
            lines.append(f"- {n}, {label}: both starts reach the same {what} (largest relative difference "
                         f"{d:.1e}).")
    lines.append("")
    by = {(f.normalisation, f.label): best(f) for f in res.fits if f.start == 0}
    for n in res.config.normalisations:
        a, b = by.get((n, "Krel")), by.get((n, "k"))
        if a is not None and b is not None and math.isfinite(a[1]) and math.isfinite(b[1]):
            lines.append(f"- {n}: the best constant Krel gives chi² = {a[1]:.1f}, the best constant k {b[1]:.1f} "
                         f"({b[1] / a[1]:.1f} times), on {n_points - 1} degrees of freedom.")
    lines.append("")
    if res.synthetic is not None:
        r, err = res.synthetic
        lines += [f"Synthetic check: a target made by the model itself at Krel = {SYNTHETIC['relative_stiffness']:g}, "
                  f"c = {SYNTHETIC['damping']:,.0f} Ns/m², beta = {math.degrees(SYNTHETIC['landing_angle']):g} deg "
                  f"is recovered from the paper's values with a largest relative error of {err:.1e} "
                  f"({r.iterations} iterations, {r.compute_time:.1f} s).", ""]
    if res.profiles:
        lines += ["### Profile likelihood of Krel", "",
                  "chi² with Krel held and the other free parameters re-fitted (re-solved gaits), beside the "
                  "Gauss-Newton interval (`profile.csv`, `profile.png`):", "",
                  "| normalisation | fit | Krel | Gauss-Newton 95% | same, widened by the reduced chi² | profile 95% "
                  f"(chi² − min ≤ {CHI2_95:.2f}; edges by root-finding on the profile, to 1e-3) | reduced chi² |",
                  "|---|---|---|---|---|---|---|"]
        for n, label, r, prof in res.profiles:
            k = r.values["relative_stiffness"]
            lo, hi = r.confidence_intervals["relative_stiffness"]
            j = r.free.index("relative_stiffness")
            w = Z95 * math.sqrt(r.scaled_covariance[j, j])
            plo, phi = prof.interval
            scanned = (prof.values.min(), prof.values.max())
            lines.append(f"| {n} | {label} | {k:.2f} | {lo:.2f}-{hi:.2f} | {k - w:.2f}-{k + w:.2f} | "
                         f"{_edge(plo, '<', scanned[0])} to {_edge(phi, '>', scanned[1])} | {r.reduced_chi_square:.2f} |")
        lines += ["", f"The profile is scanned at {res.config.profile_points} points; each edge is then found by "
                  "root-finding on the profile between the two points that bracket it (Illinois regula falsi, every "
                  "new point re-fitted), to 1e-3 in Krel, instead of the straight line between them, whose error "
                  "is the profile's curvature over the grid's spacing."]
        lines += ["", "Where the profile is not reached on a side within the scanned range, the table gives the "
                  f"range's end (chi² − min stays below {CHI2_95:.2f} there). Where the reduced chi² is far above 1 "
                  "the model "
                  "misses the data by more than their s.e.m., and neither interval says more than where the "
                  "least-bad fit lies.", ""]
    if res.beta_rows:
        lines += ["### beta with Krel and c re-fitted (per stride)", "", "| beta (deg) | chi² | Krel | c (Ns/m²) |",
                  "|---|---|---|---|"]
        for b in res.beta_rows:
            lines.append(f"| {b['landing_angle_deg']:g} | {b['chi_square']:.3f} | {b['relative_stiffness']:.2f} | "
                         f"{b['damping']:,.0f} |" if math.isfinite(b["chi_square"]) else
                         f"| {b['landing_angle_deg']:g} | no fit: {b['message']} | | |")
        ok = [b for b in res.beta_rows if math.isfinite(b["chi_square"])]
        if ok:
            lo, hi = min(ok, key=lambda b: b["chi_square"]), max(ok, key=lambda b: b["chi_square"])
            change = hi["chi_square"] - lo["chi_square"]
            verdict = (f"less than the {CHI2_95:.2f} of a 95% interval: the metabolic data do not determine beta "
                       "together with Krel and c" if change < CHI2_95 else
                       f"not less than the {CHI2_95:.2f} of a 95% interval: the metabolic data constrain beta "
                       "together with Krel and c")
            lines += ["", f"Over beta = {min(b['landing_angle_deg'] for b in ok):g}-"
                      f"{max(b['landing_angle_deg'] for b in ok):g} deg chi² changes by {change:.2f} (lowest at "
                      f"{lo['landing_angle_deg']:g} deg), {verdict}.", ""]
    if res.mech_fits:
        lines += ["### Fit to the mechanics", "",
                  "Where the mechanics findings are quantitative: contact and aerial time at 100% of normal at "
                  f"110/100-130/100 (Teunissen 2007: not significantly changed), with an assumed standard error of "
                  f"{MECHANICS_ASSUMED_SE:g}% (no values are at hand: this weight is our assumption); peak force and "
                  "impulses are not fitted (their exact gradients are not part of the sensitivities).", "",
                  "| target | normalisation | result | chi² (dof) |", "|---|---|---|---|"]
        for f in res.mech_fits:
            if f.result is not None:
                lines.append(f"| {f.target} | {f.normalisation} | {_fmt_fit(f.result)} | {f.result.chi_square:.2f} "
                             f"({f.result.degrees_of_freedom}) |")
            else:
                vals, chi2 = best(f)
                lines.append(f"| {f.target} | {f.normalisation} | **{type(f.error).__name__}**: {f.error.reason}; "
                             f"best point *{_fmt_values(vals)}* | *{chi2:.2f}* |")
        lines.append("")
    return lines


def bands_section(res: Results) -> List[str]:
    lines = ["## 5. Uncertainty bands", ""]
    missing = [n for n in res.config.normalisations if n not in res.band_fits]
    if missing:
        lines += [f"No band {', '.join(missing)}: no calibration there is a fit (section 4), and a band around a "
                  "point that misses the data would be a band around nothing.", ""]
    if not res.band_fits:
        return lines
    lines += [
             "The Figs 3-5 curves of the calibrated model with (a) the 95% band of its calibration, J C Jᵀ with "
             "C the Gauss-Newton covariance, and (b) ± 1 s.d. of a subject-to-subject spread of Krel of "
             f"{100 * STIFFNESS_SPREAD:g}% (one runner's curve; the mean of {RUNNERS} runners would spread "
             f"{math.sqrt(RUNNERS):.2f} times less), both linearised by the exact sensitivities (`bands.csv`, "
             "`bands.png`). Checked against sampling at "
             f"{', '.join(BAND_CHECK_CONDITIONS)} (`band_check.csv`): the parameters drawn from the normal "
             f"distribution of the band ({res.config.band_samples} draws, every gait solved), the half-width of the "
             "central 68% of the solved predictions over the linearised s.d. (the ratio; the sample s.d. beside it, "
             "which the tails inflate), with its bootstrap 95% interval over the draws "
             f"({BOOTSTRAP_RESAMPLES} resamples); the same draws pushed through the *linear* model (J times the "
             "draw's offset), whose ratio departs from 1 by sampling noise alone; and the paired ratio solved / "
             "linear over the same draws, from which the draws' scatter cancels (1: no curvature). Beside them the "
             "parameters moved by ± 1 s.d. along the covariance's leading direction, solved, against the linear "
             "change J·step.", "",
             "| normalisation | source | condition | linearised s.d. | sampled 68% half-width (s.d.) | ratio (95%) | "
             "linear draws' ratio (95%) | paired solved / linear (95%) | ± 1 s.d. step: linear / solved − / "
             "solved + |", "|---|---|---|---|---|---|---|---|---|"]

    def ci(c, key):
        return f"{c[key]:.2f} ({c[key + '_low']:.2f}-{c[key + '_high']:.2f})"

    for c in res.band_checks:
        lines.append(f"| {c['normalisation']} | {c['source']} | {c['condition']} | {c['linearised_sd_percent']:.2f} | "
                     f"{c['sampled_half_width_percent']:.2f} ({c['sampled_sd_percent']:.2f}, n = {c['samples']}) | "
                     f"{ci(c, 'ratio')} | {ci(c, 'linear_draws_ratio')} | {ci(c, 'paired_ratio')} | "
                     f"±{abs(c['linear_step_percent']):.2f} / {c['minus_one_sd_percent']:+.2f} / "
                     f"{c['plus_one_sd_percent']:+.2f} |")
    ok = [c for c in res.band_checks if math.isfinite(c["paired_ratio"])]
    if ok:
        lo_r, hi_r = min(c["ratio"] for c in ok), max(c["ratio"] for c in ok)
        lo_l, hi_l = min(c["linear_draws_ratio"] for c in ok), max(c["linear_draws_ratio"] for c in ok)
        resolved = [c for c in ok if not c["paired_ratio_low"] <= 1.0 <= c["paired_ratio_high"]]
        span = (f"The sampled 68% half-width is {lo_r:.2f}-{hi_r:.2f} times the linearised s.d.; the same draws "
                f"through the linear model give {lo_l:.2f}-{hi_l:.2f}, the sampling noise of "
                f"{res.config.band_samples} draws. ")
        if resolved:
            w = max(resolved, key=lambda c: abs(c["paired_ratio"] - 1.0))
            size = max(abs(c["paired_ratio"] - 1.0) for c in ok)
            verdict = (f"The paired ratio's 95% interval excludes 1 at {len(resolved)} of {len(ok)} checks (most at "
                       f"{w['source']}, {w['condition']}: {ci(w, 'paired_ratio')}): there the solved band differs "
                       "from the linear one by more than the draws' noise, the curvature of the response; nowhere "
                       f"by more than {100 * size:.0f}% of its width, so the linearised band is neither too narrow "
                       "nor too wide by more than that.")
        else:
            verdict = (f"Every paired ratio's 95% interval contains 1 ({min(c['paired_ratio'] for c in ok):.2f}-"
                       f"{max(c['paired_ratio'] for c in ok):.2f}): at {res.config.band_samples} draws no difference "
                       "between the solved and the linearised 68% band is resolved; the linearised band is not "
                       "too narrow.")
        lines += ["", span + verdict]

    def lopsidedness(c: Mapping[str, float]) -> float:  # how much the -1 and +1 s.d. steps differ, per linear step
        return abs(abs(c["minus_one_sd_percent"]) - abs(c["plus_one_sd_percent"])) / abs(c["linear_step_percent"])

    asym = max(res.band_checks, key=lopsidedness)
    lopsided = lopsidedness(asym)
    steps = (f"{asym['condition']} ({asym['source']}: {asym['minus_one_sd_percent']:+.2f} / "
             f"{asym['plus_one_sd_percent']:+.2f} points for −1 / +1 s.d. against ±{abs(asym['linear_step_percent']):.2f} "
             "linear)")
    curved = (f"the response is curved, most at {steps}: the solved distribution is skewed (one tail longer) even "
              "where its central 68% is as wide as the linear band" if lopsided > CURVED_STEP_ASYMMETRY else
              f"the response is close to linear: the two ±1 s.d. steps differ by at most {100 * lopsided:.0f}% of the "
              f"linear one, at {steps}")
    lines += ["", f"Along the leading direction {curved}.", ""]
    spreads = " / ".join(f"{100 * f:g}%" for f in STIFFNESS_SPREADS)
    for n, (label, r) in res.band_fits.items():
        rows = [b for b in res.band_rows if b["normalisation"] == n]
        widest = max(rows, key=lambda b: b["spread_sd_percent"])
        cal = Z95 * max(b["calibration_se_percent"] for b in rows)
        sem = min(b["metabolic_sem_percent"] for b in rows if b["condition"] != "100/100")
        at = {f: widest["spread_sd_percent"] * f / STIFFNESS_SPREAD for f in STIFFNESS_SPREADS}
        lines.append(f"- {n} ({label}): the calibration band is at most ±{cal:.1f} points (95%); a stiffness spread "
                     f"of {spreads} moves one runner's curve by up to "
                     + " / ".join(f"±{v:.1f}" for v in at.values())
                     + f" points (1 s.d., at {widest['condition']}; the linearised band is proportional to the "
                     f"spread), the mean of {RUNNERS} runners by "
                     + " / ".join(f"±{v / math.sqrt(RUNNERS):.1f}" for v in at.values())
                     + f" points, against the data's smallest s.e.m. of {sem:.1f} points.")
    lines += ["", "Assumed constants of this report and where they come from:", "",
              f"- the stiffness spread ({100 * STIFFNESS_SPREAD:g}% s.d. of Krel between runners): our assumption; no "
              "measurement of runners' spread of leg stiffness under these conditions is at hand, so the band is "
              f"shown at {spreads} above (and the sampled check made at {100 * STIFFNESS_SPREAD:g}%);",
              f"- the speed held ({teunissen2007.SPEED:g} m/s): Teunissen et al. (2007)'s treadmill speed, as the "
              "paper's Table 1 gives it (target running speed, 3 m/s, Teunissen et al., 2007);",
              f"- the search box ({_search_box()}): our choice, not a measurement; a best fit on its edge is reported "
              "as out of reach (section 4), not as a fit, so no interval or band here rests on where the box ends.",
              ""]
    return lines
