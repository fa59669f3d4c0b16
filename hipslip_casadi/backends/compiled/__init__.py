"""The compiled backend, in the parts acados keeps apart.

* :mod:`.options` -- :class:`FastOptions`;
* :mod:`.statement` -- the stride by fixed-step Runge-Kutta as CasADi functions;
* :mod:`.dense`, :mod:`.check` -- the verification's dense force check and step doubling, stated for the
  generated code;
* :mod:`.codegen` -- their C source;
* :mod:`.build` -- compiling it, the disk cache with its manifest checks, loading it;
* :mod:`.newton` -- Newton's method on the loaded functions;
* :mod:`.backend` -- the backend (:class:`CompiledBackend`), :func:`solve_gait_fast`, :func:`verify_gait_fast`.
"""

from ...exceptions import CompilationError
from .backend import (
    CompiledBackend,
    compiled_backend,
    solve_gait_fast,
    verify_gait_fast,
)
from .build import CompiledGaitFunctions, cache_dir, compiled_gait_functions
from .check import STEP_DOUBLING_SAFETY
from .codegen import generate_source
from .options import CACHE_ENV, FastOptions
from .statement import DETAIL_OUTPUTS

__all__ = [
    "FastOptions", "CompilationError", "CompiledBackend", "compiled_backend", "solve_gait_fast", "verify_gait_fast",
    "CompiledGaitFunctions", "compiled_gait_functions", "cache_dir", "generate_source", "DETAIL_OUTPUTS", "CACHE_ENV",
    "STEP_DOUBLING_SAFETY",
]
