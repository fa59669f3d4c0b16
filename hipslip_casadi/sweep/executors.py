"""Where the points are solved: the task a worker runs on one continuation chain, and the executors.

The executors run :func:`solve_task` inline, in a process pool or on a
dask.distributed cluster; the pool and Dask pickle the worker functions by
module path, so they stay module-level here.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import math
import multiprocessing
import os
import threading
import time
from typing import Any, Mapping, Optional, Tuple, Union

from ..exceptions import GaitNotFoundError, ParameterError, SweepError
from ..gait import GaitEquations, GaitResult, WalkingEquations, WalkingGait
from ..parameters import Parameters
from ..interrupts import check_interrupted
from .journal import RETRY_FIELD, gait_from_record, gait_record, pack_record, worker_identity

#: Seconds the Dask executor (``_Dask``) waits for the scheduler (connecting and checking it) before giving up.
SCHEDULER_TIMEOUT = 5.0

#: Environment variable for the tests only: seconds of sleep added to every point's solve, so that a
#: subprocess sweep is reliably still running when a test kills it. Unset (or 0) in normal use.
TEST_DELAY_ENV = "HIPSLIP_SWEEP_TEST_DELAY"


def delay_from_environment() -> float:
    """Seconds per point from :data:`TEST_DELAY_ENV` (0 when unset); ParameterError if it is not in [0, 10]."""
    text = os.environ.get(TEST_DELAY_ENV, "").strip()
    if not text:
        return 0.0
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 <= value <= 10.0:
        raise ParameterError(f"environment variable {TEST_DELAY_ENV} (test only) must be a number of seconds "
                             f"in [0, 10], got {text!r}")
    return value

# --------------------------------------------------------------------------- solving one point

_SOLVE_LOCK = threading.Lock()  # CasADi functions and captured_stderr are per process: one solve at a time


def _solver(backend):
    """The solve of a backend (its name; in this process also an object): :func:`hipslip_casadi.solve_gait` with
    the backend of :func:`hipslip_casadi.backend_for`."""
    from ..backends import solve_gait

    return functools.partial(solve_gait, backend=backend)


def _line_solver(backend, equations):
    """The line solve of the backend (:func:`hipslip_casadi.backends.line_solver`), or None (some 20 us a task)."""
    from ..backends import line_solver

    return line_solver(backend, equations=equations)


def _verifier(backend):
    """The verification of a candidate with a backend (:func:`hipslip_casadi.backends.verify_gait`): the check
    every solve of that backend ends with."""
    from ..backends import verify_gait

    return functools.partial(verify_gait, backend=backend)


def journal_candidate(rec):
    """What a journaled point hands on to its re-verification: None for a failure, else (unknowns, solver report).

    The unknowns are the record's (tau, vx, vy, T_s; a walking step's vx, vy, d, T_ds, T_ss), a candidate to
    verify; the solver report (status,
    iterations, continuation steps, solve time) says how that candidate was found: :func:`~hipslip_casadi.gait.verify`
    records such a report without trusting it, and a report of the wrong kind is replaced by "none given"
    (status ``"unverified"``, no iterations, 0 steps, solve time 0). Nothing else of the record is read.

    Parameters
    ----------
    rec : dict
        A point record of a journal (:func:`~hipslip_casadi.sweep.read_journal`, well-formed).
    """
    if rec["status"] != "ok":
        return None
    g = rec["gait"]
    if "foot_spacing" in g:  # a walking step (WalkingGait.unknowns)
        w = (*g["touchdown_velocity"], g["foot_spacing"], g["double_support_time"], g["single_support_time"])
    else:
        w = (g["torque"], *g["touchdown_velocity"], g["stance_time"])

    def count(v):
        return isinstance(v, int) and not isinstance(v, bool) and v >= 0

    status = g["status"] if isinstance(g["status"], str) else "unverified"
    iterations = g["iterations"] if count(g["iterations"]) else None
    steps = g["continuation_steps"] if count(g["continuation_steps"]) else 0
    t = rec["solve_time"]
    t = float(t) if isinstance(t, (int, float)) and not isinstance(t, bool) and 0 <= t < math.inf else 0.0
    return w, (status, iterations, steps, t)


#: The state of a point a task returns: solved (not journaled, or a journaled failure: nothing of it can be checked),
SOLVED = 0
#: a journaled gait that passed its verification again (published as the verification rebuilt it, not solved),
REVERIFIED = 1
#: or a journaled gait that failed its verification again, and was solved (or retried) instead.
REJECTED = 2


def _reverified(verify, candidate, params, speed, equations):
    """The GaitResult the verification builds from a journaled candidate at this point's parameters, or None.

    ``params`` and ``speed`` are the sweep's (its spec), never the record's; every number of the result is
    the verification's, only the solver report is the record's (:func:`journal_candidate`). A candidate that
    does not pass (an edited or damaged record, a gait whose residual only a polish brought below
    tolerance) gives None: the point is solved again.
    """
    w, (status, iterations, steps, solve_time) = candidate
    try:
        gait = verify(params, speed, w, equations=equations, status=status, iterations=iterations, steps=steps)
    except GaitNotFoundError as err:
        check_interrupted(str(err))
        return None
    except ParameterError:  # unknowns that are not a candidate (non-finite, a stance time <= 0)
        return None
    return dataclasses.replace(gait, solve_time=solve_time)


def prepare_backend(spec) -> None:
    """Import the backend's solver; for the compiled backend build (or load) its library once, here.

    Parameters
    ----------
    spec : SweepSpec
        Its ``backend`` and ``equations`` (its model, the damping law included) select the solver and library.

    Raises
    ------
    ParameterError
        The compiled backend cannot be imported.
    CompilationError
        Its library (and that of its step-doubling check) cannot be built or loaded.
    """
    from ..backends import backend_for

    # e.g. the compiled solve's library and its check's (CompilationError, a HipSlipError, if they cannot be built)
    backend_for(spec.backend, equations=spec.equations).prepare()


#: Smallest continuation step (fraction of the way) of a compiled-path point whose predecessor on its chain
#: failed (default 1e-4): it is continued from a farther success, across the region where the predecessor
#: failed, and its walk gives up there after a few halvings instead of some fourteen. On the 10,000-point
#: sweep of benchmarks/bench_sweep.py the 10 points after a failed predecessor that have a gait needed no
#: halving at all, and with this step the statuses and numbers of all 10,000 points are identical.
#: The CVODES path, the reference, keeps the fine walk (tests/test_sweep.py compares the two across the end
#: of the running region).
NEIGHBOUR_FAILED_MIN_STEP = 1.0 / 16.0
#: What a failure reason recorded under :data:`NEIGHBOUR_FAILED_MIN_STEP` adds.
NEIGHBOUR_FAILED_NOTE = ("; its predecessor on the sweep's continuation chain failed, so it was walked to with "
                         "steps of at least 1/16 of the way (solve it alone, e.g. hipslip solve, for a finer walk)")


@functools.lru_cache(maxsize=None)
def _neighbour_failed_options(backend, equations):
    """Extra solve arguments for a point whose predecessor failed: a coarser walk on a fast backend, none on the
    reference (:attr:`~hipslip_casadi.gait.GaitBackend.reference`).

    Made once a process (a task asked for them each time: options validated, 1000 times on the 10,000-point
    sweep); read only.
    """
    from ..backends import backend_for

    b = backend_for(backend, equations=equations)
    if b.reference:
        return {}
    return {"options": dataclasses.replace(b.options, min_continuation_step=NEIGHBOUR_FAILED_MIN_STEP)}


def _check_result(gait, backend, equations):
    """SweepError unless a solve returned the result of the sweep's equations: a GaitResult, a WalkingGait for
    walking equations (a backend that returns anything else is not trusted with a row)."""
    kind = WalkingGait if isinstance(equations, WalkingEquations) else GaitResult
    if not isinstance(gait, kind):
        raise SweepError(f"backend {backend!r} returned {type(gait).__name__}, not a {kind.__name__}")


def _line_run(points, journaled, warm):
    """The run of ``points`` up to the first journaled one that a line solves (empty for a run of one point or
    without a warm gait: the points are then solved one by one)."""
    run = []
    for pt in points:
        if pt[0] in journaled:
            break
        run.append(pt)
    return run if len(run) >= 2 and warm is not None else []


def _line_points(run, line, seconds):
    """``{point id: (its gait or None, seconds)}`` of a run solved as ``line`` in ``seconds`` (shared equally)."""
    out = {}
    for (pid, _, _), pt in zip(run, line.points):
        if pt.gait is None:
            check_interrupted(str(pt.error))  # a signal during the line: nothing of the task is returned
        out[pid] = (pt.gait, seconds / len(run))
    return out


def _line_gaits(solve_line, equations, points, journaled, warm):
    """``{point id: (its gait or None, seconds)}`` of the run of ``points`` up to the first journaled one, solved as
    one line by ``solve_line`` (the batched backend's, :func:`hipslip_casadi.backends.line_solver`) from ``warm``;
    empty (the points are then solved one by one) for a run of one point or without a warm gait.

    The line continues from the warm gait (``before``: not solved again), so every point of the run is a lane
    from the line's predictor. A point whose lane failed has None:
    :func:`solve_task` solves it as the compiled path would (from the last verified gait before it, coarsely after
    a failed predecessor), so the line loses no gait the point-by-point path finds.
    """
    run = _line_run(points, journaled, warm)
    if not run:
        return {}
    t0 = time.perf_counter()
    line = solve_line([p for _, p, _ in run], [v for _, _, v in run], before=warm)
    return _line_points(run, line, time.perf_counter() - t0)


def solve_tasks(tasks):
    """:func:`solve_task` of several line tasks (a tuple of :class:`SweepTask`), their first runs solved as lines
    together (:func:`hipslip_casadi.backends.line_solver` with ``several``: each round one batch of every line's next chunk, each
    line's gaits those it has alone); returns the tasks' entries one after the other and their hand-overs
    (the shape of one task's result, its points those of the tasks in turn).

    Parameters
    ----------
    tasks : tuple of SweepTask
        Tasks of one backend and equations.
    """
    from ..backends import line_solver

    first = tasks[0]
    solve_lines = line_solver(first.backend, equations=first.equations, several=True)
    lined = [None] * len(tasks)
    if solve_lines is not None:
        runs = [(i, _line_run(t.points, t.journaled, t.warm)) for i, t in enumerate(tasks) if t.line]
        runs = [(i, run) for i, run in runs if run]
        if runs:
            with _SOLVE_LOCK:
                t0 = time.perf_counter()
                lines = solve_lines([[p for _, p, _ in run] for _, run in runs], before=[tasks[i].warm for i, _ in runs],
                                    speeds=[[v for _, _, v in run] for _, run in runs])
                elapsed = time.perf_counter() - t0
            n = sum(len(run) for _, run in runs)
            for (i, run), line in zip(runs, lines):  # the lines' time shared equally over their points
                lined[i] = _line_points(run, line, elapsed * len(run) / n)
    entries, handed = [], {}
    for task, pre in zip(tasks, lined):
        e, h = solve_task(task, pre)
        entries += e
        handed.update(h)
    return entries, handed


def _lanes(backend, equations):
    """Whether the backend (its name) solves the equations' gaits in lanes too (a
    :class:`~hipslip_casadi.gait.LaneBackend`: several solves' calls made together)."""
    from ..backends import backend_for
    from ..gait.verification import LaneBackend

    return isinstance(backend_for(backend, equations=equations), LaneBackend)


def _solved_ahead(backend, equations, points, lined, warm, extra):
    """``{point id: (outcome, seconds)}`` of the run of ``points`` whose lanes failed in their line (the first, and
    the next ones ``lined`` holds without a gait), each
    solved alone from ``warm`` with ``extra`` as :func:`solve_task` solves it after a failed predecessor: all in
    lock step on a backend with lanes (:func:`~hipslip_casadi.gait.lockstep.drive_lanes`, each outcome the solve's
    alone: its gait, or the exception it raised); empty otherwise, or for a run of one.

    The outcomes hold while every point before stays without a gait (then its successors are solved from the same
    start, with the same options); :func:`solve_task` drops them at the first point that has one.
    """
    from ..backends import solve_gait_steps
    from ..gait.lockstep import drive_lanes

    run = [points[0]]  # its lane failed (the caller took it from lined)
    for pid, params, speed in points[1:]:
        if pid not in lined or lined[pid][0] is not None:
            break
        run.append((pid, params, speed))
    if len(run) < 2 or not _lanes(backend, equations):
        return {}
    t0 = time.perf_counter()
    steps = [solve_gait_steps(params, speed, initial_guess=warm, equations=equations, backend=backend, **extra)
             for _, params, speed in run]
    outcomes = drive_lanes(steps)
    share = (time.perf_counter() - t0) / len(run)
    return {pid: (outcome, share) for (pid, _, _), outcome in zip(run, outcomes)}


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """What a worker needs to solve one run of grid points (pickled to worker processes and Dask workers).

    Parameters
    ----------
    points : tuple of (int, Parameters, float)
        (point id, parameters, speed) of each point, each point's predecessor the one before it (the first
        one's is the warm start's chain).
    warm : GaitResult, WalkingGait or None
        The gait the first point is continued from; None: the package's reference gait.
    warm_id : int or None
        The point id of ``warm`` (None with it).
    backend : str
        The name of the backend that solves (:func:`hipslip_casadi.backends.backend_names`).
    equations : GaitEquations or WalkingEquations
        The gait equations of the sweep.
    delay : float
        Test-only sleep per point (s, :data:`TEST_DELAY_ENV`); default 0.
    handover : frozenset of int
        The points whose warm start is handed back (they have successors outside the run); default none.
    predecessor_failed : bool
        Whether the first point's predecessor failed (``warm`` is then an earlier success or None); default False.
    journaled : mapping
        ``{point id: journal_candidate(record)}`` of the points an earlier run journaled; default none.
    line : bool
        Whether a backend that solves lines solves this run as one (default True); False for a run of the
        sweep's spine, whose points are then solved one by one: where the spine is cut into tasks depends on
        the executor and the measured times, and its gaits (every line's warm start) must not.
    """

    points: Tuple[Tuple[int, Parameters, float], ...]
    warm: Optional[Union[GaitResult, WalkingGait]]
    warm_id: Optional[int]
    backend: str
    equations: Union[GaitEquations, WalkingEquations]
    delay: float = 0.0
    handover: frozenset = frozenset()
    predecessor_failed: bool = False
    journaled: Mapping[int, object] = dataclasses.field(default_factory=dict)
    line: bool = True


def solve_task(task: SweepTask, lined=None):
    """Solve a run of grid points along one continuation chain (in a worker process, a Dask worker or inline).

    ``task`` is a :class:`SweepTask`: its points are solved in order, each continued from the last
    success so far. Each point is
    continued from the last success so far (or from the reference gait when
    there is none); one whose predecessor failed, on the compiled path, with
    :data:`NEIGHBOUR_FAILED_MIN_STEP` (its failure reason then says so). A journaled gait is verified
    again instead, at the sweep's parameters (``_reverified``): the journal is a cache of candidates,
    never of results; one that does not pass, and a journaled failure, is solved as if it were not
    journaled, so a resumed sweep publishes what a fresh one would. On a backend that solves lines (the
    batched one, :func:`hipslip_casadi.backends.line_solver`) each run of points up to a journaled one of a
    line task (``task.line``) is solved first as one line (``_line_gaits``), and only the points without a gait there are solved as
    above; a point's seconds are then its share of the line's plus its own solve's. Returns (entries,
    hand-overs) with one entry (id, ok, seconds the task spent on it, its packed journal record, the record as
    a dict, its :data:`SOLVED`, :data:`REVERIFIED` or :data:`REJECTED` state) per point (the dict equals that
    packed record read back; for a journaled gait verified again, or a journaled point solved again, the
    parent decides whether the packed record replaces the journaled one), and the warm start (GaitResult or None,
    its id or None) after each point of ``task.handover`` and after the last point,
    by point id (the points with successors outside the run). A
    GaitNotFoundError is a recorded failure, unless it was really an interrupt
    (a signal arrived during the solve, or CasADi's reason names a
    KeyboardInterrupt): then :class:`~hipslip_casadi.interrupts.Interrupted`
    is raised and nothing of the task is returned, so an interrupt is never
    journaled as a failure. Any other exception propagates and stops the sweep.

    Parameters
    ----------
    task : SweepTask
        The run of points.
    lined : dict, optional
        ``{point id: (gait or None, seconds)}`` of its first run already solved as a line (:func:`solve_tasks`,
        with other tasks' lines); default None: solved here.
    """
    warm, warm_id, backend, equations, handover = task.warm, task.warm_id, task.backend, task.equations, task.handover
    pred_failed, journaled, delay, points = task.predecessor_failed, task.journaled, task.delay, task.points
    solve = _solver(backend)
    verify = _verifier(backend) if any(c is not None for c in journaled.values()) else None
    solve_line = _line_solver(backend, equations) if task.line else None
    entries: list = []  # (id, ok, seconds, packed record or None, record, state) per point
    handed: dict = {}  # point id -> (GaitResult or None, its id or None)
    # point id -> (its gait from the line or None, its share of the line's seconds): _line_gaits, or solve_tasks'
    lined = {} if lined is None else dict(lined)
    ahead: dict = {}  # point id -> (its solve's outcome, its share of the seconds): _solved_ahead
    with _SOLVE_LOCK:
        for k, (pid, params, speed) in enumerate(points):
            candidate = journaled.get(pid)
            if solve_line is not None and candidate is None and pid not in lined:
                lined = _line_gaits(solve_line, equations, points[k:], journaled, warm)
            line_gait, line_seconds = lined.pop(pid, (None, 0.0))
            t0 = time.perf_counter()
            gait = None if candidate is None else _reverified(verify, candidate, params, speed, equations)
            if gait is not None:
                rec = {"type": "point", "id": pid, "status": "ok", "failure_type": "", "failure_reason": "",
                       "warm_start": warm_id, "gait": gait_record(gait), "solve_time": gait.solve_time}
                entries.append((pid, True, time.perf_counter() - t0, pack_record(rec), rec, REVERIFIED))
                warm, warm_id, pred_failed = gait, pid, False
                if pid in handover:
                    handed[pid] = (warm, warm_id)
                continue
            if delay:
                time.sleep(delay)
            extra = _neighbour_failed_options(backend, equations) if pred_failed and line_gait is None else {}
            if extra and line_gait is None and pid not in ahead:  # failed lanes after a failure: solved together
                ahead = _solved_ahead(backend, equations, points[k:], lined, warm, extra)
            outcome, ahead_seconds = ahead.pop(pid, (None, 0.0))
            try:
                gait = line_gait
                if isinstance(outcome, BaseException):
                    raise outcome
                if outcome is not None:
                    gait = outcome
                elif gait is None:  # not solved in a line, or its lane failed there: solved alone
                    gait = solve(params, speed, initial_guess=warm, equations=equations, **extra)
            except GaitNotFoundError as err:
                check_interrupted(str(err))
                rec = {"type": "point", "id": pid, "status": "failed", "failure_type": type(err).__name__,
                       "failure_reason": str(err) + (NEIGHBOUR_FAILED_NOTE if extra else ""), "warm_start": warm_id,
                       "gait": None}
                gait = None
            else:
                _check_result(gait, backend, equations)
                rec = {"type": "point", "id": pid, "status": "ok", "failure_type": "", "failure_reason": "",
                       "warm_start": warm_id, "gait": gait_record(gait)}
            rec["solve_time"] = line_seconds + ahead_seconds + time.perf_counter() - t0
            entries.append((pid, gait is not None, rec["solve_time"], pack_record(rec), rec,
                            SOLVED if candidate is None else REJECTED))
            if gait is not None:
                warm, warm_id = gait, pid
                ahead = {}  # solved from the warm start before this one: not what its successors are solved from
            pred_failed = gait is None
            if pid in handover:
                handed[pid] = (warm, warm_id)
        if points:
            handed[points[-1][0]] = (warm, warm_id)
    return entries, handed


def draw_figures(job):
    """``figures(spec, rows, ref_index, heatmap)`` of ``job`` (that tuple): a sweep's figures drawn by a worker
    while the parent writes its rows (module-level: the pool and Dask pickle it by name)."""
    figures, spec, rows, ref_index, heatmap = job
    return dict(figures(spec, rows, ref_index, heatmap))


@dataclasses.dataclass(frozen=True)
class RetryTask:
    """Points without a gait to retry from other starts (the sweep's second pass; pickled like a SweepTask).

    Parameters
    ----------
    points : tuple of (int, Parameters, float, tuple, int)
        (point id, parameters, speed, starts, attempts before this round) of each point; ``starts`` are
        (gait record or None, its point id or None) in the order tried: a verified neighbour's
        :func:`~hipslip_casadi.sweep.gait_record`, or None for the package's reference gait (walked from as
        a point whose predecessor failed is, with :data:`NEIGHBOUR_FAILED_MIN_STEP` on a fast backend).
    backend : str
        The name of the backend that solves.
    equations : GaitEquations or WalkingEquations
        The gait equations of the sweep.
    round : int
        The retry round, from 1 (recorded with a recovered point).
    journaled : mapping
        ``{point id: (journal_candidate(record), record)}`` of the points an earlier run journaled as
        recovered in this round: verified again instead of solved; default none.
    """

    points: Tuple[Tuple[int, Parameters, float, tuple, int], ...]
    backend: str
    equations: Union[GaitEquations, WalkingEquations]
    round: int
    journaled: Mapping[int, Tuple[object, dict]] = dataclasses.field(default_factory=dict)


def retry_task(task: RetryTask):
    """Retry points without a gait, each from its starts in order: the first verified result wins.

    Each point is independent of the others (its starts were fixed by the parent before the round), so
    the result does not depend on how the points are grouped into tasks or where they run. On a backend with
    lanes (:class:`~hipslip_casadi.gait.LaneBackend`, the batched one) the points' solves run in lock step
    (:func:`~hipslip_casadi.gait.lockstep.drive_lanes`: each point's starts in turn, its gaits and failures those
    of the solves alone), else one after the other. A point an
    earlier run journaled as recovered in this round is verified again (as in :func:`solve_task`); one
    that does not pass is retried. Returns one entry (id, ok, seconds, packed journal record or None (no
    gait), the record or None, attempts in all, its :data:`SOLVED`, :data:`REVERIFIED` or :data:`REJECTED` state) per
    point: a recovered point's record carries
    ``{"round", "attempts"}`` under :data:`~hipslip_casadi.sweep.journal.RETRY_FIELD` and its winning
    start as ``warm_start``; a point still without a gait has no record (its failure stays as journaled).
    An interrupt is raised as in :func:`solve_task`; a point's seconds are its share of the lock-step solves.

    Parameters
    ----------
    task : RetryTask
        The points, their starts and the round.
    """
    from ..backends import solve_gait_steps
    from ..gait.homotopy import drive
    from ..gait.lockstep import drive_lanes

    verify = _verifier(task.backend) if task.journaled else None
    entries: dict = {}
    retried = []  # (pid, its attempts' steps, state)
    with _SOLVE_LOCK:
        for pid, params, speed, starts, before in task.points:
            t0 = time.perf_counter()
            if pid in task.journaled:
                candidate, jrec = task.journaled[pid]
                gait = _reverified(verify, candidate, params, speed, task.equations)
                if gait is not None:
                    again = {"type": "point", "id": pid, "status": "ok", "failure_type": "", "failure_reason": "",
                             "warm_start": jrec["warm_start"], "gait": gait_record(gait),
                             "solve_time": gait.solve_time, RETRY_FIELD: dict(jrec[RETRY_FIELD])}
                    entries[pid] = (pid, True, time.perf_counter() - t0, pack_record(again), again,
                                    again[RETRY_FIELD]["attempts"], REVERIFIED)
                    continue
            state = REJECTED if pid in task.journaled else SOLVED
            retried.append((pid, _attempts(solve_gait_steps, task, pid, params, speed, starts, before), state))
        t0 = time.perf_counter()
        if _lanes(task.backend, task.equations) and len(retried) > 1:
            outcomes = drive_lanes([steps for _, steps, _ in retried])
        else:
            outcomes = []
            for _, steps, _ in retried:
                try:
                    outcomes.append(drive(steps))
                except Exception as err:  # raised below, in the points' order, as one after the other would
                    outcomes.append(err)
                    break
        share = (time.perf_counter() - t0) / max(len(retried), 1)
        for (pid, _, state), outcome in zip(retried, outcomes):
            if isinstance(outcome, BaseException):
                raise outcome
            attempts, rec = outcome
            if rec is None:
                entries[pid] = (pid, False, share, None, None, attempts, state)
                continue
            rec["solve_time"] = share
            entries[pid] = (pid, True, share, pack_record(rec), rec, attempts, state)  # it replaces the failure's
    return [entries[pid] for pid, *_ in task.points]


def _attempts(solve_gait_steps, task, pid, params, speed, starts, before):
    """The steps of point ``pid``'s retry: a solve from each of its ``starts`` in turn until one is verified;
    returns (attempts in all, the recovery's record or None)."""
    attempts, rec = before, None
    for start, start_id in starts:
        attempts += 1
        if start is None:  # the reference gait, from afar: walked to as after a failed predecessor
            warm = None
            extra = _neighbour_failed_options(task.backend, task.equations)
        else:
            warm, extra = gait_from_record(start, task.equations), {}
        try:
            gait = yield from solve_gait_steps(params, speed, initial_guess=warm, equations=task.equations,
                                               backend=task.backend, **extra)
        except GaitNotFoundError as err:
            check_interrupted(str(err))
            continue
        _check_result(gait, task.backend, task.equations)
        rec = {"type": "point", "id": pid, "status": "ok", "failure_type": "", "failure_reason": "",
               "warm_start": start_id, "gait": gait_record(gait),
               RETRY_FIELD: {"round": task.round, "attempts": attempts}}
        break
    return attempts, rec


# --------------------------------------------------------------------------- executors


def _run_here(fn, arg):
    """``fn(arg)`` run in this process now, as a done Future (an interrupt propagates from here)."""
    fut = concurrent.futures.Future()
    try:
        fut.set_result(fn(arg))
    except Exception as err:  # handed to the caller through the future
        fut.set_exception(err)
    return fut


class _Inline:
    """Runs tasks in this process, synchronously (an interrupt propagates from :meth:`submit`)."""

    capacity = 1
    #: its tasks run in this process (a pool's and a cluster's elsewhere, beside it)
    in_process = True

    def submit(self, fn, arg, helped=False):
        return _run_here(fn, arg)

    def started(self):
        return True

    def ready(self):
        pass

    def release(self):
        pass

    def close(self, cancel=False):
        pass


#: Seconds between a worker's checks that the sweep's parent process is still there (a fallback: the
#: parent's death is noticed at once through the liveness pipe, see ``_worker_init``).
PARENT_CHECK_INTERVAL = 1.0


def _worker_init(lifeline, parent_pid, semaphores=(), started=None, warm=None, warmed=None):
    """Set up a worker process: signals, and exit as soon as the sweep's parent is gone; then ``warm()`` (a
    :class:`WarmUp`: the backend's libraries loaded before the first task comes, while the parent prepares),
    and a byte into the pipe ``warmed`` (a write end): how many bytes it holds is how many workers can take a
    task at once (until then the parent solves the sweep's first tasks itself, see :meth:`_Pool.submit`).

    Ctrl-C (SIGINT, sent to the whole process group by a terminal) is left to
    the parent, which stops the workers and keeps the journal consistent;
    SIGTERM keeps its default (the worker ends at once; its task is not
    journaled). ``lifeline`` is the read end of a pipe whose only write end
    is held by the parent: it reaches end-of-file when the parent exits, is
    killed (SIGKILL included) or closes it to stop the workers; a daemon
    thread then ends this process (``os._exit``), so no worker outlives its
    sweep. With the forkserver, a worker's parent process is the forkserver,
    not the sweep: ``os.getppid()`` would not tell.

    ``semaphores`` are the names of the pool's named semaphores (its queues' locks, :func:`_semaphore_names`).
    The parent unlinks them when it exits; a parent killed (SIGKILL) cannot, and multiprocessing's resource
    tracker then unlinks them and warns of "leaked semaphore objects" on the terminal. A worker that sees
    its parent gone does the parent's part instead (:func:`_release_semaphores`), once every worker of the
    pool has opened them: ``started`` is (read end, write end, number of workers) of a pipe into which
    each worker writes one byte here, after it opened them (a worker starting while its names are
    unlinked could not). Bytes never read: how many are in the pipe is how many workers started.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if started is not None:
        os.write(started[1].fileno(), b"w")

    def watch():
        stopped = False  # the parent stopped us on purpose: it is alive, and unlinks them itself when it exits
        try:
            while not lifeline.poll(PARENT_CHECK_INTERVAL):
                if not _pid_alive(parent_pid):
                    break
            else:
                stopped = lifeline.recv_bytes() == _STOP
        except (EOFError, OSError):
            pass
        if not stopped and semaphores and started is not None and _unread(started[0]) >= started[2] and \
                _parent_gone(parent_pid):
            _release_semaphores(semaphores)
        os._exit(1)  # the parent is gone (or stopped us): nobody will read a result

    threading.Thread(target=watch, name="hipslip-sweep-lifeline", daemon=True).start()
    if warm is not None:
        warm()
    if warmed is not None:
        os.write(warmed.fileno(), b"w")


@dataclasses.dataclass(frozen=True)
class WarmUp:
    """What a pool's worker loads as it starts, once its set-up is done: the sweep's backend for its equations
    (``backend_for(...).prepare()``, the libraries of the solve and its checks), so a worker's start overlaps
    the parent's own preparation instead of delaying its first task. A failure here is left to that first task
    to report (the same call raises there).

    Parameters
    ----------
    backend : str
        The backend's name.
    equations : GaitEquations or WalkingEquations
        The sweep's gait equations.
    """

    backend: str
    equations: Any

    def __call__(self) -> None:
        from ..backends import backend_for

        try:
            backend_for(self.backend, equations=self.equations).prepare()
        except Exception:  # the first task's own call raises it, where the sweep reports it
            pass


def _semaphore_names(pool):
    """Names of the named semaphores of a ProcessPoolExecutor (the locks of its call and result queues).

    Read from private attributes of concurrent.futures and multiprocessing (CPython 3.9+: ``_call_queue``,
    ``_result_queue``, ``SemLock._semlock``); an empty tuple where they are not (nothing is then released).
    """
    from multiprocessing.synchronize import SemLock

    names = []
    for q in (getattr(pool, "_call_queue", None), getattr(pool, "_result_queue", None)):
        for v in vars(q).values() if q is not None else ():
            name = getattr(getattr(v, "_semlock", None), "name", None) if isinstance(v, SemLock) else None
            if isinstance(name, str):
                names.append(name)
    return tuple(names)


def _unread(conn):
    """Bytes waiting in the pipe of ``conn`` (FIONREAD; 0 where it cannot be asked)."""
    try:
        import array
        import fcntl
        import termios

        n = array.array("i", [0])
        fcntl.ioctl(conn.fileno(), termios.FIONREAD, n, True)
        return n[0]
    except (ImportError, OSError):  # pragma: no cover - not POSIX
        return 0


def _release_semaphores(names):
    """Unlink the named semaphores ``names`` and unregister them from the resource tracker, as their creator
    does at its exit (``multiprocessing.synchronize.SemLock._cleanup``).

    Each name is unlinked by one process only (the kernel's ``sem_unlink`` succeeds once), and only that
    process unregisters it: every worker of a killed parent may call this.
    """
    try:
        from multiprocessing import resource_tracker, synchronize
    except ImportError:  # pragma: no cover - no semaphores
        return
    sem_unlink = getattr(synchronize, "sem_unlink", None)  # _multiprocessing's, on POSIX
    if sem_unlink is None:  # pragma: no cover - not POSIX
        return
    for name in names:
        try:
            sem_unlink(name)
        except OSError:  # unlinked already, by another worker
            continue
        try:
            resource_tracker.unregister(name, "semaphore")
        except Exception:  # pragma: no cover - no tracker left: nothing warns either
            pass


#: What the parent writes into the lifeline before it closes it to stop the workers (an end of file alone: it died).
_STOP = b"stop"
#: Seconds a worker waits, after the lifeline's end of file, for a dying parent to be seen gone: the kernel closes
#: a killed process's files before it becomes a zombie, so the end of file can come first.
_EXIT_GRACE = 2.0


def _parent_gone(pid):
    """Whether the parent ``pid`` is gone (dead or a zombie), waiting up to :data:`_EXIT_GRACE` s for it."""
    deadline = time.monotonic() + _EXIT_GRACE
    while _pid_alive(pid):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def _pid_alive(pid):
    """Whether process ``pid`` exists and is not a zombie (a killed parent not yet reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # pragma: no cover - exists, owned by someone else
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (OSError, IndexError):  # no /proc (not Linux): existence is all we know
        return True


class _Pool:
    """A ProcessPoolExecutor with the forkserver (POSIX) or spawn context; its workers die with the sweep.

    The parent holds the write end of a *lifeline* pipe whose read end every
    worker watches (:func:`_worker_init`): if the parent is killed, the
    workers exit, and with them the forkserver and multiprocessing's resource
    tracker (they live as long as a process holds their pipes); they unlink
    the pool's named semaphores first, which the killed parent could not, so
    the tracker has nothing to warn about (every worker is started, and its
    start awaited, before the pool takes a task: only a parent killed during
    that start leaves the names to the tracker, which then warns). On an
    interrupt or an error, :meth:`close` with ``cancel=True`` closes the
    lifeline first, so the workers stop at once rather than after their
    running tasks.
    """

    in_process = False

    def __init__(self, workers, warm=None, preload=()):
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if preload and "forkserver" in methods:  # imported once by the forkserver, before it forks the workers
            ctx.set_forkserver_preload(["__main__", *preload])
        self._lifeline_r, self._lifeline_w = ctx.Pipe(duplex=False)
        self._started = ctx.Pipe(duplex=False)  # each worker writes a byte once started (see _worker_init)
        self._warmed = ctx.Pipe(duplex=False)  # and one once warm
        semaphores = []  # filled below, before any worker starts (a worker gets its initargs when it starts)
        try:
            self.pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_worker_init,
                initargs=(self._lifeline_r, os.getpid(), semaphores, (*self._started, workers), warm,
                          self._warmed[1]))
            semaphores.extend(_semaphore_names(self.pool))
            self._workers, self._probes = workers, []
            # every worker starts now, from a thread: the first start waits for the forkserver's imports (its
            # preload), which then go on beside this process's own preparation
            self._probing = threading.Thread(target=self._probe, name="hipslip-sweep-pool-start", daemon=True)
            self._probing.start()
        except BaseException:
            for conn in (self._lifeline_r, self._lifeline_w, *self._started, *self._warmed):
                conn.close()
            raise
        self.capacity = 2 * workers
        self._manager = None

    #: Seconds the pool waits for its workers to start before it takes tasks (then it goes on without).
    START_TIMEOUT = 120.0

    def _probe(self):
        """Submit one no-op a worker (the pool starts a worker a task while none is idle)."""
        try:
            for _ in range(self._workers):
                self._probes.append(self.pool.submit(int))
        except Exception:  # the pool was shut down meanwhile (an error before the sweep began): nothing to start
            pass

    def ready(self):
        """Wait until every worker (all started with the pool) has run :func:`_worker_init`'s set-up (its byte
        in the pipe; not its warm-up, which goes on while the parent prepares).

        The pool starts a worker a submitted task while none is idle, so without the pool's probes the second
        worker would start only with the second task: a parent killed then, while that worker was starting,
        left its semaphore names to the resource tracker, which warned of them. After this, only a kill
        during the pool's own start can. A worker that fails to start ends the wait (the pool is broken:
        the first real task says so); where the pipe cannot be asked how many bytes it holds, no wait.
        """
        self._probing.join()
        deadline = time.monotonic() + self.START_TIMEOUT
        while not self.started() and time.monotonic() < deadline:
            if self._start_failed():
                return
            time.sleep(0.005)

    def started(self):
        """Whether every worker has run :func:`_worker_init`'s set-up (without waiting, as :meth:`ready` does;
        True where the pipe cannot be asked)."""
        return not hasattr(os, "fork") or _unread(self._started[0]) >= self._workers

    def _start_failed(self):
        """Whether a worker failed to start (its probe's future holds the pool's error)."""
        return any(f.done() and f.exception() is not None for f in list(self._probes))

    def _helps(self):
        """Whether this process runs a task itself: no worker is warm yet (and none failed to start; never where
        the pipe cannot be asked how many bytes it holds)."""
        return hasattr(os, "fork") and _unread(self._warmed[0]) == 0 and not self._start_failed()

    def submit(self, fn, arg, helped=False):
        """Submit ``fn(arg)`` to the workers; with ``helped``, run it in this process instead while no worker is
        warm yet (its start, the forkserver's imports and the warm-up, takes about a second, in which this
        process would wait): a sweep's first tasks, whose results do not depend on where they run."""
        if helped and self._helps():
            return _run_here(fn, arg)
        return self.pool.submit(fn, arg)

    def release(self):
        """Take no more tasks and let the workers exit, without waiting for them (:meth:`close` waits).

        Called once every point is done: the workers finish exiting while the parent renders the results
        (close would wait for a worker still starting up).
        """
        # the pool's manager thread joins the workers; shutdown(wait=False) forgets it, so it is kept to be joined.
        # It is a private attribute of concurrent.futures (CPython 3.9+): without it, nothing is released here and
        # close() shuts the pool down and waits as before.
        self._manager = getattr(self.pool, "_executor_manager_thread", None)
        if self._manager is not None:
            self.pool.shutdown(wait=False)

    def close(self, cancel=False):
        self._probing.join()  # its submits are done (or refused) before the pool shuts down
        try:
            if cancel:  # stop the workers now: their running tasks are not journaled
                try:
                    self._lifeline_w.send_bytes(_STOP)  # on purpose: a worker does not take it for our death
                except OSError:  # pragma: no cover - every worker is gone already
                    pass
                self._lifeline_w.close()
            self.pool.shutdown(wait=True, cancel_futures=cancel)
            if self._manager is not None:  # released: wait for the workers now
                self._manager.join()
        finally:
            for conn in (self._lifeline_w, self._lifeline_r, *self._started, *self._warmed):
                conn.close()


def _check_scheduler_answers(address, timeout):
    """Connect to a Dask scheduler and complete the comm handshake in bounded time; ParameterError if not.

    ``distributed.Client`` bounds the TCP connect by its timeout but then
    waits for the peer's handshake without one (distributed 2026.11): a port
    on which something else listens (an HTTP server, a plain TCP listener
    that never speaks) would hang the sweep. This probe runs distributed's own
    ``connect`` (connection within ``timeout``, retried as the Client does) in
    a private event loop on a separate thread, the whole of it, handshake
    included, under ``asyncio.wait_for`` with 2 x ``timeout``. In-process
    (``inproc://``) addresses are not probed.
    """
    import asyncio

    from distributed.comm import CommClosedError, connect

    if str(address).startswith("inproc://"):
        return
    box = {}

    async def handshake():
        comm = await connect(str(address), timeout=timeout)
        await comm.close()

    def probe():
        try:
            asyncio.run(asyncio.wait_for(handshake(), 2 * timeout))
        except BaseException as err:  # reported in the calling thread
            box["error"] = err

    thread = threading.Thread(target=probe, name="hipslip-scheduler-probe", daemon=True)
    thread.start()
    thread.join(2 * timeout + 5.0)
    err = box.get("error")
    not_dask = f"scheduler: {str(address)!r} accepted the connection but does not answer as a Dask scheduler"
    if thread.is_alive() or isinstance(err, TimeoutError):  # asyncio.TimeoutError is TimeoutError
        raise ParameterError(f"{not_dask} (no handshake within {2 * timeout:g} s): is it the scheduler's address?")
    if isinstance(err, CommClosedError):
        raise ParameterError(f"{not_dask} (it closed the connection): is it the scheduler's address?")
    if isinstance(err, (OSError, ValueError)):
        raise ParameterError(f"scheduler: cannot connect to {str(address)!r}: {err}")
    if err is not None:
        raise ParameterError(f"{not_dask} ({type(err).__name__}: {err})")


#: Seconds for the cluster's workers to report their versions and gait code (they import hipslip_casadi first).
IDENTITY_TIMEOUT = 120.0


class _Dask:
    """A dask.distributed Client: an address (ours, closed at the end) or a Client given by the caller.

    Connects (the handshake probed first, :func:`_check_scheduler_answers`)
    and checks the cluster (workers present, same versions and gait code) on
    construction, within ``timeout`` seconds for an address; a client of
    ours that failed is closed before the error is raised.
    """

    in_process = False

    def __init__(self, scheduler, timeout=None):
        try:
            import distributed
        except ImportError:
            raise ParameterError("scheduler needs dask.distributed: pip install 'hipslip-casadi[dask]' "
                                 "(or pip install 'dask[distributed]')") from None
        timeout = SCHEDULER_TIMEOUT if timeout is None else timeout
        self.futures = set()
        if isinstance(scheduler, distributed.Client):
            self.client, self.own = scheduler, False
        else:
            _check_scheduler_answers(scheduler, timeout)
            # created and initialised in two steps so that a client whose connection failed can be closed
            # (left to Client.__del__, it blocks for 2 x the timeout and prints a traceback at exit)
            self.client, self.own = distributed.Client.__new__(distributed.Client), True
            try:
                self.client.__init__(str(scheduler), timeout=f"{timeout}s", set_as_default=False)
            except (OSError, TimeoutError, ValueError) as err:
                self._discard()
                raise ParameterError(f"scheduler: cannot connect to {str(scheduler)!r}: {err}") from None
            except BaseException:
                self._discard()
                raise
        try:
            identities = self.client.run(worker_identity, callback_timeout=IDENTITY_TIMEOUT)
            threads = sum(self.client.nthreads(callback_timeout=IDENTITY_TIMEOUT).values())
        except TimeoutError:
            self._discard()
            raise SweepError(f"the Dask cluster at {scheduler!r} did not report its workers within "
                             f"{IDENTITY_TIMEOUT:g} s") from None
        except BaseException:
            self._discard()
            raise
        local = worker_identity()
        bad = {w: v for w, v in identities.items() if tuple(v) != local}
        if not identities:
            self._discard()
            raise SweepError(f"the Dask cluster at {scheduler!r} has no workers")
        if bad:
            self._discard()
            w, v = next(iter(bad.items()))
            raise SweepError(f"Dask worker {w} runs hipslip_casadi {v[0]} / casadi {v[1]} / gait code {v[2][:12]}, "
                             f"this client {local[0]} / {local[1]} / {local[2][:12]}: install the same versions "
                             "and code on every worker")
        self.capacity = 2 * max(threads, 1)

    def submit(self, fn, arg, helped=False):
        fut = self.client.submit(fn, arg, pure=False)
        self.futures.add(fut)
        fut.add_done_callback(self.futures.discard)
        return fut

    def started(self):
        return True

    def ready(self):
        pass

    def release(self):
        pass

    def close(self, cancel=False):
        if cancel and self.futures:  # an interrupt or an error: the cluster stops our running tasks
            try:
                self.client.cancel(list(self.futures))
            except Exception:  # pragma: no cover - a lost connection: nothing left to cancel
                pass
        if self.own:
            self.client.close()

    def _discard(self):
        """Close a client of ours that failed; the error being raised matters, not one from closing."""
        if self.own:
            try:
                self.client.close(timeout=SCHEDULER_TIMEOUT)
            except Exception:  # pragma: no cover - a client that never connected closes at once
                pass


def make_executor(workers, scheduler, timeout=None, warm=None, preload=()):
    """The executor of a sweep: a Dask client (connected and checked), a process pool (its workers started, the
    wait for them in its ``ready()``, whether they have started in its ``started()``; until one of them is warm,
    a task submitted with ``helped=True`` runs in this process) or inline.

    Parameters
    ----------
    workers : int
        Worker processes (validated by :func:`~hipslip_casadi.sweep.run_sweep`, in [1, 256]): > 1 a process
        pool, 1 this process; ignored with a ``scheduler``.
    scheduler : str, distributed.Client or None
        A dask.distributed scheduler address (or a Client of the caller's, not closed at the end); None: no Dask.
    timeout : float, optional
        Seconds to connect to an address (its handshake gets twice that); default
        :data:`SCHEDULER_TIMEOUT` (5 s).
    warm : WarmUp or callable, optional
        What each worker of a pool loads as it starts (a picklable callable of no arguments); default None:
        nothing.
    preload : sequence of str
        Modules a pool's forkserver imports before it forks the workers (each then has them, e.g. the figures'
        matplotlib for the worker that draws them), where the forkserver is started here; default none.

    Raises
    ------
    ParameterError
        No dask.distributed, or the address cannot be reached or does not answer as a Dask scheduler.
    SweepError
        The cluster has no workers, does not report them within :data:`IDENTITY_TIMEOUT`, or a worker runs
        other versions or gait code.
    """
    if scheduler is not None:
        return _Dask(scheduler, timeout)
    if workers > 1:
        return _Pool(workers, warm, preload)
    return _Inline()
