"""Figure properties: legends that cover no data, labels with units, one colour per stiffness setting,
legible fonts, the paper's points above the model's, error bars as the data, the section 4.2
extrapolation, sequential colour maps with the |mu| = 1 contour, forces in body weights and strides
from 1.

Every figure is drawn from synthetic inputs of the right shape (no gait is solved), so the whole
module costs a few seconds; the studies' own tests run the figures on real gaits.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib import colors as mcolors
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.container import ErrorbarContainer
from matplotlib.text import Text

from hipslip_casadi import Parameters
from hipslip_casadi.exceptions import ParameterError
from hipslip_casadi.presentation import (
    CONDITION_STYLES,
    DEFAULT_DPI,
    EXTRAPOLATED_MARKER,
    MIN_FONT_SIZE,
    PAPER_MARKER,
    FigureOutput,
    bifurcation_figure,
    family_title,
    figure_files,
    PRINT_WIDTH,
    SETTING_STYLES,
    TEUNISSEN_ERROR_BARS,
    experiment_label,
    force_figure,
    heatmap_figure,
    line_figure,
    path_figure,
    setting_label,
    speed_torque_figure,
)
from hipslip_casadi.loaders import load_study
from hipslip_casadi.stability import StabilityScan
from hipslip_casadi.sweep.spec import Axis, SweepSpec
from hipslip_studies import (damping_stability, reanalysis, retraction, sensitivities, supplement, teunissen2007,
                             teunissen2007_optimal, torque_gap)

TABLE = {c["condition"]: c for c in teunissen2007.paper_table()}


def _paper(cond, setting):
    return TABLE[cond][f"paper_work_{teunissen2007.SETTINGS[setting][2]}"]


# ----------------------------------------------------------------------------- synthetic inputs

def teunissen_rows():
    """Rows like the study's: % work = the paper's value plus a setting-dependent offset (so model != paper)."""
    return [{"condition": c, "setting": s, "percent_positive_work": _paper(c, s) + (0.0 if c == "100/100" else 0.3 * i)}
            for c in TABLE for i, s in enumerate(teunissen2007.SETTINGS)]


def optimal_rows():
    return [{"condition": r["condition"], "setting": r["setting"],
             "percent_positive_work_constant": r["percent_positive_work"],
             "percent_positive_work_optimal": r["percent_positive_work"] * (1.02 if r["condition"] != "100/100" else 1)}
            for r in teunissen_rows()]


def optimal_cases():
    """Fake optima (bang-bang torque, 40 intervals) and constant-torque gaits of the 40 cases."""
    optimal, gaits = {}, {}
    for c in TABLE:
        for i, s in enumerate(teunissen2007.SETTINGS):
            T = 0.2 + 0.01 * i
            tau = np.where(np.arange(40) < 8, 1000.0, 0.0)
            optimal[(c, s)] = SimpleNamespace(torque_profile=SimpleNamespace(time=list(np.linspace(0.0, T, 41)),
                                                                             torque=list(tau)),
                                              stance_time=T, problem=SimpleNamespace(torque_bound=1000.0))
            gaits[(c, s)] = SimpleNamespace(torque=250.0 + 10 * i, stance_time=0.19 + 0.01 * i)
    return optimal, gaits


def damping_results():
    """Fake stability scans: one that loses stability, one whose gait ends, one stable to the floor."""
    out = {}
    c = np.linspace(20_000.0, 500.0, 30)
    for j, cond in enumerate(TABLE):
        for setting in teunissen2007.SETTINGS:
            mu = 0.6 + 2.0 * (1.0 - c / 20_000.0) ** 3 + 0.01 * j
            kind = ("stability", "gait ends: flight time -1e-4 s is not positive", "floor")[j % 3]
            keep = c >= 13_000.0 if kind.startswith("gait") else np.ones_like(c, bool)
            reg = 0.3 + 0.0 * c[keep]
            limit = float(np.interp(1.0, mu[::-1], c[::-1])) if kind == "stability" else float(c[keep].min())
            out[(cond, setting)] = (None, StabilityScan("damping", tuple(c[keep]), tuple(mu[keep]), tuple(reg),
                                                        limit, kind, float(c[keep].min()), "floor",
                                                        float(c[keep].min())))
    return out


def retraction_rows():
    rows = []
    for j, cond in enumerate(TABLE):
        for i, setting in enumerate(teunissen2007.SETTINGS):
            for rate in retraction.RATES_DEG:
                why = damping_stability.why("stability" if j % 2 else "gait ends: flight time -1e-4 s; x")
                rows.append({"condition": cond, "setting": setting, "retraction_rate_deg_per_s": rate, "no_gait": "",
                             "positive_work_change_percent": -0.5 * rate - j, "open_loop_limited_by": why,
                             "lowest_stable_damping_open_loop": 8000.0 + 500 * i + 50 * rate})
    return rows


def supplement_rows():
    rows = []
    for v in supplement.VARIANTS:
        for r in teunissen_rows():
            rows.append({**r, "variant": v, "percent_positive_work": r["percent_positive_work"]
                         * (1.0 if r["condition"] == "100/100" else 1.0 + 0.01 * list(supplement.VARIANTS).index(v))})
    return rows


def sweep_inputs():
    spec = SweepSpec(axes=(Axis("relative_stiffness", (10.0, 15.0, 20.0, 25.0)),
                           Axis("gravity", ("0.5g0", "0.75g0", "1g0"), True)),
                     fixed=(("mass", 63.3), ("speed", 3.0)))
    rows = []
    for i, krel in enumerate((10.0, 15.0, 20.0, 25.0)):
        for j in range(3):
            rows.append({"i_relative_stiffness": i, "i_gravity": j, "point": 3 * i + j,
                         "percent_positive_work": 80.0 + 5 * i + 3 * j,
                         "max_multiplier": None if (i, j) == (0, 2) else 0.6 + 0.15 * i + 0.05 * j})
    return spec, rows


def simulation_inputs(n=5):
    params = Parameters()
    bw = params.mass * params.gravity
    strides = [SimpleNamespace(stride=k) for k in range(n)]  # as simulate() numbers them: from 0
    sim = SimpleNamespace(parameters=params, strides=strides, regulator="solve",
                          average_speeds=np.full(n, 3.0), torques=210.0 + 5.0 * 0.5 ** np.arange(n))
    gait = SimpleNamespace(speed=3.0, torque=210.0)
    t = np.linspace(0.0, 0.2, 101)
    shape = np.sin(np.pi * t / 0.2)
    forces = {"t": t, "F_y": 3.0 * bw * shape, "F_x": 0.5 * bw * np.cos(np.pi * t / 0.2)}
    gait_forces = {"t": t, "F_y": 3.0 * bw * shape * (1 + 1e-6), "F_x": forces["F_x"]}
    path = [{"foot": 0.8 * k + 0.4, "stance": {"x": 0.8 * k + np.linspace(0, 0.6, 5), "y": np.full(5, 0.9)},
             "flight": {"x": 0.8 * k + np.linspace(0.6, 0.8, 3), "y": np.full(3, 0.92)}} for k in range(n)]
    return sim, gait, forces, gait_forces, path


def reanalysis_figures():
    """The reanalysis study's figures from rows of its tables' shape (the study's own test draws them on gaits)."""
    settings = list(teunissen2007.SETTINGS)
    pct = {n: n.replace("-", "_") + "_percent" for n in reanalysis.NORMALISATIONS}  # the tables' column names
    norm = [{"condition": c, "setting": s, "torque_model": m,
             **{k: _paper(c, s) * (1.0 + 0.01 * j * (c != "100/100")) for j, k in enumerate(pct.values())},
             "metabolic_mean_percent": TABLE[c]["experimental_mean"], "metabolic_sem_percent": TABLE[c]["experimental_sem"]}
            for c in TABLE for s in settings for m in reanalysis.TORQUE_MODELS]
    low = [{"setting": s, "body_weight_percent": bw, pct["per-stride"]: 30 + 0.7 * bw + i, pct["per-second"]: bw}
           for i, s in enumerate(settings) for bw in (2.0, 5.0, 10.0, 25.0, 50.0, 75.0, 100.0)]
    keys = [k for qs in reanalysis.MECHANICS_FIGURES.values() for k in qs]
    mech = [{"condition": c, "setting": s, **{re.sub("_deg$", "", k) + "_percent": 100.0 + i - j for j, k in enumerate(keys)},
             **{k: (1.0 + 0.1 * i) * (j + 1) * TABLE[c]["mass_factor"] for j, k in enumerate(keys)}}
            for c in TABLE for i, s in enumerate(settings)]
    bands = [{"normalisation": "per-stride", "fit": "Krel, c", "condition": c, "prediction_percent": _paper(c, "Krel=20"),
              "calibration_se_percent": 1.0, "spread_sd_percent": 2.0,
              "metabolic_mean_percent": TABLE[c]["experimental_mean"], "metabolic_sem_percent": TABLE[c]["experimental_sem"]}
             for c in TABLE if c != "100/100"]
    v = np.linspace(20.0, 40.0, 9)
    prof = SimpleNamespace(parameter="relative_stiffness", values=v, chi_square=7.0 + ((v - 30.0) / 3.0) ** 2,
                           chi_square_min=7.0, optimum=30.0, level=3.84)
    fit = SimpleNamespace(free=("relative_stiffness",), covariance=np.array([[9.0]]))
    figs = {f"normalisation_{n}": reanalysis.normalisation_figure(norm, n) for n in pct}
    figs["low_body_weight"] = reanalysis.low_body_weight_figure(low)
    figs.update({name: reanalysis.mechanics_figure(mech, qs) for name, qs in reanalysis.MECHANICS_FIGURES.items()})
    figs["bands"] = reanalysis.bands_figure(bands, {"per-stride": ("Krel, c", fit)})
    figs["profile"] = reanalysis.profile_figure([("per-stride", "Krel", fit, prof)])
    return figs


def sensitivity_inputs():
    """Fake sensitivities: the nominal elasticities with beta's dominating (as in the study), and the
    reduced-weight cases of every setting."""
    values = {"mass": 0.9, "gravity": 0.6, "stiffness": -0.2, "damping": 0.3, "leg_length": 1.4,
              "landing_angle": -9.45, "speed": 1.1}

    class Fake:
        def __init__(self, k):
            self.k = k

        def elasticity(self, output, p):
            return values.get(p, 0.5) * (1 + 0.01 * self.k)

    sens = {}
    for i, c in enumerate(sensitivities.MANIPULATIONS[0][1]):
        for s in teunissen2007.SETTINGS:
            sens[(c, s)] = Fake(i + 1)
    sens[sensitivities.NOMINAL] = Fake(0)
    mech = [{"manipulation": sensitivities.MANIPULATIONS[0][0], "experimental_elasticity_at_100": 0.74}]
    return sens, mech


def family_result():
    """A fake continuation result: a stability change and a period doubling at the same point, one fold."""
    v = np.linspace(3.0, 2.0, 11)
    rows = [{"value": x, "torque": 200.0 + 10 * (3.0 - x), "positive_work": 50.0 + (3.0 - x), "stable": x > 2.5,
             "special_point": ""} for x in v]
    at = dict(rows[5])
    rows.insert(6, {**at, "special_point": "stability_change (open loop)", "stable": None})
    rows.insert(7, {**at, "special_point": "period_doubling (open loop)", "stable": None})
    rows.insert(12, {**rows[-1], "special_point": "fold"})

    class Result:
        parameter, unit = "speed", "m/s"
        points = list(range(11))
        folds = [object()]

        @staticmethod
        def rows(value_factor=1.0):
            return [{**r, "value": r["value"] * value_factor} for r in rows]
    return Result()


RESULTS = Path(__file__).resolve().parents[1] / "results"


@pytest.fixture(scope="module")
def figures():
    """Every figure, drawn once: {name: Figure}."""
    figs = {f"teunissen_{k}": f for k, f in teunissen2007.figures(teunissen_rows()).items()}
    figs.update({f"optimal_{k}": f for k, f in teunissen2007_optimal.figures(optimal_rows()).items()})
    figs["optimal_profiles"] = teunissen2007_optimal.profiles_figure(*optimal_cases())
    figs.update({f"supplement_{k}": f for k, f in supplement.percent_work_figures(supplement_rows()).items()})
    figs["damping"] = damping_stability.figure(damping_results())
    figs["retraction"] = retraction.figure(retraction_rows())
    figs["torque_gap"] = torque_gap.figure(load_study(RESULTS / "torque-gap").tables)  # the committed tables
    figs["sensitivities"] = sensitivities.figure(*sensitivity_inputs())
    figs["bifurcation"] = bifurcation_figure(family_result())
    spec, rows = sweep_inputs()
    for q in ("percent_positive_work", "max_multiplier"):
        figs[f"heatmap_{q}"] = heatmap_figure(spec, rows, spec.reference_index(), "relative_stiffness", "gravity", q)
    line_spec = SweepSpec(axes=(spec.axes[1],), fixed=(("mass", 63.3), ("relative_stiffness", 20.0)))
    figs["line_max_multiplier"] = line_figure(line_spec, [dict(r, point=r["i_gravity"]) for r in rows
                                                          if r["i_relative_stiffness"] == 2], "max_multiplier")
    sim, gait, forces, gait_forces, path = simulation_inputs()
    figs["path"] = path_figure(sim, path)
    figs["force"] = force_figure(sim, forces, gait_forces)
    figs["speed_torque"] = speed_torque_figure(sim, gait)
    figs.update({f"reanalysis_{k}": f for k, f in reanalysis_figures().items()})
    for f in figs.values():
        FigureCanvasAgg(f).draw()
    return figs


def _color(c):
    return mcolors.to_hex(c)


def _visible_texts(fig):
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def _legends(fig):
    return list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]


