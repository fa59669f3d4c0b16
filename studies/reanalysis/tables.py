"""The keys of the re-analysis's tables that the package does not write ("%" of a percentage is % of the 100/100
condition; a difference of two such percentages is in percentage points, also "%"), and :func:`table`: each
section module registers its own tables with it, beside their columns.
"""

from __future__ import annotations

from hipslip_casadi.schema import Field, Schema, define, study_table

__all__ = ["table"]

define(
    Field("torque_model", "", "str", "constant (one hip torque through stance, the paper's) or optimal (the optimal "
                                     "hip-torque profile, re-simulated)."),
    Field("body_weight_percent", "%", "float", "Body weight m g, % of normal (the second number of a condition)."),
    Field("body_mass_percent", "%", "float", "Body mass m, % of normal (the first number of a condition)."),
    Field("per_stride_percent", "%", "float", "Positive work per stride, % of 100/100."),
    Field("per_second_percent", "%", "float", "Positive work per second, % of 100/100."),
    Field("per_metre_percent", "%", "float", "Positive work per metre, % of 100/100."),
    Field("metabolic_mean_percent", "%", "float?", "Teunissen et al. (2007)'s net metabolic rate, % of 100/100, mean "
                                                  "(empty where they have no measurement)."),
    Field("metabolic_sem_percent", "%", "float?", "Its standard error of the mean (s.e.m., n = 10 runners)."),
    Field("figure", "", "str", "The paper's figure the row re-examines (fig3, fig4, fig5)."),
    Field("rms_difference_percent", "%", "float", "RMS of model minus data over the compared conditions "
                                                  "(percentage points)."),
    Field("largest_difference_percent", "%", "float", "The largest model minus data (percentage points, signed)."),
    Field("largest_difference_condition", "", "str", "The condition of the largest difference."),
    Field("within_1_sem_count", "", "int", "Conditions where the model is within 1 s.e.m. of the data."),
    Field("within_2_sem_count", "", "int", "Conditions where the model is within 2 s.e.m. of the data."),
    Field("compared_count", "", "int", "Conditions compared (those with a measurement)."),
    Field("rms_normalised_difference", "1", "float", "RMS of (model - data) / s.e.m. over the compared conditions."),
    Field("slope", "1", "float", "Least-squares slope of the model's % against % body weight (or % body mass)."),
    Field("metabolic_slope", "1", "float", "The same slope of the metabolic data."),
    Field("body_weight_share_linear_percent", "%", "float?", "Share of the cost for supporting body weight: 100 minus "
                                                             "the least-squares line's value at 0 % body weight "
                                                             "(Teunissen et al.'s reading)."),
    Field("body_weight_share_quadratic_percent", "%", "float?", "The same from a least-squares quadratic."),
    Field("rms_normalised_low", "1", "float", "Lower end of its 95% interval (propagated from the s.e.m.: "
                                              "RMS - 1.96 / sqrt(n), at least 0; hipslip_casadi.verdicts)."),
    Field("rms_normalised_high", "1", "float", "Upper end of its 95% interval (RMS + 1.96 / sqrt(n))."),
    Field("follows", "", "str", "The verdict of hipslip_casadi.verdicts.follow_verdict: holds (the interval at or "
                                "below 2), fails (above 2) or borderline (2 inside it)."),
    Field("conclusion", "", "str", "Short name of one of the paper's conclusions."),
    Field("statement", "", "str", "The conclusion as the paper states it."),
    Field("true_for", "", "str", "The settings for which it holds under this normalisation and torque model."),
    Field("evidence", "", "str", "The measured numbers the verdict rests on."),
    Field("lowest_body_weight_percent", "%", "float", "The lowest body weight at which a running gait was solved."),
    Field("at_lowest_percent", "%", "float", "The cost there, % of 100/100."),
    Field("body_weight_share_solved_percent", "%", "float", "Share for supporting body weight read off the solved "
                                                            "curve: 100 minus the cost at its lowest body weight."),
    Field("body_weight_share_solved_extended_percent", "%", "float", "The same, the solved curve extended linearly "
                                                                     "from its lowest point to 0 % body weight."),
    Field("contact_time", "s", "float", "Ground contact (stance) time of one step."),
    Field("aerial_time", "s", "float", "Aerial (flight) time of one step."),
    Field("duty_factor", "1", "float", "One leg's contact share of its stride of two steps: stance_time / "
                                       "(2 stride_time)."),
    Field("step_frequency", "1/s", "float", "Steps per second: 1 / stride_time (a stride of the model is one step)."),
    Field("braking_impulse", "N s", "float", "Impulse of the horizontal ground force where it brakes (F_x < 0), "
                                             "positive."),
    Field("propulsive_impulse", "N s", "float", "Impulse of the horizontal ground force where it propels (F_x > 0)."),
    Field("braking_force_angle_deg", "deg", "float", "Angle from vertical of the mean ground force over braking."),
    Field("propulsive_force_angle_deg", "deg", "float", "Angle from vertical of the mean ground force over "
                                                        "propulsion."),
    Field("peak_vertical_force_bw", "BW", "float", "Peak vertical ground force in body weights (m g)."),
    Field("vertical_impulse", "N s", "float", "Impulse of the vertical ground force over stance (m g T on a "
                                              "periodic gait)."),
    *(Field(f"{k}_percent", "%", "float", f"{k.replace('_', ' ')}, % of 100/100 (same setting).")
      for k in ("contact_time", "aerial_time", "duty_factor", "step_frequency", "peak_vertical_force",
                "braking_impulse", "propulsive_impulse", "braking_force_angle", "propulsive_force_angle")),
    Field("finding", "", "str", "An experimental finding on running with reduced weight or added mass."),
    Field("source", "", "str", "Where it (or the row's uncertainty) comes from."),
    Field("reproduced", "", "bool", "The model reproduces the finding."),
    Field("fit", "", "str", "The free parameters of the fit, in short (Krel, c, beta)."),
    Field("relative_stiffness_se", "1", "float?", "Standard error of the fitted Krel (empty when not fitted)."),
    Field("stiffness_se", "N/m", "float?", "Standard error of the fitted k (empty when not fitted)."),
    Field("damping_se", "Ns/m^2", "float?", "Standard error of the fitted c (empty when not fitted)."),
    Field("landing_angle_se_deg", "deg", "float?", "Standard error of the fitted landing angle (empty when not "
                                                   "fitted)."),
    Field("message", "", "str", "Why the row has no result (empty when it has one)."),
    Field("value", "", "float", "The profiled parameter's value, in its unit (SI; Krel dimensionless)."),
    Field("delta_chi_square", "1", "float", "chi_square minus its minimum (1 at the 68 % and 3.84 at the 95 % "
                                            "profile-likelihood bounds of one parameter)."),
    Field("gauss_newton_delta_chi_square", "1", "float", "The same from the covariance (a parabola): what the "
                                                         "linearised standard error assumes."),
    Field("calibration_se_percent", "%", "float", "Its standard error from the fit's covariance (percentage "
                                                  "points)."),
    Field("spread_sd_percent", "%", "float", "Its standard deviation over the spread of parameters (percentage "
                                             "points)."),
    Field("linearised_sd_percent", "%", "float", "The band's standard deviation by linearisation (percentage "
                                                 "points)."),
    Field("sampled_half_width_percent", "%", "float", "Half the central 68 % range of the sampled predictions "
                                                      "(percentage points)."),
    Field("sampled_sd_percent", "%", "float", "Standard deviation of the sampled predictions (percentage points)."),
    Field("ratio", "1", "float", "sampled_half_width_percent / linearised_sd_percent."),
    Field("ratio_low", "1", "float", "Lower end of the ratio's bootstrap 95% interval over the draws."),
    Field("ratio_high", "1", "float", "Upper end of the ratio's bootstrap 95% interval over the draws."),
    Field("linear_draws_ratio", "1", "float", "The same ratio of the same draws pushed through the linear model "
                                              "(its departure from 1 is sampling noise alone)."),
    Field("linear_draws_ratio_low", "1", "float", "Lower end of its bootstrap 95% interval."),
    Field("linear_draws_ratio_high", "1", "float", "Upper end of its bootstrap 95% interval."),
    Field("paired_ratio", "1", "float", "Solved over linear-model half-width of the same draws (1: no curvature)."),
    Field("paired_ratio_low", "1", "float", "Lower end of its bootstrap 95% interval."),
    Field("paired_ratio_high", "1", "float", "Upper end of its bootstrap 95% interval."),
    Field("linear_step_percent", "%", "float", "The linearised change of the prediction one standard deviation along "
                                               "the dominant direction (percentage points)."),
    Field("minus_one_sd_percent", "%", "float", "The re-solved change one standard deviation down that direction."),
    Field("plus_one_sd_percent", "%", "float", "The re-solved change one standard deviation up that direction."),
    Field("samples", "", "int", "Parameter samples re-solved."),
)


def table(file: str, description: str, *columns: "str | Field", fields=()) -> Schema:
    """Register the study's table ``file`` (:func:`hipslip_casadi.schema.study_table` of study ``reanalysis``)."""
    return study_table("reanalysis", file, description, *columns, fields=fields)
