"""``hipslip continue``: pseudo-arclength continuation of a gait family in one parameter.

    hipslip continue --parameter speed --to 1.5 --stiffness 15000 --out results/continuation-example

Starts from ``solve_gait(params, speed)`` for the gait options (as for
``hipslip solve``; with ``--backend compiled`` from ``solve_gait(..., backend="compiled")`` and on
the compiled backend throughout), follows the family with
:func:`hipslip_casadi.continuation.continue_gait` and writes, atomically and
only after every gait is verified, ``continuation.csv`` (one row per point and
per located special point), the figure ``bifurcation`` in each ``--format`` (default
``bifurcation.png`` at ``--dpi`` 300 and ``bifurcation.pdf``: torque and positive work
against the parameter; stable solid, unstable dashed, special points marked)
and ``summary.json`` (schema ``"family"``: special points, stop reason, provenance;
``--json`` prints the same object with the rows of the CSV).

A walking model's family (``--model spring-mass-walking --energy ...``) writes ``continuation.csv`` (schema
``"walking_family_point"``) and ``summary.json`` (schema ``"walking_family"``: its special points from the return
map's eigenvalues) but no figure yet (:func:`~hipslip_casadi.presentation.bifurcation_figure` draws a running
family's torque and work).

Exit 0 when the family reaches ``--to``. When it stops before (a fold, the end
of the family, ``--points``), the verified part of the family is still written
and the command exits 1 with one line saying where it stopped and why.
"""

from __future__ import annotations

import os

import math

from ..continuation import (
    COMPILED_STEPS,
    CSV_COLUMNS,
    ENERGY_COLUMNS,
    WALKING_COLUMNS,
    ContinuationOptions,
    continue_gait,
    parameter_value,
    result_rows,
    walking_special_record,
)
from ..exceptions import HipSlipError, IncompleteResultError, ParameterError
from ..gait import GIVEN, WalkingGait
from ..gait.options import GaitOptions
from ..io import check_new_output, csv_text, json_text, write_files
from ..presentation import bifurcation_figure, figure_files, figure_names
from ..validation import check_count, check_real
from ..vocabulary import resolve_parameter, vocabulary

DEFAULT_OUT = "results/continuation"
#: Largest --points: a longer family is a run that looks like a hang, not a result.
MAX_POINTS = 10_000
#: The tables of the result set; the figure ``bifurcation`` is written beside them in each ``--format``.
FILES = ("continuation.csv", "summary.json")
FIGURE = "bifurcation"


def add_arguments(parser):
    """The options of ``hipslip continue``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``hipslip continue`` subparser the options are added to.
    """
    from .arguments import (add_backend_argument, add_figure_arguments, add_gait_arguments, add_json_argument,
                            add_output_arguments)

    parser.add_argument("--parameter", metavar="NAME", required=True,
                        help=f"continuation parameter: one of {', '.join(vocabulary())}, an alias of one (krel, "
                             "beta_deg, ...) or a parameter of the --model's own")
    parser.add_argument("--to", metavar="VALUE", required=True,
                        help="end value of the parameter, in its unit (landing_angle_deg in degrees, landing_angle "
                             "in rad)")
    add_gait_arguments(parser)
    add_backend_argument(parser)
    parser.add_argument("--steps", metavar="N", default=None,
                        help=f"RK6 steps over the stance of the compiled backend, 4-1000 (default "
                             f"{COMPILED_STEPS}: near a fold the 40-step discrete family is 1e-7 m/s off the "
                             "model's and fails its check)")
    parser.add_argument("--points", metavar="N", default="200",
                        help=f"largest number of points, 2-{MAX_POINTS} (default 200)")
    parser.add_argument("--step", metavar="DS", default=None,
                        help="first arclength step, relative change (default 0.01, or --max-step if smaller)")
    parser.add_argument("--max-step", metavar="DS", default=None,
                        help=f"largest arclength step (default {ContinuationOptions().max_step:g})")
    add_output_arguments(parser, DEFAULT_OUT, "family (continuation.csv, summary.json and the figure bifurcation)")
    add_figure_arguments(parser)
    add_json_argument(parser, "family")


def _family_parameter(text, model):
    """``(spec, quantity)``: the :class:`ParameterSpec` of ``--parameter`` (any spelling of the model's
    vocabulary) and the name of the continuation parameter it runs in (SI: ``landing_angle`` for
    ``landing_angle_deg``)."""
    spec = vocabulary(model)[resolve_parameter(text, model)]
    return spec, spec.si_name


def _stop_text(result, points):
    """Why the family stopped, in command-line words: the continuation's own reason (it names the parameter
    as the command gave it, in its unit), the point limit by its option."""
    if result.stop_kind == "max_points":
        return f"--points {points} reached at {result.stop_at}"
    return result.stop_reason


def _options(args):
    """``(points, step, backend, solver options, ContinuationOptions)`` of the parsed ``args``, checked."""
    from .arguments import backend_choice, backend_options

    points = check_count("points", args.points, 2, MAX_POINTS, text=True)
    step = None if args.step is None else check_real("step", args.step, "(scaled arclength)", low=0.0, high=1.0,
                                                     text=True)
    backend = backend_choice(args.backend)
    solver = backend_options(backend, steps=args.steps, default_steps=COMPILED_STEPS)
    own = {} if solver is None else {"solver": solver}  # a registered backend: ContinuationOptions' tolerances
    options = ContinuationOptions(**own)
    if args.max_step is not None:
        max_step = check_real("max_step", args.max_step, "(scaled arclength)", low=options.min_step, high=1.0,
                              text=True)
        options = ContinuationOptions(max_step=max_step, **own)
    if step is not None and step > options.max_step:  # continue_gait checks it too, but only after the start solve
        raise ParameterError(f"step ({step:g}) must not exceed max_step ({options.max_step:g}); raise --max-step "
                             "or lower --step")
    return points, step, backend, solver, options