def _legend_items(fig):
    """(text, handle) of every legend of the figure."""
    return [(t.get_text(), h) for leg in _legends(fig) for t, h in zip(leg.get_texts(), leg.legend_handles)]


# ----------------------------------------------------------------------------- the tests

def test_fig5_legend_covers_neither_the_130_percent_error_bar_nor_any_panel(figures):
    fig = figures["teunissen_fig5"]
    renderer = fig.canvas.get_renderer()
    legends = _legends(fig)
    assert len(legends) == 1
    legend = legends[0].get_window_extent(renderer)
    for ax in fig.axes:
        assert not legend.overlaps(ax.get_window_extent(renderer))
        bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
        assert len(bars) == 1
        segments = bars[0].lines[2][0].get_segments()
        at_130 = [s for s in segments if s[0][0] == 130]
        assert len(at_130) == 1
        (x0, y0), (x1, y1) = ax.transData.transform(at_130[0])
        assert not (legend.x0 <= x0 <= legend.x1 and min(y0, y1) <= legend.y1 and max(y0, y1) >= legend.y0)


def test_error_bars_are_the_reported_spread_and_say_what_they_are(figures):
    fig = figures["teunissen_fig5"]
    ax = fig.axes[0]
    bar = next(c for c in ax.containers if isinstance(c, ErrorbarContainer))
    halves = sorted((s[0][0], 0.5 * abs(s[1][1] - s[0][1])) for s in bar.lines[2][0].get_segments())
    conds = ["100/100", "110/100", "120/100", "130/100"]
    assert [h for _, h in halves] == pytest.approx([TABLE[c]["experimental_sem"] for c in conds])
    items = dict(_legend_items(fig))
    assert TEUNISSEN_ERROR_BARS in experiment_label() and experiment_label() in items


