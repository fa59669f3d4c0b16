"""A study runner: many gaits, each warm-started from a neighbour by continuation."""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import dataclass

import casadi

from . import __version__
from .exceptions import GaitNotFoundError, ParameterError
from .gait_solver import solve_gait
from .parameters import Parameters, check_speed

__all__ = ["Case", "solve_cases", "provenance"]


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


def solve_cases(cases, *, options=None, progress=None):
    """Solve every case in order, each continued from its ``warm_from`` neighbour.

    Parameters
    ----------
    cases : sequence of Case
        A case's ``warm_from`` must name an earlier case.
    options : SolverOptions, optional
    progress : callable, optional
        Called as ``progress(i, n, case, gait)`` after each solve.

    Returns
    -------
    dict
        ``{case.key: GaitResult}`` in case order.

    Raises
    ------
    GaitNotFoundError
        The first case without a verified gait; the message names it.
    """
    results = {}
    n = len(cases)
    for i, case in enumerate(cases):
        if case.key in results:
            raise ParameterError(f"duplicate case key {case.key!r}")
        if case.warm_from is not None and case.warm_from not in results:
            raise ParameterError(f"case {case.key!r} warm-starts from {case.warm_from!r}, which is not an earlier case")
        guess = results.get(case.warm_from)
        try:
            gait = solve_gait(case.params, case.speed, initial_guess=guess, options=options)
        except GaitNotFoundError as err:
            raise type(err)(f"case {case.key!r}: {err}") from None
        results[case.key] = gait
        if progress is not None:
            progress(i + 1, n, case, gait)
    return results


def provenance(command=None):
    """Versions and the command line, for reports."""
    return {
        "hipslip_casadi": __version__,
        "casadi": casadi.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "command": command if command is not None else " ".join(["hipslip", *sys.argv[1:]]),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
