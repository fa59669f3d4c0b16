"""Section 5, uncertainty bands on the Figs 3-5 curves: from the calibrated covariance and from a
subject-to-subject spread of leg stiffness (:data:`STIFFNESS_SPREAD`, an assumption: no measurement of it
is at hand, so the report shows the bands at each of :data:`STIFFNESS_SPREADS`), both linearised by the
exact sensitivities, and checked against sampling (every sample's gaits solved) at
:data:`BAND_CHECK_CONDITIONS`.

The check's comparison means something only with its sampling noise beside it: the same parameter draws
are also pushed through the *linear* model (J times the draw's offset), and each ratio (sampled 68%
half-width / linearised s.d.) carries a bootstrap 95% interval over the draws
(:data:`BOOTSTRAP_RESAMPLES`), as does the paired ratio solved / linear over the same draws, which the
draws' own scatter cancels from: curvature shows as a paired ratio whose interval excludes 1.
"""

from __future__ import annotations

import math

import numpy as np

from hipslip_casadi.calibration import FREE_PARAMETERS, CalibrationTarget, predict
from hipslip_casadi.exceptions import GaitNotFoundError
from hipslip_casadi.interrupts import check_interrupted

from .calibration import first_fit
from .config import Config
from .tables import table

#: The subject-to-subject spread of leg stiffness propagated to the curves: one standard deviation, relative.
#: Our assumption (no measurement of runners' spread of Krel is at hand): the band is also shown at each of
#: :data:`STIFFNESS_SPREADS`, and the sampled check is made at this one.
STIFFNESS_SPREAD = 0.20
#: The spreads the report shows the stiffness band at (the linearised band is proportional to the spread).
STIFFNESS_SPREADS = (0.10, 0.20, 0.30)
#: Conditions where the linearised bands are checked against sampled ones.
BAND_CHECK_CONDITIONS = ("100/25", "130/130", "130/100")
#: Bootstrap resamples of the draws for the ratios' 95% intervals.
BOOTSTRAP_RESAMPLES = 2000


BAND_COLUMNS = ["normalisation", "fit", "condition", "prediction_percent", "calibration_se_percent",
                "spread_sd_percent", "metabolic_mean_percent", "metabolic_sem_percent"]
BAND_CHECK_COLUMNS = ["normalisation", "source", "condition", "linearised_sd_percent", "sampled_half_width_percent",
                      "sampled_sd_percent", "ratio", "ratio_low", "ratio_high", "linear_draws_ratio",
                      "linear_draws_ratio_low", "linear_draws_ratio_high", "paired_ratio", "paired_ratio_low",
                      "paired_ratio_high", "linear_step_percent", "minus_one_sd_percent", "plus_one_sd_percent",
                      "samples"]
table("bands.csv", "The calibrated predictions with their uncertainty bands.", *BAND_COLUMNS)
table("band_check.csv", "The linearised bands checked against re-solved samples.", *BAND_CHECK_COLUMNS)


def _half_width(x, axis=-1):
    """Half the width of the central 68% (the 15.865th to 84.135th percentile) of ``x`` along ``axis``."""
    lo, hi = np.percentile(x, [15.865, 84.135], axis=axis)
    return (hi - lo) / 2


def ratio_intervals(solved, linear, sd, rng, resamples=BOOTSTRAP_RESAMPLES):
    """Bootstrap 95% intervals over the draws: of the solved half-width / ``sd``, of the linear draws'
    half-width / ``sd`` and of the paired ratio solved / linear half-width (the same resampled draws).

    Returns
    -------
    dict
        ``ratio``, ``linear_draws_ratio``, ``paired_ratio`` and each with ``_low``, ``_high``.
    """
    solved, linear = np.asarray(solved, float), np.asarray(linear, float)
    idx = rng.integers(0, solved.size, size=(resamples, solved.size))
    hs, hl = _half_width(solved[idx]), _half_width(linear[idx])
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):  # a resample of a few equal draws has no width
        for key, point, boot in (("ratio", _half_width(solved) / sd, hs / sd),
                                 ("linear_draws_ratio", _half_width(linear) / sd, hl / sd),
                                 ("paired_ratio", _half_width(solved) / _half_width(linear), hs / hl)):
            boot = boot[np.isfinite(boot)]
            lo, hi = np.percentile(boot, [2.5, 97.5]) if boot.size else (math.nan, math.nan)
            out.update({key: float(point), f"{key}_low": float(lo), f"{key}_high": float(hi)})
    return out


