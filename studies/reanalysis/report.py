"""The study's report (``report.md``): a summary, sections 1-3 (normalisation, low body weight, mechanics)
and sections 4-5 (:mod:`.report_calibration`), every number from the study's results
(:class:`hipslip_studies.reanalysis.Results`), and the provenance.
"""

from __future__ import annotations

from typing import List

from hipslip_casadi.calibration import metabolic_target
from hipslip_casadi.datasets import (
    METABOLIC_UNCERTAINTY,
    REGRESSION_INTERCEPT,
    REGRESSION_R_SQUARED,
    REGRESSION_SLOPE,
)
from hipslip_casadi.study import provenance_markdown
from hipslip_studies.teunissen2007 import (
    EXPERIMENTAL_BODY_WEIGHT_SHARE,
    SETTINGS,
    SPEED,
    body_weight_share,
    paper_table,
)

from .calibration import best
from .config import Results
from .mechanics import NO_CHANGE_PERCENT, SUBSTANTIALLY
from hipslip_casadi.verdicts import FOLLOW_LIMIT, Z95, round_half_even

from .normalisation import KREL_SETTINGS, TORQUE_MODELS, quadratic_body_weight_share
from .report_calibration import bands_section, calibration_section


def _yes(b):
    return "yes" if b else "**no**"


def _outcome(o):
    """A verdict's outcome as the tables show it (holds plain, the others in bold)."""
    return o if o == "holds" else f"**{o}**"


def _overall(o):
    """The overall conclusion's status as a sentence."""
    return {"holds": f"survives, for {o['true_for']}", "fails": "**does not survive**",
            "borderline": "**is borderline** (a verdict it rests on is borderline)"}[o["status"]]


