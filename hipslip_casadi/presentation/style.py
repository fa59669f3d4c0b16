"""The one figure style of the package: sizes, fonts, colours and markers, and the labels of quantities.

Every figure of the package (``presentation.figures`` and the studies' figure
functions) draws through these names, so a stiffness setting, a Teunissen
condition, the paper's points or the experimental data look the same in every
figure and a label is written once.

* :func:`styled` -- decorator of a figure function: builds it under :data:`RC`
  (fonts sized for the printed width :data:`PRINT_WIDTH`) and fixes the tick
  label sizes of every axes it returns.
* :data:`SETTING_STYLES`, :func:`setting_style`, :func:`setting_label`,
  :func:`series_kwargs` -- the colour, marker and mathtext label of a stiffness
  setting (``"k=10kN/m"``, ``"Krel=20"``), and the line of one of its variants
  (constant vs optimal torque, a damping variant).
* :data:`CONDITION_STYLES`, :func:`condition_style` -- the colour, line and marker of a
  Teunissen condition (``"100/75"``) where conditions, not settings, are told apart.
* :data:`PAPER_MARKER`, :data:`EXPERIMENT_MARKER`, :data:`REFERENCE_LINE`,
  :data:`PAPER_LINE` -- the paper's values, the experimental data, a reference
  (fixed point, constant torque) and a value quoted by the paper.
* :data:`TEUNISSEN_ERROR_BARS`, :func:`experiment_label` -- what the experimental
  error bars are (the ONE place that says it).
* :data:`KREL`, :func:`parameter_label`, :data:`QUANTITY_LABELS` -- symbols and
  axis labels with units.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Tuple, TypeVar, cast

from matplotlib import colors as mcolors
from matplotlib import patheffects, rc_context

from ..datasets import METABOLIC_UNCERTAINTY

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "PRINT_WIDTH", "COLUMN_WIDTH", "MIN_FONT_SIZE", "RC", "styled",
    "SettingStyle", "SETTING_STYLES", "setting_style", "setting_label",
    "VARIANT_LINES", "variant_kwargs", "series_kwargs", "shade",
    "ConditionStyle", "CONDITION_STYLES", "condition_style",
    "HALO", "SIMULATION_COLOR", "FLIGHT_COLOR", "FORCE_COLORS",
    "PAPER_MARKER", "PAPER_LABEL", "EXPERIMENT_MARKER", "REFERENCE_LINE", "PAPER_LINE", "FIT_LINE",
    "EXTRAPOLATED_MARKER",
    "UNIT_CIRCLE_LINE", "LIMIT_MARKERS",
    "TEUNISSEN_ERROR_BARS", "experiment_label",
    "KREL", "PARAMETER_LABELS", "parameter_label", "QUANTITY_LABELS",
]

#: Width (in) of a full-width figure as printed (a two-column journal page); figures are drawn at
#: their printed size, so a font size here is the printed size.
PRINT_WIDTH = 7.0
#: Width (in) of a one-column figure.
COLUMN_WIDTH = 3.4
#: Smallest font size (pt) of any text in a figure (tested).
MIN_FONT_SIZE = 7.0
#: rcParams every figure is built under.
RC: Dict[str, Any] = {
    "font.size": 8.0,
    "axes.titlesize": 8.5,
    "axes.labelsize": 8.0,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "legend.fontsize": 7.5,
    "legend.title_fontsize": 7.5,
    "figure.titlesize": 9.0,
    "axes.linewidth": 0.7,
    "lines.linewidth": 1.3,
    "lines.markersize": 5.5,
    "grid.linewidth": 0.5,
    "grid.alpha": 0.35,
    "legend.frameon": False,
    "legend.handlelength": 2.2,
}


#: A function that returns a matplotlib Figure (what :func:`styled` decorates).
FigureFunction = TypeVar("FigureFunction", bound=Callable[..., "Figure"])


def styled(function: FigureFunction) -> FigureFunction:
    """Decorator of a figure function: build the figure under :data:`RC` and keep its tick labels at RC's size.

    Tick labels are created when the figure is drawn (after the ``rc_context``
    ends), so their size is also set on every axes explicitly.
    """
    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> "Figure":
        with rc_context(cast(Any, RC)):  # matplotlib types the keys as a Literal of every rcParams name
            fig = function(*args, **kwargs)
            for ax in fig.axes:
                ax.tick_params(axis="x", labelsize=RC["xtick.labelsize"], width=RC["axes.linewidth"])
                ax.tick_params(axis="y", labelsize=RC["ytick.labelsize"], width=RC["axes.linewidth"])
        return fig
    return cast(FigureFunction, wrapper)


# ----------------------------------------------------------------------------- stiffness settings

@dataclass(frozen=True)
class SettingStyle:
    """How a stiffness setting is drawn.

    Parameters
    ----------
    color : str
        Matplotlib colour of its curves and markers.
    marker : str
        Matplotlib marker.
    label : str
        Legend label (mathtext).
    """

    color: str
    marker: str
    label: str


#: The symbol of the relative leg stiffness K_rel = k l0 / (m g) (mathtext).
KREL = r"$K_{\rm rel}$"

#: The Teunissen study's four stiffness settings (Okabe-Ito colours, safe for colour-blind readers):
#: constant k in blues (circle, square), constant K_rel in oranges (triangle, diamond).
SETTING_STYLES = {
    "k=10kN/m": SettingStyle("#56B4E9", "o", r"$k$ = 10 kN/m"),
    "k=15kN/m": SettingStyle("#0072B2", "s", r"$k$ = 15 kN/m"),
    "Krel=20": SettingStyle("#E69F00", "^", KREL + " = 20"),
    "Krel=25": SettingStyle("#D55E00", "D", KREL + " = 25"),
}
_EXTRA_COLORS = ("#009E73", "#CC79A7", "#000000", "#F0E442")
_EXTRA_MARKERS = ("v", "P", "X", "h")


def setting_label(name: str) -> str:
    """The mathtext label of a stiffness setting: ``"Krel=20"`` -> ``$K_{\\rm rel}$ = 20``, ``"k=10kN/m"`` ->
    ``$k$ = 10 kN/m``; another name is returned as given."""
    if name in SETTING_STYLES:
        return SETTING_STYLES[name].label
    m = re.fullmatch(r"\s*(krel|k)\s*=\s*([0-9.eE+-]+)\s*(kN/m|N/m)?\s*", name, flags=re.IGNORECASE)
    if m is None:
        return name
    symbol = KREL if m.group(1).lower() == "krel" else "$k$"
    return f"{symbol} = {m.group(2)}" + (f" {m.group(3)}" if m.group(3) else "")


def setting_style(name: str) -> SettingStyle:
    """The style of a stiffness setting; a setting outside :data:`SETTING_STYLES` gets a fixed one of its own
    (chosen from its name, so it is the same in every figure)."""
    if name in SETTING_STYLES:
        return SETTING_STYLES[name]
    i = sum(name.encode()) % len(_EXTRA_COLORS)
    return SettingStyle(_EXTRA_COLORS[i], _EXTRA_MARKERS[i], setting_label(name))


#: Lines of the variants of one setting, in order (the first is the study's own model, open markers so
#: that the paper's crosses show inside them): (line style, filled marker, shade of the setting's
#: colour: < 0 darker, > 0 lighter).
VARIANT_LINES = (("-", False, 0.0), ("--", True, 0.0), ("-.", False, 0.4), ((0, (4, 1.2, 1, 1.2, 1, 1.2)), True, -0.4))


def shade(color: Any, amount: float) -> Tuple[float, float, float]:
    """``color`` mixed with white (``amount`` > 0) or black (< 0) by ``|amount|`` (0-1), as RGB."""
    rgb = mcolors.to_rgb(color)
    target = 1.0 if amount > 0 else 0.0
    a = abs(float(amount))
    r, g, b = ((1 - a) * c + a * target for c in rgb)
    return r, g, b


def variant_kwargs(variant: int, color: Any = "0.35", marker: str = "o") -> Dict[str, Any]:
    """``ax.plot`` keyword arguments of one variant of a curve.

    Parameters
    ----------
    variant : int
        Index into :data:`VARIANT_LINES` (taken modulo its length).
    color : str or tuple of float, optional
        The base colour (shaded as the variant says); grey by default (legend entries).
    marker : str, optional
        Matplotlib marker.
    """
    ls, filled, amount = VARIANT_LINES[variant % len(VARIANT_LINES)]
    color = shade(color, amount) if amount else mcolors.to_rgb(color)
    return dict(color=color, marker=marker, ls=ls, mfc=color if filled else "white", mec=color, mew=1.0, zorder=3)


def series_kwargs(setting: str, variant: int = 0) -> dict:
    """``ax.plot`` keyword arguments of a stiffness setting's curve: its colour and marker.

    Parameters
    ----------
    setting : str
        A setting name (``"k=10kN/m"``, ``"Krel=20"``; others get :func:`setting_style`'s own).
    variant : int, optional
        Which variant of the setting (:data:`VARIANT_LINES`; 0: the study's own model).
    """
    st = setting_style(setting)
    return variant_kwargs(variant, st.color, st.marker)


# ----------------------------------------------------------------------------- Teunissen conditions

@dataclass(frozen=True)
class ConditionStyle:
    """How a Teunissen condition (%BM/%BW) is drawn where conditions are told apart.

    Parameters
    ----------
    color : str
        Matplotlib colour (one of its own: ten distinguishable colours).
    ls : str
        Line style (one per manipulation).
    label : str
        Legend label.
    marker : str
        Matplotlib marker (one per manipulation), drawn along the curve (``markevery``) and in the legend.
    """

    color: str
    ls: str
    label: str
    marker: str = "o"


def _conditions():
    # each condition its own colour (Paul Tol's muted scheme, told apart by colour-blind readers too), the
    # manipulation its line style and marker: reduced weight dashed with down triangles, added weight and
    # mass solid with up triangles, added mass alone dash-dotted with squares; the nominal condition black
    groups = ((("100/75", "100/50", "100/25"), ("#88CCEE", "#44AA99", "#117733"), "--", "v"),
              (("110/110", "120/120", "130/130"), ("#CC6677", "#882255", "#AA4499"), "-", "^"),
              (("110/100", "120/100", "130/100"), ("#DDCC77", "#999933", "#332288"), "-.", "s"))
    out = {"100/100": ConditionStyle("#000000", "-", "100/100 (nominal)", "o")}
    for names, cols, ls, marker in groups:
        for name, col in zip(names, cols):
            out[name] = ConditionStyle(col, ls, name, marker)
    return out


#: The ten conditions of Teunissen et al. (2007) as %BM/%BW.
CONDITION_STYLES = _conditions()


def condition_style(name: str) -> ConditionStyle:
    """The style of a condition (:data:`CONDITION_STYLES`); another ``name`` gets a grey dotted line."""
    return CONDITION_STYLES.get(name, ConditionStyle("0.5", ":", name, "."))


# ----------------------------------------------------------------------------- data of others, references

#: A white outline that keeps a marker or a label legible over lines and colours (``path_effects=HALO``).
HALO: List[Any] = [patheffects.withStroke(linewidth=2.2, foreground="white")]
#: The paper's values (Ackerman & Seipel 2016): a cross in the setting's colour, drawn above the model's
#: markers with a white halo, so it shows where it coincides with them (add ``color=``).
PAPER_MARKER: Dict[str, Any] = dict(marker="x", ls="none", ms=4.2, mew=1.1, zorder=6, path_effects=HALO)
#: Legend text of the paper's values.
PAPER_LABEL = "paper (Ackerman & Seipel 2016, Table 2)"
#: The experimental metabolic cost: black open squares with error bars (``ax.errorbar`` keywords).
EXPERIMENT_MARKER: Dict[str, Any] = dict(fmt="s", color="k", mfc="white", mec="k", ms=4.5, capsize=2.5, elinewidth=0.9,
                         capthick=0.9, zorder=4)
#: A reference drawn under the data it is compared with (a fixed point, the constant torque): a wide
#: pale band, so the thinner line drawn over it stays visible on both sides (add ``color=``).
REFERENCE_LINE: Dict[str, Any] = dict(lw=4.5, alpha=0.35, solid_capstyle="butt", zorder=1)
#: Colours of a simulated or continued gait (a single curve), its flight phase, and the two force components.
SIMULATION_COLOR = "#0072B2"
FLIGHT_COLOR = "#E69F00"
FORCE_COLORS = {"F_y": "#0072B2", "F_x": "#D55E00"}
#: A value quoted by the paper (e.g. its lowest stable damping, 14,000 Ns/m^2).
PAPER_LINE: Dict[str, Any] = dict(color="0.25", ls="--", lw=0.9, zorder=1)
#: A least-squares line extrapolated beyond the data (add ``color=``).
FIT_LINE: Dict[str, Any] = dict(ls=(0, (1.2, 1.8)), lw=1.0, zorder=2)
#: A value read off an extrapolated line, not computed: a smaller half-filled marker (grey lower half),
#: unlike the open markers of computed values (add ``color=`` and ``marker=``).
EXTRAPOLATED_MARKER: Dict[str, Any] = dict(ls="none", ms=4.0, mfc="0.88", mew=0.9, zorder=3,
                                           fillstyle="bottom", markerfacecoloralt="white")
#: The unit circle |mu| = 1.
UNIT_CIRCLE_LINE: Dict[str, Any] = dict(color="k", lw=0.8, zorder=1)
#: Markers of the end of a stable range (lowest stable damping, ...) by what ends it (add ``color=``;
#: ``mfc`` defaults to the colour): a multiplier leaves the unit circle, the running gait ends first,
#: still stable at the lowest value scanned.
LIMIT_MARKERS: Dict[str, Dict[str, Any]] = {"stability": dict(ls="none", marker="o", ms=5, mec="k", mew=0.6, zorder=4),
                 "gait ends": dict(ls="none", marker="X", ms=6, mec="k", mew=0.6, zorder=4),
                 "floor": dict(ls="none", marker="<", ms=5, mfc="white", mew=1.0, zorder=4)}

#: What the "±" of the experimental metabolic cost is: the data's own label
#: (:data:`hipslip_casadi.datasets.METABOLIC_UNCERTAINTY`, "mean ± s.e.m., n = 10 runners"), which every
#: figure's legend says.
TEUNISSEN_ERROR_BARS = METABOLIC_UNCERTAINTY


def experiment_label() -> str:
    """Legend text of the experimental metabolic cost, saying what its error bars are."""
    return f"metabolic cost (Teunissen et al. 2007), {TEUNISSEN_ERROR_BARS}"


# ----------------------------------------------------------------------------- labels with units

#: Model and sweep parameters: name -> (readable name with symbol, unit); unit "" = dimensionless.
PARAMETER_LABELS = {
    "mass": ("body mass $m$", "kg"),
    "gravity": ("gravity $g$", "m/s²"),
    "stiffness": ("leg stiffness $k$", "N/m"),
    "relative_stiffness": ("relative leg stiffness " + KREL, ""),
    "damping": ("leg damping $c$", "N s/m²"),
    "leg_length": ("leg length $l_0$", "m"),
    "landing_angle": (r"landing angle $\beta$", "rad"),
    "landing_angle_deg": (r"landing angle $\beta$", "deg"),
    "speed": ("speed $v$", "m/s"),
    "retraction_rate": (r"retraction rate $\omega$", "rad/s"),
}
_RELATIVE = {"mass": ("body mass", "$m/m_0$"), "gravity": ("gravity", "$g/g_0$")}
_UNIT_TEXT = {"m/s^2": "m/s²", "Ns/m^2": "N s/m²", "Ns/m": "N s/m", "(dimensionless)": "", "dimensionless": ""}


def parameter_label(name: str, unit: str | None = None, *, relative: bool = False) -> str:
    """Axis label of a parameter with its unit: ``"gravity"`` -> ``gravity $g$ (m/s²)``.

    Parameters
    ----------
    name : str
        A key of :data:`PARAMETER_LABELS` or any parameter name (then written with spaces).
    unit : str, optional
        Overrides the unit of :data:`PARAMETER_LABELS` (e.g. ``N s/m`` for linear damping, or a
        model's own parameter); ``""`` or ``"(dimensionless)"`` is written as "(dimensionless)".
    relative : bool
        Mass or gravity given as multiples of m0 / g0: labelled ``$m/m_0$`` / ``$g/g_0$``.
    """
    if relative and name in _RELATIVE:
        text, ratio = _RELATIVE[name]
        return f"{text} {ratio} (dimensionless)"
    text, default = PARAMETER_LABELS.get(name, (name.replace("_", " "), ""))
    unit = default if unit is None else _UNIT_TEXT.get(unit.strip(), unit.strip())
    return f"{text} ({unit or 'dimensionless'})"


#: Gait quantities drawn by the sweep figures: name -> label with unit.
QUANTITY_LABELS = {
    "percent_positive_work": "positive work per stride (% of the reference point)",
    "max_multiplier": r"largest Floquet multiplier $|\mu|_{\max}$, open loop (dimensionless)",
    "positive_work": "positive work per stride (J)",
    "torque": r"hip torque $\tau$ (N m)",
    "speed": "average speed (m/s)",
    "apex_map_slope": "apex map slope at fixed energy (1)",
}
