"""A study runner: many gaits, each warm-started from a neighbour by continuation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, Optional, Sequence, Union


from .backends.cvodes import SolverOptions, solve_gait
from .exceptions import GaitNotFoundError, ParameterError
from .gait.result import GaitResult
from .interrupts import check_interrupted
from .model import GaitModel, check_model
from .parameters import Parameters, check_speed
# the provenance lives on the ground floor (hipslip_casadi.provenance, documented there); its names stay
# importable from here
from .provenance import command_text, git_commit, provenance, provenance_markdown  # noqa: F401

__all__ = ["Case", "solve_cases"]


@dataclass(frozen=True)
class Case:
    """One gait to solve in a study.

    Parameters
    ----------
    key : hashable
        Unique name of the case.
    params : Parameters
    speed : float
        Target average speed (m/s).
    warm_from : hashable or None
        Key of an earlier case whose gait starts the continuation to this one;
        None starts from the package's reference gait.
    """

    key: object
    params: Parameters
    speed: float = 3.0
    warm_from: object = None

    def __post_init__(self):
        if not isinstance(self.params, Parameters):
            raise ParameterError(f"case {self.key!r}: params must be a Parameters")
        object.__setattr__(self, "speed", check_speed(self.speed))


def solve_cases(cases: Sequence[Case], *, options: Optional[SolverOptions] = None,
                progress: Optional[Callable[[int, int, Case, Union[GaitResult, GaitNotFoundError]], None]] = None,
                failures: str = "raise", model: Optional[GaitModel] = None
                ) -> Dict[object, Union[GaitResult, GaitNotFoundError]]:
    """Solve every case in order, each continued from its ``warm_from`` neighbour.

    Parameters
    ----------
    cases : sequence of Case
        A case's ``warm_from`` must name an earlier case.
    options : SolverOptions, optional
    progress : callable, optional
        Called as ``progress(i, n, case, gait)`` after each solve (``gait`` is
        the exception for a recorded failure).
    failures : {"raise", "record"}
        ``"raise"``: the first case without a verified gait raises.
        ``"record"``: its value in the result is the :class:`GaitNotFoundError`
        (never a gait), and cases warm-started from it start from the
        package's reference gait instead. An interrupt (SIGINT, SIGTERM) is
        never recorded: it stops the study with
        :class:`~hipslip_casadi.interrupts.Interrupted`.
    model : GaitModel, optional
        The gait model of every case (default the paper's); a case's ``params`` give its own parameters
        in ``extra``.

    Returns
    -------
    dict
        ``{case.key: GaitResult or GaitNotFoundError}`` in case order.

    Raises
    ------
    GaitNotFoundError
        With ``failures="raise"``, the first case without a verified gait; the message names it.
    Interrupted
        A signal arrived (under :func:`~hipslip_casadi.interrupts.handle_signals`, or a
        KeyboardInterrupt that CasADi reported); nothing after it is solved.
    """
    if failures not in ("raise", "record"):
        raise ParameterError(f"failures must be 'raise' or 'record', got {failures!r}")
    model = check_model(model)
    results: Dict[object, Union[GaitResult, GaitNotFoundError]] = {}
    n = len(cases)
    for i, case in enumerate(cases):
        if case.key in results:
            raise ParameterError(f"duplicate case key {case.key!r}")
        if case.warm_from is not None and case.warm_from not in results:
            raise ParameterError(f"case {case.key!r} warm-starts from {case.warm_from!r}, which is not an earlier case")
        guess = results.get(case.warm_from)
        if isinstance(guess, GaitNotFoundError):
            guess = None
        gait: Union[GaitResult, GaitNotFoundError]
        try:
            gait = solve_gait(case.params, case.speed, initial_guess=guess, options=options, model=model)
        except GaitNotFoundError as err:
            check_interrupted(str(err))  # an interrupt is never recorded as a failed case: the study stops
            failed = err.in_context(f"case {case.key!r}: ")  # same type and fields: readers word it from them
            if failures == "raise":
                raise failed from None
            gait = failed
        results[case.key] = gait
        if progress is not None:
            progress(i + 1, n, case, gait)
    return results
