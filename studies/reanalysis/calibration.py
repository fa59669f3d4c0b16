"""Section 4, calibration: Krel, then Krel and c, then Krel, c and beta fitted to the metabolic data
(:func:`hipslip_casadi.calibration.calibrate`, exact gradients), for each normalisation, from two starts;
profile likelihoods of Krel; chi^2 along beta; a fit to the mechanics where it is quantitative; and a
synthetic target the fit must recover. Which fits, from how many starts: the :class:`~.config.Config`
(:data:`~.config.FITS`).

A fit that is out of the model's reach is kept as the error that says why (:class:`FitRecord`), with its
best point: the report shows it as no fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from hipslip_casadi import Parameters
from hipslip_casadi.calibration import (
    FREE_PARAMETERS,
    CalibrationResult,
    calibrate,
    combined_target,
    mechanics_target,
    metabolic_target,
    predict,
    profile_likelihood,
)
from hipslip_casadi.exceptions import CalibrationError
from hipslip_casadi.interrupts import check_interrupted
from hipslip_casadi.schema import FAILED, VERIFIED, Field

from .config import Config
from .tables import table

#: The two starts of every fit (values of the free parameters; the others are the paper's).
STARTS = (
    {"relative_stiffness": 20.0, "stiffness": 10_000.0, "damping": 20_000.0, "landing_angle": math.radians(65.0)},
    {"relative_stiffness": 40.0, "stiffness": 20_000.0, "damping": 12_000.0, "landing_angle": math.radians(62.0)},
)
#: The synthetic check: a target made by the model itself at these parameters must be recovered.
SYNTHETIC = {"relative_stiffness": 26.0, "damping": 17_000.0, "landing_angle": math.radians(63.0)}


@dataclass(frozen=True)
class FitRecord:
    """One calibration of the study: its result, or the error that says why there is none."""

    normalisation: str
    label: str
    free: Tuple[str, ...]
    start: int
    result: Optional[CalibrationResult] = None
    error: Optional[Exception] = None
    target: str = "teunissen2007"


CALIBRATION_COLUMNS = ["target", "normalisation", "fit", "start", "status", "failure_type", "relative_stiffness",
                       "relative_stiffness_se", "stiffness", "stiffness_se", "damping", "damping_se",
                       "landing_angle_deg", "landing_angle_se_deg", "chi_square", "degrees_of_freedom",
                       "reduced_chi_square", "p_value", "iterations", "evaluations",
                       "verification_difference_percent", "message"]  # no timing: a rerun gives the same table
table("calibration.csv", "Every fit of the model to the data: values, standard errors, goodness of fit.",
      *CALIBRATION_COLUMNS, fields=(
          Field("target", "", "str", "The measured data fitted (a calibration target's name)."),
          Field("failure_type", "", "str", "The error's type when there is no verified fit (its best point in "
                                           "the value columns); empty for a fit."),
          Field("relative_stiffness", "1", "float?", "Fitted or held Krel (empty with a k law)."),
          Field("stiffness", "N/m", "float?", "Fitted or held k (empty with a Krel law)."),
          Field("damping", "Ns/m^2", "float?", "Fitted or held c."),
          Field("landing_angle_deg", "deg", "float?", "Fitted or held landing angle."),
          Field("chi_square", "1", "float?", "Weighted sum of squares (empty without a fit)."),
          Field("degrees_of_freedom", "", "int?", "Target points minus free parameters."),
          Field("iterations", "", "int?", "Levenberg-Marquardt iterations."),
          Field("evaluations", "", "int?", "Gait-set evaluations of the fit."),
          Field("verification_difference_percent", "%", "float?", "Largest difference of the predictions of the "
                                                                  "optimum re-solved from scratch and of the fit.")))


def _start(free, index):
    return {n: STARTS[index][n] for n in free}


def run_fits(config: Config, options=None) -> List[FitRecord]:
    """The fits of item 4 (:data:`FITS`) for each normalisation, from ``config.starts`` starts."""
    target = metabolic_target()
    out = []
    for n in config.normalisations:
        for label, free in config.fits:
            for i in range(config.starts):
                try:
                    r = calibrate(target, free, start=_start(free, i), normalisation=n, options=options)
                    out.append(FitRecord(n, label, free, i, result=r))
                except CalibrationError as err:
                    check_interrupted(str(err))
                    out.append(FitRecord(n, label, free, i, error=err))
    return out


def mechanics_fits(options=None) -> List[FitRecord]:
    """(Krel, c, beta) fitted to the mechanics target, and to the metabolic and mechanics targets together."""
    out = []
    free = ("relative_stiffness", "damping", "landing_angle")
    for name, target, norms in (("teunissen2007-mechanics", mechanics_target(), ("per-stride",)),
                                ("teunissen2007-combined", combined_target(), ("per-stride", "per-second"))):
        for n in norms:
            try:
                r = calibrate(target, free, start=_start(free, 0), normalisation=n, options=options)
                out.append(FitRecord(n, "Krel, c, beta", free, 0, result=r, target=name))
            except CalibrationError as err:
                check_interrupted(str(err))
                out.append(FitRecord(n, "Krel, c, beta", free, 0, error=err, target=name))
    return out


def calibration_rows(records):
    """The rows of ``calibration.csv``: one per record, its fit or its error with the best point."""
    rows = []
    for f in records:
        row = {"target": f.target, "normalisation": f.normalisation, "fit": f.label, "start": f.start + 1}
        if f.result is None:
            row.update(status=FAILED, failure_type=type(f.error).__name__, message=str(f.error))
            best = getattr(f.error, "best_values", {}) or {}
            for n, v in best.items():
                row["landing_angle_deg" if n == "landing_angle" else n] = math.degrees(v) if n == "landing_angle" \
                    else v
            row["chi_square"] = getattr(f.error, "best_chi_square", math.nan)
        else:
            r = f.result
            se = r.standard_errors
            row.update(status=VERIFIED, failure_type="", message="")
            for n, v in r.parameters.items():
                if n == "landing_angle":
                    row["landing_angle_deg"] = math.degrees(v)
                    if n in se:
                        row["landing_angle_se_deg"] = math.degrees(se[n])
                else:
                    row[n] = v
                    if n in se:
                        row[f"{n}_se"] = se[n]
            row.update(chi_square=r.chi_square, degrees_of_freedom=r.degrees_of_freedom,
                       reduced_chi_square=r.reduced_chi_square, p_value=r.p_value, iterations=r.iterations,
                       evaluations=r.evaluations,
                       verification_difference_percent=r.verification_difference)
        rows.append(row)
    return rows


def best(f: FitRecord) -> Tuple[Dict[str, float], float]:
    """(fitted values, chi^2) of a record: the fit's, or the best point of a fit that was out of reach."""
    if f.result is not None:
        return dict(f.result.values), f.result.chi_square
    return dict(getattr(f.error, "best_values", {}) or {}), getattr(f.error, "best_chi_square", math.nan)


