"""Every figure of the package, drawn on matplotlib ``Figure`` objects (no pyplot global state).

Figures take plain data (rows, arrays) or a result object by its attributes; nothing
here imports an analysis, so the analyses, studies and commands all draw through it.
"""

from __future__ import annotations

import math

from typing import TYPE_CHECKING, Any, Collection, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

if TYPE_CHECKING:
    from ..continuation import ContinuationResult
    from ..gait.result import GaitResult
    from ..simulation import Simulation
    from ..sweep.spec import Axis, SweepSpec

from ..exceptions import ParameterError
from .output import FigureOutput, figure_files
from .sweep_plots import ENERGY_SWEEP_FIGURES, SWEEP_FIGURES, sweep_figure_quantities
from .style import (
    EXPERIMENT_MARKER,
    EXTRAPOLATED_MARKER,
    FIT_LINE,
    FLIGHT_COLOR,
    FORCE_COLORS,
    HALO,
    MIN_FONT_SIZE,
    PAPER_LABEL,
    PAPER_MARKER,
    PARAMETER_LABELS,
    PRINT_WIDTH,
    QUANTITY_LABELS,
    RC,
    REFERENCE_LINE,
    SIMULATION_COLOR,
    UNIT_CIRCLE_LINE,
    experiment_label,
    parameter_label,
    series_kwargs,
    setting_label,
    setting_style,
    styled,
    variant_kwargs,
)

__all__ = [
    "percent_work_figure",
    "bifurcation_figure",
    "family_title",
    "heatmap_figure",
    "line_figure",
    "grid_edges",
    "path_figure",
    "force_figure",
    "speed_torque_figure",
    "sweep_axis_label",
    "sweep_figures",
    "SWEEP_FIGURES",
    "ENERGY_SWEEP_FIGURES",
    "PERCENT_WORK_YLABEL",
    "EXTRAPOLATION_LABEL",
    "EXTRAPOLATED_LABEL",
    "HEATMAP_COLORMAPS",
]


#: y label of the % work figures (Figs 3-5 of the paper).
PERCENT_WORK_YLABEL = "positive work or metabolic cost\n(% of the 100/100 condition)"
#: Legend text of the least-squares extrapolation to 0 % body weight (paper section 4.2).
EXTRAPOLATION_LABEL = "least-squares line to 0 % body weight (§4.2)"
#: Legend text of a fitted line's value where nothing was computed (0 % body weight).
EXTRAPOLATED_LABEL = "its value at 0 % body weight (extrapolated)"


