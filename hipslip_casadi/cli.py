"""The ``hipslip`` command line.

One exit-code rule for every command (:func:`exit_status` is the only
error-to-exit-code mapping, by the error's type; :data:`EXIT_CODES` holds the table
that the README and the documentation show):

====  =====================================================================
0     complete: every result verified, every file written (``check``: nothing moved)
1     no verified result, or the target was not reached, or (``check``) a stored
      quantity moved beyond its tolerance (one line says why)
2     invalid input (one line naming the input and its valid range, or a non-empty
      ``--out`` without ``--force``), found before any work
130   interrupted by SIGINT (Ctrl-C): one line, nothing is recorded as a
      result and no partial set of files is left (a sweep keeps its journal)
143   interrupted by SIGTERM, as for 130
141   the reader closed standard output (``hipslip solve --json | head -c 300``):
      the command stops quietly, as a program killed by SIGPIPE would
====  =====================================================================

A failed solve's one line is composed from the error's fields (:func:`cli_message`:
its summary, last error, remedy, what was tried, the best residual) in the command
line's words (:data:`REMEDY_WORDS`), never by reading or rewriting its Python message.

What the package reports (continuation progress, cache rebuilds, progress lines
of studies and sweeps) goes through the ``hipslip_casadi`` logger to stderr:
``--quiet`` keeps warnings only, ``--verbose`` adds debug messages. Progress
records (the log's INFO level) start with :data:`PROGRESS_PREFIX`: they are
log lines, which a long run prints however it ends (every few seconds off a
terminal), not part of the one line on stderr of an exit code.

With ``--json`` a failure is data too: beside its one line on stderr and its exit code, a command that
printed no JSON object prints one of schema ``"error"`` on stdout (:func:`error_record`: the error's type,
that line, the exit code, what was tried, the best residual, the remedy's kind, the best point), made from
the same fields as the line. An input error (exit 2) is one too, an interrupt (130, 143) and a closed
stdout (141) are not.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import warnings
from typing import Dict, List, Optional, Sequence

from . import __version__
from .commands import COMMANDS, load
from .commands.arguments import LOGGER, PROGRESS, add_logging_arguments
from .exceptions import (
    CalibrationError,
    GaitNotFoundError,
    HipSlipError,
    IncompleteResultError,
    ParameterError,
    ReferenceMismatchError,
    RemedyKind,
)
from .interrupts import check_interrupted, exit_code, handle_signals
from .quiet import release_stderr
from .schema import parameter_key
from .validation import did_you_mean

__all__ = ["main", "exit_status", "cli_message", "error_record", "EXIT_BROKEN_PIPE", "EXIT_CODES", "PROGRESS_PREFIX", "REMEDY_WORDS"]

#: Exit code when standard output was closed by its reader: 128 + SIGPIPE, what the shell
#: reports for a program killed by SIGPIPE (Python ignores SIGPIPE and raises BrokenPipeError).
EXIT_BROKEN_PIPE = 128 + 13

#: How a progress record (the package's log at INFO level) starts on stderr, telling it from the one line of an
#: exit code (``hipslip: error: ...``, ``hipslip: no gait found: ...``) and from warnings (``hipslip: warning: ...``).
PROGRESS_PREFIX = "hipslip: progress: "

#: The exit codes of every command: code -> (meaning, what stderr shows). The docs' table is made from it.
EXIT_CODES = {
    0: ("complete: every result verified and written (check: no stored quantity moved beyond its tolerance)",
        "nothing but progress lines (hipslip: progress: ..., none with --quiet) and warnings about the result "
        "(hipslip: warning: ..., e.g. an optimum without a flight phase)"),
    1: ("no verified result, or the target not reached (continue stopped at a fold or at --points: the verified "
        "part of the family is written), or check found a quantity that moved beyond its tolerance",
        "one line saying why (after any progress lines)"),
    2: ("invalid input, found before any work: a value out of its range or not a number, an unknown option or "
        "name, an unwritable --out, a non-empty --out without --force, an argument that is not UTF-8",
        "one line naming the input and its valid range"),
    130: ("interrupted by SIGINT (Ctrl-C): nothing is recorded as a result and no partial set of files is left "
          "(a sweep keeps its journal)", "one line (after any progress lines)"),
    143: ("interrupted by SIGTERM, as for 130", "one line (after any progress lines)"),
    141: ("standard output closed by its reader (hipslip solve --json | head -c 300): stops quietly, as a program "
          "killed by SIGPIPE", "nothing"),
}

_CLOSER_START = ("start closer to the target (change one parameter at a time, or follow the family with "
                 "hipslip continue)")
#: What a command-line user does for each kind of :class:`~hipslip_casadi.exceptions.Remedy` (the command line
#: has no option for the solver's iterations: a closer start is its remedy for those too).
REMEDY_WORDS: Dict[RemedyKind, str] = {
    "closer_start": _CLOSER_START,
    "raise_max_iter": _CLOSER_START,
    "other_method": "start closer to the target or choose another --method",
    "finer_steps": "use --backend cvodes or more --steps",
}


class _UsageError(Exception):
    pass


class _Run:
    """What the command line asked about its output: ``--json`` (read from the command line until it is
    parsed, so that a usage error knows it too), the parsed options once parsed."""

    def __init__(self, argv: List[str]) -> None:
        self.argv = argv
        self.json = "--json" in argv
        self.args: Optional[argparse.Namespace] = None


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit code 2, without abbreviations of options
    (``--mas 70`` is an error, not ``--mass 70``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):
        raise _UsageError(message)


class _StderrHandler(logging.Handler):
    """The package's log on the command's stderr, each record a line of its own (after a progress line).

    The stderr of the command is the one when it started, not the current one: a record logged while CasADi's
    diagnostics are captured (:func:`~hipslip_casadi.quiet.captured_stderr` points ``sys.stderr`` and file
    descriptor 2 elsewhere; a long solve, a study's elapsed-time line from its own thread) reaches the user
    too. On a real file descriptor 2 the record is written to a duplicate of it made here.
    """

    def __init__(self) -> None:
        super().__init__()
        self.stream = sys.stderr
        self.fd: Optional[int] = None
        try:
            if self.stream.fileno() == 2:
                self.fd = os.dup(2)
        except (AttributeError, OSError, ValueError):  # not a file (captured in tests): written to as it is
            pass

    def emit(self, record):
        try:
            text = ("\n" if PROGRESS.line_open else "") + self.format(record) + "\n"
            if self.fd is None:
                self.stream.write(text)
                self.stream.flush()
            else:
                self.stream.flush()  # what was written before it comes first
                os.write(self.fd, text.encode("utf-8", errors="replace"))
            PROGRESS.line_open = False
        except (OSError, ValueError):
            pass
        except Exception:  # pragma: no cover - logging's own convention
            self.handleError(record)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
        super().close()


class _Format(logging.Formatter):
    def format(self, record):
        msg = record.getMessage()
        if msg.startswith("hipslip-casadi: "):
            msg = msg[len("hipslip-casadi: "):]
        if record.levelno == logging.INFO:  # the package logs only progress at INFO
            return PROGRESS_PREFIX + msg
        return f"hipslip: {record.levelname.lower()}: {msg}"


def _command_of(argv: List[str]) -> Optional[str]:
    """The sub-command named on the command line (the first argument that is not an option), if known."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg if arg in COMMANDS else None
    return None


def _build_parser(command: Optional[str]) -> argparse.ArgumentParser:
    """The parser, with the options of ``command`` only (its module is imported; the others are not)."""
    parser = _Parser(prog="hipslip", description="Hip-Actuated SLIP running model: periodic gaits and studies.",
                     epilog="exit status: " + "; ".join(f"{c} {m.split(':')[0].split(',')[0]}"
                                                         for c, (m, _) in EXIT_CODES.items()))
    parser.add_argument("--version", action="version", version=f"hipslip-casadi {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    sub.required = True
    for name, (_, help_line) in COMMANDS.items():
        p = sub.add_parser(name, help=help_line)
        if name == command:
            load(name).add_arguments(p)
            add_logging_arguments(p)
    return parser


def _run(run: _Run):
    """Parse ``run.argv`` and run the command; raises on failure (see :func:`exit_status`)."""
    argv = run.argv
    for i, arg in enumerate(argv):
        try:
            str(arg).encode("utf-8")
        except UnicodeEncodeError:  # undecodable bytes of the real command line (surrogate escapes)
            raise _UsageError(f"argument {i + 1} is not valid UTF-8 text: {arg!r}") from None
    command = _command_of(argv)
    with warnings.catch_warnings(record=True) as caught:  # the sub-command's imports (matplotlib, ...)
        parser = _build_parser(command)
    # a signal during those imports can surface as a library's "cannot import" warning: it is an interrupt
    check_interrupted()
    for w in caught:
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    if command is None:
        unknown = next((arg for arg in argv if not arg.startswith("-")), None)
        if unknown is not None:
            raise _UsageError(f"unknown command {unknown!r}: one of {', '.join(COMMANDS)}"
                              f"{did_you_mean(unknown, COMMANDS)}")
    a = parser.parse_args(argv)
    a.argv = argv
    run.args, run.json = a, bool(getattr(a, "json", False))
    LOGGER.setLevel(logging.WARNING if a.quiet else logging.DEBUG if a.verbose else logging.INFO)
    from .commands.arguments import elapsed_lines

    with elapsed_lines(f"study {a.name}" if a.command == "study" else a.command):  # alive when piped
        return int(load(a.command).run(a) or 0)


def cli_message(err: BaseException) -> str:
    """The message of ``err`` in command-line words, composed from its type and fields (never from its text).

    A :class:`GaitNotFoundError` is its summary, its last error (so composed, without the advice the line
    gives anyway and without a best residual), its remedy in :data:`REMEDY_WORDS`, what was tried and one
    best residual (its own, the lowest); any other error is its message.

    Parameters
    ----------
    err : BaseException
        The error.
    """
    if not isinstance(err, GaitNotFoundError):
        return str(err)
    return _gait_failure(err)


def _gait_failure(err: GaitNotFoundError, within: Optional[str] = None) -> str:
    """``err`` in command-line words; ``within``: the advice of the failure it is the last error of."""
    if "summary" not in vars(err):  # made without GaitNotFoundError.__init__ (a backend's own error): as it is
        return str(err)
    advice = REMEDY_WORDS[err.remedy.kind] if err.remedy is not None else ""
    parts = [err.summary]
    if err.last_error is not None:
        parts.append("last error: " + _gait_failure(err.last_error, within=advice))
    if advice and advice != within:
        parts.append(advice)
    if err.tried:
        parts.append(f"tried: {err.tried}")
    if within is None and err.best_residual == err.best_residual:  # not NaN
        parts.append(f"best residual {err.best_residual:.3g}")
    return "; ".join(parts)


def exit_status(err: BaseException) -> Optional[tuple[int, str]]:
    """The exit code and the one line on stderr for an error; None for an error that is a bug.

    The command line's only error-to-exit-code mapping (the table in the module docstring).
    A command that keeps something on an interrupt says so by setting ``err.note``
    (e.g. where a sweep's journal is) instead of printing a line of its own.
    """
    if isinstance(err, KeyboardInterrupt):  # Interrupted (SIGINT, SIGTERM) or a bare Ctrl-C
        code = exit_code(err)
        note = getattr(err, "note", "") or "no result was recorded and no partial output was left"
        return code, f"hipslip: interrupted by {signal.Signals(code - 128).name}; {note}"
    if isinstance(err, _UsageError):
        return 2, f"hipslip: error: {err}"
    if isinstance(err, ParameterError):
        return 2, f"hipslip: invalid input: {cli_message(err)}"
    if isinstance(err, IncompleteResultError):
        return 1, f"hipslip: incomplete: {cli_message(err)}"
    if isinstance(err, ReferenceMismatchError):
        return 1, f"hipslip: check failed: {err}"
    if isinstance(err, GaitNotFoundError):  # every "no verified result" (also optima, simulations, families)
        return 1, f"hipslip: no gait found: {cli_message(err)}"
    if isinstance(err, HipSlipError):  # e.g. the compiled path's CompilationError
        return 1, f"hipslip: error: {cli_message(err)}"
    if isinstance(err, OSError) and not isinstance(err, BrokenPipeError):  # e.g. the disk filled while writing
        where = f": {err.filename}" if err.filename else ""
        return 1, f"hipslip: error: {err.strerror or type(err).__name__}{where}"
    return None


def error_record(err: BaseException, code: int, line: str) -> Dict[str, object]:
    """The object of schema ``"error"`` (without its ``kind`` and provenance) of a failure that exits with
    ``code`` and prints ``line`` on stderr (:func:`exit_status`), from the error's type and fields.

    ``best`` is the best point when the error has one: a calibration's
    (:class:`~hipslip_casadi.exceptions.CalibrationError`'s
    ``best_chi_square`` and ``best_values``), or what a command attached to the error as ``best_point``
    (``hipslip continue``: the last verified gait).

    Parameters
    ----------
    err : BaseException
        The error.
    code : int
        Its exit code.
    line : str
        Its one line on stderr.
    """
    best_residual = getattr(err, "best_residual", None)
    remedy = getattr(err, "remedy", None) if isinstance(err, GaitNotFoundError) else None
    best = getattr(err, "best_point", None)
    if best is None and isinstance(err, CalibrationError) and (err.best_values or
                                                               err.best_chi_square == err.best_chi_square):
        best = {"chi_square": err.best_chi_square,
                "values": {parameter_key(n): v for n, v in err.best_values.items()}}
    record: Dict[str, object] = {
        "error_type": "UsageError" if isinstance(err, _UsageError) else type(err).__name__,
        "message": line,
        "exit_code": code,
        "tried": str(getattr(err, "tried", "") or ""),
        "best_residual": best_residual if isinstance(best_residual, float) and best_residual == best_residual
        else None,
        "remedy": remedy.kind if remedy is not None else None,
    }
    if isinstance(err, GaitNotFoundError) and err.condition is not None:
        record["condition"] = err.condition
    record["best"] = best
    return record


def _print_error(run: _Run, err: BaseException, code: int, line: str) -> None:
    """With ``--json``, and no JSON object printed yet: the error's object on stdout (a closed stdout ignored)."""
    from .commands.arguments import json_printed, print_json

    args = run.args if run.args is not None else argparse.Namespace(argv=run.argv)
    if not run.json or json_printed(args):
        return
    try:
        print_json("error", error_record(err, code, line), args)
        sys.stdout.flush()
    except (OSError, ValueError):
        _stdout_gone()


def _say(line):
    """Write one line to stderr (on a line of its own after a progress line); a closed stderr is ignored.

    A capture of stderr that an interrupt cut short is undone first (:func:`~hipslip_casadi.quiet.release_stderr`).
    """
    release_stderr()
    try:
        print(("\n" if PROGRESS.line_open else "") + line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
    PROGRESS.line_open = False


def _stdout_gone():
    """After a BrokenPipeError: point stdout at /dev/null so that the interpreter's final flush is quiet."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # stdout is not a file (captured in tests)
        pass


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``hipslip`` console script; returns the exit code (see the module docstring).

    ``argv`` is the command line without the program name (default ``sys.argv[1:]``).

    SIGINT and SIGTERM are turned into :class:`~hipslip_casadi.interrupts.Interrupted`
    while the command runs, so an interrupt stops it with exit 130 / 143 and is never
    reported as a failed solve.
    """
    PROGRESS.line_open = False
    handler = _StderrHandler()
    handler.setFormatter(_Format())
    LOGGER.addHandler(handler)
    level = LOGGER.level
    LOGGER.setLevel(logging.INFO)
    try:
        return _main(argv)
    finally:
        LOGGER.removeHandler(handler)
        handler.close()
        LOGGER.setLevel(level)


def _main(argv):
    run = _Run(sys.argv[1:] if argv is None else list(argv))
    try:
        with handle_signals():
            try:
                code = _run(run)
                sys.stdout.flush()  # a closed pipe is found here, not at interpreter exit
                check_interrupted()  # a signal that a CasADi call swallowed: not a complete run
            except (KeyboardInterrupt, SystemExit, HipSlipError, OSError, _UsageError):
                check_interrupted()  # an interrupt that surfaced as a failure is an interrupt
                raise
            except BaseException as err:  # e.g. a RuntimeError of a CasADi call during a signal
                check_interrupted(str(err))
                raise
    except BrokenPipeError:
        _stdout_gone()
        return EXIT_BROKEN_PIPE
    except SystemExit as err:  # --help
        return err.code if isinstance(err.code, int) else 0
    except BaseException as err:
        status = exit_status(err)
        if status is None:
            raise
        code, line = status
        if not isinstance(err, KeyboardInterrupt):
            _print_error(run, err, code, line)
        _say(line)
        return code
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
