"""Optimal hip-torque profiles: periodic-gait optimal control by direct multiple shooting and IPOPT.

The problem statement is kept apart from how it is transcribed and solved, in
the style of rockit:

* :mod:`.problem`: the statement (:class:`OptimalGaitProblem`: constraints and
  objectives), :class:`OptimizerOptions`, the result types
  (:class:`TorqueProfile`, :class:`OptimalGait`) and the exceptions;
* :mod:`.multiple_shooting`: the direct multiple-shooting NLP (exact slack
  formulation of the work objectives), its cache, the warm start from the
  constant-torque gait and the IPOPT solve;
* :mod:`.verification`: the independent re-simulation (:func:`simulate_stride`,
  liftoff located at the first zero of eq 11) every optimum must pass;
* :func:`solve_optimal_gait` (here) ties them together.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Optional, Union

import numpy as np

from ..exceptions import (
    OptimizationError,
    OptimizationInfeasibleError,
    OptimizationNotConvergedError,
    OptimumLiftoffError,
    OptimumVerificationError,
    ParameterError,
)
from ..validation import check_choice
from .multiple_shooting import (
    constant_torque_start,
    get_transcription,
    nlp_parameters,
    solve_multiple_shooting,
    warm_start_point,
)
from .problem import (
    NO_FLIGHT_TIME,
    OBJECTIVES,
    PROFILES,
    TRANSCRIPTIONS,
    VERTICAL_FORCE_MARGIN_RANGE,
    OptimalGait,
    OptimalGaitProblem,
    OptimizerOptions,
    TorqueProfile,
)
from .verification import simulate_stride, verify_optimum

if TYPE_CHECKING:
    from ..gait import GaitResult

__all__ = [
    "PROFILES",
    "OBJECTIVES",
    "TRANSCRIPTIONS",
    "OptimalGaitProblem",
    "OptimizerOptions",
    "TorqueProfile",
    "OptimalGait",
    "OptimizationError",
    "OptimizationInfeasibleError",
    "OptimizationNotConvergedError",
    "OptimumVerificationError",
    "OptimumLiftoffError",
    "VERTICAL_FORCE_MARGIN_RANGE",
    "NO_FLIGHT_TIME",
    "solve_optimal_gait",
    "simulate_stride",
    "constant_torque_start",
    "get_transcription",
    "nlp_parameters",
]


#: The fields of an OptimalGait that are its event-located re-simulation's (:func:`verify_optimum`).
_RESIMULATED = ("flight_time", "stride_time", "step_length", "positive_work", "negative_work", "net_work",
                "absolute_work", "torque_squared", "damper_dissipation", "spring_energy_at_liftoff",
                "peak_vertical_force", "min_vertical_force", "min_leg_angular_velocity", "periodicity_error",
                "speed_error", "liftoff_force_error", "liftoff_time_error")


def solve_optimal_gait(problem: OptimalGaitProblem, *, warm_start: Union[None, GaitResult, OptimalGait] = None,
                       transcription: str = "multiple-shooting",
                       options: Optional[OptimizerOptions] = None) -> OptimalGait:
    """Solve and verify the optimal periodic gait of an :class:`OptimalGaitProblem`.

    Parameters
    ----------
    problem : OptimalGaitProblem
    warm_start : None, GaitResult or OptimalGait
        None: start from the constant-torque gait of the problem's parameters
        (:func:`solve_gait`, continued from the reference gait); a
        :class:`GaitResult`: that constant-torque gait (it must have the
        problem's parameters and speed); an :class:`OptimalGait` with the same
        intervals and profile: its optimum (e.g. a neighbouring case).
    transcription : {"multiple-shooting"}
    options : OptimizerOptions, optional

    Returns
    -------
    OptimalGait
        Verified by an independent re-simulation.

    Raises
    ------
    ParameterError
        Invalid input.
    OptimizationInfeasibleError
        IPOPT found the constraints infeasible (for example a torque bound too
        small to reach the speed); the message has IPOPT's status.
    OptimizationNotConvergedError
        IPOPT stopped without converging.
    OptimumLiftoffError
        Under eq (11) the re-simulated stance ends before the optimum's liftoff (the vertical force
        reaches zero inside stance).
    OptimumVerificationError
        The re-simulated optimum is not a valid periodic gait at the tolerance.
    GaitNotFoundError
        The constant-torque start gait was not found.
    """
    t_start = time.perf_counter()
    if not isinstance(problem, OptimalGaitProblem):
        raise ParameterError(f"problem must be an OptimalGaitProblem, got {type(problem).__name__}")
    check_choice("transcription", transcription, TRANSCRIPTIONS)
    options = OptimizerOptions() if options is None else options
    if not isinstance(options, OptimizerOptions):
        raise ParameterError(f"options must be an OptimizerOptions, got {type(options).__name__}")
    const_gait, start = warm_start_point(problem, warm_start, options)
    sol = solve_multiple_shooting(problem, start, options)
    x, status, iters = sol["x"], sol["status"], sol["iterations"]
    profile = TorqueProfile(
        time=tuple(float(v) for v in np.linspace(0.0, x["Ts"], problem.intervals + 1)),
        torque=tuple(float(v) for v in x["torque"]),
        interpolation=problem.profile,
    )
    nlp_pos = sol["nlp_positive_work"]
    sim = verify_optimum(problem, profile, (x["vx"], x["vy"]), nlp_pos, options, status, iters)
    return OptimalGait(
        problem=problem,
        transcription=transcription,
        torque_profile=profile,
        touchdown_velocity=(float(x["vx"]), float(x["vy"])),
        stance_time=float(x["Ts"]),
        liftoff_state=tuple(float(v) for v in sim["liftoff_state"]),
        nlp_positive_work=nlp_pos,
        objective_value=sol["objective_value"],
        constant_torque_positive_work=None if const_gait is None else const_gait.positive_work,
        constant_torque=None if const_gait is None else const_gait.torque,
        **{name: sim[name] for name in _RESIMULATED},
        status=status,
        iterations=iters,
        ipopt_time=sol["ipopt_time"],
        solve_time=time.perf_counter() - t_start,
        nlp_start=tuple(x.items()),
    )