@styled
def percent_work_figure(panels: Sequence[Mapping[str, Any]], *, xlabel: str, title: Optional[str] = None,
                        ylabel: str = PERCENT_WORK_YLABEL) -> Figure:
    """Panels of % positive work against a condition axis beside the metabolic cost, like Figs 3-5 of the paper.

    Small multiples: give one panel per stiffness setting (four panels are laid out
    2 x 2), so that no two settings' curves lie on top of each other. One legend for
    the whole figure, below the panels (it covers no data). Each stiffness setting
    has its colour and marker (:data:`~.style.SETTING_STYLES`), each variant of a
    setting (constant vs optimal torque, a damping variant) its line
    (:data:`~.style.VARIANT_LINES`); the model's markers are open and the paper's
    values are crosses drawn above every other marker (the experiment's squares
    too), so a cross shows where it coincides with them. A fitted line's value at
    ``extrapolate_to`` is not computed: it is drawn hatched and named so in the
    legend. The experimental error bars say what they are
    (:func:`~.style.experiment_label`).

    Parameters
    ----------
    panels : sequence of dict
        One dict per panel with

        * ``title`` (str) and ``x`` (list of x values);
        * ``series``: list of ``{"setting": str, "y": list, "variant": str or None,
          "fit": (slope, intercept) or None}``; ``fit`` draws the least-squares line
          of the series extended to ``extrapolate_to``;
        * ``paper`` (optional): ``{setting: list of the paper's values}``;
        * ``experiment``: ``{"mean": list, "error": list, "fit": (slope, intercept) or None}``;
        * ``extrapolate_to`` (optional): the x value the fits are drawn to (0 for 0 % body weight).
    xlabel : str
        Label of the x axes (with the unit).
    title : str, optional
        A title over the panels; default none (a publication's caption says what the figure shows).
    ylabel : str
        Label of the y axes (with the unit).

    Returns
    -------
    matplotlib.figure.Figure
    """
    n = len(panels)
    shape = (2, 2) if n == 4 else (1, n)
    fig = Figure(figsize=(PRINT_WIDTH, 2.55 * shape[0] + 1.15), layout="constrained")
    axes = np.atleast_1d(fig.subplots(*shape, sharey=True, sharex=True)).ravel()
    variants = []
    for panel in panels:
        for s in panel["series"]:
            if s.get("variant") not in variants:
                variants.append(s.get("variant"))
    fits = extrapolated = None
    for k, (ax, panel, letter) in enumerate(zip(axes, panels, "ABCDEFGH")):
        x = np.asarray(panel["x"], float)
        x0 = panel.get("extrapolate_to")
        notes = []
        for s in panel["series"]:
            kw = series_kwargs(s["setting"], variants.index(s.get("variant")))
            ax.plot(x, s["y"], **kw)
            if _finite_fit(s.get("fit")) and x0 is not None:
                fits, point = _fit_line(ax, s["fit"], x0, x.max(), kw["color"], kw["marker"])
                extrapolated = extrapolated or point
                if len(variants) == 1:
                    notes.append(f"{setting_label(s['setting'])}: {s['fit'][1]:.0f} %")
        for setting, y in panel.get("paper", {}).items():
            ax.plot(x, y, color=setting_style(setting).color, **PAPER_MARKER)
        exp = panel["experiment"]
        bars = ax.errorbar(x, exp["mean"], yerr=exp["error"], **EXPERIMENT_MARKER)
        if _finite_fit(exp.get("fit")) and x0 is not None:
            fits, point = _fit_line(ax, exp["fit"], x0, x.max(), "k", "s")
            extrapolated = extrapolated or point
            notes.append(f"metabolic cost: {exp['fit'][1]:.0f} %")
        if notes:  # the intercepts; with variants the lines alone (too many numbers)
            ax.text(0.97, 0.04, "line at 0 % body weight:\n" + "\n".join(notes), transform=ax.transAxes,
                    ha="right", va="bottom", fontsize=RC["legend.fontsize"], linespacing=1.3)
        ax.set_xticks(([x0] if x0 is not None else []) + list(x))
        ax.set_title(f"({letter}) {panel['title']}")
        if k >= len(panels) - shape[1]:
            ax.set_xlabel(xlabel)
        if k % shape[1] == 0:
            ax.set_ylabel(ylabel)
        ax.grid(True)
    handles: list = []
    if len(variants) > 1:
        handles += [Line2D([], [], label=v, **variant_kwargs(i)) for i, v in enumerate(variants)]
    else:
        handles.append(Line2D([], [], label="model (the panel's setting)", **variant_kwargs(0)))
    if any(panel.get("paper") for panel in panels):
        handles.append(Line2D([], [], color="0.35", label=PAPER_LABEL, **PAPER_MARKER))
    bars.set_label(experiment_label())
    handles.append(bars)
    if fits is not None:
        handles.append(Line2D([], [], color="0.35", label=EXTRAPOLATION_LABEL, **FIT_LINE))
    if extrapolated is not None:
        handles.append(Line2D([], [], label=EXTRAPOLATED_LABEL, **{**EXTRAPOLATED_MARKER, "color": "0.35",
                                                                   "marker": "o"}))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(2, len(handles)))
    if title:
        fig.suptitle(title)
    return fig


def _finite_fit(fit):
    return fit is not None and all(math.isfinite(v) for v in fit)


def _fit_line(ax, fit, x0, x1, color, marker):
    """The least-squares line from ``x0`` (extrapolated) to ``x1`` and its hatched value at ``x0``:
    (line, point)."""
    slope, intercept = fit
    xs = np.array([x0, x1])
    line, = ax.plot(xs, intercept + slope * xs, color=color, **FIT_LINE)
    point, = ax.plot([x0], [intercept + slope * x0], marker=marker, color=color, **EXTRAPOLATED_MARKER)
    return line, point


