"""Many solves in lock step: the steps of each, stated once (:func:`~hipslip_casadi.gait.backend.solve_steps`),
driven together, each round one batch of each kind of call.

A solve's steps ask for backend calls (:class:`~hipslip_casadi.gait.homotopy.Call`: a Newton solve, an
evaluation, a residual, the verification) and are sent each one's result. :func:`drive_lanes` runs many
such steps at once: each round it takes the call every unfinished one asks for, makes the calls of one kind
and one backend together where the backend has lanes (a :class:`~hipslip_casadi.gait.verification.LaneBackend`:
``solve_lanes``, ``evaluate_lanes``, ``residual_lanes``; the verification by
:func:`~hipslip_casadi.gait.verify_lanes`) and one by one otherwise, and hands each result (or exception) back
to the steps that asked. A lane's values are those of the one-lane call (the protocol's rule), so each solve
takes the steps, and ends with the result or the error, it has alone (``tests/test_lockstep.py``); only the
wall times differ.
"""

from __future__ import annotations

from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

from .equations import GaitEquations
from .homotopy import Call, Steps
from .verification import LaneBackend, verify_lanes

__all__ = ["drive_lanes"]

#: The call kinds a lane backend makes together.
_BATCHED = ("solve", "evaluate", "residual", "verify")


def drive_lanes(items: Sequence[Steps]) -> List[Any]:
    """Run every steps of ``items`` in lock step; each one's return value, or the exception it ended with (a
    solve's GaitNotFoundError is its failure), in the order of ``items``.

    Parameters
    ----------
    items : sequence
        Generators of steps (e.g. :func:`~hipslip_casadi.gait.backend.solve_steps`, or a generator that runs several of
        them in turn with ``yield from``); the calls of one kind on one backend object (one per set of
        options) are made together.
    """
    results: List[Any] = [None] * len(items)
    pending: Dict[int, Call] = {}
    for k, steps in enumerate(items):
        _advance(k, steps, None, None, pending, results)
    while pending:
        groups: Dict[Tuple[Any, ...], List[int]] = {}
        for k, call in pending.items():
            groups.setdefault(_group(call), []).append(k)
        answers: Dict[int, Tuple[Any, Any]] = {}
        for key, ks in groups.items():
            answers.update(_make(pending[ks[0]].backend, key[0], [pending[k] for k in ks], ks))
        pending = {}
        for k, (value, error) in answers.items():
            _advance(k, items[k], value, error, pending, results)
    return results


def _advance(k: int, steps: Steps, value: Any, error: Any, pending: Dict[int, Call], results: List[Any]) -> None:
    """Send ``value`` (or throw ``error``) into item ``k``'s steps: its next call goes to ``pending``, its end to
    ``results``."""
    try:
        pending[k] = steps.send(value) if error is None else steps.throw(error)
    except StopIteration as stop:
        results[k] = stop.value
    except Exception as err:  # the steps ended with it (an interrupt, BaseException, stops them all)
        results[k] = err


def _group(call: Call) -> Tuple[Any, ...]:
    """The calls made together: of one kind, one backend object and the same options of the call."""
    backend = call.backend
    if call.kind not in _BATCHED or not _has_lanes(type(backend)) or (
            call.kind == "verify" and not isinstance(backend.equations, GaitEquations)) or (
            call.kind == "solve" and set(call.kwargs) - {"check", "tolerance"}):  # e.g. a Newton matrix handed on
        return ("one", id(call))
    if call.kind == "solve":
        return ("solve", id(backend), bool(call.kwargs.get("check", True)), call.kwargs.get("tolerance"))
    return (call.kind, id(backend))


#: Whether a backend class is a :class:`LaneBackend`, by class (a protocol's isinstance is slow).
_LANE_CLASSES: Dict[type, bool] = {}


def _has_lanes(cls: type) -> bool:
    """Whether a backend class is a :class:`LaneBackend` (asked once a class)."""
    if cls not in _LANE_CLASSES:
        _LANE_CLASSES[cls] = issubclass(cls, LaneBackend)
    return _LANE_CLASSES[cls]


def _make(backend: Any, kind: str, calls: List[Call], ks: List[int]) -> Dict[int, Tuple[Any, Any]]:
    """``{item: (value, None) or (None, exception)}`` of ``calls`` (one group), made together where they can be."""
    if kind == "one" or len(calls) == 1:  # a lane of one costs more than the call itself
        out: Dict[int, Tuple[Any, Any]] = {}
        for k, call in zip(ks, calls):
            try:
                out[k] = (call.fn(*call.args, **call.kwargs), None)
            except Exception as err:
                out[k] = (None, err)
        return out
    if kind == "verify":
        params = [c.args[1] for c in calls]
        got = verify_lanes(backend, params, [c.args[2] for c in calls], np.array([c.args[3] for c in calls], float),
                           statuses=[c.kwargs["status"] for c in calls],
                           iterations=[c.kwargs["iterations"] for c in calls],
                           steps=[c.kwargs["steps"] for c in calls], t_starts=[c.kwargs["t_start"] for c in calls])
        return {k: ((None, g) if isinstance(g, Exception) else (g, None)) for k, g in zip(ks, got)}
    W = np.array([c.args[0] for c in calls], float)
    P = np.array([c.args[1] for c in calls], float)
    S = np.array([c.args[2] for c in calls], float)
    if kind == "solve":
        got = backend.solve_lanes(W, P, S, check=bool(calls[0].kwargs.get("check", True)),
                                  tolerance=calls[0].kwargs.get("tolerance"))
        return {k: ((None, g) if isinstance(g, Exception) else (g, None)) for k, g in zip(ks, got)}
    if kind == "evaluate":
        return {k: (out, None) for k, out in zip(ks, backend.evaluate_lanes(W, P, S))}
    R = backend.residual_lanes(W, P, S)
    return {k: ({"residual": R[j]}, None) for j, k in enumerate(ks)}
