"""``hipslip study NAME``: run one of the studies of ``hipslip_studies`` (imported only here).

Writes the study's tables, figures and report into ``--out`` (default
``results/NAME``); a folder that holds results already is refused unless
``--force``. ``--json`` prints one object of schema ``"study"`` (the files, provenance).
"""

from __future__ import annotations

import argparse

from ..exceptions import ParameterError
from ..io import check_new_output
from ..validation import did_you_mean
from .arguments import add_json_argument, add_output_arguments, command_line, print_json, progress_printer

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
    files = load(args.name).run(out, progress=progress_printer(), command=command_line(args))
    if args.json:
        print_json("study", {"study": args.name, "out": str(out), "files": [str(f) for f in files]}, args)
    else:
        for f in files:
            print(f)
    return 0