#: Special points: type -> (marker, colour, short name, size). Sizes differ so that points at the same
#: place nest (the larger open marker drawn first, under the smaller) instead of hiding each other.
_MARKERS = {
    "fold": ("o", "tab:red", "F", 10.0),
    "stability_change": ("s", "tab:purple", "S", 8.5),
    "period_doubling": ("D", "tab:orange", "PD", 5.5),
    "regulated_stability_change": ("^", "tab:green", "S-reg", 7.0),
    "regulated_period_doubling": ("v", "tab:olive", "PD-reg", 4.5),
}


def _count(n: int, noun: str) -> str:
    """``"1 fold"``, ``"2 folds"``."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


@styled
def bifurcation_figure(result: "ContinuationResult", *, value_factor: float = 1.0, xlabel: Optional[str] = None,
                       title: Optional[str] = None) -> Figure:
    """Torque and positive work against the parameter: stable solid, unstable dashed, special points marked.

    A family of conservative gaits of given energy (the passive SLIP: no torque, no work) draws instead its
    measured speed and the slope of its return map at fixed energy, solid where that map is self-stable
    (|slope| < 1), with the slope's bounds +1 and -1 (a fold, a period doubling). With special points a second
    row zooms on them (the x range of the special points, widened by half of it on each side).

    Parameters
    ----------
    result : ContinuationResult
    value_factor : float
        Multiplies the parameter on the x axis (e.g. 180/pi for degrees).
    xlabel : str, optional
        Label of the x axes (default the parameter and its unit).
    title : str, optional
        A title over the panels (e.g. :func:`family_title`); default none.

    Returns
    -------
    matplotlib.figure.Figure
    """
    rows = result.rows(value_factor=value_factor)
    x = np.array([r["value"] for r in rows])
    special = [r for r in rows if r["special_point"]]
    nrows = 2 if special else 1
    fig = Figure(figsize=(PRINT_WIDTH, 2.9 * nrows + 0.6), layout="constrained")
    axes = np.atleast_2d(fig.subplots(nrows, 2))
    energy_map = all(r.get("apex_map_slope") is not None for r in rows)
    quantities = ((("speed", QUANTITY_LABELS["speed"]), ("apex_map_slope", QUANTITY_LABELS["apex_map_slope"]))
                  if energy_map else
                  (("torque", QUANTITY_LABELS["torque"]), ("positive_work", QUANTITY_LABELS["positive_work"])))
    for row_axes, zoom in zip(axes, (False, True)):
        for ax, (key, ylabel) in zip(row_axes, quantities):
            y = np.array([r[key] for r in rows])
            _stability_lines(ax, x, y, rows, self_stable=energy_map)
            if key == "apex_map_slope":
                for bound in (1.0, -1.0):
                    ax.axhline(bound, color="0.5", lw=0.8, ls=":", zorder=0)
            _mark_special(ax, special, key, annotate=zoom or nrows == 1)
            ax.set_xlabel(xlabel or f"{result.parameter} ({result.unit})")
            ax.set_ylabel(ylabel)
            ax.grid(True)
            if zoom:
                xs = np.array([r["value"] for r in special])
                span = max(float(xs.max() - xs.min()), 1e-3 * max(abs(float(xs.mean())), 1e-9))
                lo, hi = float(xs.min()) - 0.5 * span, float(xs.max()) + 0.5 * span
                inside = (x >= lo) & (x <= hi)
                ys = y[inside]
                pad = 0.08 * max(float(ys.max() - ys.min()), 1e-9 * max(abs(float(ys.mean())), 1.0))
                ax.set_xlim(lo, hi)
                ax.set_ylim(float(ys.min()) - pad, float(ys.max()) + pad)
                ax.set_title("zoom on the special points")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=3)
    if title:
        fig.suptitle(title)
    return fig


def family_title(result: "ContinuationResult") -> str:
    """A title for :func:`bifurcation_figure` of ``result``: the parameter, the verified gaits, the folds
    (``"gait family in speed: 120 verified gaits, 1 fold"``).

    Parameters
    ----------
    result : ContinuationResult
        The followed family.
    """
    return (f"gait family in {result.parameter}: {_count(len(result.points), 'verified gait')}, "
            f"{_count(len(result.folds), 'fold')}")


def _mark_special(ax, special, key, annotate):
    """Markers for the special points; one annotation per location (coincident points share it)."""
    groups = []
    for r in special:
        for g in groups:
            if abs(g[0]["value"] - r["value"]) <= 1e-7 * max(abs(r["value"]), 1e-12) and \
                    abs(g[0][key] - r[key]) <= 1e-5 * max(abs(r[key]), 1.0):
                g.append(r)
                break
        else:
            groups.append([r])
    seen = set()
    for g in groups:
        shorts = []
        for r in g:
            type_ = r["special_point"].split(" ")[0]
            marker, color, short, size = _MARKERS[type_]
            lab = None if type_ in seen else f"{short}: {type_.replace('_', ' ')}"
            seen.add(type_)
            ax.plot(r["value"], r[key], marker, color=color, mfc="none", ms=size, mew=1.3, label=lab,
                    zorder=5 + 10.0 / size)  # the smaller on top
            shorts.append(short)
        if annotate:
            ax.annotate(f"{'+'.join(shorts)} {g[0]['value']:.6g}", (g[0]["value"], g[0][key]),
                        textcoords="offset points", xytext=(7, -3), fontsize=MIN_FONT_SIZE)


def _stability_lines(ax, x, y, rows, self_stable=False):
    """Polylines: solid where both ends are stable (open loop; with ``self_stable`` the map at fixed energy,
    |apex map slope| < 1), dashed otherwise; a located stability-change point takes the style of its other
    neighbour."""
    def stable_at(r):
        return abs(r["apex_map_slope"]) < 1.0 if self_stable else r["stable"]

    styles = []
    for a, b in zip(rows[:-1], rows[1:]):
        sa = None if a["special_point"].startswith("stability_change") else stable_at(a)
        sb = None if b["special_point"].startswith("stability_change") else stable_at(b)
        known = [s for s in (sa, sb) if s is not None]
        styles.append(bool(known) and all(known))
    start = 0
    labelled = set()
    for k in range(1, len(styles) + 1):
        if k == len(styles) or styles[k] != styles[start]:
            stable = styles[start]
            words = ("self-stable", "not self-stable (fixed energy)") if self_stable else ("stable", "unstable (open loop)")
            lab = None if stable in labelled else words[0 if stable else 1]
            labelled.add(stable)
            ax.plot(x[start:k + 1], y[start:k + 1], "-" if stable else "--", color=SIMULATION_COLOR, lw=1.3,
                    label=lab)
            start = k


#: Colour maps of the sweep figures (sequential; cells without a gait grey).
HEATMAP_COLORMAPS = {"percent_positive_work": "viridis", "max_multiplier": "YlOrRd", "speed": "viridis",
                     "apex_map_slope": "RdBu_r"}
#: The bounds of a self-stable apex map's slope, drawn on its figures (a fold at +1, a period doubling at -1).
_SLOPE_BOUNDS = (-1.0, 1.0)
#: Where the colour scale of the slope saturates (it grows without bound where the flight phase vanishes).
_SLOPE_SCALE = 3.0
_NO_GAIT = "0.8"


def sweep_axis_label(spec: "SweepSpec", axis: "Axis") -> str:
    """The label with unit of a sweep axis.

    Parameters
    ----------
    spec : SweepSpec
        The sweep (its damping model sets the unit of the damping).
    axis : Axis
        One of its axes; named by :func:`~.style.parameter_label`, a model's own
        parameter by its name and the unit in ``axis.label``.
    """
    if axis.name == "damping":
        return parameter_label("damping", "N s/m²" if spec.damping_model == "bilinear" else "N s/m")
    if axis.name in PARAMETER_LABELS or axis.relative:
        return parameter_label(axis.name, relative=axis.relative)
    label = axis.label  # a model's own parameter: "name (unit)"
    unit = label[len(axis.name) + 2:-1] if label.startswith(axis.name + " (") else ""
    return parameter_label(axis.name, unit)


@styled
def heatmap_figure(spec: "SweepSpec", rows: Sequence[Mapping[str, Any]], ref_index: Sequence[int], x: str, y: str,
                   quantity: str) -> Figure:
    """A heatmap of ``quantity`` over two axes of a sweep.

    Other axes are held at the reference point's values. Sequential colour maps
    (:data:`HEATMAP_COLORMAPS`); cells without a verified gait are grey; the
    reference point is a star; for the multipliers the colour bar includes 1 and the
    |mu| = 1 stability boundary is drawn (and labelled) where it is crossed.

    Parameters
    ----------
    spec : SweepSpec
        The sweep (its axes, their values and names, the damping model).
    rows : list of dict
        The sweep's rows: ``i_<axis>`` grid indices and the quantity (None without a gait).
    ref_index : tuple of int
        Grid index of the reference point (per axis).
    x, y : str
        Names of the axes drawn.
    quantity : {"percent_positive_work", "max_multiplier", "speed", "apex_map_slope"}

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib
    from matplotlib import colors

    names = spec.names
    ax_x, ax_y = spec.axis(x), spec.axis(y)
    ix, iy = names.index(ax_x.name), names.index(ax_y.name)
    Z = np.full((len(ax_y.values), len(ax_x.values)), np.nan)
    for r in rows:
        idx = [r[f"i_{n}"] for n in names]
        if all(idx[k] == ref_index[k] for k in range(len(names)) if k not in (ix, iy)):
            v = r.get(quantity)
            Z[idx[iy], idx[ix]] = np.nan if v is None else float(v)
    xs, ys = np.asarray(ax_x.display_values), np.asarray(ax_y.display_values)
    fig = Figure(figsize=(0.68 * PRINT_WIDTH, 3.6), layout="constrained")
    ax = fig.subplots()
    cmap = matplotlib.colormaps[HEATMAP_COLORMAPS[quantity]].with_extremes(bad=_NO_GAIT)
    finite = Z[np.isfinite(Z)]
    norm = None
    if quantity == "max_multiplier" and finite.size:  # the scale always reaches |mu| = 1
        norm = colors.Normalize(vmin=min(float(finite.min()), 1.0), vmax=max(float(finite.max()), 1.0))
    extend = "neither"
    if quantity == "apex_map_slope" and finite.size:  # diverging about 0, both bounds inside; beyond 3 saturated
        reach = min(max(float(np.abs(finite).max()), 1.5), _SLOPE_SCALE)
        norm = colors.Normalize(vmin=-reach, vmax=reach)
        extend = "both" if float(np.abs(finite).max()) > reach else "neither"
    mesh = ax.pcolormesh(grid_edges(xs), grid_edges(ys), np.ma.masked_invalid(Z), cmap=cmap, norm=norm,
                         shading="flat")
    label = QUANTITY_LABELS[quantity]
    bar = fig.colorbar(mesh, ax=ax, label=label.replace(", open loop", ",\nopen loop"), extend=extend)
    crossed = quantity == "max_multiplier" and finite.size and finite.min() < 1.0 < finite.max()
    if quantity == "max_multiplier":
        bar.ax.axhline(1.0, color="k", lw=1.2)
    if crossed and min(Z.shape) > 1:
        cs = ax.contour(xs, ys, np.ma.masked_invalid(Z), levels=[1.0], colors="k", linewidths=1.3)
        for text in ax.clabel(cs, fmt={1.0: "|μ| = 1"}, fontsize=RC["legend.fontsize"]):
            text.set_path_effects(HALO)
    if quantity == "apex_map_slope":
        for bound in _SLOPE_BOUNDS:
            bar.ax.axhline(bound, color="k", lw=1.2)
        levels = [b for b in _SLOPE_BOUNDS if finite.size and finite.min() < b < finite.max()]
        if levels and min(Z.shape) > 1:
            cs = ax.contour(xs, ys, np.ma.masked_invalid(Z), levels=levels, colors="k", linewidths=1.3)
            for text in ax.clabel(cs, fmt={-1.0: "slope -1", 1.0: "slope +1"}, fontsize=RC["legend.fontsize"]):
                text.set_path_effects(HALO)
    percent = spec.given == "speed"  # a sweep of given energy has no percentages of its reference point's work
    if percent:
        ax.plot(xs[ref_index[ix]], ys[ref_index[iy]], marker="*", ls="none", ms=11, mfc="white", mec="k", mew=0.8)
    _cell_ticks(ax.xaxis, xs)
    _cell_ticks(ax.yaxis, ys)
    ax.set_xlabel(sweep_axis_label(spec, ax_x))
    ax.set_ylabel(sweep_axis_label(spec, ax_y))
    others = [f"{a.name.replace('_', ' ')} = {a.display_values[ref_index[k]]:g}"
              for k, a in enumerate(spec.axes) if k not in (ix, iy)]
    n_fail = int(np.isnan(Z).sum())
    lines = [f"{len(finite)} verified gaits, {n_fail} without a gait (grey)" + ("; ☆ reference point" if percent else "")]
    if quantity == "max_multiplier" and finite.size:
        lines.append("every gait stable (|μ| < 1)" if finite.max() < 1.0 else
                     "every gait unstable (|μ| > 1)" if finite.min() > 1.0 else "black line: |μ| = 1")
    if quantity == "apex_map_slope" and finite.size:
        lines.append("self-stable between the black lines (|slope| < 1)")
    if others:
        lines.append(f"at {', '.join(others)}")
    ax.set_title("\n".join(lines))
    return fig


