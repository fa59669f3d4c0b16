"""``hipslip simulate``: N strides from a touchdown, open loop or with a stride-to-stride torque regulator.

By default the start is the solver's fixed point (:func:`solve_gait`) with the
torque and the touchdown vy perturbed by ``--perturb`` (relative). Prints a
summary (or, with ``--json``, one JSON object of schema ``"simulation"``: the
strides, the inputs, the fixed point, provenance). Files are written only with
``--out DIR``: ``strides.csv``, ``simulation.json`` (the same object) and three
figures, once everything is computed, as one set.
"""

from __future__ import annotations

import math
import os

from ..backends.cvodes import solve_gait
from ..exceptions import ParameterError
from ..io import check_new_output, csv_text, json_text, write_files
from ..simulation import (
    DEFAULT_GAIN,
    REGULATORS,
    STRIDE_COLUMNS,
    check_touchdown_velocity,
    simulate,
    simulation_path,
    stance_forces,
)
from ..provenance import provenance
from ..validation import check_choice, check_count, check_real
from .arguments import (
    add_figure_arguments,
    add_gait_arguments,
    add_json_argument,
    add_output_arguments,
    command_line,
    figure_output,
    gait_inputs,
    model_from_args,
    print_json,
)

#: Largest --strides. The time and the figures grow with N: 10,000 strides take minutes and about half a GB;
#: ten times more (the former limit) would look like a hang.
MAX_STRIDES = 10_000


def add_arguments(parser):
    """The options of ``hipslip simulate`` on ``parser`` (its argparse subparser): the gait's (as ``hipslip solve``)
    and the simulation's: ``--strides``, ``--torque``, ``--touchdown-vx/-vy``,
    ``--regulator``, ``--gain``, ``--perturb``."""
    add_gait_arguments(parser)
    parser.add_argument("--strides", metavar="N", default="20",
                        help=f"number of strides, 1-{MAX_STRIDES} (default 20)")
    parser.add_argument("--torque", metavar="NM", default=None,
                        help="torque of the first stride with --regulator none or proportional; with solve, "
                             "the first guess of the per-stride torque solve (default: the fixed point's, perturbed)")
    parser.add_argument("--touchdown-vx", metavar="M/S", default=None,
                        help="first touchdown vx (with --touchdown-vy); > vy tan(beta): the leg compresses")
    parser.add_argument("--touchdown-vy", metavar="M/S", default=None, help="first touchdown vy < 0 (with --touchdown-vx)")
    parser.add_argument("--regulator", default="solve",
                        help="none (torque held), solve (paper's method, default) or proportional")
    parser.add_argument("--gain", metavar="G", default=None,
                        help=f"proportional gain, N m per m/s (default {DEFAULT_GAIN:g})")
    parser.add_argument("--perturb", metavar="FRACTION", default="0.05",
                        help="relative perturbation of the fixed point's torque and touchdown vy for the "
                             "default start (default 0.05)")
    add_output_arguments(parser, None, "simulation (strides.csv, simulation.json and the figures com_path, "
                                       "ground_force and speed_torque)")
    add_figure_arguments(parser)
    add_json_argument(parser, "simulation")


def _inputs(args):
    params, speed = gait_inputs(args)
    strides = check_count("strides", args.strides, 1, MAX_STRIDES, text=True)
    check_choice("regulator", args.regulator, REGULATORS)
    if args.gain is not None and args.regulator != "proportional":
        raise ParameterError(f"--gain applies only to --regulator proportional (regulator is {args.regulator!r})")
    gain = DEFAULT_GAIN if args.gain is None else check_real("gain", args.gain, "N m per m/s", low=0.0, high=1e6,
                                                             text=True)
    perturb = check_real("perturb", args.perturb, "(relative)", low=-0.5, high=0.5, low_open=False,
                         high_open=False, text=True)
    torque = None if args.torque is None else check_real("torque", args.torque, "N m", low=0.0, high=1e5, text=True)
    if (args.touchdown_vx is None) != (args.touchdown_vy is None):
        raise ParameterError("give both --touchdown-vx and --touchdown-vy, or neither")
    v = None
    if args.touchdown_vx is not None:  # before the fixed point's solve: an invalid start exits 2 at once
        v = check_touchdown_velocity(params, (args.touchdown_vx, args.touchdown_vy), text=True)
    figure_output(args)  # checked before any solve: a bad --format exits 2 at once
    if args.out is not None:
        check_new_output(args.out, force=args.force)  # before the simulation, not after
    return params, speed, strides, args.regulator, gain, perturb, torque, v


def run(args):
    """Run ``hipslip simulate``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    params, speed, n, regulator, gain, perturb, torque, v = _inputs(args)
    model = model_from_args(args)
    gait = solve_gait(params, speed, model=model)
    if torque is None:
        torque = gait.torque * (1.0 + perturb)
    if v is None:
        v = (gait.touchdown_velocity[0], gait.touchdown_velocity[1] * (1.0 + perturb))
    sim = simulate(params, n, v, torque, regulator=regulator, speed=speed, gain=gain, model=model)
    last = sim.strides[-1]
    summary = {
        "kind": "simulation",
        **sim.to_dict(),
        "inputs": {"speed": speed, "strides_requested": n, "regulator": regulator, "gain": gain, "perturb": perturb,
                   "start_torque": torque, "start_touchdown_vx": v[0], "start_touchdown_vy": v[1],
                   "first_stride_torque": sim.strides[0].torque},
        "fixed_point": gait.to_dict(),
        "last_stride": {"torque": last.torque, "torque_relative_to_fixed_point": last.torque / gait.torque - 1.0,
                        "touchdown_velocity_distance": math.hypot(last.touchdown_vx - gait.touchdown_velocity[0],
                                                                  last.touchdown_vy - gait.touchdown_velocity[1]),
                        "average_speed": last.average_speed},
        "files": [],
        "provenance": provenance(command_line(args)),
    }
    written = []
    if args.out is not None:
        from ..presentation import figure_files, force_figure, path_figure, speed_torque_figure

        path = simulation_path(sim)
        forces = stance_forces(params, sim.strides[-1], model=model)
        gait_forces = stance_forces(params, gait, model=model)
        drawn = figure_files({
            "com_path": path_figure(sim, path),
            "ground_force": force_figure(sim, forces, gait_forces),
            "speed_torque": speed_torque_figure(sim, gait),
        }, figure_output(args))
        names = ["strides.csv", "simulation.json", *drawn]
        # the file written beside them names them relative to its folder (a results folder moves with its
        # checkout); the --json printout names them where they are
        files = {"strides.csv": csv_text(sim.rows(), list(STRIDE_COLUMNS)),
                 "simulation.json": json_text({**summary, "files": names})}
        summary["files"] = [os.path.join(os.path.abspath(args.out), f) for f in names]
        files.update(drawn)
        written = write_files(args.out, files)
    if args.json:
        print_json("simulation", summary, args)
    else:
        print(f"{n} strides, regulator {regulator}: last torque {last.torque:.6f} N m "
              f"(fixed point {gait.torque:.6f} N m, {100 * (last.torque / gait.torque - 1):+.2e}%), "
              f"last average speed {last.average_speed:.6f} m/s")
        for f in written:
            print(f)
    return 0
