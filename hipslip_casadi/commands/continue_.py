"""``hipslip continue``: pseudo-arclength continuation of a gait family in one parameter.

    hipslip continue --parameter speed --to 1.5 --stiffness 15000 --out results/continuation-example

Starts from ``solve_gait(params, speed)`` for the gait options (as for
``hipslip solve``; with ``--backend compiled`` from ``solve_gait(..., backend="compiled")`` and on
the compiled backend throughout), follows the family with
:func:`hipslip_casadi.continuation.continue_gait` and writes, atomically and
only after every gait is verified, ``continuation.csv`` (one row per point and
per located special point), ``bifurcation.png`` (torque and positive work
against the parameter; stable solid, unstable dashed, special points marked)
and ``summary.json`` (schema ``"family"``: special points, stop reason, provenance;
``--json`` prints the same object with the rows of the CSV).

Exit 0 when the family reaches ``--to``. When it stops before (a fold, the end
of the family, ``--points``), the verified part of the family is still written
and the command exits 1 with one line saying where it stopped and why.
"""

from __future__ import annotations

import math
import re

from ..continuation import (
    COMPILED_STEPS,
    CSV_COLUMNS,
    PARAMETERS,
    ContinuationOptions,
    continue_gait,
    parameter_value,
    result_rows,
)
from ..exceptions import HipSlipError, IncompleteResultError, ParameterError
from ..gait.options import GaitOptions
from ..io import check_new_output, csv_text, figure_png_bytes, json_text, write_files
from ..presentation import bifurcation_figure
from ..validation import check_count, check_real, did_you_mean

#: CLI parameter names -> (Python parameter, factor from CLI units to SI, CLI unit, column name).
CLI_PARAMETERS = {
    "speed": ("speed", 1.0, "m/s", "speed"),
    "gravity": ("gravity", 1.0, "m/s^2", "gravity"),
    "mass": ("mass", 1.0, "kg", "mass"),
    "stiffness": ("stiffness", 1.0, "N/m", "stiffness"),
    "relative-stiffness": ("relative_stiffness", 1.0, "(dimensionless)", "relative_stiffness"),
    "damping": ("damping", 1.0, "Ns/m^2 (bilinear) or Ns/m (linear)", "damping"),
    "landing-angle-deg": ("landing_angle", math.pi / 180.0, "deg", "landing_angle_deg"),
    "leg-length": ("leg_length", 1.0, "m", "leg_length"),
}
DEFAULT_OUT = "results/continuation"
#: Largest --points. A point costs about 12 ms (2,000 points of a speed family: 25 s), so the longest
#: run takes about 2 minutes; 100,000 (the former limit) was half an hour that looked like a hang.
MAX_POINTS = 10_000
FILES = ("continuation.csv", "bifurcation.png", "summary.json")


def add_arguments(parser):
    """The options of ``hipslip continue``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``hipslip continue`` subparser the options are added to.
    """
    from .arguments import add_backend_argument, add_gait_arguments, add_json_argument, add_output_arguments

    parser.add_argument("--parameter", metavar="NAME", required=True,
                        help=f"continuation parameter: one of {', '.join(CLI_PARAMETERS)}")
    parser.add_argument("--to", metavar="VALUE", required=True,
                        help="end value of the parameter (its CLI unit: m/s, m/s^2, kg, N/m, -, Ns/m^2, deg, m)")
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
    add_output_arguments(parser, DEFAULT_OUT, "family (continuation.csv, bifurcation.png, summary.json)")
    add_json_argument(parser, "family")


def _cli_parameter(text):
    key = str(text).strip().lower().replace("_", "-")
    if key == "landing-angle":
        raise ParameterError("parameter landing-angle is given in degrees on the command line: use landing-angle-deg")
    if key not in CLI_PARAMETERS:
        raise ParameterError(f"parameter must be one of {', '.join(CLI_PARAMETERS)}; got {text!r}"
                             f"{did_you_mean(key, CLI_PARAMETERS)}")
    return key


_NUMBER = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"


def _cli_text(text, name, si_unit, key, factor, cli_unit):
    """``text`` of the continuation (the parameter in SI units, Python names) in command-line words."""
    def value(m):
        return f"{key} = {float(m.group(1)) / factor:.8g} {cli_unit}"

    text = re.sub(rf"\b{re.escape(name)} = {_NUMBER} {re.escape(si_unit)}", value, text)
    text = text.replace("FastOptions.steps", "--steps")
    return re.sub(r"\bmax_points = (\d+)", r"--points \1", text)