#: Most cells of a heat-map axis that each get a tick; a longer axis ticks every n-th cell.
_MAX_CELL_TICKS = 12
#: The characters a heat map's x axis holds side by side (its width in the tick labels' font, with room between
#: them): fewer ticks where their labels are longer (a 100-cell axis of 5-character labels ran them together).
_X_TICK_CHARACTERS = 50


def _tick_text(value):
    """A grid value as a tick label: 4 significant digits, a whole number below 10^6 written out (12000, not
    1.2e+04: exponents ran into each other on a stiffness axis)."""
    text = f"{value:.4g}"
    if "e+" in text and abs(value) < 1e6:
        return f"{value:.0f}" if float(value).is_integer() else f"{value:.6g}"
    return text


def _cell_ticks(axis, values):
    """Ticks at the centres of the cells (every n-th cell on a long axis), labelled with the grid values; on the
    x axis at most as many as their labels fit side by side (:data:`_X_TICK_CHARACTERS`)."""
    step = max(1, math.ceil(len(values) / _MAX_CELL_TICKS))
    if axis.axis_name == "x":
        longest = max(len(_tick_text(v)) for v in values)
        step = max(step, math.ceil(len(values) * (longest + 1) / _X_TICK_CHARACTERS))
    shown = list(values)[::step]
    axis.set_ticks(shown, [_tick_text(v) for v in shown])
    axis.set_ticks([], minor=True)


