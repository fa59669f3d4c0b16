"""The study's figures, drawn from its rows in the package's style (:mod:`hipslip_casadi.presentation`):
each normalisation in the layout of Figs 3-5, the low-body-weight curve, the mechanics, the profile
likelihoods and the calibrated bands.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

from hipslip_casadi.calibration import NORMALISATIONS, Z95
from hipslip_casadi.datasets import REGRESSION_INTERCEPT, REGRESSION_SLOPE
from hipslip_casadi.presentation import (
    EXPERIMENT_MARKER,
    KREL,
    PRINT_WIDTH,
    SIMULATION_COLOR,
    experiment_label,
    parameter_label,
    series_kwargs,
    setting_label,
    setting_style,
    styled,
    variant_kwargs,
)
from hipslip_studies.teunissen2007 import FIGURES, REDUCED_WEIGHT_CONDITIONS, SETTINGS, paper_table

from .bands import STIFFNESS_SPREAD
from .mechanics import MECHANICS
from .normalisation import TORQUE_MODELS, body_weight_and_mass, percent_key

EXPERIMENT_LABEL = experiment_label()
#: The calibrated model (one curve per panel, not a stiffness setting) and its stiffness-spread band.
CALIBRATED_COLOR = "#009E73"
SPREAD_COLOR = "0.35"


def _experiment(ax, x, mean, sem):
    ax.errorbar(x, mean, yerr=sem, label=EXPERIMENT_LABEL, **EXPERIMENT_MARKER)


def _unique_handles(axes):
    """(handles, labels) of the figure's axes, each label once, in drawing order."""
    seen = {}
    for ax in axes:
        for h, label in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(label, h)
    return list(seen.values()), list(seen)


def _legend_below(fig, ncols=3):
    """One legend for the figure, outside the panels (it covers no data)."""
    fig.legend(*_unique_handles(fig.axes), loc="outside lower center", ncols=ncols)


#: The y label of the inner columns of a row of Figs 3-5 (the outer one names the quantity).
_PERCENT = "(% of 100/100)"
#: The x labels of Figs 3-5 side by side (the panel titles say what is held).
_SHORT_XLABELS = ("body weight (% of normal)", "mass and weight (% of normal)", "body mass (% of normal)")


def _words(normalisation):
    return normalisation.replace("-", " ")


def _fit_symbols(label):
    """A fit's label ("Krel, c, beta") in the figures' symbols."""
    return label.replace("Krel", KREL).replace("beta", r"$\beta$")


#: Percentage points within which two normalisations' % of 100/100 are the same figure: far below what a
#: figure shows (a line is about 0.1 points wide); per second and per metre differ by 4e-8 points in the
#: study (its gaits' speeds are 3 m/s to the solver's tolerance).
SAME_PERCENT = 1e-6


def same_percentages(rows, normalisations):
    """The normalisations of ``normalisations`` whose % of 100/100 equal the first one's in every row (within
    :data:`SAME_PERCENT` points): per second and per metre, when every gait runs at the same speed. Their
    figures are one."""
    first = percent_key(normalisations[0])
    return [n for n in normalisations
            if all(abs(r[percent_key(n)] - r[first]) <= SAME_PERCENT for r in rows)]


def normalisation_figures(rows, normalisations):
    """:func:`normalisation_figure` of each normalisation by file stem (``normalisation_per-stride``); those
    whose percentages are the same (:func:`same_percentages`: per second and per metre at one speed) share
    one figure, named after the first and labelled with both."""
    figs, done = {}, set()
    for n in normalisations:
        if n in done:
            continue
        same = same_percentages(rows, [n] + [m for m in normalisations if m not in done and m != n])
        done.update(same)
        figs[f"normalisation_{n}"] = normalisation_figure(rows, n, also=same[1:])
    return figs


@styled
def normalisation_figure(rows, normalisation, also=()):
    """Figs 3-5 in one, as small multiples: a row per stiffness setting, a column per figure, % work of one
    normalisation under each torque model (constant torque open markers, optimal filled and dashed) beside
    the data; ``also``: the normalisations with the same percentages, named in the y label."""
    key = percent_key(normalisation)
    by = {(r["condition"], r["setting"], r["torque_model"]): r for r in rows}
    models = sorted({r["torque_model"] for r in rows}, key=TORQUE_MODELS.index)
    settings = [s for s in SETTINGS if any(r["setting"] == s for r in rows)]
    fig = Figure(figsize=(PRINT_WIDTH, 1.75 * len(settings) + 1.3), layout="constrained")
    axes = fig.subplots(len(settings), 3, sharex="col", sharey="col", squeeze=False)
    words = " = ".join(_words(n) for n in (normalisation, *also))
    for col, ((_, ftitle, _, conds, x), xlabel) in enumerate(zip(FIGURES, _SHORT_XLABELS)):
        for row, s in enumerate(settings):
            ax = axes[row, col]
            for variant, model in enumerate(models):
                ax.plot(x, [by[(c, s, model)][key] for c in conds], **series_kwargs(s, variant))
            _experiment(ax, x, [by[(c, s, models[0])]["metabolic_mean_percent"] for c in conds],
                        [by[(c, s, models[0])]["metabolic_sem_percent"] for c in conds])
            ax.grid(True)
            if row == 0:
                ax.set_title(ftitle)
            if row == len(settings) - 1:
                ax.set_xlabel(xlabel)
            if col == 2:  # the row's setting, in its colour
                ax.text(1.04, 0.5, setting_label(s), transform=ax.transAxes, rotation=-90, ha="left",
                        va="center", color=setting_style(s).color)
            ax.set_ylabel(f"work {words}\n(% of 100/100)" if col == 0 else _PERCENT)
    handles = [Line2D([], [], label=f"{model} torque", **variant_kwargs(i)) for i, model in enumerate(models)]
    handles.append(axes[0, 0].containers[-1])
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles))
    return fig


