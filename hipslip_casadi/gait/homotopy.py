"""From a known gait to the requested one: natural-parameter continuation, shared by every backend.

A direct solve from a far start can land on another gait branch (for example,
from the nominal guess at 100/75 Newton finds a gait of 146 N m instead of the
family's). The solvers therefore walk from a start -- the model's reference
gait, or a neighbouring :class:`GaitResult` -- to the target along a straight
line in "path coordinates" (logarithms of the positive parameters and of the
speed; damping, angles and a model's signed parameters linearly, see
:attr:`hipslip_casadi.model.ParameterSpec.step_scale`), with a secant predictor
and step control. Every intermediate point is checked to be a running gait, so
a family is not followed onto solutions with negative flight time, and a step
that jumps to another branch is rejected.

The first step is predicted by the tangent of the start gait, ``w0 + lam
dw/dlambda`` with ``dw/dlambda = -J0^-1 dR/dlambda`` (its Jacobian dR/dw, memoised
by the backend from the start's verification, and the rate of the residual along
the path), not by the start itself. Where the walk is a single step (the target
within ``continuation_step``: no intermediate point is checked either way) that
step must also pass the jump rule against the tangent prediction, or it is taken
again from the start itself, as before. A target farther away is walked to;
its intermediate points are solved to :data:`INTERMEDIATE_TOLERANCE` only (they
are the predictors' bases and the running-gait checks' points). It is not solved
straight: unchecked, such a solve can cross a vanishing flight phase that the walk
stops at, and checking its path (on the cubic Hermite interpolant of its two ends)
costs as much as the walk.

The backend (see :mod:`hipslip_casadi.backends`) supplies ``solve(w0, p, speed,
check)``: one rootfinder or Newton solve of the gait equations, and
``evaluate(w, p, speed, jacobian)``.

The walk is stated once, as steps (:func:`find_unknowns_steps`): a generator that asks for each backend
call as a :class:`Call` and is sent its result (or thrown its exception). :func:`drive` makes the calls one
by one (:func:`find_unknowns` is that); :func:`hipslip_casadi.gait.lockstep.drive_lanes` makes the calls of
many such walks together, one batch of each kind (a backend with lanes), so each walk takes the same steps
as alone.
"""

from __future__ import annotations

import logging
import math
import time
import weakref
from typing import TYPE_CHECKING, Any, Callable, Dict, Generator, Mapping, NamedTuple, Optional, Tuple

import numpy as np

from ..exceptions import GaitNotFoundError, InvalidGaitError, NonConvergenceError, ParameterError, Remedy
from ..model import GaitModel
from ..parameters import Parameters
from ..validation import check_int
from .result import GaitGuess, GaitResult
from .walking import WalkingGait

if TYPE_CHECKING:  # the protocol module imports this one
    from .backend import GaitBackend

__all__ = ["find_unknowns", "find_unknowns_steps", "Call", "Steps", "drive", "check_continuation_limit",
           "PROGRESS_INTERVAL", "TANGENT_PREDICTOR", "INTERMEDIATE_TOLERANCE", "forget_reference_gaits"]

_log = logging.getLogger(__name__)
#: Seconds between progress messages of a long continuation.
PROGRESS_INTERVAL = 5.0
#: Scale of the jump test: a corrector step larger than 5% of |w| plus these (N m, m/s, m/s, s) is a branch jump.
_JUMP_SCALE = np.array([10.0, 0.1, 0.1, 0.01])
#: Convergence threshold of the intermediate points of a walk (max-norm of the residual, m/s and body weights):
#: they are the predictors' bases (an error of 1e-6 moves a secant prediction by ~1e-6, against prediction
#: errors of ~1e-2) and the running-gait checks' points (their flight time good to ~1e-7 s); the target is
#: solved to the solver's own tolerance.
INTERMEDIATE_TOLERANCE = 1e-6
#: Predict the first step by the start gait's tangent (False: by the start itself, the walk of before).
TANGENT_PREDICTOR = True
#: Path step of the difference that gives the tangent of a direct solve.
_TANGENT_STEP = 1e-3
#: The reference gait of each backend and start, solved once (a deterministic solve from a fixed guess).
_REFERENCE: "weakref.WeakKeyDictionary[Any, Dict[Any, Any]]" = weakref.WeakKeyDictionary()