@pytest.mark.parametrize("name", ["teunissen_fig3", "teunissen_fig5", "optimal_fig4"])
def test_papers_crosses_are_drawn_above_the_model_and_kept(figures, name):
    fig = figures[name]
    assert len(fig.axes) == len(teunissen2007.SETTINGS)  # small multiples: one panel per setting
    for ax, setting in zip(fig.axes, teunissen2007.SETTINGS):
        assert setting_label(setting) in ax.get_title()
        crosses = [ln for ln in ax.lines if ln.get_marker() == "x"]
        assert len(crosses) == 1
        others = [ln for ln in ax.lines if ln.get_marker() != "x"]
        bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
        others += [bars[0].lines[0]]  # the experiment's squares too
        assert min(ln.get_zorder() for ln in crosses) > max(ln.get_zorder() for ln in others)
        model = [ln for ln in others if len(ln.get_xdata()) == 4 and ln.get_marker() not in ("None", "", None)
                 and ln is not bars[0].lines[0]]
        assert model and all(mcolors.to_hex(ln.get_markerfacecolor()) == "#ffffff" or ln.get_fillstyle() != "full"
                             or "optimal" in name for ln in model[:1])  # the study's own model: open markers
        conds = next(f[3] for f in teunissen2007.FIGURES if name.endswith(f[0]))
        assert _color(crosses[0].get_color()) == _color(SETTING_STYLES[setting].color)
        assert list(crosses[0].get_ydata()) == pytest.approx([_paper(c, setting) for c in conds])