def run(args):
    """Run ``hipslip continue``; IncompleteResultError (exit 1, the family written) when the target is not reached.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    from ..backends import solve_gait
    from .arguments import figure_output, gait_target, model_from_args, print_json

    output = figure_output(args)
    model = model_from_args(args)
    spec, name = _family_parameter(args.parameter, model)
    to_cli = spec.check(args.to, "to", text=True)
    to = to_cli * spec.factor
    points, step, backend, solver, options = _options(args)
    params, target, given = gait_target(args)
    if name in GIVEN and name != given:
        raise ParameterError(f"--parameter {spec.name}: the start gait is solved at a given {given}, so its {name} is "
                             f"measured, not followed; follow --parameter {given} (or give --{name})")
    unit = model.damping_unit if name == "damping" else spec.unit
    start_value = parameter_value(params, target, name, model)
    if to == start_value:
        raise ParameterError(f"to must differ from the start value {spec.name} = {start_value / spec.factor:g} "
                             f"{unit}")
    out = check_new_output(args.out, force=args.force)  # before the continuation, not after

    speed, energy = (target, None) if given == "speed" else (None, target)
    start = solve_gait(params, speed, energy=energy, options=solver, backend=backend, model=model)
    try:  # the parameter as the command names it (degrees for landing_angle_deg): so are the messages
        result = continue_gait(start, spec.name, to_cli, max_points=points, step=step, options=options,
                               backend=backend)
    except HipSlipError as err:
        err.best_point = start.to_dict()  # the last verified gait of the family: its start (--json's "best")
        raise
    stop_reason = _stop_text(result, points)
    walking = isinstance(start, WalkingGait)
    rows, summary, fig = _outputs(args, result, spec, unit, stop_reason, params, start, backend, out, output)
    columns = ([spec.name, *WALKING_COLUMNS] if walking else
               [spec.name, *CSV_COLUMNS, *(ENERGY_COLUMNS if "apex_map_slope" in rows[0] else ())])
    figures = {} if fig is None else figure_files({FIGURE: fig}, output)
    # summary.json names its files relative to its folder (a results folder moves with its checkout); the
    # --json printout names them where they are
    saved = {**summary, "files": [os.path.relpath(f, out) for f in summary["files"]]}
    written = write_files(out, {FILES[0]: csv_text(rows, columns), **figures, FILES[1]: json_text(saved)})
    if args.json:
        print_json(summary["kind"], {**summary, "rows": rows}, args)
    else:
        n = len(result.special_points)
        print(f"{len(result.points)} verified gaits, {n} special point{'' if n == 1 else 's'}; {stop_reason}")
        for s in result.special_points:
            at = (f"|lambda| {s.gait.max_eigenvalue_modulus:.9f}" if s.torque is None else
                  f"torque {s.torque:.6g} N m")
            print(f"  {s.type:28s} {spec.name} = {s.parameter_value / spec.factor:.8g} {unit}, {at} "
                  f"({s.description})")
        for path in written:
            print(path)
    if not result.reached_target:
        raise IncompleteResultError(
            f"the target {spec.name} = {to_cli:g} {unit} was not reached: {stop_reason}; "
            f"the {len(result.points)} verified gaits found are written to {str(args.out)!r}")
    return 0


def _outputs(args, result, spec, unit, stop_reason, params, start, backend, out, output):
    """``(rows, summary, figure)`` of a followed family: the parameter by its canonical name and in its unit (a
    walking family: schema ``"walking_family"``, no figure: None)."""
    from ..provenance import provenance
    from ..schema import parameters_record
    from .arguments import command_line

    value_factor = 1.0 / spec.factor
    rows = result_rows(result, value_factor=value_factor)
    for r in rows:
        r[spec.name] = r.pop("value")
    walking = isinstance(start, WalkingGait)
    fig = None if walking else bifurcation_figure(result, value_factor=value_factor, xlabel=f"{spec.name} ({unit})")
    summary = {
        "kind": "walking_family" if walking else "family",
        "parameter": spec.name,
        "unit": unit,
        "start_value": result.start_value * value_factor,
        "target": result.target * value_factor,
        "reached_target": result.reached_target,
        "stop_reason": stop_reason,
        "points": len(result.points),
        "rejected_steps": result.rejected_steps,
        "backend": backend,
        "max_residual": max(p.gait.residual for p in result.points),
        # every point is a verified gait; re-checked here on what the table holds
        "all_points_verified": all(math.isfinite(p.gait.residual)
                                   and p.gait.residual <= GaitOptions().residual_tolerance for p in result.points),
        "start_parameters": parameters_record(params, result.points[0].gait.equations.model.damping_model),
        "start_speed": start.speed,
        **({} if start.energy is None else {"start_energy": start.energy}),
        "special_points": [
            walking_special_record(s, value_factor=value_factor) if walking else
            {"type": s.type, "parameter_value": s.parameter_value * value_factor, "torque": s.torque,
             "positive_work": s.gait.positive_work, "arclength": s.arclength, "located": s.located,
             "max_multiplier": s.gait.max_multiplier, "regulated_max_multiplier": s.gait.regulated_max_multiplier,
             "between_points": list(s.interval), "description": s.description}
            for s in result.special_points
        ],
        "wall_time": result.wall_time,
        "files": [str(out / f) for f in (FILES[0], *(() if walking else figure_names(FIGURE, output)), FILES[1])],
        "provenance": provenance(command_line(args)),
    }
    return rows, summary, fig