class Call(NamedTuple):
    """A call the steps of a solve ask for: ``fn(*args, **kwargs)``, of the kind ``kind``, on ``backend``.

    Parameters
    ----------
    kind : str
        ``"solve"`` (``backend.solve``), ``"evaluate"`` (``backend.evaluate`` with the Jacobian),
        ``"residual"`` (``backend.evaluate`` with ``residual_only``) or ``"verify"``
        (:func:`hipslip_casadi.gait.verify` of a candidate ``backend`` solved): what a lock-step driver may make
        for many solves at once.
    backend : GaitBackend
        The backend it is made with.
    fn : callable
        What makes it alone (:func:`drive`).
    args : tuple
    kwargs : mapping
    """

    kind: str
    backend: Any
    fn: Callable[..., Any]
    args: Tuple[Any, ...]
    kwargs: Mapping[str, Any]


#: The steps of a solve: a generator yielding :class:`Call` objects, sent each one's result, returning its own.
Steps = Generator[Call, Any, Any]


def drive(steps: Steps) -> Any:
    """Run ``steps``, making each :class:`Call` it asks for when it asks (a call's exception is thrown into it);
    returns what the steps return, raises what they raise."""
    value: Any = None
    error: Optional[BaseException] = None
    while True:
        try:
            call = steps.send(value) if error is None else steps.throw(error)
        except StopIteration as stop:
            return stop.value
        value = error = None
        try:
            value = call.fn(*call.args, **call.kwargs)
        except BaseException as err:  # handed to the steps, which catch it or let it propagate
            error = err


def _solve_call(backend: "GaitBackend", *args: Any, **kwargs: Any) -> Call:
    return Call("solve", backend, backend.solve, args, kwargs)


def check_continuation_limit(value: Any) -> int:
    """Validate ``max_continuation_steps`` (an integer in [1, 1e6]) and return it.

    Parameters
    ----------
    value : int
        The number of solves; an int in [1, 1000000] (ParameterError otherwise).
    """
    return check_int("max_continuation_steps", value, 1, 10**6)


def forget_reference_gaits() -> None:
    """Forget the reference gaits solved so far (a benchmark that repeats a sequence times it afresh)."""
    _REFERENCE.clear()


def _to_path(model: GaitModel, p: np.ndarray, speed: float) -> np.ndarray:
    """Parameter vector and speed in the coordinates in which continuation steps are uniform."""
    coords = [math.log(v) if s.step_scale is None else v / s.step_scale for s, v in zip(model.parameter_specs, p)]
    return np.array([*coords, math.log(speed)])


def _from_path(model: GaitModel, s: np.ndarray) -> Tuple[np.ndarray, float]:
    values = []
    for spec, x in zip(model.parameter_specs, s[:-1]):
        if spec.step_scale is None:
            values.append(math.exp(x))
        else:
            v = x * spec.step_scale
            values.append(max(v, spec.low) if not spec.low_open else v)
    return np.array(values), math.exp(s[-1])


def _max_abs(r: Optional[np.ndarray]) -> float:
    """The max-norm of a residual for a debug line (NaN when the solver returned none)."""
    return float(np.abs(np.asarray(r, float)).max()) if r is not None else float("nan")


def _jump(w_new: np.ndarray, guess: np.ndarray, w: np.ndarray, scale: np.ndarray = _JUMP_SCALE) -> float:
    """The corrector's step from ``guess`` in jump radii (5% of |w| plus the equations' ``jump_scale``,
    :data:`_JUMP_SCALE` for the stance-flight unknowns)."""
    return float((np.abs(w_new - guess) / (np.abs(w) * 0.05 + scale)).max())


