"""``hipslip solve``: one verified periodic gait, as text or JSON."""

from __future__ import annotations

import argparse
import math

from ..backends import solve_gait
from ..gait import WalkingGait
from ..model import stored_model
from .arguments import (
    add_backend_argument,
    add_gait_arguments,
    add_json_argument,
    backend_choice,
    backend_options,
    gait_target,
    model_from_args,
    print_json,
)

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``hipslip solve``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``hipslip solve`` subparser the options are added to.
    """
    add_gait_arguments(parser)
    add_backend_argument(parser)
    parser.add_argument("--method", default=None,
                        help="how the CVODES backend solves: newton (default; Broyden updates between exact "
                             "Jacobians), kinsol, or ipopt (the equations as a bounded feasibility problem: "
                             "for a start far from the gait)")
    add_json_argument(parser, "gait")


def _title(g):
    """The model's name (the paper's model by its name) and its own parameters."""
    if stored_model(g.model) is None:  # the paper's model, of either damping law
        return "Hip-Actuated SLIP"
    own = ", ".join(f"{s.name} = {g.model.value(g.parameters, s.name):g} {s.unit}" for s in g.model.extra_parameters)
    return f"{g.model.name} model" + (f" ({own})" if own else "")


def _solve_text(g):
    p = g.parameters
    return "\n".join([
        f"{_title(g)} gait at {_target_text(g)} (verified, residual {g.residual:.1e})",
        f"  parameters    m = {p.mass:g} kg, g = {p.gravity:g} m/s^2, k = {p.stiffness:g} N/m "
        f"(Krel = {p.relative_stiffness:.2f}), c = {p.damping:g} ({g.model.damping_model}), l0 = {p.leg_length:g} m, "
        f"beta = {p.landing_angle_deg:g} deg",
        f"  torque        {g.torque:.4f} N m",
        f"  touchdown     v = ({g.touchdown_velocity[0]:.4f}, {g.touchdown_velocity[1]:.4f}) m/s, "
        f"v0 = {g.touchdown_speed:.4f} m/s, delta = {math.degrees(g.touchdown_angle):.3f} deg",
        f"  times         stance {g.stance_time:.4f} s, flight {g.flight_time:.4f} s, stride {g.stride_time:.4f} s",
        f"  step length   {g.step_length:.4f} m; peak vertical force {g.peak_vertical_force:.1f} N",
        f"  positive work {g.positive_work:.4f} J/stride, {g.positive_work_per_second:.2f} W, "
        f"{g.positive_work_per_metre:.3f} J/m",
        f"  energy        system {g.system_energy:.4f} J, damper {g.damper_dissipation:.4f} J, spring at liftoff "
        f"{g.spring_energy_at_liftoff:.4f} J",
        _stability_text(g),
        f"  solver        {g.solver} ({g.status}), {g.continuation_steps} solve(s), {1e3 * g.solve_time:.1f} ms",
    ])


def _target_text(g):
    """What the gait was solved at: its speed, or its energy (and the measured speed)."""
    if g.energy is None:
        return f"{g.speed:g} m/s"
    return f"energy {g.energy:g} J (speed {g.speed:.4f} m/s)"


def _stability_text(g):
    """The stability line: the open-loop and regulated maps, or at fixed energy the apex map's slope."""
    if g.apex_map_slope is not None:
        verdict = "self-stable" if abs(g.apex_map_slope) < 1 else "not self-stable"
        return (f"  stability     apex map slope {g.apex_map_slope:.4f} at fixed energy ({verdict}); the energy's "
                "multiplier is 1")
    return (f"  stability     max |multiplier| {g.max_multiplier:.4f} open loop ({'stable' if g.stable else 'unstable'}), "
            f"{g.regulated_max_multiplier:.4f} regulated ({'stable' if g.regulated_stable else 'unstable'})")


def run(args: argparse.Namespace) -> int:
    """Run ``hipslip solve``: the gait as text, or as one JSON object (schema ``"gait"``) with ``--json``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    params, target, given = gait_target(args)
    backend = backend_choice(args.backend)
    speed, energy = (target, None) if given == "speed" else (None, target)
    gait = solve_gait(params, speed, energy=energy, options=backend_options(backend, method=args.method),
                      backend=backend, model=model_from_args(args))
    walking = isinstance(gait, WalkingGait)
    if args.json:
        print_json("walking_gait" if walking else "gait", gait.to_dict(), args)
    else:
        print(_walking_text(gait) if walking else _solve_text(gait))
    return 0


def _walking_text(g):
    """A walking step as text: the phases' times, the section state and the return map's eigenvalues."""
    p = g.parameters
    (re, im), _ = g.eigenvalues
    return "\n".join([
        f"{g.equations.model.name} gait at energy {g.energy:g} J (speed {g.speed:.4f} m/s; verified, residual "
        f"{g.residual:.1e})",
        f"  parameters    m = {p.mass:g} kg, g = {p.gravity:g} m/s^2, k = {p.stiffness:g} N/m, l0 = {p.leg_length:g} "
        f"m, alpha0 = {p.landing_angle_deg:g} deg",
        f"  touchdown     v = ({g.touchdown_velocity[0]:.4f}, {g.touchdown_velocity[1]:.4f}) m/s, foot spacing "
        f"{g.foot_spacing:.4f} m",
        f"  times         double support {g.double_support_time:.4f} s, single support {g.single_support_time:.4f} s, "
        f"step {g.step_time:.4f} s",
        f"  apex          {g.apex_height:.4f} m, {g.apex_offset:+.1e} m ahead of the stance foot; peak vertical force "
        f"{g.peak_vertical_force:.1f} N",
        f"  stability     eigenvalues {re:.4f} +- {abs(im):.4f}i, |lambda| {g.max_eigenvalue_modulus:.4f} at fixed "
        f"energy ({'self-stable' if g.stable else 'not self-stable'})",
        f"  solver        {g.solver} ({g.status}), {g.continuation_steps} solve(s), {1e3 * g.solve_time:.1f} ms",
    ])