def run(args):
    """Run ``hipslip continue``; IncompleteResultError (exit 1, the family written) when the target is not reached.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    from ..schema import parameters_record
    from ..backends import solve_gait
    from ..provenance import provenance
    from .arguments import backend_choice, backend_options, command_line, gait_inputs, model_from_args, print_json

    key = _cli_parameter(args.parameter)
    name, factor, cli_unit, column = CLI_PARAMETERS[key]
    si_unit, low, high, low_open = PARAMETERS[name]
    to_cli = check_real("to", args.to, cli_unit, low=low / factor, high=high / factor, low_open=low_open, text=True)
    to = to_cli * factor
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
    params, speed = gait_inputs(args)
    if name == "damping":
        cli_unit = "Ns/m^2" if params.damping_model == "bilinear" else "Ns/m"
    model = model_from_args(args)
    start_value = parameter_value(params, speed, name, model)
    if to == start_value:
        raise ParameterError(f"to must differ from the start value {key} = {start_value / factor:g} {cli_unit}")
    out = check_new_output(args.out, force=args.force)  # before the continuation, not after

    start = solve_gait(params, speed, options=solver, backend=backend, model=model)
    try:
        result = continue_gait(start, name, to, max_points=points, step=step, options=options, backend=backend)
    except HipSlipError as err:  # the message in command-line units and words
        err.args = (_cli_text(str(err), name, si_unit, key, factor, cli_unit),)
        raise
    stop_reason = _cli_text(result.stop_reason, name, si_unit, key, factor, cli_unit)

    value_factor = 1.0 / factor
    rows = result_rows(result, value_factor=value_factor)
    for r in rows:
        r[column] = r.pop("value")
    csv = csv_text(rows, [column, *CSV_COLUMNS])
    fig = bifurcation_figure(result, value_factor=value_factor, xlabel=f"{key} ({cli_unit})",
                             title=_title(result, params, speed, key))
    summary = {
        "kind": "family",
        "parameter": key,
        "unit": cli_unit,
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
        "start_parameters": parameters_record(params),
        "start_speed": speed,
        "special_points": [
            {"type": s.type, "parameter_value": s.parameter_value * value_factor, "torque": s.torque,
             "positive_work": s.gait.positive_work, "arclength": s.arclength, "located": s.located,
             "max_multiplier": s.gait.max_multiplier, "regulated_max_multiplier": s.gait.regulated_max_multiplier,
             "between_points": list(s.interval), "description": s.description}
            for s in result.special_points
        ],
        "wall_time": result.wall_time,
        "files": [str(out / f) for f in FILES],
        "provenance": provenance(command_line(args)),
    }
    files = {FILES[0]: csv, FILES[1]: figure_png_bytes(fig), FILES[2]: json_text(summary)}
    written = write_files(out, files)
    if args.json:
        print_json("family", {**summary, "rows": rows}, args)
    else:
        print(f"{len(result.points)} verified gaits, {len(result.special_points)} special point(s); "
              f"{stop_reason}")
        for s in result.special_points:
            print(f"  {s.type:28s} {key} = {s.parameter_value * value_factor:.8g} {cli_unit}, "
                  f"torque {s.torque:.6g} N m ({s.description})")
        for path in written:
            print(path)
    if not result.reached_target:
        raise IncompleteResultError(
            f"the target {key} = {to_cli:g} {cli_unit} was not reached: {stop_reason}; "
            f"the {len(result.points)} verified gaits found are written to {str(args.out)!r}")
    return 0


def _title(result, params, speed, key):
    p = params
    c_unit = "N s/m²" if p.damping_model == "bilinear" else "N s/m"
    fixed = (f"m = {p.mass:g} kg, g = {p.gravity:g} m/s², k = {p.stiffness:g} N/m, c = {p.damping:g} {c_unit} "
             f"({p.damping_model}), β = {p.landing_angle_deg:g}°, $l_0$ = {p.leg_length:g} m, v = {speed:g} m/s")
    return (f"Gait family in {key}: {len(result.points)} verified gaits, {len(result.folds)} fold(s)\n"
            f"start: {fixed}")