@styled
def low_body_weight_figure(rows, normalisations=("per-stride", "per-second")):
    """% work down to the lowest body weight solved, with the linear and quadratic fits of the four conditions.

    Small multiples: a row per normalisation, a column per stiffness setting (per second the four settings'
    curves coincide and would hide one another on one panel), each with the data and their regression.
    """
    settings = [s for s in SETTINGS if any(r["setting"] == s for r in rows)]
    fig = Figure(figsize=(PRINT_WIDTH, 2.0 * len(normalisations) + 1.3), layout="constrained")
    axes = fig.subplots(len(normalisations), len(settings), sharex=True, sharey=True, squeeze=False)
    xs = np.linspace(0.0, 100.0, 201)
    exp = [next(c for c in paper_table() if c["condition"] == n) for n in REDUCED_WEIGHT_CONDITIONS]
    for row, n in enumerate(normalisations):
        key = percent_key(n)
        for col, s in enumerate(settings):
            ax = axes[row, col]
            color = setting_style(s).color
            rs = sorted([r for r in rows if r["setting"] == s], key=lambda r: r["body_weight_percent"])
            x = np.array([r["body_weight_percent"] for r in rs])
            y = np.array([r[key] for r in rs])
            four = np.isin(x, [body_weight_and_mass(c)[0] for c in REDUCED_WEIGHT_CONDITIONS])
            ax.plot(xs, REGRESSION_SLOPE * xs + REGRESSION_INTERCEPT, "k--", lw=0.8)
            ax.plot(xs, np.polyval(np.polyfit(x[four], y[four], 1), xs), ":", color=color, lw=1.0)
            ax.plot(xs, np.polyval(np.polyfit(x[four], y[four], 2), xs), "-.", color=color, lw=0.8)
            ax.plot(x, y, **{**series_kwargs(s), "ms": 3.0})
            _experiment(ax, [body_weight_and_mass(c["condition"])[0] for c in exp],
                        [c["experimental_mean"] for c in exp], [c["experimental_sem"] for c in exp])
            ax.set_xlim(0, 102)
            ax.set_ylim(0, 105)
            ax.grid(True)
            if row == 0:
                ax.set_title(setting_label(s))
            if row == len(normalisations) - 1:
                ax.set_xlabel("body weight\n(% of normal)")
            if col == 0:
                ax.set_ylabel(f"work {_words(n)}\n(% of 100/100)")
    handles = [Line2D([], [], label="solved (the column's setting)", **{**variant_kwargs(0), "ms": 3.0}),
               Line2D([], [], ls=":", color="0.3", lw=1.0, label="line through 25–100 % BW"),
               Line2D([], [], ls="-.", color="0.3", lw=0.8, label="quadratic through 25–100 % BW"),
               Line2D([], [], ls="--", color="k", lw=0.8,
                      label=f"Teunissen regression {REGRESSION_SLOPE:g} × %BW + {REGRESSION_INTERCEPT:g}"),
               axes[0, 0].containers[-1]]
    fig.legend(handles=handles, loc="outside lower center", ncols=2)
    return fig


#: The panels of the two mechanics figures: file stem -> quantities.
MECHANICS_FIGURES = {
    "mechanics_timing": ("contact_time", "aerial_time", "duty_factor", "step_frequency"),
    "mechanics_forces": ("peak_vertical_force", "braking_impulse", "braking_force_angle_deg",
                             "propulsive_force_angle_deg"),
}


#: How a mechanics quantity is drawn: key -> (factor from its unit, axis unit, log axis). Times in ms, the
#: aerial time on a log axis (it grows tenfold at the lowest body weight and would flatten every other curve).
_MECHANICS_AXES = {"contact_time": (1e3, "ms", False), "aerial_time": (1e3, "ms", True),
                   "duty_factor": (1.0, "dimensionless", False), "step_frequency": (1.0, "steps/s", False)}


