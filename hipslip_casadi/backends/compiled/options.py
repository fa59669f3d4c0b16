"""Options of the compiled backend: how its code is built and how it solves gaits."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, ClassVar, Optional

from ...exceptions import ParameterError
from ...gait import GaitOptions
from ...validation import check_choice, check_int

__all__ = ["FastOptions", "CACHE_ENV", "OPTIMIZATIONS"]

#: Environment variable naming the folder of compiled libraries.
CACHE_ENV = "HIPSLIP_CACHE_DIR"
#: Accepted optimisation flags of the C compiler.
OPTIMIZATIONS = ("-O1", "-O2", "-O3")


@dataclass(frozen=True)
class FastOptions(GaitOptions):
    """How the compiled backend builds its code and solves gaits (and the options of :class:`GaitOptions`).

    Parameters
    ----------
    steps : int
        Fixed 6th-order Runge-Kutta steps over the stance, in [4, 1000] (the
        verification re-evaluates with twice as many). Default 40 (torque within
        1e-7 relative of the CVODES backend on the Table 2 gaits; the integration
        error falls as steps^-6).
    newton_tolerance : float
        Newton stops when the max-norm residual (m/s and body weights) is at most
        this; > 0 and at most ``residual_tolerance``. Default 1e-11 (as the
        rootfinder_tolerance of SolverOptions).
    max_iter : int
        Newton iterations per solve, in [1, 1000]; default 50.
    cache_dir : str, os.PathLike or None
        Folder of the compiled libraries; None (default): ``$HIPSLIP_CACHE_DIR``, else
        ``$XDG_CACHE_HOME/hipslip-casadi``, else ``~/.cache/hipslip-casadi``.
    compiler : str
        C compiler command (gcc-compatible flags), a non-empty name; default ``"gcc"``.
    optimization : {"-O1", "-O2", "-O3"}
        Optimisation flag, default ``"-O2"``.
    residual_tolerance, model_tolerance, liftoff_tolerance, verify_points, continuation_step, min_continuation_step, max_continuation_steps
        The acceptance thresholds and continuation steps of :class:`~hipslip_casadi.gait.GaitOptions` (meaning,
        ranges and defaults there).

    Raises
    ------
    ParameterError
        A value outside its range (the message names it).
    """

    backend_name: ClassVar[Optional[str]] = "compiled"

    steps: int = 40
    newton_tolerance: float = 1e-11
    max_iter: int = 50
    cache_dir: Any = None
    compiler: str = "gcc"
    optimization: str = "-O2"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("steps", self.steps, 4, 1000)  # the check doubles it
        check_int("max_iter", self.max_iter, 1, 1000)
        self.check_below_residual_tolerance("newton_tolerance")
        if self.cache_dir is not None and not isinstance(self.cache_dir, (str, os.PathLike)):
            raise ParameterError(f"cache_dir must be a path or None, got {self.cache_dir!r}")
        if not isinstance(self.compiler, str) or not self.compiler.strip():
            raise ParameterError(f"compiler must be a non-empty command name, got {self.compiler!r}")
        check_choice("optimization", self.optimization, OPTIMIZATIONS)