def test_fig3_draws_the_extrapolation_to_zero_body_weight_of_section_4_2(figures):
    rows = teunissen_rows()
    shares = teunissen2007.body_weight_shares(rows)
    fig = figures["teunissen_fig3"]
    for ax, s in zip(fig.axes, teunissen2007.SETTINGS):
        at_zero = {}
        for ln in ax.lines:
            x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
            if len(x) == 2 and x[0] == 0.0:  # a fitted line from 0% body weight
                at_zero[_color(ln.get_color())] = y[0]
        assert at_zero[_color(SETTING_STYLES[s].color)] == pytest.approx(100.0 - shares[s], abs=1e-9)
        metabolic = teunissen2007.body_weight_share({c: TABLE[c]["experimental_mean"] for c in TABLE})
        assert at_zero[_color("k")] == pytest.approx(100.0 - metabolic, abs=1e-9)
        assert ax.get_xlim()[0] < 0.0
    assert all(ax.get_xlim()[0] > 50 for ax in figures["teunissen_fig4"].axes)  # no extrapolation there


def test_every_axis_has_a_readable_label_with_a_unit(figures):
    unit = re.compile(r"\(([^()]+)\)\s*$")
    for name, fig in figures.items():
        for ax in fig.axes:
            for axis, label in ((ax.xaxis, ax.get_xlabel()), (ax.yaxis, ax.get_ylabel())):
                ticks = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
                if not ticks:
                    continue  # a shared axis labelled on its outer panel
                assert unit.search(label), f"{name}: axis label {label!r} names no unit"
                assert "_" not in re.sub(r"\$[^$]*\$", "", label), f"{name}: raw name in {label!r}"


def test_one_colour_per_stiffness_setting_in_every_figure(figures):
    seen = {s: set() for s in SETTING_STYLES}
    for name, fig in figures.items():
        drawn = {(_color(ln.get_color()), ln.get_marker()) for ax in fig.axes for ln in ax.lines}
        for text, handle in _legend_items(fig):
            for s in SETTING_STYLES:
                if text.startswith(setting_label(s)) and hasattr(handle, "get_color"):
                    seen[s].add((name, _color(handle.get_color())))
                    # the legend's colour and marker are those of a curve drawn in the figure
                    assert (_color(handle.get_color()), handle.get_marker()) in drawn, f"{name}: {text!r}"
        for ax in fig.axes:  # a small multiple names its setting in its title: its crosses and torques
            for s in SETTING_STYLES:
                if setting_label(s) in ax.get_title():
                    own = [ln for ln in ax.lines if ln.get_drawstyle() == "steps-post" or ln.get_marker() == "x"]
                    seen[s] |= {(name, _color(ln.get_color())) for ln in own}
    for s, found in seen.items():
        figs = {n for n, _ in found}
        assert len(figs) >= 5, f"{s} drawn in only {sorted(figs)}"
        assert {c for _, c in found} == {_color(SETTING_STYLES[s].color)}, f"{s}: {sorted(found)}"