def start_agreement(records):
    """Per (target, normalisation, fit): the largest relative difference of the best values between starts
    (NaN unless every start ended with the same kind of outcome and has values), and the outcome."""
    groups: Dict[tuple, List[FitRecord]] = {}
    for f in records:
        groups.setdefault((f.target, f.normalisation, f.label), []).append(f)
    out = {}
    for key, fs in groups.items():
        kinds = {"fit" if f.result is not None else type(f.error).__name__ for f in fs}
        vals = [best(f)[0] for f in fs]
        if len(fs) > 1 and len(kinds) == 1 and all(set(v) == set(f.free) for v, f in zip(vals, fs)):
            out[key] = (max(abs(a[n] - b[n]) / abs(a[n]) for a in vals for b in vals for n in a), kinds.pop())
        else:
            out[key] = (math.nan, ", ".join(sorted(kinds)))
    return out


PROFILE_COLUMNS = ["normalisation", "fit", "parameter", "value", "chi_square", "delta_chi_square",
                   "gauss_newton_delta_chi_square", "fitted_damping", "fitted_relative_stiffness"]
table("profile.csv", "Profile likelihoods: chi_square with one parameter held, the others re-fitted.",
      *PROFILE_COLUMNS, fields=(
          Field("chi_square", "1", "float?", "Weighted sum of squares (empty where no gait)."),
          Field("delta_chi_square", "1", "float?", "chi_square minus its minimum."),
          Field("fitted_damping", "Ns/m^2", "float?", "The re-fitted c (empty when held or not free)."),
          Field("fitted_relative_stiffness", "1", "float?", "The re-fitted Krel (empty when held or not free).")))


