"""The studies of hipslip-casadi, run by ``hipslip study NAME`` (results in ``results/NAME/``).

An explicit list: :data:`STUDIES` maps each name to its module, which defines
``run(out_dir, *, progress=None, command=None, figure_output=None, ...)`` (``figure_output``: the
:class:`~hipslip_casadi.presentation.FigureOutput` of its figures, default 300-dpi PNG and PDF). A study uses the public
API of :mod:`hipslip_casadi` only.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["STUDIES", "load"]

#: name -> module of this package.
STUDIES = {
    "teunissen2007": "teunissen2007",
    "torque-gap": "torque_gap",
    "damping-stability": "damping_stability",
    "supplement": "supplement",
    "sensitivities": "sensitivities",
    "teunissen2007-optimal": "teunissen2007_optimal",
    "retraction": "retraction",
    "reanalysis": "reanalysis",
    "seyfarth2002": "seyfarth2002",
    "slip-presets": "slip_presets",
    "geyer2006": "geyer2006",
}


def load(name: str) -> ModuleType:
    """The module of study ``name`` (imported now)."""
    return importlib.import_module(f"{__name__}.{STUDIES[name]}")