def test_fonts_are_legible_at_the_printed_width_and_krel_is_a_symbol(figures):
    for name, fig in figures.items():
        assert fig.get_figwidth() <= PRINT_WIDTH + 1e-9, name
        for t in _visible_texts(fig):
            assert t.get_fontsize() >= MIN_FONT_SIZE - 1e-9, f"{name}: {t.get_text()!r} at {t.get_fontsize()} pt"
            assert "Krel" not in re.sub(r"\$[^$]*\$", "", t.get_text()), f"{name}: {t.get_text()!r}"


def _is_sequential(cmap):
    rgb = cmap(np.linspace(0.0, 1.0, 64))[:, :3]
    luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
    d = np.diff(luminance)
    return bool(np.all(d <= 1e-3) or np.all(d >= -1e-3))


def test_heatmaps_use_sequential_maps_and_draw_the_unit_circle(figures):
    from matplotlib.collections import QuadMesh
    from matplotlib.contour import ContourSet

    for q in ("percent_positive_work", "max_multiplier"):
        ax = figures[f"heatmap_{q}"].axes[0]
        mesh = next(c for c in ax.collections if isinstance(c, QuadMesh))
        assert _is_sequential(mesh.get_cmap()), q
        assert "relative leg stiffness" in ax.get_xlabel() and "g/g_0" in ax.get_ylabel()
    ax = figures["heatmap_max_multiplier"].axes[0]
    mesh = next(c for c in ax.collections if isinstance(c, QuadMesh))
    assert mesh.norm.vmin < 1.0 < mesh.norm.vmax or mesh.norm.vmax == 1.0
    contours = [c for c in ax.collections if isinstance(c, ContourSet)]
    assert len(contours) == 1 and list(contours[0].levels) == [1.0]
    assert not _is_sequential(mcolors.LinearSegmentedColormap.from_list("div", ["b", "w", "r"]))  # the check bites


def test_simulation_figures_body_weights_strides_from_one_and_visible_fixed_point(figures):
    sim, gait, forces, gait_forces, _ = simulation_inputs()
    bw = sim.parameters.mass * sim.parameters.gravity
    ax = figures["force"].axes[0]
    assert "body weights" in ax.get_ylabel()
    assert max(max(ln.get_ydata()) for ln in ax.lines) == pytest.approx(max(forces["F_y"]) / bw, rel=1e-5)
    fixed = [ln for ln in ax.lines if ln.get_label().endswith("fixed point")]
    simulated = [ln for ln in ax.lines if "stride 5 (last)" in ln.get_label()]
    assert len(fixed) == 2 and len(simulated) == 2
    for f, s in zip(fixed, simulated):  # the fixed point is a wider band under the simulated stride
        assert f.get_zorder() < s.get_zorder() and f.get_linewidth() > 2 * s.get_linewidth()
    ax1, ax2 = figures["speed_torque"].axes
    data = [ln for ln in ax2.lines if ln.get_marker() == "o"]
    assert list(data[0].get_xdata()) == [1, 2, 3, 4, 5]
    band = next(ln for ln in ax2.lines if ln.get_label().startswith("fixed point"))
    assert band.get_zorder() < data[0].get_zorder() and list(band.get_ydata()) == [gait.torque] * 2


def test_damping_figure_tells_conditions_apart_and_marks_each_limit(figures):
    fig = figures["damping"]
    results = damping_results()
    open_loop = fig.axes[:4]
    for ax, setting in zip(open_loop, teunissen2007.SETTINGS):
        curves = [ln for ln in ax.lines if len(ln.get_xdata()) > 2]
        assert len({(_color(ln.get_color()), ln.get_linestyle()) for ln in curves}) == len(TABLE)
        marks = [ln for ln in ax.lines if len(ln.get_xdata()) == 1]
        assert len(marks) == len(TABLE)
        for cond in TABLE:
            s = results[(cond, setting)][1]
            expect = s.open_loop_limit if s.open_loop_reason == "stability" else s.gait_limit
            assert any(math.isclose(m.get_xdata()[0], 1e-3 * expect, rel_tol=1e-12) for m in marks), cond
        assert any(ln.get_xdata()[0] == 14.0 and len(ln.get_xdata()) == 2 for ln in ax.lines)  # the paper's 14,000
    assert {m.get_marker() for ax in open_loop for m in ax.lines if len(m.get_xdata()) == 1} == {"o", "X", "<"}


def test_profiles_mark_liftoff_and_the_constant_torque_on_a_torque_axis(figures):
    optimal, gaits = optimal_cases()
    fig = figures["optimal_profiles"]
    conds = list(TABLE)
    axes = np.asarray(fig.axes).reshape(len(conds), len(teunissen2007.SETTINGS))  # a panel per case
    for j, setting in enumerate(teunissen2007.SETTINGS):
        assert axes[0, j].get_title() == setting_label(setting)
        for i, cond in enumerate(conds):
            ax = axes[i, j]
            steps = [ln for ln in ax.lines if ln.get_drawstyle() == "steps-post"]
            constant = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
            ticks = [ln for ln in ax.lines if ln.get_marker() == "|"]
            assert len(steps) == len(constant) == 1 and len(ticks) == 2
            ends = {round(ln.get_xdata()[0], 9) for ln in ticks}
            assert ends == {round(1e3 * optimal[(cond, setting)].stance_time, 9),
                            round(1e3 * gaits[(cond, setting)].stance_time, 9)}
            # the torques on the axis in N m, not on a band: the constant torque at its value
            assert list(constant[0].get_ydata()) == [gaits[(cond, setting)].torque] * 2
            assert max(steps[0].get_ydata()) == 1000.0
    assert "N m" in axes[0, 0].get_ylabel()