def _normalisation_section(res: Results) -> List[str]:
    sm = res.summary
    lines = ["## 1. Normalisation: per stride, per second, per metre", "",
             "Table 2's % positive work is work **per stride** relative to 100/100; the metabolic cost is a "
             "**rate** (net metabolic power). Per second the work is divided by the stride time, per metre by the "
             "step length. Compared over each figure's three conditions other than 100/100 (which is 100% by "
             f"definition): the data are {METABOLIC_UNCERTAINTY}. Whether a setting *follows* a figure's data is the "
             "package's one rule (`hipslip_casadi.verdicts.follow_verdict`, which the optimal-torque study uses "
             "too): the statistic is the RMS of (model − mean) / s.e.m. over the informative conditions; its "
             f"95% interval, propagated from the s.e.m. of the means, is RMS ± {Z95:.2f} / √n (± "
             f"{Z95 / 3 ** 0.5:.2f} for a figure's three conditions); the verdict *holds* when the whole interval "
             f"is at or below {FOLLOW_LIMIT:g}, *fails* when it is above, and is *borderline* when {FOLLOW_LIMIT:g} "
             "lies inside it (the data cannot tell).", ""]
    st = [r for r in res.norm_rows if r["torque_model"] == "constant" and r["setting"] == "k=10kN/m"]
    t = {r["condition"]: r["stride_time"] for r in st}
    lines += [f"Stride time, k = 10 kN/m: {t['100/100']:.3f} s at 100/100, {t['100/25']:.3f} s at 100/25 "
              f"({t['100/25'] / t['100/100']:.2f} times).", ""]
    if "per-second" in res.config.normalisations and "per-metre" in res.config.normalisations:
        d = max(abs(r["per_second_percent"] - r["per_metre_percent"]) for r in res.norm_rows)
        lines += [f"Per metre equals per second here (largest difference {d:.1e} points): every gait runs at "
                  f"{SPEED:g} m/s, so the step length is {SPEED:g} m/s times the stride time.", ""]
    lines += ["| figure | setting | torque | normalisation | RMS diff. (points) | largest diff. (points) | within "
              "1 / 2 s.e.m. | RMS in s.e.m. (95%) | follows | slope (model / data) | BW share linear / quadratic |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sm:
        share = (f"{round_half_even(r['body_weight_share_linear_percent'])}% / "
                 f"{round_half_even(r['body_weight_share_quadratic_percent'])}%" if r["figure"] == "fig3" else "")
        lines.append(f"| {r['figure']} | {r['setting']} | {r['torque_model']} | {r['normalisation']} | "
                     f"{r['rms_difference_percent']:.1f} | {r['largest_difference_percent']:+.1f} "
                     f"({r['largest_difference_condition']}) | {r['within_1_sem_count']} / {r['within_2_sem_count']} "
                     f"of {r['compared_count']} | {r['rms_normalised_difference']:.2f} ({r['rms_normalised_low']:.2f}-"
                     f"{r['rms_normalised_high']:.2f}) | {_outcome(r['follows'])} | "
                     f"{r['slope']:.3f} / {r['metabolic_slope']:.3f} | {share} |")
    exp_slope = next(r["metabolic_slope"] for r in sm if r["figure"] == "fig3")
    lines += ["", f"Slope against % body weight (Fig. 3): the metabolic means give {exp_slope:.3f} %/%BW, "
              f"Teunissen et al.'s rolling-trolley regression {REGRESSION_SLOPE:g} (intercept "
              f"{REGRESSION_INTERCEPT:g}, R² = {REGRESSION_R_SQUARED:g}). The model's:", ""]
    for n in res.config.normalisations:
        f3 = [r for r in sm if r["figure"] == "fig3" and r["normalisation"] == n and r["torque_model"] == "constant"]
        lines.append(f"- {n}: " + ", ".join(f"{r['setting']} {r['slope']:.3f} ({r['slope'] / REGRESSION_SLOPE:.2f} "
                                             f"x {REGRESSION_SLOPE:g})" for r in f3) + ".")
    lines += ["", "### Which of the paper's conclusions survive", "",
              "A setting agrees with a conclusion when its verdict (above) is what the conclusion says; a "
              "borderline verdict neither agrees nor disagrees. A conclusion *holds* when every setting it names "
              "agrees, *fails* when every one disagrees, is *borderline* when none disagrees but some are "
              "borderline, and holds *partly* otherwise. The overall conclusion holds when some Krel setting "
              "follows all three figures while neither k setting follows Fig. 3 or 4, fails when the verdicts "
              "exclude that, and is borderline otherwise.", "",
              "| normalisation | torque | conclusion | status | true for | numbers |", "|---|---|---|---|---|---|"]
    for c in res.conclusions:
        status = c["status"] if c["status"] == "holds" else f"**{c['status']}**"
        lines.append(f"| {c['normalisation']} | {c['torque_model']} | {c['statement']} | {status} | "
                     f"{c['true_for'] or 'none'} | {c['evidence']} |")
    lines.append("")
    for n in res.config.normalisations:
        for model in sorted({c["torque_model"] for c in res.conclusions}, key=TORQUE_MODELS.index):
            cs = {c["conclusion"]: c for c in res.conclusions if c["normalisation"] == n and c["torque_model"] == model}
            part = {st: [c["statement"].split(":")[0] + (f" ({c['true_for']})" if st == "partly" else "")
                         for k, c in cs.items() if c["status"] == st and k != "overall"]
                    for st in ("holds", "partly", "borderline", "fails")}
            o = cs["overall"]
            lines.append(f"- **{n}, {model} torque**: the overall conclusion {_overall(o)}"
                         + f" (holds: {', '.join(part['holds']) or 'none'}; partly: {', '.join(part['partly']) or 'none'}"
                         f"; borderline: {', '.join(part['borderline']) or 'none'}"
                         f"; fails: {', '.join(part['fails']) or 'none'}).")
    lines.append("")
    return lines


def _low_section(res: Results) -> List[str]:
    lines = ["## 2. Low body weight", "",
             "Each setting continued from its 100/25 gait down in body weight (body mass m0) to "
             f"{min(res.config.low_body_weights):g}% BW. The body-weight share from the solved curve is 100 minus its "
             "value at the lowest body weight solved (and extended to 0% by the line through its two lowest "
             "points); beside it the paper's linear extrapolation of the four conditions 25-100% BW "
             "(`teunissen2007.body_weight_share`) and a quadratic one.", ""]
    for s, (lowest, why) in res.low_ends.items():
        if why:
            lines.append(f"- {s}: gaits end below {lowest:g}% BW ({why}).")
    lines += ["| setting | normalisation | lowest BW solved | % of 100/100 there | share: solved curve | "
              "solved, extended to 0% | linear | quadratic |", "|---|---|---|---|---|---|---|---|"]
    for r in res.low_summary:
        lines.append(f"| {r['setting']} | {r['normalisation']} | {r['lowest_body_weight_percent']:g}% | "
                     f"{r['at_lowest_percent']:.1f}% | {round_half_even(r['body_weight_share_solved_percent'])}% | "
                     f"{round_half_even(r['body_weight_share_solved_extended_percent'])}% | "
                     f"{round_half_even(r['body_weight_share_linear_percent'])}% | {round_half_even(r['body_weight_share_quadratic_percent'])}% |")
    met = {c["condition"]: c["experimental_mean"] for c in paper_table()}
    flight = max(r["flight_time"] for r in res.low_rows)
    lines += ["", f"The metabolic means give {round_half_even(body_weight_share(met))}% (linear) and "
              f"{round_half_even(quadratic_body_weight_share(met))}% (quadratic); Teunissen et al. quote "
              f"{EXPERIMENTAL_BODY_WEIGHT_SHARE[0]:g} ± {EXPERIMENTAL_BODY_WEIGHT_SHARE[1]:g}% (the paper does not say "
              f"what the ± is). At the lowest body weights the flights last up to {flight:.1f} s: a gait of the "
              "model, not of a runner.", ""]
    return lines


def _mechanics_section(res: Results) -> List[str]:
    by = {(r["condition"], r["setting"]): r for r in res.mech_rows}
    lines = ["## 3. Mechanics against measured running", "",
             "Each quantity as % of 100/100 of the same setting (`mechanics.csv` has the values, which the figures "
             "`mechanics_timing` and `mechanics_forces` draw in their units in the layout of Figs 3-5). Contact time = stance, "
             "aerial time = flight, duty factor = stance / (2 x stride time) (one leg's share of its two-step "
             "stride), step frequency = 1 / stride time (a stride of the model is one step); the braking and "
             "propulsive impulses integrate the negative and positive horizontal ground force; the resultant "
             "force angle is the angle from vertical of the mean ground force over braking and over propulsion. "
             f"'No change' is read as within ±{NO_CHANGE_PERCENT:g}% of normal, 'substantially more' as more than "
             f"{SUBSTANTIALLY:g} times (our thresholds: the papers' statements are of significance, without the "
             "numbers here).", ""]
    r0 = by[("130/100", "k=10kN/m")]
    lines += [f"At 130/100, k = 10 kN/m the model's contact time is {r0['contact_time_percent'] - 100:+.1f}% and its "
              f"aerial time {r0['aerial_time_percent'] - 100:+.1f}% of normal.", "",
              "| setting | finding (source) | reproduced | numbers |", "|---|---|---|---|"]
    for f in res.findings:
        lines.append(f"| {f['setting']} | {f['finding']} ({f['source']}) | {_yes(f['reproduced'])} | {f['evidence']} |")
    lines.append("")
    for s in SETTINGS:
        fs = [f for f in res.findings if f["setting"] == s]
        lines.append(f"- {s}: {sum(f['reproduced'] for f in fs)} of {len(fs)} findings reproduced.")
    lines.append("")
    # invariants of the stance integrals
    worst_x = max(abs(r["braking_impulse"] - r["propulsive_impulse"]) / r["braking_impulse"] for r in res.mech_rows)
    lines += [f"Check: on a periodic gait the braking and propulsive impulses are equal (largest relative "
              f"difference {worst_x:.1e}).", ""]
    return lines


def _summary_section(res: Results) -> List[str]:
    """The findings in a few sentences, every number from the sections below."""
    lines = ["## Summary", ""]
    models = sorted({c["torque_model"] for c in res.conclusions}, key=TORQUE_MODELS.index)
    for n in res.config.normalisations:
        o = {m: next(c for c in res.conclusions if c["normalisation"] == n and c["torque_model"] == m
                     and c["conclusion"] == "overall") for m in models}
        f3 = [r for r in res.summary if r["figure"] == "fig3" and r["normalisation"] == n
              and r["torque_model"] == "constant"]
        rms = {r["setting"]: r["rms_difference_percent"] for r in f3}
        verdict = "the paper's conclusion " + "; ".join(f"with {m} torque {_overall(o[m])}" for m in models)
        krel_fit = next((best(f) for f in res.fits if f.normalisation == n and f.label == "Krel" and f.start == 0), None)
        k_fit = next((best(f) for f in res.fits if f.normalisation == n and f.label == "k" and f.start == 0), None)
        fit_text = ""
        if krel_fit and k_fit:
            fit_text = (f" Calibrated, the best constant Krel reaches chi² = {krel_fit[1]:.1f} and the best constant k "
                        f"{k_fit[1]:.1f} on {len(metabolic_target().points) - 1} degrees of freedom.")
        lines.append(f"- **{n.replace('-', ' ')}**: {verdict}. On Fig. 3 the RMS difference from the metabolic "
                     "data is " + ", ".join(f"{v:.1f} points ({s})" for s, v in rms.items()) + "." + fit_text)
    share = [r for r in res.low_summary if r["normalisation"] == "per-stride" and r["setting"] in KREL_SETTINGS]
    if share:
        def shares(key):
            return " / ".join(f"{round_half_even(r[key])}%" for r in share)

        lines.append(f"- Body-weight share per stride, {' / '.join(r['setting'] for r in share)}: "
                     f"{shares('body_weight_share_solved_percent')} from the curve solved down to "
                     f"{share[0]['lowest_body_weight_percent']:g}% BW, {shares('body_weight_share_linear_percent')} by "
                     f"the paper's linear extrapolation, {shares('body_weight_share_quadratic_percent')} by a "
                     "quadratic one.")
    counts = {s: (sum(f["reproduced"] for f in res.findings if f["setting"] == s),
                  sum(1 for f in res.findings if f["setting"] == s)) for s in SETTINGS}
    timing = [f for f in res.findings if f["finding"].split(" unchanged")[0] in ("contact time", "aerial time")]
    lines.append("- Mechanics: of the experiments' qualitative findings the model reproduces "
                 + ", ".join(f"{a} of {b} ({s})" for s, (a, b) in counts.items())
                 + f"; unchanged contact and aerial time with added mass alone in {sum(f['reproduced'] for f in timing)} "
                 f"of {len(timing)} cases (setting x quantity).")
    lines += ["- The paper's c = 14,000 Ns/m² as the lowest stable damping: see the Teunissen report "
              "(`results/teunissen2007/report.md`), which reads it per setting.", ""]
    return lines


def _closing_note(res: Results) -> List[str]:
    """What became of each finding of the statistical review (issue 21), with this run's numbers."""
    by = {(r["figure"], r["setting"], r["torque_model"], r["normalisation"]): r for r in res.summary}
    lines = ["## Closing note: the statistical review's findings", ""]
    if res.band_checks:
        ok = [c for c in res.band_checks if c["paired_ratio"] == c["paired_ratio"]]
        if ok:
            lines.append(f"- *Bands*: sampled 68% half-widths of 1.16-1.26 times the linearised s.d. from 48 draws were "
                         "read as curvature. Now "
                         f"{res.config.band_samples} draws, each ratio with its bootstrap 95% interval, the same draws "
                         f"through the linear model beside them (ratios {min(c['linear_draws_ratio'] for c in ok):.2f}-"
                         f"{max(c['linear_draws_ratio'] for c in ok):.2f}) and the paired ratio solved / linear "
                         f"({min(c['paired_ratio'] for c in ok):.2f}-{max(c['paired_ratio'] for c in ok):.2f}); "
                         "section 5 says what their intervals support.")
    lines.append("- *An assumption without a source*: the 20% stiffness spread has none at hand; section 5 says so "
                 "and shows the band at 10 / 20 / 30%; the speed held and the search box are sourced or stated as "
                 "ours there.")
    key = ("fig4", "Krel=20", "optimal", "per-stride")
    if key in by:
        r = by[key]
        lines.append(f"- *Borderline verdicts stated as verdicts*: \"Fig. 4B holds with optimal torque\" rested on RMS "
                     f"{r['rms_normalised_difference']:.4f} s.e.m. against 2. Every verdict is now "
                     "`hipslip_casadi.verdicts.follow_verdict`, with the statistic's 95% interval "
                     f"({r['rms_normalised_low']:.2f}-{r['rms_normalised_high']:.2f} here): {r['follows']}.")
    key = ("fig3", "Krel=20", "optimal", "per-stride")
    if key in by:
        r = by[key]
        lines.append("- *Two studies, two rules*: the optimal-torque study now takes its RMS over the 9 informative "
                     "conditions (not 10 with 100/100, zero by definition) and states its verdicts through the same "
                     "functions as this report (Krel = 20, Fig. 3, optimal torque: "
                     f"{r['rms_normalised_difference']:.2f} s.e.m., {r['follows']}, in both); a test compares the two "
                     "reports.")
    if res.force_minima:
        real = {k: v for k, (_, v) in res.force_minima.items()}
        named = [("100/100", "k=10kN/m"), ("120/100", "k=15kN/m")]
        lines.append(f"- *\"In 40 of 40 optima the vertical force has a local minimum inside stance\"*: a minimum now counts "
                     "only when it stands out of the solver's noise (re-simulated interval by interval; rise > "
                     f"{max(n for n, _ in res.force_minima.values()):.2g} N): {sum(bool(v) for v in real.values())} of "
                     f"{len(real)} optima; "
                     + ", ".join(f"{c} {s}: {'a minimum' if real.get((c, s)) else 'none'}" for c, s in named)
                     + " (`results/teunissen2007-optimal/report.md`).")
    if res.profiles:
        lines.append("- *Profile-likelihood intervals*: the edges were interpolated linearly on the scan's grid; "
                     "they are now found by root-finding on the profile to 1e-3 (section 4; tested against a fine "
                     "scan).")
    lines += ["- *A verdict at the rounding digit*: reported shares are rounded once, half-even, from the stored "
              "number (`hipslip_casadi.verdicts.round_half_even`), and the Teunissen study computes the share in "
              "exact arithmetic: Table 2's k = 15 share, 20.85 exactly, prints 20.8 in every run.", ""]
    return lines


def markdown(res: Results, prov) -> str:
    """The report (``report.md``) of the results ``res`` with the provenance ``prov``."""
    lines = ["# Re-analysis of Ackerman & Seipel (2016): normalisation, low body weight, mechanics, calibration", "",
             "Every number below is computed by `hipslip study reanalysis` (`hipslip_studies.reanalysis`); the "
             f"experimental values are Teunissen et al. (2007), {METABOLIC_UNCERTAINTY} (their Figs 2-3: "
             "\"Error bars are s.e.m.\").", ""]
    lines += _summary_section(res)
    lines += _normalisation_section(res)
    lines += _low_section(res)
    lines += _mechanics_section(res)
    lines += calibration_section(res)
    lines += bands_section(res)
    lines += _closing_note(res)
    lines += ["## Provenance", "", *provenance_markdown(prov), "",
              "Files: " + ", ".join(f"`{f}`" for f in _FILES) + "; the figures "
              + ", ".join(f"`{f}`" for f in _FIGURES) + " (PNG and PDF by default; per metre is drawn with per "
              "second when their percentages are the same)."]
    return "\n".join(lines) + "\n"


_FILES = ("report.md", "normalisation.csv", "normalisation_summary.csv", "conclusions.csv", "low_body_weight.csv",
          "low_body_weight_summary.csv", "mechanics.csv", "mechanics_findings.csv", "calibration.csv",
          "profile.csv", "beta_profile.csv", "bands.csv", "band_check.csv")
_FIGURES = ("normalisation_*", "low_body_weight", "mechanics_timing", "mechanics_forces", "profile", "bands")
