"""A study runner: many gaits, each warm-started from a neighbour by continuation."""

from __future__ import annotations

import functools
import os
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Union


from . import __version__
from .backends.cvodes import SolverOptions, solve_gait
from .exceptions import GaitNotFoundError, ParameterError
from .gait.result import GaitResult
from .interrupts import check_interrupted
from .parameters import Parameters, check_speed

__all__ = ["Case", "solve_cases", "provenance", "provenance_markdown", "git_commit", "command_text"]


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
                failures: str = "raise") -> Dict[object, Union[GaitResult, GaitNotFoundError]]:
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
            gait = solve_gait(case.params, case.speed, initial_guess=guess, options=options)
        except GaitNotFoundError as err:
            check_interrupted(str(err))  # an interrupt is never recorded as a failed case: the study stops
            failed = GaitNotFoundError.__new__(type(err))
            GaitNotFoundError.__init__(failed, f"case {case.key!r}: {err.args[0] if err.args else err}")
            failed.tried, failed.best_residual = err.tried, err.best_residual
            if failures == "raise":
                raise failed from None
            gait = failed
        results[case.key] = gait
        if progress is not None:
            progress(i + 1, n, case, gait)
    return results


@functools.lru_cache(maxsize=None)
def git_commit(root: Optional[Path] = None) -> Optional[str]:
    """The commit of the git checkout the package runs from (``-dirty`` appended when tracked files changed).

    The generated ``results/`` do not count: regenerating them study by study changes them, not the code
    that made them.

    None when the package is not run from a checkout (an installed copy) or git is not there.

    Parameters
    ----------
    root : pathlib.Path, optional
        The checkout; default the one this package is imported from.
    """
    root = Path(__file__).resolve().parent.parent if root is None else Path(root)
    if not (root / ".git").exists():
        return None
    try:
        def git(*args):
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=5,
                                  env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"})

        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results")
        return head.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _version(distribution: str) -> Optional[str]:
    """The installed version of ``distribution`` without importing it (None when it is not installed)."""
    from importlib import metadata

    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def command_text(argv: Optional[Sequence[str]] = None) -> str:
    """A command line as provenance records it: ``hipslip`` and its arguments, shell-quoted.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program's name; default the running process's (``sys.argv[1:]``).
    """
    return " ".join(["hipslip", *(shlex.quote(str(a)) for a in (sys.argv[1:] if argv is None else argv))])


def provenance(command: Optional[str] = None) -> Dict[str, Any]:
    """Where a result comes from, for every JSON output and report (schema ``"provenance"``).

    Parameters
    ----------
    command : str, optional
        The command line to record; default the running process's (:func:`command_text`).

    Returns
    -------
    dict
        The package, CasADi, NumPy, matplotlib and Python versions, the platform,
        the git commit (when run from a checkout, else None), the command and
        the UTC date (ISO 8601).
    """
    import numpy

    return {
        "hipslip_casadi": __version__,
        "casadi": _version("casadi"),
        "numpy": numpy.__version__,
        "matplotlib": _version("matplotlib"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "git_commit": git_commit(),
        "command": command if command is not None else command_text(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def provenance_markdown(prov: Dict[str, Any]) -> List[str]:
    """The lines of a report's provenance block (Markdown list items) of :func:`provenance`'s dict.

    Parameters
    ----------
    prov : dict
        A :func:`provenance` dict.

    Returns
    -------
    list of str
    """
    return [
        f"- hipslip-casadi {prov.get('hipslip_casadi')}, CasADi {prov.get('casadi')}, NumPy {prov.get('numpy')}, "
        f"matplotlib {prov.get('matplotlib')}, Python {prov.get('python')} ({prov.get('platform')})",
        f"- git commit: {prov.get('git_commit') or 'not run from a git checkout'}",
        f"- command: `{prov.get('command')}`",
        f"- date (UTC): {prov.get('date')}",
    ]