# ----------------------------------------------------------------------------- saving: formats and dpi

def _png_dpi(data):
    """The resolution a PNG records (its pHYs chunk, pixels per metre), in dpi."""
    import struct

    at = data.index(b"pHYs")
    x, y, unit = struct.unpack(">IIB", data[at + 4:at + 13])
    assert unit == 1  # per metre
    return round(x * 0.0254), round(y * 0.0254)


@pytest.fixture
def small_figure():
    sim, gait, *_ = simulation_inputs(3)
    return speed_torque_figure(sim, gait)


def test_default_output_is_a_300_dpi_png_and_a_pdf(small_figure):
    files = figure_files({"speed_torque": small_figure})
    assert sorted(files) == ["speed_torque.pdf", "speed_torque.png"]
    png, pdf = files["speed_torque.png"], files["speed_torque.pdf"]
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and _png_dpi(png) == (DEFAULT_DPI, DEFAULT_DPI) == (300, 300)
    width = int.from_bytes(png[16:20], "big")  # IHDR: the pixels are the printed size at 300 dpi
    assert width == pytest.approx(300 * small_figure.get_figwidth(), abs=2)
    assert pdf[:5] == b"%PDF-" and b"CreationDate" not in pdf  # no date: a redraw has the same bytes
    sim, gait, *_ = simulation_inputs(3)
    assert figure_files({"speed_torque": speed_torque_figure(sim, gait)})["speed_torque.pdf"] == pdf


def test_formats_and_dpi_are_the_callers():
    sim, gait, *_ = simulation_inputs(3)
    files = figure_files({"a": speed_torque_figure(sim, gait)}, FigureOutput("svg,png", dpi=120))
    assert list(files) == ["a.svg", "a.png"]
    assert _png_dpi(files["a.png"]) == (120, 120)
    assert files["a.svg"].lstrip().startswith(b"<?xml") and b"<svg" in files["a.svg"][:2000]
    again = speed_torque_figure(sim, gait)  # the same figure drawn again: the same bytes (no date, fixed ids)
    assert figure_files({"a": again}, FigureOutput(("svg",), 120))["a.svg"] == files["a.svg"]


@pytest.mark.parametrize("kwargs, words", [
    (dict(formats="png,jpg"), "formats must be among png, pdf, svg, got 'jpg'"),
    (dict(formats=""), "formats must be a comma-separated list"),
    (dict(formats="pdf,pdf"), "must not repeat"),
    (dict(dpi=10), "dpi must be an integer in [50, 1200], got 10"),
    (dict(dpi=150.5), "dpi must be an integer in [50, 1200]"),
])
def test_bad_formats_and_dpi_are_refused_naming_the_range(kwargs, words):
    with pytest.raises(ParameterError) as info:
        FigureOutput(**kwargs)
    assert words in str(info.value)


def test_a_figure_is_named_by_its_stem(small_figure):
    with pytest.raises(ParameterError, match="stem"):
        figure_files({"a.png": small_figure})


def test_no_module_but_the_presentation_saves_a_figure():
    """One saving function: no ``savefig`` or figure format written anywhere else in the package or studies."""
    root = Path(__file__).resolve().parents[1]
    offenders = []
    for path in [*(root / "hipslip_casadi").rglob("*.py"), *(root / "studies").rglob("*.py")]:
        if path.name == "output.py" and path.parent.name == "presentation":
            continue
        text = path.read_text(encoding="utf-8")
        if ".savefig(" in text or re.search(r"format=[\"'](png|pdf|svg)", text):
            offenders.append(str(path.relative_to(root)))
    assert offenders == []


@pytest.mark.parametrize("argv, words", [
    (["study", "teunissen2007", "--format", "png,gif"], "--format must be among png, pdf, svg, got 'gif'"),
    (["study", "teunissen2007", "--dpi", "20"], "--dpi must be an integer in [50, 1200], got '20'"),
    (["sweep", "--grid", "speed=2.9,3", "--format", ""], "--format must be a comma-separated list"),
    (["continue", "--parameter", "speed", "--to", "2.9", "--dpi", "x"], "--dpi must be an integer"),
    (["simulate", "--format", "svg,svg"], "--format must not repeat a format"),
])
def test_every_command_that_draws_checks_format_and_dpi_first(capfd, tmp_path, argv, words):
    from hipslip_casadi.cli import main

    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    out, err = capfd.readouterr()
    assert out == "" and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# ----------------------------------------------------------------------------- what a reviewer takes as it is