def _durations_positive(backend: "GaitBackend", w: np.ndarray) -> bool:
    """Whether the unknowns that are durations (the equations' ``duration_indices``) are positive."""
    return all(w[i] > 0 for i in backend.equations.duration_indices)


def _tangent(backend: "GaitBackend", p_from: np.ndarray, v_from: float, w_from: np.ndarray, s0: np.ndarray,
             s1: np.ndarray) -> Steps:
    """``dw/dlambda`` at the start (lambda in [0, 1] from s0 to s1), or None where it cannot be had.

    ``dR/dlambda`` by a one-sided difference over a path step of :data:`_TANGENT_STEP` (a predictor
    needs a few digits; the solver's integrator noise, ~1e-10, costs at most ~1e-7 of it).
    """
    delta = _TANGENT_STEP / float(np.abs(s1 - s0).max())
    try:
        start = yield Call("evaluate", backend, backend.evaluate, (w_from, p_from, v_from), {"jacobian": True})
        p_d, v_d = _from_path(backend.equations.model, s0 + delta * (s1 - s0))
        moved = yield Call("residual", backend, backend.evaluate, (w_from, p_d, v_d), {"residual_only": True})
        rate = (np.asarray(moved["residual"], float) - start["residual"]) / delta
        t = -np.linalg.solve(np.asarray(start["jacobian"], float), rate)
    except (GaitNotFoundError, np.linalg.LinAlgError):
        return None
    return t if np.isfinite(t).all() else None


def _direct(backend: "GaitBackend", w_from: np.ndarray, tangent: np.ndarray, p_to: np.ndarray,
            v_to: float) -> Steps:
    """The one step to the target from the tangent predictor; (w, r, status, it) or None if rejected."""
    guess = np.asarray(w_from, float) + tangent
    if not _durations_positive(backend, guess):
        return None
    try:
        w, r, status, it = yield _solve_call(backend, guess, p_to, v_to, check=False)
    except GaitNotFoundError:
        return None
    if not _durations_positive(backend, w) or _jump(w, guess, w_from, backend.equations.jump_scale) > 1.0:
        _log.debug("the one step to the target from the tangent predictor jumped: walking instead")
        return None
    if _log.isEnabledFor(logging.DEBUG):
        _log.debug("continuation in one step with %s (tangent predictor): %s iterations, residual %.3g",
                   backend.label, it, _max_abs(r))
    return w, r, status, it


def _continue(backend: "GaitBackend", p_from: np.ndarray, v_from: float, w_from: np.ndarray, p_to: np.ndarray,
              v_to: float) -> Steps:
    """Natural-parameter continuation: the first step from the tangent predictor, then a secant predictor.

    Returns (w, residual, status, iterations, steps).
    """
    model = backend.equations.model
    s0, s1 = _to_path(model, p_from, v_from), _to_path(model, p_to, v_to)
    dist = float(np.abs(s1 - s0).max())
    if dist == 0.0:
        w, r, status, it = yield _solve_call(backend, w_from, p_to, v_to, check=False)
        return w, r, status, it, 1
    h_max = min(1.0, backend.options.continuation_step / dist)
    tangent = (yield from _tangent(backend, p_from, v_from, w_from, s0, s1)) if TANGENT_PREDICTOR else None
    if tangent is not None and h_max == 1.0:
        direct = yield from _direct(backend, w_from, tangent, p_to, v_to)
        if direct is not None:
            return (*direct, 1)
        tangent = None  # rejected: the one step of before, from the start itself
    return (yield from _walk(backend, s0, s1, w_from, p_to, v_to, h_max, tangent))


