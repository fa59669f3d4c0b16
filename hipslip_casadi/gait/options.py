"""What every backend's options share: acceptance thresholds and the continuation's step control."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Optional

from ..exceptions import ParameterError
from ..validation import check_int, check_positive, check_real
from .homotopy import check_continuation_limit
from .verification import LIFTOFF_TOLERANCE, MODEL_TOLERANCE

__all__ = ["GaitOptions"]


@dataclass(frozen=True)
class GaitOptions:
    """Options every backend has (a base of :class:`~hipslip_casadi.SolverOptions` and :class:`~hipslip_casadi.FastOptions`).

    Parameters
    ----------
    residual_tolerance : float
        Acceptance threshold on the max-norm of the gait equations re-evaluated by
        the backend that solved them (m/s and body weights), > 0. Default 1e-9.
    model_tolerance : float
        Bound on the periodicity and speed residuals of the stride re-simulated under
        the model's own rules (m/s), in (0, 1); default
        :data:`~hipslip_casadi.gait.verification.MODEL_TOLERANCE` (1e-7, see that module).
    liftoff_tolerance : float
        Bound on |first zero of the liftoff force - stance time| (s), in (0, 1); default
        :data:`~hipslip_casadi.gait.verification.LIFTOFF_TOLERANCE` (1e-6).
    verify_points : int
        Stance intervals of the event-located re-simulation, in [10, 100000]; default 400.
    continuation_step : float
        Largest step of the continuation to a target, in path coordinates (log units
        for positive parameters: 0.1 is about 10% per step; damping per 20,000 Ns/m^2
        and angles in rad linearly), > 0; default 0.1.
    min_continuation_step : float
        The continuation gives up when its step (fraction of the way) falls below this, > 0;
        default 1e-4.
    max_continuation_steps : int
        The continuation gives up after this many solves, in [1, 1e6]; default 2000
        (a solve across the whole documented range takes < 100; progress is logged
        every few seconds on the ``hipslip_casadi`` logger).

    Notes
    -----
    A subclass names the backend it configures in the class attribute ``backend_name`` (None here: these
    options alone select no backend); :func:`hipslip_casadi.backend_for` reads it.
    """

    backend_name: ClassVar[Optional[str]] = None
    residual_tolerance: float = 1e-9
    model_tolerance: float = MODEL_TOLERANCE
    liftoff_tolerance: float = LIFTOFF_TOLERANCE
    verify_points: int = 400
    continuation_step: float = 0.1
    min_continuation_step: float = 1e-4
    max_continuation_steps: int = 2000

    def __post_init__(self) -> None:
        for name in ("residual_tolerance", "continuation_step", "min_continuation_step"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("model_tolerance", "liftoff_tolerance"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), low=0.0, high=1.0))
        check_int("verify_points", self.verify_points, 10, 100000)
        check_continuation_limit(self.max_continuation_steps)

    def check_below_residual_tolerance(self, name: str) -> None:
        """A solver's own convergence threshold must not exceed residual_tolerance.

        Parameters
        ----------
        name : str
            The field holding the threshold (e.g. ``"rootfinder_tolerance"``); it must be positive and at
            most :attr:`residual_tolerance` (ParameterError otherwise).
        """
        v = check_positive(name, getattr(self, name))
        if v > self.residual_tolerance:
            raise ParameterError(
                f"{name} ({v:g}) must not exceed residual_tolerance ({self.residual_tolerance:g}): "
                "the solver must converge below the acceptance threshold"
            )
