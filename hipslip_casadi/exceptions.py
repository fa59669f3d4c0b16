"""Exceptions raised by hipslip-casadi.

Every class subclasses a built-in exception as well as :class:`HipSlipError`,
so callers can catch either the package's own error or the built-in one
(``except ValueError`` catches a :class:`ParameterError`).
"""

import math
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Literal, Mapping, Optional

__all__ = [
    "describe_values",
    "Remedy",
    "RemedyKind",
    "PYTHON_REMEDIES",
    "HipSlipError",
    "ParameterError",
    "GaitNotFoundError",
    "NonConvergenceError",
    "ResidualNaNError",
    "ResidualToleranceError",
    "InvalidGaitError",
    "CompilationError",
    "IncompleteResultError",
    "SimulationError",
    "BodyFellError",
    "RegulatorError",
    "ContinuationError",
    "SensitivityError",
    "SingularGaitJacobianError",
    "OptimizationError",
    "OptimizationInfeasibleError",
    "OptimizationNotConvergedError",
    "OptimumVerificationError",
    "OptimumLiftoffError",
    "SweepError",
    "ReferenceMismatchError",
    "ReferenceFileError",
    "CalibrationError",
    "TargetOutOfReachError",
]


class HipSlipError(Exception):
    """Base class of every error raised by hipslip-casadi."""


class ParameterError(HipSlipError, ValueError):
    """An input is outside its valid range; the message names it and the range."""


#: What to try after a failed solve, by kind:
#:
#: - ``"closer_start"``: start closer to the target (a neighbouring gait, one parameter changed at a time);
#: - ``"raise_max_iter"``: allow the solver more iterations (:attr:`Remedy.option`, which was
#:   :attr:`Remedy.value`), or start closer;
#: - ``"other_method"``: start closer, or solve with another method;
#: - ``"finer_steps"``: the compiled backend's fixed-step stance is too coarse: use the CVODES backend or
#:   more steps (:attr:`Remedy.option`, which was :attr:`Remedy.value`).
RemedyKind = Literal["closer_start", "raise_max_iter", "other_method", "finer_steps"]


@dataclass(frozen=True)
class Remedy:
    """What to try after a failed solve, as data: each reader words it for its user.

    ``str(error)`` words it for a Python caller (naming ``initial_guess`` and the options' fields,
    see :data:`PYTHON_REMEDIES`); the command line words it for a command-line user.

    Parameters
    ----------
    kind : RemedyKind
        What to try (see :data:`RemedyKind`).
    option : str
        The options field to change, in Python words (``"SolverOptions.max_iter"``); default ``""`` (none).
    value : int or None
        That option's value in the failed solve; default None (not given).
    """

    kind: RemedyKind
    option: str = ""
    value: Optional[int] = None


#: The Python caller's words for each :data:`RemedyKind` (``{option}`` is :attr:`Remedy.option`).
PYTHON_REMEDIES: Dict[RemedyKind, str] = {
    "closer_start": "start closer to the target with initial_guess",
    "raise_max_iter": "raise {option} or give a closer initial_guess",
    "other_method": "give a closer initial_guess or another method",
    "finer_steps": "use the CVODES backend (solve_gait) or more {option}",
}


class GaitNotFoundError(HipSlipError, RuntimeError):
    """No verified periodic gait was found.

    ``str(error)`` is :attr:`summary`, then ``last error:`` and the :attr:`last_error`, the
    :attr:`remedy` in Python words, ``tried:`` and :attr:`tried`, and the best residual, each when given
    (separated by ``"; "``). A reader that words the message for another user (the command line)
    composes it from these fields, never from the message's text.

    Attributes
    ----------
    summary : str
        What failed: the message as given, without the details below.
    tried : str
        What was attempted (method, start point, continuation steps).
    best_residual : float
        The smallest max-norm residual seen (``nan`` if none was finite).
    remedy : Remedy or None
        What to try next (None: nothing to suggest).
    last_error : GaitNotFoundError or None
        The last failure of the steps this failure gave up after (a continuation's last step); None if none.
    condition : str or None
        The condition of a multi-condition problem (a calibration target's) it failed at; ``None`` otherwise.

    Parameters
    ----------
    message : str
        What failed; stored as :attr:`summary`.
    tried : str
        Stored as :attr:`tried`; default ``""`` (not reported).
    best_residual : float
        Stored as :attr:`best_residual`; default NaN (not reported).
    remedy : Remedy, optional
        Stored as :attr:`remedy`; default None.
    last_error : GaitNotFoundError, optional
        Stored as :attr:`last_error`; default None.
    """

    condition: Optional[str] = None
    remedy: Optional[Remedy] = None
    last_error: Optional["GaitNotFoundError"] = None

    def __init__(self, message: str, *, tried: str = "", best_residual: float = float("nan"),
                 remedy: Optional[Remedy] = None, last_error: Optional["GaitNotFoundError"] = None) -> None:
        self.summary = message
        self.tried = tried
        self.best_residual = best_residual
        self.remedy = remedy
        self.last_error = last_error
        super().__init__(self._python_message())

    def _python_message(self) -> str:
        detail = self.summary
        if self.last_error is not None:
            detail += f"; last error: {self.last_error}"
        if self.remedy is not None:
            detail += "; " + PYTHON_REMEDIES[self.remedy.kind].format(option=self.remedy.option)
        if self.tried:
            detail += f"; tried: {self.tried}"
        if self.best_residual == self.best_residual:  # not NaN
            detail += f"; best residual {self.best_residual:.3g}"
        return detail

    def in_context(self, prefix: str = "", suffix: str = "", *,
                   remedy: Optional[Remedy] = None) -> "GaitNotFoundError":
        """This failure, of the same type and fields, with its summary put in context.

        For a caller that says where a failure happened (a study's case, a coarse compiled stance)
        without folding the whole message into new text, so that a reader can still word it from its fields.

        Parameters
        ----------
        prefix, suffix : str
            Put before and after the summary (``prefix="case 'a': "``); default ``""``.
        remedy : Remedy, optional
            A remedy replacing this error's; default None (keep it).
        """
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.summary = prefix + self.summary + suffix
        if remedy is not None:
            new.remedy = remedy
        new.args = (new._python_message(),)
        return new


