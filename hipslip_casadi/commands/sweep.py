"""``hipslip sweep``: a grid of verified gaits over any parameters, in parallel, resumable.

    hipslip sweep --grid relative_stiffness=10:30:21 --grid gravity=0.2g0:1.5g0:14 --workers 2
    hipslip sweep --config examples/sweep_example.toml --out results/sweep-example

See :mod:`hipslip_casadi.sweep` for the continuation order, the journal and
the reference point of ``percent_positive_work``. Writes, atomically and only
when every point is done, ``sweep.csv`` (one row per point), ``summary.json``
(schema ``"sweep"``: spec, reference point, provenance; ``--json`` prints it with
the rows), ``report.md`` and the heatmaps ``percent_positive_work`` and
``max_multiplier`` in each ``--format`` (default PNG at ``--dpi`` 300 and PDF; drawn by :func:`hipslip_casadi.presentation.sweep_figures`, handed to
:func:`~hipslip_casadi.sweep.run_sweep` as its ``figures``). A non-empty ``--out`` is refused
unless ``--force``, except a folder holding only the sweep's own unfinished journal, which it resumes.
"""

from __future__ import annotations

import argparse
import sys
import threading

from ..exceptions import ParameterError
from ..validation import check_count

DEFAULT_OUT = "results/sweep"

DESCRIPTION = """\
Solve and verify a gait at every point of a grid over any parameters, each
continued from a grid neighbour, and write a tidy CSV, heatmaps of % positive
work and max |Floquet multiplier|, a summary (with provenance) and a report.

Grid axes (repeat --grid; the continuation lines run along the LAST one):
  NAME=START:STOP:N   N evenly spaced values, START and STOP included
  NAME=V1,V2,...      explicit values, swept in this order
  NAME=V              one value
NAME is one of: mass (kg), gravity (m/s^2), stiffness (N/m), relative_stiffness
(Krel = k l0/(m g)), damping (Ns/m^2 bilinear, Ns/m linear), landing_angle_deg
(deg), landing_angle (rad), leg_length (m), speed (m/s), or a parameter of the
--model's own (--model examples/progressive_spring.py:ProgressiveSpring --grid
hardening_length=0.1:0.4:4; --set fixes one not swept); '-' may replace '_'.
Gravity values may be multiples of g0 = 9.81 m/s^2 (0.2g0), mass values of
m0 = 63.3 kg (1.2m0). Parameters not swept take the gait options below
(default Table 1, k = 10 kN/m, 3 m/s). With --relative-stiffness (or a
relative_stiffness axis) k = m g Krel / l0 follows mass and gravity at every
point; otherwise k is held fixed.

With --model spring-mass-walking every point is a verified walking step at a
given energy (--energy J, or an energy axis): parameters not given take the
model's preset (80 kg, 9.81 m/s^2, 14 kN/m, 1 m, 69 deg, 816 J); speed, torque
and damping other than 0 are not its parameters. Its sweep.csv has the walking
columns (schema walking_sweep_row) and its one figure is the mean speed.

Or give the whole sweep in a TOML file (--config; see examples/sweep_example.toml):
  [grid]   relative_stiffness = "10:30:21"   gravity = "0.2g0:1.5g0:14"
  [fixed]  speed = 3.0 ...        (overrides the gait options)
  damping_model, backend, heatmap = ["X", "Y"], reference = {NAME = VALUE}

% positive work = 100 W / W_ref, W_ref the positive work at the reference
point: the grid point nearest the fixed parameters, or --reference.

The output folder is checked writable before any work; a folder that holds
results already is refused unless --force (a folder holding only the journal
of an unfinished sweep is resumed without it). An interrupted sweep
(Ctrl-C, kill, crash) resumes when the same command is run again: finished
points are journaled in OUT/.partial/ (blocks sealed with SHA-256); on
resume each journaled gait is verified again (not solved again) and published
as that verification rebuilds it; one that fails it, and a journaled failure,
is solved again (and journaled again). A journal written by other gait code
(another commit or CasADi version), one that fails its seals (damaged), or
the JSON-lines journal of an earlier version, is refused: delete
OUT/.partial/ or use a new --out. --scheduler is connected to and
checked (5 s timeout; the Dask handshake 10 s) before anything is written.
"""