def test_titles_are_off_by_default(figures):
    for name, fig in figures.items():
        if name.startswith("heatmap"):
            continue  # its title is its key: grey cells, the star, the |mu| = 1 line
        assert fig._suptitle is None or not fig._suptitle.get_text(), name
    assert percent_work_title(teunissen2007.figures(teunissen_rows(), title="3 m/s")["fig3"]) == \
        "Reduced body weight: 3 m/s"


def percent_work_title(fig):
    return fig._suptitle.get_text()


def test_fig3_marks_the_extrapolated_values_as_not_computed(figures):
    fig = figures["teunissen_fig3"]
    for ax in fig.axes:
        at_zero = [ln for ln in ax.lines if list(ln.get_xdata()) == [0.0]]
        computed = [ln for ln in ax.lines if len(ln.get_xdata()) == 4 and ln.get_marker() != "x"]
        assert len(at_zero) == 2  # the setting's and the metabolic cost's line
        for ln in at_zero:
            assert ln.get_fillstyle() == EXTRAPOLATED_MARKER["fillstyle"] != "full"
            assert ln.get_markersize() < computed[0].get_markersize()
    labels = [t for t, _ in _legend_items(fig)]
    assert any("extrapolated" in t for t in labels)


def test_damping_conditions_each_have_a_colour_and_a_marker_in_the_legend(figures):
    colours = {_color(st.color) for st in CONDITION_STYLES.values()}
    assert len(colours) == len(CONDITION_STYLES) == 10
    items = dict(_legend_items(figures["damping"]))
    for cond, st in CONDITION_STYLES.items():
        handle = items[st.label]
        assert _color(handle.get_color()) == _color(st.color) and handle.get_marker() == st.marker
    limits = [h for t, h in _legend_items(figures["damping"]) if t.startswith("lowest stable damping")]
    assert len(limits) == 1 and _color(limits[0].get_color()) in colours  # in a curve's colour, not grey


def test_retraction_draws_a_panel_per_setting(figures):
    fig = figures["retraction"]
    assert len(fig.axes) == 2 * len(teunissen2007.SETTINGS)
    for ax, setting in zip(fig.axes[:4], teunissen2007.SETTINGS):
        assert ax.get_title() == setting_label(setting)
        curves = [ln for ln in ax.lines if len(ln.get_xdata()) > 1 and ln.get_linestyle() != "None"]
        assert len({_color(ln.get_color()) for ln in curves if _color(ln.get_color()) != _color("0.5")}) == 10


def test_sensitivity_bars_are_horizontal_on_a_symlog_axis_with_every_value(figures):
    ax = figures["sensitivities"].axes[0]
    assert ax.get_xscale() == "symlog"
    bars = ax.patches
    beta = min(bars, key=lambda b: b.get_width())
    assert beta.get_width() == pytest.approx(-9.45)  # horizontal: the value is the width
    others = [b for b in bars if b is not beta]
    lo, hi = ax.get_xlim()
    to = ax.transScale.transform  # on the axis' own scale a bar of 0.3 is not flattened by beta's
    assert min(abs(to((b.get_width(), 0))[0]) for b in others) > 0.02 * (to((hi, 0))[0] - to((lo, 0))[0])
    texts = {t.get_text().strip() for t in ax.texts}
    assert {f"{b.get_width():.2f}" for b in bars} <= texts


def test_coinciding_special_points_nest_and_the_folds_are_counted(figures):
    fig = figures["bifurcation"]
    zoom = fig.axes[2]
    marks = {ln.get_marker(): ln for ln in zoom.lines if len(ln.get_xdata()) == 1}
    square, diamond = marks["s"], marks["D"]
    assert square.get_xdata()[0] == diamond.get_xdata()[0]  # the same point: the smaller drawn on top
    assert square.get_markersize() > diamond.get_markersize() and diamond.get_zorder() > square.get_zorder()
    assert family_title(family_result()) == "gait family in speed: 11 verified gaits, 1 fold"


def test_heatmap_ticks_sit_on_the_cells(figures):
    spec, _ = sweep_inputs()
    ax = figures["heatmap_max_multiplier"].axes[0]
    assert list(ax.get_xticks()) == pytest.approx(spec.axes[0].display_values)
    assert list(ax.get_yticks()) == pytest.approx(spec.axes[1].display_values)


def _drawn_x_tick_labels(x, xs, y, ys):
    """The x tick labels of a heat map over ``x`` (values ``xs``) by ``y`` (``ys``), drawn, with whether no two of
    them overlap."""
    spec = SweepSpec(axes=(Axis(x, xs), Axis(y, ys)), fixed=(("mass", 80.0), ("speed", 3.0)))
    rows = [{f"i_{x}": i, f"i_{y}": j, "point": len(ys) * i + j, "percent_positive_work": 90.0 + i + j,
             "max_multiplier": 0.5} for i in range(len(xs)) for j in range(len(ys))]
    fig = heatmap_figure(spec, rows, spec.reference_index(), x, y, "percent_positive_work")
    FigureCanvasAgg(fig).draw()
    labels = [t for t in fig.axes[0].get_xticklabels() if t.get_text()]
    boxes = [t.get_window_extent(fig.canvas.get_renderer()) for t in labels]
    return [t.get_text() for t in labels], all(a.x1 < b.x0 for a, b in zip(boxes, boxes[1:]))


