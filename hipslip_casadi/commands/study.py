"""``hipslip study NAME``: run one of the studies of ``hipslip_studies`` (imported only here).

Writes the study's tables, figures and report into ``--out`` (default
``results/NAME``); a folder that holds results already is refused unless
``--force``. The figures are written in each ``--format`` at ``--dpi`` (default PNG at 300 dpi and
PDF). ``--redraw`` draws the figures again from the tables in ``--out`` without solving anything (for
the studies whose figures are drawn from their tables alone: those whose module defines ``redraw``) and
replaces the figure files only. ``--json`` prints one object of schema ``"study"`` (the files, provenance).

Off a terminal a study shows that it is alive: its own progress lines (the ``progress`` callback it is
given, a line every :data:`~.arguments.PROGRESS_INTERVAL` seconds at most) and, in every interval in which
nothing else was logged, one line with the time elapsed (a study that reports no progress of its own still
prints one every few seconds).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, List

from ..exceptions import ParameterError
from ..io import atomic_write_bytes, check_new_output
from ..validation import did_you_mean
from .arguments import (
    LOGGER,
    PROGRESS_INTERVAL,
    add_json_argument,
    add_figure_arguments,
    add_output_arguments,
    command_line,
    figure_output,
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
    add_figure_arguments(parser)
    redrawn = ", ".join(name for name in STUDIES if _redraws(name))
    parser.add_argument("--redraw", action="store_true",
                        help=f"draw the figures again from the tables already in --out, solving nothing, and replace "
                             f"the figure files only ({redrawn}: their figures are drawn from their tables)")
    add_json_argument(parser, "study")




def _redraws(name: str) -> bool:
    """Whether study ``name`` can draw its figures from its saved tables (its module defines ``redraw``)."""
    from hipslip_studies import STUDIES, load

    return name in STUDIES and callable(getattr(load(name), "redraw", None))


def _redraw(name: str, out: str, output: Any) -> List[Path]:
    """The figures of study ``name`` drawn again from its tables in ``out`` and written there, each file
    atomically (the tables and the report are left as they are); ParameterError for a study that cannot."""
    from hipslip_studies import STUDIES, load

    if not _redraws(name):
        able = ", ".join(n for n in STUDIES if _redraws(n))
        raise ParameterError(f"--redraw: study {name} draws its figures from its gaits, which its tables do not "
                             f"hold; run it again (--force replaces its results). Studies that redraw: {able}")
    written = []
    for file_name, data in load(name).redraw(out, figure_output=output).items():
        path = Path(out) / file_name
        atomic_write_bytes(path, data)
        written.append(path)
    return written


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
    output = figure_output(args)
    out = args.out if args.out not in (None, "results/NAME") else f"results/{args.name}"
    if args.redraw:
        files = _redraw(args.name, out, output)
    else:
        check_new_output(out, force=args.force)  # before hours of work, not after
        files = load(args.name).run(out, progress=progress_printer(), command=command_line(args),
                                    figure_output=output)
    if args.json:
        print_json("study", {"study": args.name, "out": str(out), "files": [str(f) for f in files]}, args)
    else:
        for f in files:
            print(f)
    return 0