EPILOG = """\
examples:
  hipslip sweep --grid relative_stiffness=10:30:21 --grid gravity=0.2g0:1.5g0:14 --workers 2
  hipslip sweep --grid mass=0.8m0:1.5m0:8 --grid gravity=0.5g0,1g0 --relative-stiffness 20
  hipslip sweep --config examples/sweep_example.toml --out results/sweep-example
  hipslip sweep --config big.toml --scheduler tcp://10.0.0.5:8786   # dask.distributed workers
  hipslip sweep --model spring-mass-walking --grid stiffness=12000:16000:3 --grid landing-angle-deg=68:70:3
exit status: 0 every point done (some may have no gait: the summary says how many),
1 no point has a verified gait, or a worker or the cluster failed (finished points stay
journaled), 2 invalid input (one line naming the parameter and its valid range, or a
corrupted journal), 130 / 143 interrupted by SIGINT / SIGTERM (finished points stay journaled)."""


def add_arguments(parser):
    """The options of ``hipslip sweep``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``hipslip sweep`` subparser the options (and its description and epilog) are added to.
    """
    from .arguments import (add_backend_argument, add_figure_arguments, add_gait_arguments, add_json_argument,
                            add_output_arguments)

    parser.description = DESCRIPTION
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    src = parser.add_argument_group("the grid (give --grid options or --config)")
    src.add_argument("--grid", metavar="NAME=SPEC", action="append", default=None,
                     help="one grid axis: NAME=START:STOP:N, NAME=V1,V2,... or NAME=V (repeat for more axes)")
    src.add_argument("--config", metavar="FILE.toml", default=None, help="the sweep as a TOML file")
    gait = parser.add_argument_group("fixed gait parameters (for the parameters not swept)")
    add_gait_arguments(gait)
    out = parser.add_argument_group("output and execution")
    out.add_argument("--reference", metavar="NAME=VALUE[,...]", default=None,
                     help="grid values of the reference point of %% positive work (default: nearest the fixed "
                          "parameters)")
    out.add_argument("--heatmap", metavar="X,Y", default=None,
                     help="axes of the heatmaps (default the first two); other axes at the reference point")
    out.add_argument("--workers", metavar="N", default="1", help="worker processes (default 1: this process)")
    out.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="run on a dask.distributed cluster (tcp://host:8786); needs the dask extra")
    add_backend_argument(out, None, "the config's backend, else cvodes")
    add_output_arguments(out, DEFAULT_OUT, "sweep")
    add_figure_arguments(out)
    add_json_argument(out, "sweep")


