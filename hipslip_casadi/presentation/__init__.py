"""Presentation: every figure of the package (:mod:`.figures`), the one style they share (:mod:`.style`) and
the one way they are saved (:mod:`.output`: formats and dpi).

Figures are drawn from plain data on matplotlib ``Figure`` objects (no pyplot
state); nothing here imports an analysis or a study.

Drawing a new figure (a study's, a command's) in the package's style
--------------------------------------------------------------------

* Decorate the function that builds it with :func:`styled` and size it at its
  printed width (:data:`PRINT_WIDTH` for a full page width, :data:`COLUMN_WIDTH`
  for one column): the fonts of :data:`RC` are then the printed sizes (none below
  :data:`MIN_FONT_SIZE`).
* A stiffness setting (``"k=10kN/m"``, ``"Krel=20"``, ...) is drawn with
  ``ax.plot(x, y, **series_kwargs(setting))`` (its colour and marker from
  :data:`SETTING_STYLES`; ``series_kwargs(setting, 1)`` for its second variant, e.g.
  optimal vs constant torque) and labelled ``setting_label(setting)``
  (``$K_{\\rm rel}$ = 20``). :func:`setting_style` gives its colour and marker alone.
* Where the Teunissen conditions (``"100/75"``, ...) are told apart, use
  ``condition_style(name)`` (a colour of its own; the manipulation its line style and marker).
* The paper's values: ``ax.plot(x, y, color=setting_style(s).color, **PAPER_MARKER)``,
  labelled :data:`PAPER_LABEL`; the experimental metabolic cost:
  ``ax.errorbar(x, mean, yerr=err, **EXPERIMENT_MARKER)`` labelled
  :func:`experiment_label` (what the error bars are: :data:`TEUNISSEN_ERROR_BARS`,
  the one place to change it); a reference curve (fixed point, constant torque)
  under the data: ``**REFERENCE_LINE``; a value the paper quotes: ``**PAPER_LINE``.
* Axis labels name the quantity and its unit: :func:`parameter_label` for model
  parameters, :data:`QUANTITY_LABELS` for gait quantities, :data:`KREL` for the symbol.
* Return the ``Figure`` (a caller restyles it); a title is optional and off by default (a
  publication's caption, the report, says what the figure shows).
* Save it through :func:`figure_files` (by file stem, in the formats and dpi of a
  :class:`FigureOutput`), never with ``savefig`` of its own.
* Put a legend where it covers no data (outside the axes: ``fig.legend(...,
  loc="outside lower center")``); ``tests/test_figures.py`` checks legends, labels,
  units, font sizes and that a setting has one colour in every figure.
"""

import importlib
from typing import TYPE_CHECKING, Any, List

from . import output
from .output import DEFAULT_DPI, DEFAULT_FORMATS, FIGURE_FORMATS, FigureOutput, figure_bytes, figure_files, figure_names

if TYPE_CHECKING:  # at run time the figures and the style come with their first use (see __getattr__)
    from . import figures, style
    from .figures import *  # noqa: F401,F403
    from .style import *  # noqa: F401,F403

#: The figures of :mod:`.figures` this package names (its other functions are the module's).
_FIGURES = ("percent_work_figure", "bifurcation_figure", "family_title", "heatmap_figure", "line_figure",
            "path_figure", "force_figure", "speed_torque_figure", "sweep_figures")
_OUTPUT = ("FigureOutput", "figure_files", "figure_bytes", "figure_names", "FIGURE_FORMATS", "DEFAULT_FORMATS",
           "DEFAULT_DPI")


def __getattr__(name: str) -> Any:
    """The figures and the style, imported on their first use: matplotlib is imported then, not with the package,
    so a command that draws nothing (or whose figures a sweep's worker draws) never imports it; ``__all__`` too."""
    if name.startswith("__") and name != "__all__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    # import_module, not "from . import": its fromlist asks this package for the names, which would come here again
    figures, style = (importlib.import_module(f"{__name__}.{m}") for m in ("figures", "style"))  # noqa: F811

    if name == "__all__":
        return [*_FIGURES, *_OUTPUT, *style.__all__]
    if name in ("figures", "style"):
        return figures if name == "figures" else style
    if name in _FIGURES:
        return getattr(figures, name)
    if name in style.__all__:
        return getattr(style, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> List[str]:
    return sorted(set(globals()) | set(__getattr__("__all__")))