@styled
def line_figure(spec: "SweepSpec", rows: Sequence[Mapping[str, Any]], quantity: str) -> Figure:
    """``quantity`` along the one axis of a one-axis sweep (points without a gait left out; |mu| = 1 drawn).

    Parameters
    ----------
    spec : SweepSpec
        A sweep with one axis.
    rows : list of dict
        The sweep's rows (``point`` orders them along the axis).
    quantity : {"percent_positive_work", "max_multiplier", "speed", "apex_map_slope"}
    """
    a = spec.axes[0]
    fig = Figure(figsize=(0.68 * PRINT_WIDTH, 3.4), layout="constrained")
    ax = fig.subplots()
    xs = a.display_values
    ys = [np.nan if r.get(quantity) is None else float(r[quantity]) for r in sorted(rows, key=lambda r: r["point"])]
    ax.plot(xs, ys, "-o", color="k", ms=3.5)
    if quantity == "max_multiplier":
        ax.axhline(1.0, **UNIT_CIRCLE_LINE)
    if quantity == "apex_map_slope":
        for bound in _SLOPE_BOUNDS:
            ax.axhline(bound, **UNIT_CIRCLE_LINE)
    ax.set_xlabel(sweep_axis_label(spec, a))
    ax.set_ylabel(QUANTITY_LABELS[quantity].replace(", open loop", ",\nopen loop"))
    ax.grid(True)
    return fig