def _walk(backend: "GaitBackend", s0: np.ndarray, s1: np.ndarray, w_from: np.ndarray, p_to: np.ndarray,
          v_to: float, h_max: float, tangent: Optional[np.ndarray]) -> Steps:
    """The walk from ``s0`` (the gait ``w_from``) to ``s1`` in path steps of at most ``h_max``, halved on a
    failure and grown by 1.5 on a success; returns (w, residual, status, iterations, steps)."""
    opts = backend.options
    model = backend.equations.model
    h = h_max
    lam, w = 0.0, np.asarray(w_from, float)
    lam_prev: float = 0.0
    w_prev: Optional[np.ndarray] = None
    total_it: Optional[int] = 0
    steps, best = 0, float("nan")
    solves, t_next = 0, time.perf_counter() + PROGRESS_INTERVAL
    r, status = None, "unknown"
    matrix = None  # the Newton matrix an intermediate point leaves for the next (a walk's own, never a stale one)
    while lam < 1.0:
        solves += 1
        if solves > opts.max_continuation_steps:
            raise NonConvergenceError(
                f"the continuation to the target needed more than max_continuation_steps = "
                f"{opts.max_continuation_steps} solves ({100 * lam:.1f}% of the way)",
                tried=f"{steps} continuation steps with {backend.label}", best_residual=best,
                remedy=Remedy("closer_start"))
        if time.perf_counter() > t_next:
            _log.info("continuation with %s: %.1f%% of the way after %d solves (step %.3g)", backend.label,
                      100 * lam, solves, h)
            t_next = time.perf_counter() + PROGRESS_INTERVAL
        lam_try = min(1.0, lam + h)
        if w_prev is not None:
            guess = w + (w - w_prev) * (lam_try - lam) / (lam - lam_prev)
        elif tangent is not None:
            guess = w + tangent * lam_try
        else:
            guess = w
        p_try, v_try = _from_path(model, s0 + lam_try * (s1 - s0))
        if lam_try == 1.0:
            p_try, v_try = np.asarray(p_to, float), float(v_to)
        try:
            w_new, r, status, it, matrix = yield from _step(backend, guess, p_try, v_try, lam_try < 1.0, matrix)
            if w_prev is not None and _jump(w_new, guess, w, backend.equations.jump_scale) > 1.0:
                raise NonConvergenceError("continuation step jumped to another branch")
            if not _durations_positive(backend, w_new):
                raise NonConvergenceError("a phase's duration (the stance time) became non-positive")
        except GaitNotFoundError as err:
            if err.best_residual == err.best_residual:
                best = err.best_residual if best != best else min(best, err.best_residual)
            _log.debug("continuation step to %.1f%% of the way rejected (%s: %s); step halved to %.3g",
                       100 * lam_try, type(err).__name__, getattr(err, "summary", err), h / 2.0)
            h /= 2.0
            if h < opts.min_continuation_step:
                raise _fold(backend, s0, s1, lam, err, steps, best) from None
            continue
        steps += 1
        if _log.isEnabledFor(logging.DEBUG):
            _log.debug("continuation step %d with %s: %.1f%% of the way (step %.3g), %s iterations, residual %.3g",
                       steps, backend.label, 100 * lam_try, h, it, _max_abs(r))
        total_it = None if it is None or total_it is None else total_it + int(it)
        lam_prev, w_prev, lam, w = lam, w, lam_try, w_new
        h = min(h * 1.5, h_max)
    return w, r, status, total_it, steps


def _step(backend: "GaitBackend", guess: np.ndarray, p: np.ndarray, speed: float, intermediate: bool,
          matrix) -> Steps:
    """One point of a walk: (w, residual, status, iterations, the Newton matrix it leaves for the next).

    An intermediate point is a checked running gait, converged as far as a predictor needs
    (:data:`INTERMEDIATE_TOLERANCE`, from the last point's Newton matrix); the target is solved in full.
    """
    if not intermediate:
        return (*(yield _solve_call(backend, guess, p, speed, check=False)), matrix)
    try:
        kw: Dict[str, Any] = {} if matrix is None else {"matrix": matrix}
        w, r, status, it = yield _solve_call(backend, guess, p, speed, check=True, tolerance=INTERMEDIATE_TOLERANCE,
                                             **kw)
    except (NonConvergenceError, InvalidGaitError):  # stalled or not running: the full solve decides
        if not backend.quick_intermediate:
            raise  # the backend's solve was the full one already
        w, r, status, it = yield _solve_call(backend, guess, p, speed, check=True)
    return w, r, status, it, backend.last_matrix


