"""``hipslip check FILE...``: re-solve stored gaits with the code installed now; exit 1 if one moved.

    hipslip solve --relative-stiffness 20 --json > tests/data/my_gait.json
    hipslip check tests/data/my_gait.json            # in CI: exit 0, or 1 naming every quantity that moved
    hipslip check tests/data/my_gait.json --update   # after an intended change: rewrite the stored values

The files and tolerances are described in :mod:`hipslip_casadi.testing` (a gait of
``hipslip solve --json``, a list of them, or a reference file with tolerances).
Exit 0 when nothing moved; 1 when a quantity moved beyond its tolerance or a gait
is not found now (one line naming each; stdout lists them); 2 for a file that cannot
be read or is damaged (a quantity missing, null or not a number, a parameter missing,
an unknown key, model or speed measure: one line naming the file, the gait, the key,
what it holds and what is expected), found before any gait is solved. ``--update``
rewrites each file atomically with the current values and exits 0.
"""

from __future__ import annotations

import argparse

from .arguments import add_backend_argument, add_json_argument, backend_choice, command_line, print_json

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``hipslip check``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``hipslip check`` subparser the options are added to.
    """
    parser.add_argument("files", metavar="FILE", nargs="+",
                        help="JSON files of gaits (hipslip solve --json, or a reference file with tolerances)")
    parser.add_argument("--name", metavar="NAME", action="append", default=None,
                        help="check only the gait of this name (repeat for more)")
    add_backend_argument(parser)
    parser.add_argument("--update", action="store_true",
                        help="rewrite each file (atomically) with the values computed now; exit 0")
    add_json_argument(parser, "check")


def run(args: argparse.Namespace) -> int:
    """Run ``hipslip check``; raises ReferenceMismatchError (exit 1) when a stored gait moved.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    from ..testing import check_files, raise_if_moved

    results = check_files(args.files, names=args.name, backend=backend_choice(args.backend), update=args.update,
                          command=command_line(args))
    ok = all(r.ok for r in results)
    if args.json:
        print_json("check", {"ok": ok, "updated": bool(args.update and all(not r.error for r in results)),
                             "gaits": [r.to_dict() for r in results]}, args)
    else:
        for r in results:
            state = "ok" if r.ok else ("updated" if args.update and not r.error else "MOVED")
            print(f"{state:8s} {r.file}: {r.name} ({len(r.checked)} quantities)")
            for line in r.lines():
                print("         " + line)
    if args.update and all(not r.error for r in results):
        return 0
    raise_if_moved(results)
    return 0
