"""A critical re-analysis of Ackerman & Seipel (2016): how its conclusion depends on the normalisation of the
work, the model at low body weight, its mechanics against measured running, and the model calibrated to
the metabolic data with exact gradients (issue 11).

The conclusion under test (the paper's sections 4.1-4.3 and Figs 3-5): with a constant relative leg
stiffness Krel the % positive mechanical work of the model follows the % metabolic cost that
Teunissen et al. (2007) measured when body weight and mass are changed, with a constant leg stiffness k
it does not; and supporting body weight takes 66-71% of the work.

1. Normalisation: Table 2's % work is work per stride; the metabolic cost is a rate. The same
   comparison per stride, per second and per metre (constant and optimal hip torque), figure by figure.
2. Low body weight: the model solved down to 1% body weight; the body-weight share from the solved
   curve beside the paper's linear and a quadratic extrapolation.
3. Mechanics against measured running: contact and aerial time, duty factor, step frequency, peak
   vertical force, braking and propulsive impulses and the resultant force's angle, against the
   qualitative findings of Teunissen et al. (2007) and Chang et al. (2000).
4. Calibration: Krel, then Krel and c, then Krel, c and beta fitted to the metabolic data
   (:func:`hipslip_casadi.calibration.calibrate`, exact gradients), for each normalisation, from two
   starts; profile likelihoods; a fit to the mechanics where it is quantitative.
5. Uncertainty bands on the Figs 3-5 curves from the calibrated covariance and from a subject-to-subject
   spread of leg stiffness, linearised by the sensitivities and checked against sampling.

One module per section, each read top to bottom: :mod:`.normalisation`, :mod:`.low_body_weight`,
:mod:`.mechanics`, :mod:`.calibration`, :mod:`.bands`; the figures in :mod:`.figures`, the report in
:mod:`.report` (sections 4-5 in :mod:`.report_calibration`); what is computed and what was in
:mod:`.config` (:class:`Config`, :class:`Results`). This module computes it (:func:`compute`) and writes
the result set (:func:`files`, :func:`run`).
The measured data and the calibration targets are the package's (:mod:`hipslip_casadi.datasets`,
:func:`hipslip_casadi.calibration.metabolic_target`).
"""

from __future__ import annotations

from typing import Dict

from hipslip_casadi.calibration import (  # the targets re-exported: they were this study's
    MECHANICS_ASSUMED_SE,
    NORMALISATIONS,
    TARGETS,
    combined_target,
    mechanics_target,
    metabolic_target,
)
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.presentation import figure_files
from hipslip_casadi.study import provenance, solve_cases
from hipslip_studies import teunissen2007

from . import report
from .bands import BAND_CHECK_COLUMNS, BAND_COLUMNS, STIFFNESS_SPREAD, run_bands
from .calibration import (
    BETA_COLUMNS,
    CALIBRATION_COLUMNS,
    PROFILE_COLUMNS,
    STARTS,
    SYNTHETIC,
    beta_profile,
    calibration_rows,
    mechanics_fits,
    profile_rows,
    run_fits,
    run_profiles,
    synthetic_check,
)
from .config import COARSE, FITS, LOW_BODY_WEIGHTS, Config, Results
from .figures import (
    MECHANICS_FIGURES,
    bands_figure,
    low_body_weight_figure,
    mechanics_figure,
    normalisation_figure,
    normalisation_figures,
    profile_figure,
)
from .low_body_weight import LOW_COLUMNS, LOW_SUMMARY_COLUMNS, low_body_weight_rows, low_body_weight_summary
from .mechanics import FINDING_COLUMNS, MECHANICS_COLUMNS, mechanics_findings, mechanics_rows
from .normalisation import (
    CONCLUSION_COLUMNS,
    NORMALISATION_COLUMNS,
    SUMMARY_COLUMNS,
    TORQUE_MODELS,
    normalisation_rows,
    normalisation_summary,
    paper_conclusions,
    quadratic_body_weight_share,
)