def _fold(backend: "GaitBackend", s0: np.ndarray, s1: np.ndarray, lam: float, last: GaitNotFoundError,
          steps: int, best: float) -> NonConvergenceError:
    """The failure of a walk whose step fell below ``min_continuation_step`` at ``lam`` (a fold or the end of
    the family), naming the moving parameters there and the last step's failure."""
    model = backend.equations.model
    here, v_here = _from_path(model, s0 + lam * (s1 - s0))
    moving = [f"{name}={val:.6g}"
              for name, val, a, b in zip((*model.parameter_names, backend.equations.given), [*here, v_here], s0, s1)
              if a != b]
    return NonConvergenceError(
        f"the gait family could not be followed past {', '.join(moving)} "
        f"({100 * lam:.1f}% of the way from the start to the target: a fold or the end of the family)",
        last_error=last, remedy=Remedy("closer_start"),
        tried=f"{steps} continuation steps with {backend.label}", best_residual=best)


def find_unknowns(backend: "GaitBackend", params: Parameters, speed: float,
                  initial_guess: Optional[Any]) -> Tuple[np.ndarray, str, Optional[int], int]:
    """The unknowns (tau, vx, vy, T_s) of a gait, before verification (every backend): :func:`find_unknowns_steps`
    with each backend call made when asked (:func:`drive`).

    Parameters
    ----------
    backend, params, speed, initial_guess
        As in :func:`find_unknowns_steps`.
    """
    return drive(find_unknowns_steps(backend, params, speed, initial_guess))


def find_unknowns_steps(backend: "GaitBackend", params: Parameters, speed: float, initial_guess: Optional[Any]
                        ) -> Steps:
    """The steps of :func:`find_unknowns`: the unknowns (tau, vx, vy, T_s) of a gait, before verification, with
    each backend call asked for as a :class:`Call` (see the module docstring).

    ``initial_guess``: None (continue from the model's reference gait), a
    :class:`GaitResult` (continue from it) or a :class:`GaitGuess` (one direct
    solve). Returns (w, status, iterations, rootfinder solves).

    Parameters
    ----------
    backend : GaitBackend
        The backend whose ``solve`` takes each step.
    params : Parameters
        The target parameters (validated by the model).
    speed : float
        The target speed (m/s).
    initial_guess : None, GaitResult or GaitGuess
        Where to start (above); a GaitResult of other equations (another model or damping law) raises
        ParameterError.
    """
    equations = backend.equations
    model = equations.model
    p = model.vector(params)
    if isinstance(initial_guess, GaitGuess):
        w, _, status, it = yield _solve_call(backend, initial_guess.vector(), p, speed, check=False)
        return w, status, it, 1
    if initial_guess is None:
        # a model of before the energy could be given overrides reference_start() without an argument
        ref_params, ref_speed, ref_guess = (model.reference_start() if equations.given == "speed"
                                            else model.reference_start(equations.given))
        p0, v0 = model.vector(ref_params), ref_speed
        known = _REFERENCE.setdefault(backend, {})
        key = (p0.tobytes(), float(v0), tuple(float(v) for v in ref_guess))
        if key not in known:
            known[key] = yield _solve_call(backend, np.array(ref_guess, float), p0, v0)
        w0, _, status, it0 = known[key]
    elif isinstance(initial_guess, (GaitResult, WalkingGait)):
        if initial_guess.equations != equations:
            raise ParameterError(
                f"initial_guess is a gait of {initial_guess.equations.describe()}, not of {equations.describe()}; "
                "pass a GaitGuess to start across models (or damping laws)")
        w0, p0, v0, it0 = initial_guess.unknowns(), model.vector(initial_guess.parameters), initial_guess.target, 0
    else:
        raise ParameterError(
            f"initial_guess must be None, a GaitResult or a GaitGuess, got {type(initial_guess).__name__}"
        )
    w, _, status, it, steps = yield from _continue(backend, p0, v0, w0, p, speed)
    if it is not None and it0 is not None:
        it += int(it0)
    return w, status, it, steps