def test_heatmap_tick_labels_of_a_stiffness_axis_are_whole_numbers_that_do_not_overlap():
    """15 stiffness cells from 8 to 22 kN/m: every second one labelled, written out (12000, not 1.2e+04), and no
    two labels overlapping once drawn."""
    ks = tuple(float(k) for k in range(8000, 22001, 1000))
    labels, apart = _drawn_x_tick_labels("stiffness", ks, "landing_angle_deg", (68.0, 69.0, 70.0))
    assert labels == [f"{k:.0f}" for k in ks[::2]]
    assert apart


def test_heatmap_tick_labels_of_a_100_cell_axis_do_not_overlap():
    """A 100-cell Krel axis (10 to 30, labels such as 11.82): fewer ticks than on a short axis, none of their
    labels overlapping once drawn (they ran into each other on the README's 10^6-point sweep)."""
    krel = tuple(float(k) for k in np.linspace(10.0, 30.0, 100))
    labels, apart = _drawn_x_tick_labels("relative_stiffness", krel, "gravity", (9.81, 12.0))
    assert 5 <= len(labels) < 12
    assert apart


def test_a_one_axis_sweeps_labels_fit_in_the_figure(figures):
    fig = figures["line_max_multiplier"]
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    for label in (fig.axes[0].yaxis.label, fig.axes[0].xaxis.label):
        extent = label.get_window_extent(renderer)
        assert box.x0 <= extent.x0 and extent.x1 <= box.x1 and box.y0 <= extent.y0 and extent.y1 <= box.y1


def test_mechanics_in_their_units_without_bands(figures):
    from matplotlib.patches import Polygon, Rectangle

    for name in reanalysis.MECHANICS_FIGURES:
        fig = figures[f"reanalysis_{name}"]
        labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
        assert not any("% of 100/100" in lab for lab in labels), labels
        assert not [p for ax in fig.axes for p in ax.patches if isinstance(p, (Polygon, Rectangle))]
        if name == "mechanics_forces":
            assert sum("(deg)" in lab for lab in labels) == 2
        else:
            aerial = next(ax for ax in fig.axes if ax.get_ylabel().startswith("aerial time"))
            assert aerial.get_yscale() == "log" and "(ms)" in aerial.get_ylabel()


def test_identical_normalisations_share_one_figure():
    norm = [{"condition": c, "setting": s, "torque_model": m, "per_stride_percent": _paper(c, s) + 1.0,
             "per_second_percent": _paper(c, s), "per_metre_percent": _paper(c, s),
             "metabolic_mean_percent": TABLE[c]["experimental_mean"],
             "metabolic_sem_percent": TABLE[c]["experimental_sem"]}
            for c in TABLE for s in teunissen2007.SETTINGS for m in reanalysis.TORQUE_MODELS]
    figs = reanalysis.normalisation_figures(norm, ["per-stride", "per-second", "per-metre"])
    assert list(figs) == ["normalisation_per-stride", "normalisation_per-second"]
    assert "per second = per metre" in figs["normalisation_per-second"].axes[0].get_ylabel()
    norm[3]["per_metre_percent"] += 4e-8  # the study's speeds: 3 m/s to the solver's tolerance, the same figure
    assert len(reanalysis.normalisation_figures(norm, ["per-stride", "per-second", "per-metre"])) == 2
    norm[3]["per_metre_percent"] += 0.1  # they differ: each its own figure
    assert len(reanalysis.normalisation_figures(norm, ["per-stride", "per-second", "per-metre"])) == 3


def test_the_papers_cross_is_above_the_experiments_square():
    assert PAPER_MARKER["zorder"] > teunissen2007_experiment_zorder()


def teunissen2007_experiment_zorder():
    from hipslip_casadi.presentation import EXPERIMENT_MARKER

    return EXPERIMENT_MARKER["zorder"]


def test_redraw_draws_a_studys_figures_from_its_tables_alone(tmp_path, capfd):
    """``hipslip study NAME --redraw``: the figures from the committed tables, nothing solved, the tables kept."""
    import shutil

    from hipslip_casadi.cli import main

    out = tmp_path / "retraction"
    out.mkdir()
    shutil.copy(RESULTS / "retraction" / "retraction.csv", out)
    before = (out / "retraction.csv").read_bytes()
    assert main(["study", "retraction", "--redraw", "--out", str(out), "--format", "svg", "--dpi", "72"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["retraction.csv", "retraction.svg"]
    assert (out / "retraction.csv").read_bytes() == before
    assert capfd.readouterr().out.strip() == str(out / "retraction.svg")
    assert main(["study", "supplement", "--redraw", "--out", str(out)]) == 2  # its figures need its gaits
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "--redraw: study supplement draws its figures from its gaits" in err
    assert main(["study", "teunissen2007", "--redraw", "--out", str(out)]) == 2  # no table2.csv there
    assert "table2.csv" in capfd.readouterr().err
