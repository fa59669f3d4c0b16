"""``hipslip study NAME``: run one of the studies of ``hipslip_studies`` (imported only here).

Writes the study's tables, figures and report into ``--out`` (default
``results/NAME``); a folder that holds results already is refused unless
``--force``. ``--json`` prints one object of schema ``"study"`` (the files, provenance).

Off a terminal a study shows that it is alive: its own progress lines (the ``progress`` callback it is
given, a line every :data:`~.arguments.PROGRESS_INTERVAL` seconds at most) and, in every interval in which
nothing else was logged, one line with the time elapsed (a study that reports no progress of its own still
prints one every few seconds).
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from contextlib import contextmanager
from typing import Callable, Iterator, List

from ..exceptions import ParameterError
from ..io import check_new_output
from ..validation import did_you_mean
from .arguments import (
    LOGGER,
    PROGRESS_INTERVAL,
    add_json_argument,
    add_output_arguments,
    command_line,
    print_json,
    progress_printer,
)

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``hipslip study``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``hipslip study`` subparser the options are added to.
    """
    from hipslip_studies import STUDIES

    parser.add_argument("name", help=f"one of {', '.join(STUDIES)}")
    add_output_arguments(parser, "results/NAME", "study")
    add_json_argument(parser, "study")


#: The clock of the elapsed-time lines (a test puts a fake one here).
_clock: Callable[[], float] = time.monotonic
#: Seconds between two looks at that clock.
_POLL = 0.25


class _Seen(logging.Handler):
    """Notes when the package last logged a progress record (the log's INFO level)."""

    def __init__(self, last: List[float]) -> None:
        super().__init__(logging.INFO)
        self.last = last

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno == logging.INFO:
            self.last[0] = _clock()


@contextmanager
def _elapsed_lines(name: str) -> Iterator[None]:
    """While the block runs: ``study NAME: running, N s elapsed`` logged in every :data:`PROGRESS_INTERVAL`
    in which no other progress line was, off a terminal and without ``--quiet`` (a thread of its own)."""
    if not LOGGER.isEnabledFor(logging.INFO) or sys.stderr.isatty():
        yield
        return
    start = _clock()
    last = [start]
    seen = _Seen(last)
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(_POLL):
            now = _clock()
            if now - last[0] >= PROGRESS_INTERVAL:
                LOGGER.info("study %s: running, %.0f s elapsed", name, now - start)
                last[0] = now

    LOGGER.addHandler(seen)
    thread = threading.Thread(target=beat, name="hipslip-study-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        LOGGER.removeHandler(seen)


def run(args: argparse.Namespace) -> int:
    """Run the study ``args.name``; ParameterError (exit 2) for an unknown name, naming the closest.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    from hipslip_studies import STUDIES, load

    if args.name not in STUDIES:
        raise ParameterError(f"study name must be one of {', '.join(STUDIES)}, got {args.name!r}"
                             f"{did_you_mean(args.name, STUDIES)}")
    out = args.out if args.out not in (None, "results/NAME") else f"results/{args.name}"
    check_new_output(out, force=args.force)  # before hours of work, not after
    with _elapsed_lines(args.name):
        files = load(args.name).run(out, progress=progress_printer(), command=command_line(args))
    if args.json:
        print_json("study", {"study": args.name, "out": str(out), "files": [str(f) for f in files]}, args)
    else:
        for f in files:
            print(f)
    return 0
