"""The Teunissen et al. (2007) cases: ten mass/gravity conditions x four leg-stiffness settings, and the rows of
Table 2 from their gaits.

The base that :mod:`hipslip_studies.teunissen2007` (which re-exports every name here) and the studies built on
its gaits (:mod:`hipslip_studies.damping_stability`, :mod:`hipslip_studies.torque_gap`) share, so that the
Teunissen study can draw on them without their importing it back.
"""

from __future__ import annotations

import math

from hipslip_casadi import NOMINAL_GRAVITY, NOMINAL_MASS, Parameters
from hipslip_casadi.datasets import paper_table
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.study import Case

__all__ = ["SPEED", "DAMPING", "SETTINGS", "WARM_FROM", "COLUMNS", "parameters", "cases", "table_rows",
           "paper_table"]

SPEED = 3.0  # m/s
DAMPING = 20_000.0  # Ns/m^2, bilinear
#: The four stiffness settings: name -> (kind, value, key of the paper's columns).
SETTINGS = {
    "k=10kN/m": ("stiffness", 10_000.0, "k10"),
    "k=15kN/m": ("stiffness", 15_000.0, "k15"),
    "Krel=20": ("relative_stiffness", 20.0, "krel20"),
    "Krel=25": ("relative_stiffness", 25.0, "krel25"),
}
#: Each condition is reached by continuation from its neighbour.
WARM_FROM = {
    "100/100": None,
    "100/75": "100/100",
    "100/50": "100/75",
    "100/25": "100/50",
    "110/110": "100/100",
    "120/120": "110/110",
    "130/130": "120/120",
    "110/100": "100/100",
    "120/100": "110/100",
    "130/100": "120/100",
}
COLUMNS = [
    "condition", "setting", "mass_factor", "gravity_factor", "mass", "gravity", "stiffness", "relative_stiffness",
    "torque", "paper_torque", "torque_deviation_percent",
    "positive_work", "percent_positive_work", "paper_percent_positive_work", "percent_work_deviation",
    "experimental_metabolic_mean", "experimental_metabolic_sem",
    "touchdown_vx", "touchdown_vy", "touchdown_speed", "touchdown_angle_deg",
    "stance_time", "flight_time", "stride_time", "step_length", "peak_vertical_force",
    "positive_work_per_second", "positive_work_per_metre", "damper_dissipation", "spring_energy_at_liftoff",
    "max_multiplier", "stable", "regulated_max_multiplier", "regulated_multiplier_1_re", "regulated_multiplier_1_im",
    "regulated_stable", "residual",
]
# the keys of the study's tables that the package does not write (the Teunissen studies build on them)
define(
    Field("setting", "", "str", "Stiffness setting: k=10kN/m, k=15kN/m, Krel=20 or Krel=25."),
    Field("paper_torque", "N m", "float", "The paper's Table 2 torque."),
    Field("torque_deviation_percent", "%", "float", "100 (torque - paper_torque) / paper_torque."),
    Field("paper_percent_positive_work", "%", "float", "The paper's % positive mechanical work (Table 2)."),
    Field("percent_work_deviation", "%", "float", "percent_positive_work - paper_percent_positive_work (points)."),
    Field("experimental_metabolic_mean", "%", "float", "Teunissen et al.'s metabolic cost, % of 100/100, mean."),
    Field("experimental_metabolic_sem", "%", "float", "Its standard error of the mean (s.e.m., n = 10 runners)."),
)
study_table("teunissen2007", "table2.csv", "Table 2: the 40 gaits beside the paper's torques and % work.", *COLUMNS)


def parameters(condition, setting, *, damping=DAMPING):
    """Model parameters of one condition (a row of :func:`paper_table`) and setting."""
    kind, value, _ = SETTINGS[setting]
    mass = NOMINAL_MASS * condition["mass_factor"]
    gravity = NOMINAL_GRAVITY * condition["gravity_factor"]
    common = dict(mass=mass, gravity=gravity, damping=damping)
    if kind == "stiffness":
        return Parameters(stiffness=value, **common)
    return Parameters.from_relative_stiffness(value, **common)


def cases(*, damping=DAMPING):
    """The 40 gaits, ordered so each is continued from its neighbour (the damping law is the model's, given
    to :func:`hipslip_casadi.study.solve_cases`)."""
    table = paper_table()
    out = []
    for setting in SETTINGS:
        for cond in table:
            name = cond["condition"]
            warm = WARM_FROM[name]
            params = parameters(cond, setting, damping=damping)
            out.append(Case((name, setting), params, SPEED, None if warm is None else (warm, setting)))
    return out


def table_rows(gaits):
    """One row per condition and setting of ``gaits`` (each setting's 100/100 among them), ours beside the
    paper's."""
    rows = []
    for cond in paper_table():
        name = cond["condition"]
        for setting, (_, _, col) in SETTINGS.items():
            if (name, setting) not in gaits:
                continue
            g = gaits[(name, setting)]
            ref = gaits[("100/100", setting)]
            pct = 100.0 * g.positive_work / ref.positive_work
            p = g.parameters
            paper_tau, paper_pct = cond[f"paper_torque_{col}"], cond[f"paper_work_{col}"]
            rows.append({
                "condition": name, "setting": setting,
                "mass_factor": cond["mass_factor"], "gravity_factor": cond["gravity_factor"],
                "mass": p.mass, "gravity": p.gravity, "stiffness": p.stiffness,
                "relative_stiffness": p.relative_stiffness,
                "torque": g.torque, "paper_torque": paper_tau,
                "torque_deviation_percent": 100.0 * (g.torque - paper_tau) / paper_tau,
                "positive_work": g.positive_work, "percent_positive_work": pct,
                "paper_percent_positive_work": paper_pct, "percent_work_deviation": pct - paper_pct,
                "experimental_metabolic_mean": cond["experimental_mean"],
                "experimental_metabolic_sem": cond["experimental_sem"],
                "touchdown_vx": g.touchdown_velocity[0], "touchdown_vy": g.touchdown_velocity[1],
                "touchdown_speed": g.touchdown_speed, "touchdown_angle_deg": math.degrees(g.touchdown_angle),
                "stance_time": g.stance_time, "flight_time": g.flight_time, "stride_time": g.stride_time,
                "step_length": g.step_length, "peak_vertical_force": g.peak_vertical_force,
                "positive_work_per_second": g.positive_work_per_second,
                "positive_work_per_metre": g.positive_work_per_metre,
                "damper_dissipation": g.damper_dissipation, "spring_energy_at_liftoff": g.spring_energy_at_liftoff,
                "max_multiplier": g.max_multiplier, "stable": g.stable,
                "regulated_max_multiplier": g.regulated_max_multiplier,
                # the dominant regulated multiplier (largest modulus; its conjugate is the other if complex)
                "regulated_multiplier_1_re": g.regulated_multipliers[0][0],
                "regulated_multiplier_1_im": g.regulated_multipliers[0][1],
                "regulated_stable": g.regulated_stable,
                "residual": g.residual,
            })
    return rows