class NonConvergenceError(GaitNotFoundError):
    """The root finder stopped without converging (or CasADi raised)."""


class ResidualNaNError(GaitNotFoundError):
    """The root finder returned a point whose residual is NaN or infinite."""


class ResidualToleranceError(GaitNotFoundError):
    """The root finder reported success but the re-evaluated residual is too large."""


class InvalidGaitError(GaitNotFoundError):
    """The periodic orbit solves the equations but is not a physical gait.

    For example the vertical ground force crosses zero before the imposed
    liftoff, or the swing foot would be below ground during flight.
    """


class CompilationError(HipSlipError, RuntimeError):
    """The compiled backend's C code could not be generated, compiled or loaded.

    The message names what failed. The CVODES backend,
    :func:`hipslip_casadi.solve_gait`, needs no compiler and is the fallback.
    """


class IncompleteResultError(HipSlipError, RuntimeError):
    """A command wrote its verified results but did not reach what was asked (exit 1).

    For example ``hipslip continue`` stopped at a fold before ``--to``: the
    verified part of the family is written, and the command says on one line
    that the target was not reached.
    """


# ---------------------------------------------------------------- errors of the analyses


class SimulationError(GaitNotFoundError):
    """A simulated stride could not be completed.

    Attributes
    ----------
    stride : int
        Index (from 0) of the stride that failed.

    Parameters
    ----------
    message : str
        Why it failed (kept as ``reason``; ``str(error)`` starts with ``stride N:``).
    stride : int
        Stored as :attr:`stride`.
    tried, best_residual, remedy, last_error
        As for :class:`GaitNotFoundError`.
    """

    def __init__(self, message: str, *, stride: int, tried: str = "", best_residual: float = float("nan"),
                 remedy: Optional[Remedy] = None, last_error: Optional[GaitNotFoundError] = None) -> None:
        self.stride = int(stride)
        self.reason = message
        super().__init__(f"stride {self.stride}: {message}", tried=tried, best_residual=best_residual, remedy=remedy,
                         last_error=last_error)


class BodyFellError(SimulationError):
    """The body fell: no liftoff, the centre of mass hit the ground, or no next touchdown."""


class RegulatorError(SimulationError):
    """The ``"solve"`` regulator found no torque giving the target average speed."""


class ContinuationError(GaitNotFoundError):
    """Not a single continuation step succeeded from the start gait."""


class SensitivityError(GaitNotFoundError):
    """The sensitivities of a gait could not be computed (no result)."""


class SingularGaitJacobianError(SensitivityError):
    """dR/dw is singular at the gait (a fold): the derivatives with respect to parameters do not exist."""


class OptimizationError(GaitNotFoundError):
    """No verified optimal gait. ``status`` is IPOPT's return status (or ``"verification"``); ``reason``
    the message without the ``tried`` and ``best_residual`` details (see :class:`GaitNotFoundError`).

    Parameters
    ----------
    message : str
        What failed (kept as ``reason``).
    status : str
        Stored as ``status``; default ``""``.
    iterations : int or None
        IPOPT iterations, stored as ``iterations``; default None (not known).
    tried, best_residual, remedy, last_error
        As for :class:`GaitNotFoundError`.
    """

    def __init__(self, message: str, *, status: str = "", iterations: Optional[int] = None, tried: str = "",
                 best_residual: float = float("nan"), remedy: Optional[Remedy] = None,
                 last_error: Optional[GaitNotFoundError] = None) -> None:
        self.status = status
        self.iterations = iterations
        self.reason = message
        super().__init__(message, tried=tried, best_residual=best_residual, remedy=remedy, last_error=last_error)


class OptimizationInfeasibleError(OptimizationError):
    """IPOPT found no point satisfying the constraints (e.g. torque bounds too tight for the speed)."""


class OptimizationNotConvergedError(OptimizationError, NonConvergenceError):
    """IPOPT stopped without converging (iteration limit, NaN, ...)."""


