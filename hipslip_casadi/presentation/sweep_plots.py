"""Which figures a sweep draws: the quantity of each file stem (no matplotlib here).

The parent process of a sweep on workers chooses them (:func:`sweep_figure_quantities`) and hands each figure
to a worker of its own (:func:`hipslip_casadi.presentation.sweep_figures` with ``only``), so it never imports
matplotlib itself.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Dict, Optional, Tuple

if TYPE_CHECKING:
    from ..sweep.spec import SweepSpec

__all__ = ["SWEEP_FIGURES", "ENERGY_SWEEP_FIGURES", "sweep_figure_quantities"]

#: The figures of a sweep (:func:`~hipslip_casadi.presentation.sweep_figures`): file stem -> the quantity drawn.
SWEEP_FIGURES = {"percent_positive_work": "percent_positive_work", "max_multiplier": "max_multiplier"}
#: The figures of a sweep of given energy (the passive SLIP's): no work to compare, a neutral energy multiplier;
#: the measured speed and the slope of the map at fixed energy instead.
ENERGY_SWEEP_FIGURES = {"speed": "speed", "apex_map_slope": "apex_map_slope"}


def sweep_figure_quantities(spec: "SweepSpec", heatmap: Optional[Tuple[str, str]]) -> Dict[str, str]:
    """File stem -> quantity of the figures :func:`~hipslip_casadi.presentation.sweep_figures` draws for ``spec``:
    :data:`SWEEP_FIGURES`, :data:`ENERGY_SWEEP_FIGURES` for a sweep of given energy, the mean speed alone for a
    sweep of walking steps; none for a sweep of more than one axis without ``heatmap`` axes.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    heatmap : (str, str) or None
        The heatmap's x and y axes, or None (a one-axis sweep draws line plots).
    """
    if heatmap is None and len(spec.axes) != 1:
        return {}
    which = ENERGY_SWEEP_FIGURES if spec.given == "energy" else SWEEP_FIGURES
    if getattr(spec, "walking", False):  # a walking step's measured speed (no apex map slope; no eigenvalue figure yet)
        which = {"speed": "speed"}
    return dict(which)
