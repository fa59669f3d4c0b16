"""The measured targets of the package's data (:mod:`hipslip_casadi.datasets`, Teunissen et al. 2007): the
metabolic cost, the unchanged contact and aerial times, and both; by name in :data:`TARGETS`
(``hipslip calibrate --to NAME``)."""

from __future__ import annotations

from ..datasets import ADDED_MASS_CONDITIONS, METABOLIC_UNCERTAINTY, paper_table
from .target import CalibrationTarget, TargetPoint

__all__ = ["MECHANICS_ASSUMED_SE", "metabolic_target", "mechanics_target", "combined_target", "TARGETS"]

#: The mechanics finding of Teunissen et al. (2007): with added mass alone contact and aerial time did not
#: change significantly. No means or errors are published with it, so :func:`mechanics_target` gives 100% of
#: normal with this assumed standard error (%), stated in its uncertainty label.
MECHANICS_ASSUMED_SE = 2.5


def metabolic_target() -> CalibrationTarget:
    """The % metabolic cost of Teunissen et al. (2007) (Table 2 of the paper,
    :func:`hipslip_casadi.datasets.paper_table`), nine conditions, mean +/- s.e.m.

    Returns
    -------
    CalibrationTarget
        ``"teunissen2007"``: the positive work (``"work"`` points) of every condition but 100/100.
    """
    points = tuple(TargetPoint(c["condition"], c["mass_factor"], c["gravity_factor"], c["experimental_mean"],
                               c["experimental_sem"]) for c in paper_table() if c["condition"] != "100/100")
    return CalibrationTarget("teunissen2007", points, METABOLIC_UNCERTAINTY,
                             source="Teunissen et al. 2007 (J Exp Biol 210:4418), as in Table 2 of Ackerman & "
                                    "Seipel 2016")


def mechanics_target() -> CalibrationTarget:
    """Contact and aerial time unchanged with added mass alone (Teunissen et al. 2007): 100% of normal at
    110/100-130/100, with the assumed standard error :data:`MECHANICS_ASSUMED_SE`.

    Returns
    -------
    CalibrationTarget
        ``"teunissen2007-mechanics"``: ``"stance_time"`` and ``"flight_time"`` points of the three conditions.
    """
    added_mass = [c for c in paper_table() if c["condition"] in ADDED_MASS_CONDITIONS and c["condition"] != "100/100"]
    points = tuple(TargetPoint(c["condition"], c["mass_factor"], c["gravity_factor"], 100.0, MECHANICS_ASSUMED_SE, q)
                   for c in added_mass for q in ("stance_time", "flight_time"))
    return CalibrationTarget("teunissen2007-mechanics", points,
                             f"assumed standard error {MECHANICS_ASSUMED_SE:g}% (no values published with the "
                             "finding)", source="Teunissen et al. 2007: not significantly changed with added mass")


def combined_target() -> CalibrationTarget:
    """The metabolic target and the mechanics target together.

    Returns
    -------
    CalibrationTarget
        ``"teunissen2007-combined"``: the points of :func:`metabolic_target` and :func:`mechanics_target`.
    """
    m, k = metabolic_target(), mechanics_target()
    return CalibrationTarget("teunissen2007-combined", m.points + k.points,
                             f"{m.uncertainty_label} (metabolic); {k.uncertainty_label} (mechanics)",
                             source=f"{m.source}; {k.source}")


#: The measured targets by name (``hipslip calibrate --to NAME``): name -> the function that makes it.
TARGETS = {
    "teunissen2007": metabolic_target,
    "teunissen2007-mechanics": mechanics_target,
    "teunissen2007-combined": combined_target,
}

