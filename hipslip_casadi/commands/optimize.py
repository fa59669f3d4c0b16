"""``hipslip optimize``: the optimal hip-torque profile of one periodic gait.

Prints the optimum (text, or one JSON object with ``--json``); with ``--out DIR``
also writes it as ``optimum.json`` (the same object, with provenance). Exit 0 with the verified optimum; 1 when no verified optimum exists (infeasible,
IPOPT not converged, re-simulation check failed), with the reason on one line;
2 on invalid input.
"""

from __future__ import annotations

from ..optimal_control import (
    OBJECTIVES,
    PROFILES,
    OptimalGaitProblem,
    solve_optimal_gait,
)
from ..validation import check_count, check_real
from ..io import check_new_output, json_text, write_files
from ..provenance import provenance
from .arguments import (
    add_gait_arguments,
    add_json_argument,
    LOGGER,
    add_output_arguments,
    command_line,
    gait_inputs,
    model_from_args,
    print_json,
)


def add_arguments(parser):
    """The options of ``hipslip optimize`` on ``parser`` (its argparse subparser): the gait's (as ``hipslip solve``)
    and the problem's: ``--intervals``, ``--profile``, ``--objective``,
    ``--torque-bound``, ``--min-flight-time``."""
    add_gait_arguments(parser)
    d = OptimalGaitProblem()
    parser.add_argument("--intervals", metavar="N", default=str(d.intervals),
                        help=f"number of stance intervals of the torque profile, 2-400 (default {d.intervals})")
    parser.add_argument("--profile", default=d.profile, help=f"one of {', '.join(PROFILES)} (default {d.profile})")
    parser.add_argument("--objective", default=d.objective,
                        help=f"one of {', '.join(OBJECTIVES)} (default {d.objective})")
    parser.add_argument("--torque-bound", metavar="NM", default=f"{d.torque_bound:g}",
                        help=f"|tau| <= NM N m (default {d.torque_bound:g})")
    parser.add_argument("--min-flight-time", metavar="S", default="0",
                        help="least flight time in s (default 0: the optimum may give up the aerial phase)")
    add_json_argument(parser, "optimum")
    add_output_arguments(parser, None, "optimum (optimum.json)")


def _problem(args):
    params, speed = gait_inputs(args)
    n = check_count("intervals", args.intervals, 2, 400, text=True)
    bound = check_real("torque_bound", args.torque_bound, "N m", low=0.0, high=1e5, text=True)
    t_f = check_real("min_flight_time", args.min_flight_time, "s", low=0.0, high=10.0, low_open=False, text=True)
    return OptimalGaitProblem(params=params, speed=speed, intervals=n, profile=args.profile,
                              objective=args.objective, torque_bound=bound, min_flight_time=t_f,
                              model=model_from_args(args))


def _text(g):
    p = g.problem
    tau = g.torque_profile.torque
    const = ("" if g.constant_torque_positive_work is None else
             f" (constant torque {g.constant_torque:.2f} N m: {g.constant_torque_positive_work:.4f} J, "
             f"{100 * g.work_saving:.2f}% saved)")
    nlp = "" if g.nlp_positive_work is None else f", {g.nlp_positive_work:.4f} J in the NLP"
    return "\n".join([
        f"Optimal hip torque ({p.objective}, {p.intervals} {p.profile} intervals, |tau| <= {p.torque_bound:g} N m) "
        f"at {p.speed:g} m/s",
        f"  positive work {g.positive_work:.4f} J/stride re-simulated{nlp}{const}",
        f"  torque        {min(tau):.2f} .. {max(tau):.2f} N m; int tau^2 dt {g.torque_squared:.2f} N^2 m^2 s",
        f"  touchdown     v = ({g.touchdown_velocity[0]:.4f}, {g.touchdown_velocity[1]:.4f}) m/s",
        f"  times         stance {g.stance_time:.4f} s, flight {g.flight_time:.4f} s, stride {g.stride_time:.4f} s"
        + ("" if g.has_flight_phase else " (no flight phase: a grounded gait)"),
        f"  verified      periodicity {g.periodicity_error:.1e} m/s, speed {g.speed_error:.1e} m/s, "
        f"liftoff F_y {g.liftoff_force_error:.1e} BW (first zero of eq 11), lowest dip of F_y "
        f"{'none' if g.min_vertical_force != g.min_vertical_force else f'{g.min_vertical_force:.3g} N'}",
        f"  IPOPT         {g.status}, {g.iterations} iterations, {g.ipopt_time:.2f} s (total {g.solve_time:.2f} s)",
    ])


def run(args):
    """Run ``hipslip optimize``: the optimum as text, or one JSON object (schema ``"optimum"``) with ``--json``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    problem = _problem(args)
    if args.out is not None:
        check_new_output(args.out, force=args.force)  # before the optimisation, not after
    g = solve_optimal_gait(problem)
    if g.note():
        LOGGER.warning("%s; ask for one with --min-flight-time", g.note())
    d = {"kind": "optimum", **g.to_dict(), "provenance": provenance(command_line(args))}
    written = write_files(args.out, {"optimum.json": json_text(d)}) if args.out is not None else []
    if args.json:
        print_json("optimum", d, args)
    else:
        print(_text(g))
        for f in written:
            print(f)
    return 0