__all__ = [
    "Config", "COARSE", "FITS", "LOW_BODY_WEIGHTS", "Results", "compute", "files", "run",
    # the tables' columns (each registered beside them: .tables.table)
    "NORMALISATION_COLUMNS", "SUMMARY_COLUMNS", "CONCLUSION_COLUMNS", "LOW_COLUMNS", "LOW_SUMMARY_COLUMNS",
    "MECHANICS_COLUMNS", "FINDING_COLUMNS", "CALIBRATION_COLUMNS", "PROFILE_COLUMNS", "BETA_COLUMNS",
    "BAND_COLUMNS", "BAND_CHECK_COLUMNS",
    # the sections' names that tests, the benchmark and the figures use
    "NORMALISATIONS", "TORQUE_MODELS", "STARTS", "SYNTHETIC", "STIFFNESS_SPREAD", "MECHANICS_FIGURES",
    "normalisation_summary", "paper_conclusions", "quadratic_body_weight_share", "normalisation_figure",
    "normalisation_figures",
    "low_body_weight_figure", "mechanics_figure", "profile_figure", "bands_figure",
    # the calibration targets, now hipslip_casadi.calibration's
    "metabolic_target", "mechanics_target", "combined_target", "TARGETS", "MECHANICS_ASSUMED_SE",
]


def compute(config: Config = Config(), *, options=None, progress=None) -> Results:
    """Run every part of the study (see the module docstring)."""
    if config.optimal:
        from hipslip_studies import teunissen2007_optimal

        gaits, optimal = teunissen2007_optimal.solve_all(progress=progress)
    else:
        gaits, optimal = solve_cases(teunissen2007.cases(), options=options, progress=progress), None
    norm_rows = normalisation_rows(gaits, optimal)
    summary = normalisation_summary(norm_rows, config.normalisations)
    low_rows, low_ends = low_body_weight_rows(gaits, config.low_body_weights)
    mech_rows = mechanics_rows(gaits)
    fits = run_fits(config, options)
    res = Results(config, norm_rows, summary, paper_conclusions(summary), low_rows, low_ends,
                  low_body_weight_summary(low_rows), mech_rows, mechanics_findings(mech_rows), fits)
    if config.mechanics_fits:
        res.mech_fits = mechanics_fits(options)
    res.profiles = run_profiles(fits, config, options)
    res.beta_rows = beta_profile(config, fits, options)
    res.band_rows, res.band_checks, res.band_fits = run_bands(fits, config, options)
    if config.synthetic_check:
        res.synthetic = synthetic_check(options)
    if optimal:  # the optima's stance-force minima above the solver's noise (the closing note counts them)
        res.force_minima = {k: (teunissen2007_optimal.force_noise(o), teunissen2007_optimal.stance_force_minima(
            o, teunissen2007_optimal.force_noise(o))) for k, o in optimal.items()}
    return res


def files(res: Results, prov, figure_output=None) -> Dict[str, object]:
    """The result set: CSVs, figures (in the formats and dpi of ``figure_output``, a
    :class:`~hipslip_casadi.presentation.FigureOutput`; default 300-dpi PNG and PDF) and the report."""
    out = {
        "normalisation.csv": csv_text(res.norm_rows, NORMALISATION_COLUMNS),
        "normalisation_summary.csv": csv_text(res.summary, SUMMARY_COLUMNS),
        "conclusions.csv": csv_text(res.conclusions, CONCLUSION_COLUMNS),
        "low_body_weight.csv": csv_text(res.low_rows, LOW_COLUMNS),
        "low_body_weight_summary.csv": csv_text(res.low_summary, LOW_SUMMARY_COLUMNS),
        "mechanics.csv": csv_text(res.mech_rows, MECHANICS_COLUMNS),
        "mechanics_findings.csv": csv_text(res.findings, FINDING_COLUMNS),
        "calibration.csv": csv_text(calibration_rows(res.fits + res.mech_fits), CALIBRATION_COLUMNS),
        "profile.csv": csv_text(profile_rows(res.profiles), PROFILE_COLUMNS),
        "beta_profile.csv": csv_text(res.beta_rows, BETA_COLUMNS),
        "bands.csv": csv_text(res.band_rows, BAND_COLUMNS),
        "band_check.csv": csv_text(res.band_checks, BAND_CHECK_COLUMNS),
    }
    figs = normalisation_figures(res.norm_rows, list(res.config.normalisations))
    figs["low_body_weight"] = low_body_weight_figure(res.low_rows)
    for name, qs in MECHANICS_FIGURES.items():
        figs[name] = mechanics_figure(res.mech_rows, qs)
    if res.profiles:
        figs["profile"] = profile_figure(res.profiles)
    if res.band_fits:
        figs["bands"] = bands_figure(res.band_rows, res.band_fits)
    out.update(figure_files(figs, figure_output))
    out["report.md"] = report.markdown(res, prov)
    return out


def run(out_dir="results/reanalysis", *, config: Config = Config(), options=None, progress=None, command=None,
        figure_output=None):
    """Compute the study and write its files into ``out_dir`` (atomically; nothing unless every part ran).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    res = compute(config, options=options, progress=progress)
    return write_files(out_dir, files(res, provenance(command), figure_output))
