"""The measured data the model is compared with: Table 2 of Ackerman & Seipel (2016) and the metabolic
cost that Teunissen et al. (2007) measured.

Teunissen, Grabowski & Kram (2007), J Exp Biol 210:4418-4427, ran 10 runners at 3 m/s with their body
weight reduced (a harness pulling up) and with added mass and weight (lead worn) or added mass alone
(lead worn, its weight taken off by the harness). A condition is named "% body mass / % body weight"
("100/25": normal mass, a quarter of the weight); the model runs it at mass ``m0 * mass_factor`` and
gravity ``g0 * gravity_factor``.

The file ``hipslip_casadi/data/teunissen2007_table2.csv`` (package data) holds one row per condition,
read by :func:`paper_table`:

===========================  ================================================================
``condition``                the condition's name (``"100/100"`` is the reference)
``mass_factor``              m / m0
``gravity_factor``           g / g0 (so that m g / (m0 g0) is the body-weight fraction)
``paper_torque_k10`` ...     Table 2 of the paper: the hip torque (N m) of the settings k = 10
                             and 15 kN/m and Krel = 20 and 25 (``k10``, ``k15``, ``krel20``, ``krel25``)
``paper_work_k10`` ...       Table 2: the % positive work per stride of those settings (% of 100/100)
``experimental_mean``        Teunissen et al.'s net metabolic rate, % of normal (:data:`METABOLIC_UNCERTAINTY`)
``experimental_sem``         its standard error of the mean (percentage points; 0 at 100/100)
===========================  ================================================================

The calibration targets made from these data are in :mod:`hipslip_casadi.calibration`
(:func:`~hipslip_casadi.calibration.measured.metabolic_target`,
:data:`~hipslip_casadi.calibration.measured.TARGETS`).
"""

from __future__ import annotations

import csv
from importlib import resources
from typing import Any, Dict, List

__all__ = [
    "TABLE_FILE",
    "RUNNERS",
    "METABOLIC_UNCERTAINTY",
    "REGRESSION_SLOPE",
    "REGRESSION_INTERCEPT",
    "REGRESSION_R_SQUARED",
    "EXPERIMENTAL_BODY_WEIGHT_SHARE",
    "REDUCED_WEIGHT_CONDITIONS",
    "ADDED_WEIGHT_AND_MASS_CONDITIONS",
    "ADDED_MASS_CONDITIONS",
    "paper_table",
]

#: The table's file, in the package's ``data`` folder.
TABLE_FILE = "teunissen2007_table2.csv"
#: Runners in Teunissen et al. (2007).
RUNNERS = 10
#: What the "±" of the experimental metabolic cost is (the column ``experimental_sem``). The paper quotes
#: Teunissen et al.'s values as "mean ± x" without saying what x is; Teunissen et al. (2007) draw them with
#: s.e.m. error bars over their 10 runners (their Figs 2 and 3: "Error bars are s.e.m."). Every figure,
#: table, report and calibration target says it with this constant.
METABOLIC_UNCERTAINTY = f"mean ± s.e.m., n = {RUNNERS} runners"
#: Teunissen et al. (2007), Fig. 2, rolling-trolley method: net metabolic rate (% of normal)
#: = 0.73 x %BW + 26.18 (R^2 = 0.88).
REGRESSION_SLOPE = 0.73
REGRESSION_INTERCEPT = 26.18
REGRESSION_R_SQUARED = 0.88
#: Teunissen et al.'s own estimate of the share of the metabolic cost for supporting body weight
#: (%, value and spread as the paper's section 4.2 quotes them).
EXPERIMENTAL_BODY_WEIGHT_SHARE = (73.8, 6.1)
#: The conditions of the paper's three figures, the reference first. Fig. 3: reduced body weight (body
#: mass m0, weight 25-100%; its section 4.2 extrapolates them to 0% body weight).
REDUCED_WEIGHT_CONDITIONS = ("100/25", "100/50", "100/75", "100/100")
#: Fig. 4: added body weight and mass.
ADDED_WEIGHT_AND_MASS_CONDITIONS = ("100/100", "110/110", "120/120", "130/130")
#: Fig. 5: added mass alone (body weight 100%).
ADDED_MASS_CONDITIONS = ("100/100", "110/100", "120/100", "130/100")


def paper_table() -> List[Dict[str, Any]]:
    """Table 2 of the paper and the experimental data, one dict per condition (read from the package's
    :data:`TABLE_FILE` at every call: the caller may change its copy).

    Returns
    -------
    list of dict
        One row per condition, in the file's order (100/100 first): ``condition`` as text, every other
        column (see the module's docstring) as a float.
    """
    with resources.files(__package__).joinpath("data").joinpath(TABLE_FILE).open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return [{k: (v if k == "condition" else float(v)) for k, v in r.items()} for r in rows]