def _band_fit(records, n):
    """The fit whose covariance the bands propagate: Krel and c if it converged, else Krel alone."""
    for label in ("Krel, c", "Krel"):
        r = first_fit(records, n, label)
        if r is not None:
            return label, r
    return None, None


def _spread_covariance(r):
    """The covariance of a subject-to-subject spread of leg stiffness (:data:`STIFFNESS_SPREAD`, one s.d.)."""
    C = np.zeros((len(r.free), len(r.free)))
    j = r.free.index("relative_stiffness")
    C[j, j] = (STIFFNESS_SPREAD * r.values["relative_stiffness"]) ** 2
    return C


def run_bands(records, config: Config, options=None):
    """Bands on the % work of every condition by the calibrated covariance and by the stiffness spread,
    and the linearised bands against sampled ones at :data:`BAND_CHECK_CONDITIONS`."""
    rows, checks, fits = [], [], {}
    rng = np.random.default_rng(20071)
    for n in config.normalisations:
        label, r = _band_fit(records, n)
        if r is None:
            continue
        fits[n] = (label, r)
        cal = r.prediction_standard_errors()
        spread = r.prediction_standard_errors(_spread_covariance(r))
        for p, y, a, b in zip(r.target.points, r.predictions, cal, spread):
            rows.append({"normalisation": n, "fit": label, "condition": p.condition, "prediction_percent": y,
                         "calibration_se_percent": a, "spread_sd_percent": b, "metabolic_mean_percent": p.value,
                         "metabolic_sem_percent": p.uncertainty})
        idx = [i for i, p in enumerate(r.target.points) if p.condition in BAND_CHECK_CONDITIONS]
        sub = CalibrationTarget(r.target.name, tuple(r.target.points[i] for i in idx), r.target.uncertainty_label)
        for source, C, sd in (("calibration covariance", r.covariance, cal), ("stiffness spread",
                                                                                  _spread_covariance(r), spread)):
            theta = np.array([r.values[k] for k in r.free])
            draws = rng.multivariate_normal(theta, C, size=config.band_samples)
            samples, kept = [], []
            for d in draws:
                vals = {**r.fixed, **dict(zip(r.free, d))}
                if not all(FREE_PARAMETERS[k].low <= v <= FREE_PARAMETERS[k].high for k, v in vals.items()):
                    continue
                try:
                    samples.append(predict(sub, vals, normalisation=n, gaits=r.gaits, options=options).values)
                    kept.append(d)
                except GaitNotFoundError as err:
                    check_interrupted(str(err))
            samples = np.array(samples)
            # the same draws through the linear model: what the sampled ratio is without any curvature
            lin = (np.array(kept) - theta) @ r.jacobian[idx].T if kept else np.empty((0, len(idx)))
            # one standard deviation along the leading direction, solved: the linearisation's asymmetry
            w, V = np.linalg.eigh(C)
            step = V[:, -1] * math.sqrt(max(w[-1], 0.0))
            ends = []
            for sign in (-1.0, 1.0):
                vals = {**r.fixed, **{k: r.values[k] + sign * s for k, s in zip(r.free, step)}}
                try:
                    ends.append(predict(sub, vals, normalisation=n, gaits=r.gaits, options=options).values)
                except GaitNotFoundError as err:
                    check_interrupted(str(err))
                    ends.append(np.full(len(idx), np.nan))
            linear = r.jacobian[idx] @ step
            for j, i in enumerate(idx):
                ok = len(samples) > 2
                half = float(_half_width(samples[:, j])) if ok else math.nan
                ratios = (ratio_intervals(samples[:, j], lin[:, j], float(sd[i]), rng) if ok else
                          {k: math.nan for k in BAND_CHECK_COLUMNS if "ratio" in k})
                checks.append({"normalisation": n, "source": source, "condition": r.target.points[i].condition,
                               "linearised_sd_percent": float(sd[i]), "sampled_half_width_percent": half,
                               "sampled_sd_percent": float(np.std(samples[:, j], ddof=1)) if ok else math.nan,
                               **ratios, "linear_step_percent": float(linear[j]),
                               "minus_one_sd_percent": float(ends[0][j] - r.predictions[i]),
                               "plus_one_sd_percent": float(ends[1][j] - r.predictions[i]), "samples": len(samples)})
    return rows, checks, fits
