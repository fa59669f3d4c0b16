"""``hipslip calibrate``: fit free parameters of the model to measured data (weighted least squares, exact
gradients; :func:`hipslip_casadi.calibration.calibrate`).

Exit 0 with the verified fit; 1 when there is none (the target is out of the model's reach, the fit did
not converge, a parameter is not identifiable), with the reason on one line; 2 on invalid input.
"""

from __future__ import annotations

import argparse
import math

from ..calibration import FREE_PARAMETERS, NORMALISATIONS, TARGETS, calibrate
from ..exceptions import ParameterError
from ..validation import check_choice, check_real
from ..parameters import Parameters
from .arguments import add_json_argument, add_model_arguments, model_from_args, model_settings, print_json

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``hipslip calibrate``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``hipslip calibrate`` subparser the options are added to.
    """
    parser.add_argument("--to", metavar="TARGET", required=True,
                        help=f"the data to fit: one of {', '.join(TARGETS)}")
    parser.add_argument("--free", metavar="NAMES", default="relative_stiffness",
                        help=f"comma-separated parameters to fit, from {', '.join(FREE_PARAMETERS)} "
                             "(default relative_stiffness)")
    parser.add_argument("--normalisation", default="per-stride",
                        help=f"how the positive work is compared: one of {', '.join(NORMALISATIONS)} "
                             "(default per-stride, the paper's)")
    parser.add_argument("--start", metavar="NAME=VALUE,...", default="",
                        help="start values of the free parameters and values of the held ones (SI; the landing "
                             "angle as landing_angle_deg); default the paper's (c = 20,000, beta = 65 deg)")
    add_model_arguments(parser)
    add_json_argument(parser, "calibration")


def _start(text: str) -> dict:
    out = {}
    for item in (t.strip() for t in text.split(",") if t.strip()):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise ParameterError(f"start must be NAME=VALUE pairs separated by commas, got {item!r}")
        if name == "landing_angle_deg":
            out["landing_angle"] = math.radians(check_real("landing_angle_deg", value.strip(), "deg", low=0.0,
                                                           high=90.0, text=True))
            continue
        check_choice("start parameter", name, (*FREE_PARAMETERS, "landing_angle_deg"))
        spec = FREE_PARAMETERS[name]
        out[name] = check_real(name, value.strip(), spec.unit, low=spec.low, high=spec.high, low_open=False,
                               high_open=False, text=True)
    return out


def _value(name, v, se=None):
    if name == "landing_angle":
        text = f"{math.degrees(v):.3f} deg"
        return text + (f" ± {math.degrees(se):.3f}" if se is not None else "")
    unit = FREE_PARAMETERS[name].unit.split(" ")[0]
    unit = "" if unit.startswith("(") else f" {unit}"
    return f"{v:.6g}" + (f" ± {se:.3g}" if se is not None else "") + unit


def _text(r) -> str:
    se, ci = r.standard_errors, r.confidence_intervals
    lines = [
        f"Calibration to {r.target.name} ({len(r.target.points)} points, {r.target.uncertainty_label}), positive "
        f"work {r.normalisation.replace('-', ' ')}",
        "  held                " + (", ".join(f"{n} = {_value(n, v)}" for n, v in r.fixed.items()) or "nothing"),
    ]
    for n in r.free:
        lo, hi = ci[n]
        if n == "landing_angle":
            lo, hi = math.degrees(lo), math.degrees(hi)
        lines.append(f"  {n:<20s}{_value(n, r.values[n], se[n])} (± 1 s.e.; 95%: {lo:.6g} to {hi:.6g})")
    lines += [
        f"  chi-square          {r.chi_square:.4g} on {r.degrees_of_freedom} degrees of freedom (reduced "
        f"{r.reduced_chi_square:.3g}, p = {r.p_value:.3g})",
        f"  verified            every condition re-solved from the reference gait: largest gait residual "
        f"{max(g.residual for g in r.gaits.values()):.1e}, predictions equal to the fit's within "
        f"{r.verification_difference:.1e} points",
        f"  solver              {r.iterations} iterations, {r.evaluations} solves of every condition, {r.compute_time:.1f} s",
        "  condition  quantity      value  uncert.   model  (model-value)/uncert.",
    ]
    for row in r.rows():
        lines.append(f"  {row['condition']:<10s} {row['quantity']:<12s} {row['value_percent']:6.1f} "
                     f"{row['uncertainty_percent']:7.1f} {row['prediction_percent']:7.2f} "
                     f"{row['normalised_residual']:+8.2f}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``hipslip calibrate``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_arguments`.
    """
    name = check_choice("target (--to)", args.to, TARGETS)
    normalisation = check_choice("normalisation", args.normalisation, NORMALISATIONS)
    start = _start(args.start)
    model = model_from_args(args)
    own = model_settings(args, model)  # the model's own parameters, held through the fit
    r = calibrate(TARGETS[name](), args.free, start=start or None, normalisation=normalisation,
                  base=Parameters(extra=tuple(own.items())) if own else None, model=model)
    if args.json:
        print_json("calibration", r.to_dict(), args)
    else:
        print(_text(r))
    return 0