def sweep_figures(spec: "SweepSpec", rows: Sequence[Mapping[str, Any]], ref_index: Sequence[int],
                  heatmap: Optional[Tuple[str, str]], output: Optional[FigureOutput] = None,
                  only: Optional[Collection[str]] = None) -> Dict[str, bytes]:
    """The figures of a sweep as file bytes by file name: what ``hipslip sweep`` writes beside its tables.

    Heatmaps of % positive work and max |mu| over the ``heatmap`` axes (:func:`heatmap_figure`), or, for a
    one-axis sweep, line plots (:func:`line_figure`); none for more axes without ``heatmap``. A sweep of given
    energy draws its measured speed and apex map slope instead (:data:`.sweep_plots.ENERGY_SWEEP_FIGURES`), a sweep of walking
    steps (:attr:`SweepSpec.walking <hipslip_casadi.sweep.SweepSpec.walking>`) its mean speed only. Pass it as
    ``run_sweep(..., figures=sweep_figures)`` to write them with the sweep's result set, or call it on a
    result: ``sweep_figures(res.spec, res.rows, res.reference, heatmap)``.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    rows : sequence of dict
        Its CSV rows, every point (:attr:`SweepResult.rows <hipslip_casadi.sweep.SweepResult.rows>`).
    ref_index : sequence of int
        Per-axis index of the reference point.
    heatmap : (str, str) or None
        The heatmap's x and y axes (as :func:`hipslip_casadi.sweep.outputs.heatmap_axes` gives them); None
        for a one-axis sweep.
    output : FigureOutput, optional
        Formats and dpi (default 300-dpi PNG and PDF).
    only : sequence of str, optional
        Only the figures of these file stems (of :func:`.sweep_plots.sweep_figure_quantities`: a sweep's workers
        draw one each); default None: every one.
    """
    which = sweep_figure_quantities(spec, heatmap)
    if only is not None:
        unknown = sorted(set(only) - set(which))
        if unknown:
            raise ParameterError(f"only must name figures of this sweep ({', '.join(which) or 'none'}), got {unknown}")
        which = {name: q for name, q in which.items() if name in only}
    if heatmap is not None:
        figs = {name: heatmap_figure(spec, rows, ref_index, heatmap[0], heatmap[1], q) for name, q in which.items()}
    elif len(spec.axes) == 1:
        figs = {name: line_figure(spec, rows, q) for name, q in which.items()}
    else:
        figs = {}
    return figure_files(figs, output)