class OptimumVerificationError(OptimizationError, InvalidGaitError):
    """IPOPT reported an optimum but its independent re-simulation is not a valid periodic gait.

    ``tried`` names the problem and the re-simulation; ``best_residual`` is the re-simulated
    stride's residual max(periodicity error, speed error) (m/s), NaN if it was not reached.
    """


class OptimumLiftoffError(OptimumVerificationError):
    """Under eq (11) the re-simulated stance ends before the optimum's liftoff.

    The vertical force reaches zero inside stance (a grazing liftoff the NLP's check points missed);
    the message quotes the event-located stride (liftoff time, periodicity and speed errors, work).
    ``liftoff_time`` is the located first zero of eq (11) and ``stance_time`` the optimum's (s); ``status``,
    ``iterations``, ``tried``, ``best_residual``, ``remedy`` and ``last_error`` as for :class:`OptimizationError`.
    """

    def __init__(self, message: str, *, liftoff_time: float = float("nan"), stance_time: float = float("nan"),
                 status: str = "", iterations: Optional[int] = None, tried: str = "",
                 best_residual: float = float("nan"), remedy: Optional[Remedy] = None,
                 last_error: Optional[GaitNotFoundError] = None) -> None:
        self.liftoff_time = liftoff_time
        self.stance_time = stance_time
        super().__init__(message, status=status, iterations=iterations, tried=tried, best_residual=best_residual,
                         remedy=remedy, last_error=last_error)


class SweepError(HipSlipError, RuntimeError):
    """A sweep could not run to the end (a worker died, the cluster is unusable, an unexpected error)."""


class ReferenceMismatchError(HipSlipError, AssertionError):
    """Stored gaits re-solved with the current code moved beyond their tolerances (``hipslip check``).

    An AssertionError, so that :func:`hipslip_casadi.testing.check_gaits` fails a test. The message
    names every quantity that moved (file, gait, quantity, stored and current value, tolerance).

    Attributes
    ----------
    moved : list of dict
        One dict per moved quantity: file, name, quantity, stored, current, tolerance.
    """

    def __init__(self, message: str, *, moved: Iterable[Dict[str, object]] = ()) -> None:
        self.moved: List[Dict[str, object]] = list(moved)
        super().__init__(message)


class ReferenceFileError(ParameterError):
    """A file of stored gaits cannot be checked (``hipslip check``): a key the check reads is missing or damaged.

    A :class:`ParameterError` (a ValueError; exit 2 on the command line), raised while the files are read,
    before any gait is solved. The message names the file, the gait or case, the key, what the file holds
    there and what is expected.

    Attributes
    ----------
    file : str
        The file.
    name : str
        The gait or case (``""`` for the file as a whole).
    key : str
        Where in it, dotted (``"torque"``, ``"parameters.mass"``, ``"spec.speed"``, ``"values.torque"``).

    Parameters
    ----------
    message : str
        The whole one-line message.
    file, name, key : str
        Stored as the attributes of the same names.
    """

    def __init__(self, message: str, *, file: str = "", name: str = "", key: str = "") -> None:
        self.file = file
        self.name = name
        self.key = key
        super().__init__(message)


class CalibrationError(HipSlipError, RuntimeError):
    """No verified calibration: the fit did not converge, a parameter is not identifiable, or its
    re-solved optimum disagrees with the fit.

    Attributes
    ----------
    reason : str
        The message without the details below.
    tried : str
        What was attempted (free parameters, start, iterations).
    best_chi_square : float
        The smallest weighted sum of squares seen (``nan`` if none).
    best_values : dict
        The free parameters at that point (SI units; empty if none).
    fit : CalibrationResult or None
        The verified fit the data reject, when one was found (a :class:`TargetOutOfReachError` of a p-value
        below ``min_p_value``: the command line prints it with ``accepted: false``); None otherwise.
    """

    fit: Optional[Any] = None

    def __init__(self, message: str, *, tried: str = "", best_chi_square: float = float("nan"),
                 best_values: Optional[Mapping[str, float]] = None) -> None:
        self.reason = message
        self.tried = tried
        self.best_chi_square = best_chi_square
        self.best_values = dict(best_values or {})
        detail = message
        if tried:
            detail += f"; tried: {tried}"
        if best_chi_square == best_chi_square:  # not NaN
            detail += f"; best chi-square {best_chi_square:.4g}"
        if self.best_values:
            detail += " at " + describe_values(self.best_values)
        super().__init__(detail)


def describe_values(values: Mapping[str, float]) -> str:
    """``"name = value, ..."`` of parameter values for a message, the landing angle in degrees as every other part of
    a calibration's messages states it (``landing_angle = 65 deg``).

    Parameters
    ----------
    values : mapping
        ``{name: value}`` (SI; the landing angle in rad).
    """
    return ", ".join(f"landing_angle = {math.degrees(v):.4g} deg" if k == "landing_angle" else f"{k} = {v:.6g}"
                     for k, v in values.items())


class TargetOutOfReachError(CalibrationError):
    """The target lies outside what the model can reach: the best fit sits on the edge of the search box
    or of the gait family (no periodic gait beyond it), so no interior optimum exists and no fit is reported.
    """