def build_spec(args):
    """(SweepSpec, reference dict or None, heatmap axes or None) from the parsed options; ParameterError if invalid.

    The grid comes from ``--grid`` or ``--config`` (exactly one); the gait options fix the parameters not
    swept, a config's ``[fixed]`` overrides them and ``--backend``, ``--reference`` and ``--heatmap``
    override the config.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """

    from ..sweep import SweepSpec, load_config, parse_assignments, parse_axis
    from .arguments import backend_choice, gait_target, model_from_args

    if args.config is not None and args.grid:
        raise ParameterError("give the grid either with --grid or in --config, not both")
    if args.config is None and not args.grid:
        raise ParameterError("no grid: give --grid NAME=START:STOP:N (one per axis) or --config FILE.toml")
    params, target, given = gait_target(args)
    model = model_from_args(args)
    fixed = {"mass": params.mass, "gravity": params.gravity, "damping": params.damping,
             "leg_length": params.leg_length, "landing_angle": params.landing_angle, given: target}
    if args.relative_stiffness is not None:
        fixed["relative_stiffness"] = params.relative_stiffness
    else:
        fixed["stiffness"] = params.stiffness
    fixed.update(params.extra)  # --set: the model's own parameters not swept
    backend, reference, heatmap = "cvodes", None, None
    if args.config is not None:
        cfg = load_config(args.config, model)
        if cfg.get("damping_model", model.damping_model) != model.damping_model:  # the file's law: the model's
            args.damping_model, args._model = cfg["damping_model"], None
            model = model_from_args(args)
            cfg = load_config(args.config, model)
        axes = cfg["axes"]
        file_fixed = dict(cfg["fixed"])  # as written (SweepSpec converts and checks them, landing_angle_deg too)
        overridden = {"landing_angle" if n == "landing_angle_deg" else n for n in file_fixed}  # canonical names
        if overridden & {"stiffness", "relative_stiffness"}:
            overridden |= {"stiffness", "relative_stiffness"}
        for name in overridden:  # the command line's value of a parameter the file fixes
            fixed.pop(name, None)
        fixed.update(file_fixed)
        backend = cfg.get("backend", backend)
        reference = cfg.get("reference")
        heatmap = cfg.get("heatmap")
    else:
        axes = [parse_axis(g, model=model) for g in args.grid]
    if args.backend is not None:
        backend = backend_choice(args.backend)
    if args.reference is not None:
        reference = parse_assignments(args.reference, "reference", model)
    if args.heatmap is not None:
        heatmap = [h.strip() for h in args.heatmap.split(",")]
        if len(heatmap) != 2 or not all(heatmap):
            raise ParameterError(f"heatmap must be two axis names X,Y, got {args.heatmap!r}")
    if args.speed is None and "energy" in {a.name for a in axes} | set(fixed) - {"speed"}:
        fixed.pop("speed", None)  # the default speed gives way to an energy swept or fixed (in --config)
    spec = SweepSpec(tuple(axes), tuple(fixed.items()), backend=backend, model=model)
    return spec, reference, heatmap


def progress_bar(stream=None):
    """A ``progress(done, total, failed, elapsed)`` callback: a bar rewritten on a terminal, a logged line every
    few seconds elsewhere (:func:`~hipslip_casadi.commands.arguments.progress_reporter`); None under --quiet.

    Parameters
    ----------
    stream : text stream, optional
        Where the bar is written; default None: stderr.
    """
    from .arguments import progress_bar_text, progress_reporter

    report = progress_reporter(stream)
    if report is None:
        return None

    def progress(done, total, failed, elapsed):
        rate = done / elapsed if elapsed > 0 else 0.0
        report(f"{progress_bar_text(done, total)} {done}/{total} points, {failed} failed, "
               f"{elapsed:6.1f} s ({rate:.1f}/s)", done == total)

    return progress


def _journaled_points(out):
    """Number of points in the journal of an unfinished sweep in ``out`` (0 if it cannot be read)."""
    from ..sweep import journal_path
    from ..sweep.journal import journaled_points

    return journaled_points(journal_path(out))


def _preload_figures() -> None:
    try:
        from ..presentation import figures  # noqa: F401
    except Exception:  # pragma: no cover - _figures raises it where the sweep handles it
        pass


class _Figures:
    """The sweep's figures (:func:`hipslip_casadi.presentation.sweep_figures`) in the formats and dpi of
    ``output`` (those of the file stems ``only``, default every one), drawn with its result set: a callable a
    worker can be sent (it pickles by name), split by :meth:`parts` into one a figure."""

    #: the modules its figures import (a sweep's workers may have them imported before they start)
    modules = ("hipslip_casadi.presentation.figures",)

    def __init__(self, output, only=None):
        self.output, self.only = output, only

    def __call__(self, spec, rows, ref_index, heatmap):
        from ..presentation.figures import sweep_figures

        return sweep_figures(spec, rows, ref_index, heatmap, self.output, only=self.only)

    def parts(self, spec, heatmap):
        """One :class:`_Figures` a figure of the sweep, for the workers to draw side by side (chosen without
        matplotlib: :func:`hipslip_casadi.presentation.sweep_plots.sweep_figure_quantities`)."""
        from ..presentation.sweep_plots import sweep_figure_quantities

        return [_Figures(self.output, (name,)) for name in sweep_figure_quantities(spec, heatmap)
                if self.only is None or name in self.only]


