"""The gait layer: the gait equations of a model, their results and their verification, shared by every backend.

* :mod:`.equations` -- :class:`GaitEquations` (the four equations of a stride,
  with the hooks studies vary: :class:`SpeedMeasure`, :class:`LiftoffRule`);
* :mod:`.integration` -- :class:`IntegratorSettings` and the one builder of CVODES stance integrators;
* :mod:`.result` -- :class:`GaitResult`, :class:`GaitGuess`, :class:`ModelCheck`;
* :mod:`.verification` -- the check under the model's own rules and :func:`verify`;
* :mod:`.return_map` -- the Floquet multipliers from the Jacobian of the gait equations;
* :mod:`.homotopy` -- the continuation from a known gait to a target;
* :mod:`.options` -- :class:`GaitOptions`, what every backend's options share;
* :mod:`.liftoff` -- :func:`first_liftoff`, the first-zero liftoff of a free stance (every backend's);
* :mod:`.walking` -- :class:`WalkingEquations`, the equations of a model with its own phases (spring-mass
  walking), their check :func:`check_walking_rules` and their result :class:`WalkingGait`;
* :mod:`.backend` -- :class:`GaitBackend`, the protocol a backend implements, and the shared solve.
"""

from .equations import (
    GIVEN,
    QUADRATURES,
    Given,
    STRIDE_AVERAGE,
    STRIDE_OUTPUTS,
    UNKNOWNS,
    VERTICAL_FORCE,
    GaitEquations,
    LiftoffRule,
    SpeedMeasure,
)
from .homotopy import find_unknowns
from .integration import BufferedFunction, IntegratorSettings, stance_integrator
from .options import GaitOptions
from .result import GaitGuess, GaitResult, ModelCheck, gaits_to_pandas
from .return_map import (
    max_modulus,
    multipliers_of,
    multipliers_of_maps,
    reduced_stride_jacobian,
    return_map_jacobians,
    return_map_multipliers,
    return_map_multipliers_lanes,
    return_map_jacobians_lanes,
)
from .liftoff import LiftoffSearch, first_liftoff
from .verification import (
    LIFTOFF_TOLERANCE,
    MODEL_TOLERANCE,
    WORK_TOLERANCE,
    check_model_rules,
    check_running,
    clear_of_ground,
    rises_from_zero,
    dense_force_check,
    hermite_extrema,
    own_residual_check,
    verify,
    verify_lanes,
    LaneBackend,
    works_agree,
)
from .walking import (
    WALKING_OUTPUTS,
    WALKING_UNKNOWNS,
    WalkingCheck,
    WalkingEquations,
    WalkingGait,
    check_walking_rules,
    walking_map_eigenvalues,
    walking_step,
)
from .backend import GaitBackend  # noqa: E402 - after the modules it builds on

__all__ = [
    "GaitEquations", "SpeedMeasure", "LiftoffRule", "STRIDE_AVERAGE", "VERTICAL_FORCE", "STRIDE_OUTPUTS",
    "QUADRATURES", "UNKNOWNS", "IntegratorSettings", "stance_integrator", "BufferedFunction", "GaitOptions", "GaitGuess", "GaitResult", "gaits_to_pandas",
    "ModelCheck", "return_map_jacobians", "return_map_multipliers", "return_map_multipliers_lanes", "return_map_jacobians_lanes", "reduced_stride_jacobian", "multipliers_of", "multipliers_of_maps", "max_modulus", "find_unknowns", "MODEL_TOLERANCE",
    "LIFTOFF_TOLERANCE", "check_model_rules", "check_running", "dense_force_check", "hermite_extrema",
    "own_residual_check", "verify", "verify_lanes", "WORK_TOLERANCE", "works_agree", "clear_of_ground", "rises_from_zero", "GIVEN", "Given", "LiftoffSearch", "first_liftoff", "GaitBackend", "LaneBackend",
    "WalkingEquations", "WalkingGait", "WalkingCheck", "WALKING_UNKNOWNS", "WALKING_OUTPUTS", "check_walking_rules",
    "walking_map_eigenvalues", "walking_step",
]