@styled
def mechanics_figure(rows, quantities):
    """Figs 3-5 layout (columns) for mechanics quantities (rows) in their own units, the four settings.

    The values themselves, not % of 100/100 (each setting's 100/100 value is its point at
    100 %): times in ms, angles in degrees, forces in N, impulses in N s; the aerial time
    on a log axis. The experiments' findings are read in the report (``mechanics_findings.csv``).
    """
    by = {(r["condition"], r["setting"]): r for r in rows}
    fig = Figure(figsize=(PRINT_WIDTH, 1.8 * len(quantities) + 1.0), layout="constrained")
    axes = fig.subplots(len(quantities), 3, sharex="col", sharey="row", squeeze=False)
    for col, ((_, ftitle, _, conds, x), xlabel) in enumerate(zip(FIGURES, _SHORT_XLABELS)):
        for row, key in enumerate(quantities):
            ax = axes[row, col]
            label, unit = MECHANICS[key]
            factor, unit, log = _MECHANICS_AXES.get(key, (1.0, unit, False))
            for s in SETTINGS:
                ax.plot(x, [factor * by[(c, s)][key] for c in conds], **series_kwargs(s), label=setting_label(s))
            if log:  # ticks at 1, 2 and 5 of each decade, written as numbers (ms), not powers of ten
                ax.set_yscale("log")
                ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
                ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
                ax.yaxis.set_minor_formatter(NullFormatter())
            name = "horizontal impulse" if key == "braking_impulse" else label
            if row == 0:
                ax.set_title(ftitle)
            ax.grid(True)
            if col == 0:
                ax.set_ylabel(f"{name}\n({unit})")
            if row == len(quantities) - 1:
                ax.set_xlabel(xlabel)
    _legend_below(fig, ncols=4)
    return fig


@styled
def profile_figure(profiles):
    """chi^2 - chi^2_min of the Krel profiles beside the Gauss-Newton parabola, and the 95% level."""
    n_panels = max(1, len(profiles))
    fig = Figure(figsize=(PRINT_WIDTH, 3.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n_panels, sharey=True))
    for ax, (n, label, r, prof) in zip(axes, profiles):
        j = r.free.index(prof.parameter)
        se = math.sqrt(r.covariance[j, j])
        xs = np.linspace(prof.values.min(), prof.values.max(), 200)
        ax.plot(prof.values, prof.chi_square - prof.chi_square_min, "o-", color=SIMULATION_COLOR, ms=3.5,
                label="profile likelihood (re-fitted, re-solved)")
        ax.plot(xs, ((xs - prof.optimum) / se) ** 2, "--", color="0.35", label="Gauss–Newton parabola (linearised)")
        ax.axhline(prof.level, color="k", lw=0.8, label=f"95 % level ({prof.level:.2f})")
        ax.set_ylim(-0.2, 3 * prof.level)
        ax.set_xlabel(parameter_label("relative_stiffness"))
        ax.set_title(f"{_words(n)}, fit: {_fit_symbols(label)}")
        ax.grid(True)
    axes[0].set_ylabel(r"$\chi^2 - \chi^2_{\min}$ (dimensionless)")
    _legend_below(fig)
    return fig


@styled
def bands_figure(band_rows, fits):
    """Figs 3-5 with the calibrated model, its 95% band (calibration) and +/- 1 s.d. (stiffness spread)."""
    norms = [n for n in NORMALISATIONS if n in fits]
    fig = Figure(figsize=(PRINT_WIDTH, 2.3 * max(1, len(norms)) + 1.2), layout="constrained")
    axes = fig.subplots(max(1, len(norms)), 3, sharex="col", squeeze=False)
    for row, n in enumerate(norms):
        label, r = fits[n]
        by = {b["condition"]: b for b in band_rows if b["normalisation"] == n}
        for col, ((_, ftitle, _, conds, x), xlabel) in enumerate(zip(FIGURES, _SHORT_XLABELS)):
            ax = axes[row, col]
            y = np.array([100.0 if c == "100/100" else by[c]["prediction_percent"] for c in conds])
            cal = np.array([0.0 if c == "100/100" else by[c]["calibration_se_percent"] for c in conds])
            spr = np.array([0.0 if c == "100/100" else by[c]["spread_sd_percent"] for c in conds])
            ax.fill_between(x, y - spr, y + spr, facecolor="none", edgecolor=SPREAD_COLOR, hatch="///", lw=0.6,
                            label=f"± 1 s.d. of a {100 * STIFFNESS_SPREAD:g} % stiffness spread (one runner)")
            ax.fill_between(x, y - Z95 * cal, y + Z95 * cal, color=CALIBRATED_COLOR, alpha=0.3, lw=0,
                            label="95 % band of the calibration")
            ax.plot(x, y, "-", color=CALIBRATED_COLOR, label="calibrated model")
            pts = [c for c in conds if c != "100/100"]
            _experiment(ax, [x[conds.index(c)] for c in pts], [by[c]["metabolic_mean_percent"] for c in pts],
                        [by[c]["metabolic_sem_percent"] for c in pts])
            ax.set_title(f"{ftitle}" if row == 0 else "")
            ax.grid(True)
            if row == len(norms) - 1:
                ax.set_xlabel(xlabel)
            ax.set_ylabel(f"work {_words(n)}, fit {_fit_symbols(label)}\n(% of 100/100)" if col == 0 else _PERCENT)
    _legend_below(fig, ncols=1)
    return fig