def run(args):
    """Run ``hipslip sweep``; returns the exit code (see :data:`EPILOG`), raises ParameterError/GaitNotFoundError.

    SIGINT and SIGTERM are turned into :class:`~hipslip_casadi.interrupts.Interrupted`
    while the sweep runs (also when the command is called without the CLI's own
    handling): the sweep stops its workers and keeps its journal, and the interrupt
    is raised on with ``note`` saying what was kept, for the CLI's one line and its
    exit code 130 (SIGINT) or 143 (SIGTERM).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments` (``--workers`` an integer in [1, 256], not with
        ``--scheduler``).
    """
    from ..exceptions import GaitNotFoundError
    from ..interrupts import handle_signals
    from ..io import KEPT_FOLDERS, check_new_output
    from ..sweep import journal_path, run_sweep
    from .arguments import command_line, figure_output, print_json

    output = figure_output(args)
    workers = check_count("workers", args.workers, 1, 256, text=True)
    if args.scheduler is not None and workers != 1:
        raise ParameterError("give either --workers (local processes) or --scheduler (a Dask cluster), not both")
    spec, reference, heatmap = build_spec(args)
    check_new_output(args.out, force=args.force, resumable=KEPT_FOLDERS)
    bar = progress_bar(sys.stderr)
    if workers == 1 and args.scheduler is None:  # drawn here: the figures' modules (matplotlib) are imported while
        # the points are solved, not after them (on workers, a worker draws them and this process never imports them)
        threading.Thread(target=_preload_figures, name="hipslip-sweep-figures", daemon=True).start()
    try:
        with handle_signals():
            result = run_sweep(spec, args.out, workers=int(workers), scheduler=args.scheduler, reference=reference,
                               heatmap=heatmap, progress=bar, command=command_line(args),
                               figures=_Figures(output), keep_rows=bool(args.json))
    except KeyboardInterrupt as err:  # Interrupted (SIGINT, SIGTERM) or a plain Ctrl-C: the CLI's line and code,
        n = _journaled_points(args.out)  # with what the sweep kept (cli.exit_status reads err.note)
        err.note = (f"{n} finished point{'s' if n != 1 else ''} kept in {journal_path(args.out)}: "
                    "rerun the same command to resume") if n else "no point was finished"
        raise
    import json

    n_ok = spec.size - result.failed
    summary = json.loads(next(p for p in result.written if p.name == "summary.json").read_text())
    if args.json:
        print_json(summary.pop("kind"), {**summary, "files": [str(p) for p in result.written], "rows": list(result.rows)}, args)
    else:
        n = result.rejected
        rejected = (f" ({n} journaled gait{'s' if n != 1 else ''} failed {'their' if n != 1 else 'its'} "
                    f"verification again and {'were' if n != 1 else 'was'} solved again)") if n else ""
        print(f"{spec.size} points: {n_ok} verified gaits, {result.failed} without a gait; "
              f"{result.resumed} resumed from the journal, {result.computed} computed{rejected}, "
              f"{result.retried} retried ({result.retry_attempts} solves) and {result.recovered} recovered, "
              f"{result.wall_time:.1f} s")
        for path in result.written:
            print(path)
    if n_ok == 0:
        reasons = summary["failures_by_type"]  # the rows are in sweep.csv, not held (--json holds them)
        which = ("the sweep's only point has no verified gait" if spec.size == 1
                 else f"none of the {spec.size} points of the sweep has a verified gait")
        raise GaitNotFoundError(
            f"{which} ("
            + ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items()))
            + f"); the reasons are in {result.written[0]}")
    return 0

