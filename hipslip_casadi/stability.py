"""Stability boundaries along one model parameter (e.g. the lowest damping that keeps a gait stable)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

from .backends import BackendSpec, backend_for, solve_gait
from .backends.compiled.options import FastOptions
from .backends.cvodes import SolverOptions
from .exceptions import GaitNotFoundError, ParameterError
from .gait import GaitResult
from .interrupts import check_interrupted
from .validation import check_choice, check_instance, check_real

__all__ = ["StabilityScan", "scan_stability"]


@dataclass(frozen=True)
class StabilityScan:
    """Result of :func:`scan_stability` for one gait family.

    Attributes
    ----------
    parameter : str
        The model parameter that was lowered.
    values : tuple of float
        Parameter values of the verified gaits of the scan, from the start downward
        (bisection points included, sorted descending).
    max_multiplier, regulated_max_multiplier : tuple of float
        max |multiplier| of each gait, open loop and regulated.
    open_loop_limit, regulated_limit : float
        Lowest value of the parameter down to which every gait of the family
        (from the start) is stable; located by bisection on max |multiplier| = 1
        when stability is lost. NaN if the start itself is unstable.
    open_loop_reason, regulated_reason : str
        Why the stable range ends: ``"stability"`` (a multiplier leaves the unit
        circle), ``"gait ends: ..."`` (no verified running gait below; the
        solver's reason) or ``"floor"`` (still stable at the scan's lower end).
    gait_limit : float
        Lowest value at which a verified gait was found.
    """

    parameter: str
    values: tuple
    max_multiplier: tuple
    regulated_max_multiplier: tuple
    open_loop_limit: float
    open_loop_reason: str
    regulated_limit: float
    regulated_reason: str
    gait_limit: float


def _open_ok(g):
    return g.max_multiplier < 1.0


def _regulated_ok(g):
    return g.regulated_max_multiplier < 1.0


_CRITERIA = (("open", _open_ok), ("regulated", _regulated_ok))


class _Scan:
    """The gaits of one scan, by parameter value, and how they are solved and bisected."""

    def __init__(self, start, parameter, tolerance, options, backend):
        self.start, self.parameter, self.tolerance = start, parameter, tolerance
        self.options, self.backend = options, backend
        self.gaits = {start.model.value(start.parameters, parameter): start}

    def solve(self, value, guess):
        """The verified gait at ``value`` of the parameter, from ``guess``, recorded (or GaitNotFoundError)."""
        start = self.start
        params = start.model.with_value(start.parameters, self.parameter, value)
        g = solve_gait(params, start.target, initial_guess=guess, options=self.options, equations=start.equations,
                       backend=self.backend)
        self.gaits[value] = g
        return g

    def bisect(self, hi_val, hi_gait, lo_val, is_ok):
        """Largest-interval bisection: hi is ok, lo is not; returns (limit, reason-of-failure at lo side)."""
        reason = None
        while hi_val - lo_val > self.tolerance:
            mid = 0.5 * (hi_val + lo_val)
            try:
                g = self.solve(mid, hi_gait)
            except GaitNotFoundError as err:
                check_interrupted(str(err))  # an interrupt is not where the family ends
                reason = f"gait ends: {err}"
                lo_val = mid
                continue
            if is_ok(g):
                hi_val, hi_gait = mid, g
            else:
                lo_val = mid
        return hi_val, reason

    def descend(self, top, floor, ratio):
        """Follow the family down from ``top`` in steps of ``ratio`` until both limits are found, the gait
        ends or ``floor`` is reached: (limits found, last value and gait, (value, reason) of the failure or
        None)."""
        limits = {}
        prev_val, prev = top, self.start
        for name, ok in _CRITERIA:
            if not ok(self.start):
                limits[name] = (math.nan, "start is unstable")
        value = top
        while value > floor and len(limits) < 2:
            value = max(value * ratio, floor)
            try:
                g = self.solve(value, prev)
            except GaitNotFoundError as err:
                check_interrupted(str(err))  # an interrupt is not where the family ends
                return limits, prev_val, prev, (value, str(err))
            for name, ok in _CRITERIA:
                if name not in limits and not ok(g):
                    lim, why = self.bisect(prev_val, prev, value, ok)
                    limits[name] = (lim, "stability" if why is None else why)
            prev_val, prev = value, g
        return limits, prev_val, prev, None


def scan_stability(start: GaitResult, parameter: str = "damping", *, floor: float, ratio: float = 0.95,
                   tolerance: float = 1.0, options: Optional[Union[SolverOptions, FastOptions]] = None,
                   backend: BackendSpec = None) -> StabilityScan:
    """Lower one parameter from a verified gait and locate where stability is lost.

    The family is followed downward by continuation in steps of ``ratio``
    (geometric); when the open-loop (or regulated) max |multiplier| crosses 1,
    or the gait ceases to exist, the crossing is bisected to ``tolerance``.

    Parameters
    ----------
    start : GaitResult
        The gait to start from (its parameter value is the top of the scan).
    parameter : str
        A positive parameter of the start's model: mass, gravity, stiffness,
        damping, leg_length, landing_angle, or one of the model's own.
    floor : float
        Lowest value to scan, > 0 and below the start value.
    ratio : float
        Step ratio in (0.5, 1).
    tolerance : float
        Absolute tolerance of the bisected limits, in the units of the parameter
        (e.g. 1 Ns/m^2 for damping; choose about 1e-4 rad for the landing angle).
    options : SolverOptions or FastOptions, optional
        Used for every gait of the scan; a :class:`~hipslip_casadi.FastOptions` scans with
        the compiled backend (default: the CVODES backend with :class:`SolverOptions()`).
    backend : str, GaitBackend or callable, optional
        The backend of every solve (:func:`hipslip_casadi.backend_for`); default the one ``options`` select.

    Returns
    -------
    StabilityScan
    """
    check_instance("start", start, GaitResult, "GaitResult (from solve_gait)")
    check_choice("parameter", parameter, start.model.parameter_names)
    top = start.model.value(start.parameters, parameter)
    if not top > 0:
        raise ParameterError(f"parameter {parameter!r} must be positive at the start to be lowered, got {top!r}")
    floor = check_real("floor", floor, f"(below the start's {parameter})", low=0.0, high=top)
    ratio = check_real("ratio", ratio, "", low=0.5, high=1.0)
    tolerance = check_real("tolerance", tolerance, f"(units of {parameter})", low=0.0, high=top)
    backend = backend_for(backend, options=options,
                          equations=start.equations)

    scan = _Scan(start, parameter, tolerance, options, backend)
    limits, prev_val, prev, failure = scan.descend(top, floor, ratio)
    gait_limit = prev_val
    if failure is not None:
        lim, _ = scan.bisect(prev_val, prev, failure[0], lambda g: True)
        gait_limit = lim
        for name in ("open", "regulated"):
            if name not in limits:
                limits[name] = (lim, f"gait ends: {failure[1]}")
    for name in ("open", "regulated"):
        if name not in limits:
            limits[name] = (prev_val, "floor")
    gaits = scan.gaits
    vals = sorted(gaits, reverse=True)
    return StabilityScan(
        parameter=parameter,
        values=tuple(vals),
        max_multiplier=tuple(gaits[v].max_multiplier for v in vals),
        regulated_max_multiplier=tuple(gaits[v].regulated_max_multiplier for v in vals),
        open_loop_limit=limits["open"][0],
        open_loop_reason=limits["open"][1],
        regulated_limit=limits["regulated"][0],
        regulated_reason=limits["regulated"][1],
        gait_limit=min(gait_limit, min(vals)),
    )