def first_fit(records, n, label):
    """The result of the first record of normalisation ``n`` and fit ``label`` that is a fit, or None."""
    return next((f.result for f in records if f.normalisation == n and f.label == label and f.result is not None),
                None)


def run_profiles(records, config: Config, options=None):
    """Profile likelihoods of Krel (its fit alone: a scan; with c: c re-fitted), per normalisation,
    over +/- 4 Gauss-Newton standard errors (at most a factor 2 either way), and of beta for the
    three-parameter fit where it stopped on an edge (Krel and c re-fitted at beta = 50-70 deg)."""
    out = []
    for n in config.normalisations:
        for label in ("Krel", "Krel, c"):
            r = first_fit(records, n, label)
            if r is None:
                continue
            k, se = r.values["relative_stiffness"], r.standard_errors["relative_stiffness"]
            lo, hi = max(k - 4 * se, k / 2, FREE_PARAMETERS["relative_stiffness"].low), min(k + 4 * se, 2 * k)
            values = np.linspace(lo, hi, config.profile_points)
            out.append((n, label, r, profile_likelihood(r, "relative_stiffness", values, options=options)))
    return out


def profile_rows(profiles):
    """The rows of ``profile.csv``: every point of every profile beside the Gauss-Newton parabola."""
    rows = []
    for n, label, r, prof in profiles:
        j = r.free.index(prof.parameter)
        se = math.sqrt(r.covariance[j, j])
        for row in prof.rows():
            rows.append({"normalisation": n, "fit": label, **row,
                         "gauss_newton_delta_chi_square": ((row["value"] - prof.optimum) / se) ** 2})
    return rows


def beta_profile(config: Config, records=(), options=None):
    """chi^2 per stride with beta held at 50-70 deg, Krel and c fitted (a valley, or a minimum?).

    At the paper's 65 deg it is the study's (Krel, c) fit per stride from the first start when ``records`` has
    it (the same calibration: not made twice)."""
    if "per-stride" not in config.normalisations or not any(label == "Krel, c, beta" for label, _ in config.fits):
        return []
    target = metabolic_target()
    free = ("relative_stiffness", "damping")
    rows, start = [], _start(free, 0)
    known = next((f.result for f in records if (f.normalisation, f.free, f.start) == ("per-stride", free, 0)
                  and f.result is not None), None)
    for deg in (65.0, 62.5, 60.0, 57.5, 55.0, 52.5, 50.0):
        try:
            if math.radians(deg) == Parameters().landing_angle and known is not None:  # the paper's beta
                r = known
            else:
                r = calibrate(target, free, start={**start, "landing_angle": math.radians(deg)},
                              normalisation="per-stride", options=options)
        except CalibrationError as err:
            check_interrupted(str(err))
            rows.append({"landing_angle_deg": deg, "chi_square": math.nan, "relative_stiffness": math.nan,
                         "damping": math.nan, "message": str(err)})
            break
        start = dict(r.values)
        rows.append({"landing_angle_deg": deg, "chi_square": r.chi_square, **r.values, "message": ""})
    return sorted(rows, key=lambda r: r["landing_angle_deg"])


BETA_COLUMNS = ["landing_angle_deg", "chi_square", "relative_stiffness", "damping", "message"]
table("beta_profile.csv", "The fit of Krel and c at each held landing angle.", *BETA_COLUMNS, fields=(
    Field("chi_square", "1", "float?", "Weighted sum of squares (empty without a fit)."),
    Field("relative_stiffness", "1", "float?", "The fitted Krel."),
    Field("damping", "Ns/m^2", "float?", "The fitted c.")))


def synthetic_check(options=None):
    """A target made by the model at :data:`SYNTHETIC` (the metabolic target's points and errors), fitted
    with the three parameters from the paper's values: (result, largest relative error of the recovery)."""
    target = metabolic_target()
    made = predict(target, SYNTHETIC, options=options)
    r = calibrate(target.with_values(made.values, name="synthetic"), tuple(SYNTHETIC),
                  start=_start(tuple(SYNTHETIC), 0), options=options)
    return r, max(abs(r.values[n] / v - 1.0) for n, v in SYNTHETIC.items())
