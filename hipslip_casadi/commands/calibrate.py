"""``hipslip calibrate``: fit free parameters of the model to measured data (weighted least squares, exact
gradients; :func:`hipslip_casadi.calibration.calibrate`).

Exit 0 with the verified fit; 1 when there is none (the target is out of the model's reach, the fit did
not converge, a parameter is not identifiable), with the reason on one line; 2 on invalid input. With
``--json`` a fit the data reject (its chi-square too large for the target's uncertainties) is printed with
``accepted: false`` and ``rejected_because``; a failure without a fit prints the ``"error"`` object (its best
point in ``best``).
"""

from __future__ import annotations

import argparse
import math

from ..calibration import FREE_PARAMETERS, NORMALISATIONS, TARGETS, calibrate, check_normalisation
from ..exceptions import CalibrationError, ParameterError
from ..validation import check_choice, check_real
from ..parameters import Parameters
from ..vocabulary import resolve_parameter, vocabulary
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
                        help=f"comma-separated parameters to fit, from {', '.join(FREE_PARAMETERS)} (or an "
                             f"alias: {', '.join(a for n in FREE_PARAMETERS for a in vocabulary()[n].aliases)}) "
                             "(default relative_stiffness)")
    parser.add_argument("--normalisation", default="per-stride",
                        help=f"how the positive work is compared: one of {', '.join(NORMALISATIONS)} "
                             "(default per-stride, the paper's)")
    parser.add_argument("--start", metavar="NAME=VALUE,...", default="",
                        help="start values of the free parameters and values of the held ones (SI; the landing "
                             "angle as landing_angle_deg); default the paper's (c = 20,000, beta = 65 deg)")
    add_model_arguments(parser)
    add_json_argument(parser, "calibration")


def _fitted(text: str, model, what: str) -> tuple:
    """``(spec, quantity)`` of a name of ``--free`` or ``--start`` (any spelling of the vocabulary): its
    :class:`~hipslip_casadi.vocabulary.ParameterSpec` and the calibration's name of it (the landing angle for
    ``landing_angle_deg``, a view in degrees)."""
    vocab = vocabulary(model)
    among = [n for n, sp in vocab.items() if sp.si_name in FREE_PARAMETERS]
    spec = vocab[resolve_parameter(text, model, among=among, what=what)]
    return spec, spec.si_name


def _free(text: str, model) -> tuple:
    """The canonical names of ``--free``'s comma-separated parameters (calibrate() checks that it fits them)."""
    return tuple(_fitted(t, model, "free parameter")[1] for t in text.split(",") if t.strip())


def _start(text: str, model=None) -> dict:
    out = {}
    for item in (t.strip() for t in text.split(",") if t.strip()):
        name, sep, value = item.partition("=")
        if not sep:
            raise ParameterError(f"start must be NAME=VALUE pairs separated by commas, got {item!r}")
        spec, quantity = _fitted(name, model, "start parameter")
        box = FREE_PARAMETERS[quantity]
        # checked in the unit typed (a view in degrees against the box in degrees), then converted to SI
        out[quantity] = check_real(spec.name, value.strip(), spec.unit, low=box.low / spec.factor,
                                   high=box.high / spec.factor, low_open=False, high_open=False,
                                   text=True) * spec.factor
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
    normalisation = check_normalisation(args.normalisation)
    model = model_from_args(args)
    start = _start(args.start, model)
    own = model_settings(args, model)  # the model's own parameters, held through the fit
    try:
        r = calibrate(TARGETS[name](), _free(args.free, model), start=start or None, normalisation=normalisation,
                      base=Parameters(extra=tuple(own.items())) if own else None, model=model)
    except CalibrationError as err:  # a fit the data reject is still printed, as rejected (exit 1 as any failure)
        if args.json and err.fit is not None:
            print_json("calibration", {**err.fit.to_dict(), "accepted": False, "rejected_because": err.reason},
                       args)
        raise
    if args.json:
        print_json("calibration", {**r.to_dict(), "accepted": True}, args)
    else:
        print(_text(r))
    return 0