def grid_edges(values: Any) -> np.ndarray:
    """Cell edges around the grid ``values`` (midpoints; the outer cells mirrored)."""
    v = np.asarray(values, float)
    if v.size == 1:
        d = 0.5 * max(abs(v[0]), 1.0) * 0.1
        return np.array([v[0] - d, v[0] + d])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _body_weight(params):
    return params.mass * params.gravity


@styled
def path_figure(sim: "Simulation", path: Sequence[Mapping[str, Any]], *, title: Optional[str] = None) -> Figure:
    """The centre-of-mass path of a simulation.

    Parameters
    ----------
    sim : Simulation
        The simulation (its strides, parameters and regulator).
    path : list of dict
        :func:`hipslip_casadi.simulation.simulation_path` of ``sim``.
    title : str, optional
        A title over the panel (e.g. the strides and the regulator); default none.
    """
    fig = Figure(figsize=(PRINT_WIDTH, 2.6), layout="constrained")
    ax = fig.subplots()
    y_low = min(float(np.min(s["stance"]["y"])) for s in path)
    y_mark = y_low - 0.01
    for i, s in enumerate(path):
        ax.plot(s["stance"]["x"], s["stance"]["y"], "-", color=SIMULATION_COLOR, lw=1.5,
                label="stance" if i == 0 else None)
        ax.plot(s["flight"]["x"], s["flight"]["y"], "--", color=FLIGHT_COLOR, lw=1.2,
                label="flight" if i == 0 else None)
        ax.plot([s["foot"]], [y_mark], "k^", ms=4, label="foot position (x only)" if i == 0 else None)
    ax.axhline(sim.parameters.touchdown_height, color="0.5", lw=0.8, ls=":", label="touchdown height")
    ax.set_xlabel("horizontal position x (m)")
    ax.set_ylabel("centre-of-mass\nheight y (m)")
    if title:
        ax.set_title(title)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=4)
    ax.grid(True)
    return fig


