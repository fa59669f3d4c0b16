"""hipslip-casadi: periodic gaits and energetics of the Hip-Actuated SLIP running model.

Reproduces Ackerman & Seipel (2016), J. Biomech., with CasADi and CVODES.

>>> from hipslip_casadi import Parameters, solve_gait
>>> gait = solve_gait(Parameters(), speed=3.0)
"""

__version__ = "0.1.0"

from .exceptions import (  # noqa: E402
    GaitNotFoundError,
    HipSlipError,
    InvalidGaitError,
    NonConvergenceError,
    ParameterError,
    ResidualNaNError,
    ResidualToleranceError,
)
from .fast_path import CompilationError, FastOptions, solve_gait_fast  # noqa: E402
from .gait_solver import GaitGuess, GaitResult, SolverOptions, solve_gait, verify_gait  # noqa: E402
from .parameters import NOMINAL_GRAVITY, NOMINAL_MASS, Parameters  # noqa: E402
from .stride_map import IntegratorSettings, get_stride_map  # noqa: E402

__all__ = [
    "Parameters",
    "NOMINAL_MASS",
    "NOMINAL_GRAVITY",
    "solve_gait",
    "solve_gait_fast",
    "FastOptions",
    "CompilationError",
    "verify_gait",
    "GaitResult",
    "GaitGuess",
    "SolverOptions",
    "IntegratorSettings",
    "get_stride_map",
    "HipSlipError",
    "ParameterError",
    "GaitNotFoundError",
    "NonConvergenceError",
    "ResidualNaNError",
    "ResidualToleranceError",
    "InvalidGaitError",
    "__version__",
]
