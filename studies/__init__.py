"""The studies of hipslip-casadi, run by ``hipslip study NAME`` (results in ``results/NAME/``).

An explicit list: :data:`STUDIES` maps each name to its module, which defines
``run(out_dir, *, progress=None, command=None, ...)``. A study uses the public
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
}


def load(name: str) -> ModuleType:
    """The module of study ``name`` (imported now)."""
    return importlib.import_module(f"{__name__}.{STUDIES[name]}")