@styled
def force_figure(sim: "Simulation", forces: Mapping[str, Any], gait_forces: Mapping[str, Any], *,
                 title: Optional[str] = None) -> Figure:
    """Ground forces (body weights) over the last stance of a simulation beside the fixed point's.

    The fixed point is a wide pale band under the simulated stride (so both show
    where they agree); the lower panel gives their difference.

    Parameters
    ----------
    sim : Simulation
        The simulation (its parameters give the body weight; strides are counted from 1).
    forces, gait_forces : dict
        :func:`hipslip_casadi.simulation.stance_forces` of the last stride and of the fixed point
        (``t`` in s, ``F_x`` and ``F_y`` in N).
    title : str, optional
        A title over the panels; default none.
    """
    bw = _body_weight(sim.parameters)
    fig = Figure(figsize=(0.68 * PRINT_WIDTH, 4.2), layout="constrained")
    ax, dx = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    last = len(sim.strides)  # strides counted from 1
    t, tg = 1e3 * np.asarray(forces["t"]), 1e3 * np.asarray(gait_forces["t"])
    for key, name in (("F_y", "vertical"), ("F_x", "horizontal")):
        color = FORCE_COLORS[key]
        ax.plot(tg, np.asarray(gait_forces[key]) / bw, color=color, **REFERENCE_LINE,
                label=f"{name}, fixed point")
        ax.plot(t, np.asarray(forces[key]) / bw, color=color, lw=1.1, label=f"{name}, stride {last} (last)")
        inside = t <= tg[-1]
        diff = (np.asarray(forces[key])[inside] - np.interp(t[inside], tg, np.asarray(gait_forces[key]))) / bw
        dx.plot(t[inside], diff, color=color, lw=1.1, label=name)
    ax.axhline(0.0, color="0.5", lw=0.6)
    dx.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("ground force (body weights)")
    dx.set_ylabel("last stride − fixed point\n(body weights)")
    dx.set_xlabel("time from touchdown (ms)")
    if title:
        ax.set_title(title)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=2)
    dx.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    for a in (ax, dx):
        a.grid(True)
    return fig


@styled
def speed_torque_figure(sim: "Simulation", gait: "GaitResult", *, title: Optional[str] = None) -> Figure:
    """Average speed and torque per stride (counted from 1) of a simulation beside the fixed point.

    Parameters
    ----------
    sim : Simulation
        The simulation (``average_speeds``, ``torques``, ``strides``, ``regulator``).
    gait : GaitResult
        The fixed point (its ``speed`` and ``torque``).
    title : str, optional
        A title over the panels (e.g. the regulator); default none.
    """
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(0.68 * PRINT_WIDTH, 4.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    n = np.arange(1, len(sim.strides) + 1)
    band = (n[0] - 0.5, n[-1] + 0.5)
    ax1.plot(band, [gait.speed] * 2, color="k", **REFERENCE_LINE)
    ax1.plot(n, sim.average_speeds, "o-", ms=3, color=SIMULATION_COLOR, lw=1.0)
    ax1.set_ylabel("average speed of\nthe stride (m/s)")
    lo, hi = min(sim.average_speeds.min(), gait.speed), max(sim.average_speeds.max(), gait.speed)
    pad = max(0.01 - 0.5 * (hi - lo), 0.0) + 0.05 * (hi - lo)
    ax1.set_ylim(lo - pad, hi + pad)  # a regulated speed held to 1e-11 m/s is not drawn as noise
    ax1.ticklabel_format(axis="y", useOffset=False)
    ax2.plot(band, [gait.torque] * 2, color="k", **REFERENCE_LINE,
             label=f"fixed point ({gait.speed:g} m/s, {gait.torque:.2f} N m)")
    ax2.plot(n, sim.torques, "o-", ms=3, color=SIMULATION_COLOR, lw=1.0, label="simulated strides")
    ax2.set_ylabel(r"hip torque $\tau$ (N m)")
    ax2.set_xlabel(f"stride (1 to {len(sim.strides)})")
    ax2.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax2.set_xlim(*band)
    fig.legend(*ax2.get_legend_handles_labels(), loc="outside lower center", ncol=2)
    for a in (ax1, ax2):
        a.grid(True)
    if title:
        fig.suptitle(title)
    return fig
