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

from .bands import BAND_CHECK_CONDITIONS, STIFFNESS_SPREAD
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
                  f"(chi² − min ≤ {CHI2_95:.2f}) | reduced chi² |", "|---|---|---|---|---|---|---|"]
        for n, label, r, prof in res.profiles:
            k = r.values["relative_stiffness"]
            lo, hi = r.confidence_intervals["relative_stiffness"]
            j = r.free.index("relative_stiffness")
            w = Z95 * math.sqrt(r.scaled_covariance[j, j])
            plo, phi = prof.interval
            scanned = (prof.values.min(), prof.values.max())
            lines.append(f"| {n} | {label} | {k:.2f} | {lo:.2f}-{hi:.2f} | {k - w:.2f}-{k + w:.2f} | "
                         f"{_edge(plo, '<', scanned[0])} to {_edge(phi, '>', scanned[1])} | {r.reduced_chi_square:.2f} |")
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
             "central 68% of the solved predictions beside the linearised s.d. (and the sample s.d., which the tails "
             "inflate); and the parameters moved by ± 1 s.d. along the covariance's leading direction, solved, "
             "beside the linear change J·step.", "",
             "| normalisation | source | condition | linearised s.d. | sampled 68% half-width (s.d.) | ratio | "
             "± 1 s.d. step: linear / solved − / solved + |", "|---|---|---|---|---|---|---|"]
    for c in res.band_checks:
        lines.append(f"| {c['normalisation']} | {c['source']} | {c['condition']} | {c['linearised_sd_percent']:.2f} | "
                     f"{c['sampled_half_width_percent']:.2f} ({c['sampled_sd_percent']:.2f}, n = {c['samples']}) | "
                     f"{c['ratio']:.2f} | ±{abs(c['linear_step_percent']):.2f} / {c['minus_one_sd_percent']:+.2f} / "
                     f"{c['plus_one_sd_percent']:+.2f} |")
    worst = max(res.band_checks, key=lambda c: abs(c["ratio"] - 1.0))

    def lopsidedness(c: Mapping[str, float]) -> float:  # how much the -1 and +1 s.d. steps differ, per linear step
        return abs(abs(c["minus_one_sd_percent"]) - abs(c["plus_one_sd_percent"])) / abs(c["linear_step_percent"])

    asym = max(res.band_checks, key=lopsidedness)
    lopsided = lopsidedness(asym)
    steps = (f"{asym['condition']} ({asym['source']}: {asym['minus_one_sd_percent']:+.2f} / "
             f"{asym['plus_one_sd_percent']:+.2f} points for −1 / +1 s.d. against ±{abs(asym['linear_step_percent']):.2f} "
             "linear)")
    curved = (f"the response is curved, most at {steps}, so the tails of a sampled distribution are wider on one "
              "side than the linear band says" if lopsided > CURVED_STEP_ASYMMETRY else
              f"the response is close to linear: the two ±1 s.d. steps differ by at most {100 * lopsided:.0f}% of the "
              f"linear one, at {steps}")
    lines += ["", f"The linearised band is within {100 * abs(worst['ratio'] - 1):.0f}% of the sampled one (worst: "
              f"{worst['source']}, {worst['condition']}); {curved}.", ""]
    for n, (label, r) in res.band_fits.items():
        rows = [b for b in res.band_rows if b["normalisation"] == n]
        widest = max(rows, key=lambda b: b["spread_sd_percent"])
        lines.append(f"- {n} ({label}): the calibration band is at most ±{Z95 * max(b['calibration_se_percent'] for b in rows):.1f} "
                     f"points (95%); the stiffness spread moves one runner's curve by up to "
                     f"±{widest['spread_sd_percent']:.1f} points (1 s.d., at {widest['condition']}).")
    lines.append("")
    return lines
