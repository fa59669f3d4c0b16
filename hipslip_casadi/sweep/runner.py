"""Running a sweep: the continuation plan (lines, spine, snake order), task sizing and warm starts, :func:`run_sweep`."""

from __future__ import annotations

import heapq
import queue
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from ..exceptions import ParameterError, SweepError
from ..frames import sweep_frame
from ..io import PathLike, Row
from .executors import (
    REJECTED,
    REVERIFIED,
    RetryTask,
    SweepTask,
    delay_from_environment,
    journal_candidate,
    make_executor,
    prepare_backend,
    retry_task,
    solve_task,
)
from .journal import (
    FSYNC_INTERVAL,
    RETRY_FIELD,
    Journal,
    check_record,
    journal_path,
    needs_replacement,
    pack_record,
    remove_journal,
    replacement,
)
from .outputs import heatmap_axes, render, sweep_rows
from .spec import SweepSpec

# --------------------------------------------------------------------------- the plan


def _snake(shape):
    """Index tuples of a grid in boustrophedon order: consecutive tuples differ by 1 in one index."""
    if not shape:
        return [()]
    sub = _snake(shape[1:])
    out = []
    for i in range(shape[0]):
        out.extend((i,) + s for s in (sub if i % 2 == 0 else sub[::-1]))
    return out


@dataclass(frozen=True)
class _Plan:
    """Point ids (flat C-order grid indices), their per-axis indices and continuation predecessors."""

    spec: SweepSpec
    order: tuple  # every point id, spine first in line order then along lines (a topological order)
    pred: dict  # id -> predecessor id or None
    children: dict
    spine: frozenset
    index: dict  # id -> per-axis index tuple
    line: dict  # id -> line number (position of its line in snake order)


def _plan(spec):
    shape = spec.shape
    lead, n_last = shape[:-1], shape[-1]
    lines = _snake(lead)
    pred, index, line, children = {}, {}, {}, {}
    order, spine = [], []
    prev_first = None
    for li, lead_idx in enumerate(lines):
        ids = [int(np.ravel_multi_index(lead_idx + (j,), shape)) for j in range(n_last)]
        for j, pid in enumerate(ids):
            index[pid] = lead_idx + (j,)
            line[pid] = li
            pred[pid] = p = prev_first if j == 0 else ids[j - 1]
            children[pid] = []
            if p is not None:
                children[p].append(pid)
        order.extend(ids)
        spine.append(ids[0])
        prev_first = ids[0]
    return _Plan(spec, tuple(order), pred, children, frozenset(spine), index, line)


# --------------------------------------------------------------------------- running


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    spec : SweepSpec
    records : tuple of dict
        One journal record per point, by point id.
    rows : tuple of dict
        The CSV rows, by point id.
    reference : tuple of int
        Per-axis index of the reference point of ``percent_positive_work``.
    written : tuple of Path
        Files written.
    resumed : int
        Gaits of an earlier run's journal that passed their verification again (not solved again: published
        as this run's verification rebuilt them).
    computed : int
        Points solved in this run: those not journaled, the journaled failures and the journaled gaits that
        failed their verification again.
    failed : int
        Points without a verified gait.
    wall_time : float
        Seconds of this run.
    rejected : int
        Journaled gaits that failed their verification again (a record edited or damaged on disk, or a gait
        whose residual only a polish brought below tolerance), solved again; default 0.
    retried : int
        Points without a gait after the continuation that were retried from other starts (their verified
        grid neighbours, the reference gait); default 0.
    retry_attempts : int
        Solves of those retries, in all; default 0.
    recovered : int
        Retried points that got a verified gait; default 0.
    """

    spec: SweepSpec
    records: Tuple[Dict[str, Any], ...]
    rows: Tuple[Row, ...]
    reference: Tuple[int, ...]
    written: Tuple[Path, ...]
    resumed: int
    computed: int
    failed: int
    wall_time: float
    rejected: int = 0
    retried: int = 0
    retry_attempts: int = 0
    recovered: int = 0

    def to_pandas(self) -> Any:
        """The rows as a pandas DataFrame: a row per point, typed columns (``stable`` is bool where every point
        has a gait), units in ``attrs["units"]``; the frame :meth:`hipslip_casadi.loaders.SavedSweep.to_pandas`
        reads back from sweep.csv (:func:`hipslip_casadi.frames.sweep_frame`; needs pandas)."""
        return sweep_frame(self.rows, self.spec)


def run_sweep(spec: SweepSpec, out_dir: PathLike, *, workers: int = 1, scheduler: Any = None,
              reference: Optional[Mapping[str, float]] = None, heatmap: Optional[Tuple[str, str]] = None,
              progress: Optional[Callable[[int, int, int, float], None]] = None, command: Optional[str] = None,
              scheduler_timeout: Optional[float] = None,
              figures: Optional[Callable[[SweepSpec, List[Row], Tuple[int, ...], Optional[Tuple[str, str]]],
                                         Mapping[str, bytes]]] = None) -> SweepResult:
    """Solve every point of a sweep (resuming its journal) and write the results to ``out_dir``.

    Parameters
    ----------
    spec : SweepSpec
        What the sweep computes (grid, fixed parameters, damping model, backend).
    out_dir : str or Path
        Output folder; the journal lives in ``out_dir/.partial/`` until the end.
    workers : int
        Worker processes, an integer in [1, 256]; default 1: in this process.
    scheduler : str or distributed.Client, optional
        Address of a dask.distributed scheduler (or a Client) to run the points
        on instead (then ``workers`` must be 1); its workers need the same
        hipslip_casadi and CasADi versions and gait code. Default None: no Dask.
    reference : dict, optional
        ``{axis: value}`` of the reference point (see :meth:`SweepSpec.reference_index`); default None:
        the grid point nearest the fixed parameters.
    heatmap : (str, str), optional
        x and y axes of the figures, two different axes of the sweep; default the first two axes
        (a one-axis sweep gets line plots).
    progress : callable, optional
        ``progress(done, total, failed, elapsed_s)`` as points finish (after each task, a run of points
        on one chain); default None: no report.
    command : str, optional
        The command line, for the provenance record; default ``"hipslip sweep (Python API)"``.
    scheduler_timeout : float, optional
        Seconds to wait for the scheduler at ``scheduler`` (an address), in (0, 600];
        default :data:`hipslip_casadi.sweep.executors.SCHEDULER_TIMEOUT` (5 s). The
        cluster is connected to and checked before anything is written: an
        unreachable scheduler leaves no journal.
    figures : callable, optional
        ``figures(spec, rows, ref_index, heatmap_axes)`` returns ``{file name: figure bytes}``, written with the
        result set; ``figures=hipslip_casadi.presentation.sweep_figures`` draws the heatmaps (or line plots)
        of ``hipslip sweep``. Default None: the data alone (the rows, summary and report).

    Returns
    -------
    SweepResult

    Raises
    ------
    ParameterError
        Invalid input; ``out_dir`` cannot be written (checked before any work); an
        unreachable scheduler or an address that does not answer as a Dask scheduler;
        ``out_dir`` holds the journal of a different sweep, one computed by different
        gait code, a corrupted one (a block failing its seal, a malformed record) or the JSON-lines journal of
        an earlier version.
    SweepError
        A worker or the cluster failed, or the journal cannot be written (a full disk);
        the journal keeps every finished point.
    KeyboardInterrupt
        Ctrl-C, or :class:`~hipslip_casadi.interrupts.Interrupted` (SIGINT, SIGTERM under
        :func:`~hipslip_casadi.interrupts.handle_signals`): the workers are stopped, the
        journal keeps every finished point and nothing was journaled because of the interrupt.
    """
    from ..io import check_output_dir, write_files
    from ..provenance import provenance

    t_start = time.perf_counter()
    _check_run_arguments(spec, workers, scheduler, scheduler_timeout)
    ref_index = spec.reference_index(reference)
    hm = heatmap_axes(spec, heatmap)
    out_dir = check_output_dir(out_dir)  # before any work: writable (a probe file), not "", not the current folder
    prepare_backend(spec)  # fails early (and builds the compiled code once, for every worker)
    plan = _plan(spec)
    inputs = dict(zip(plan.index, spec.grid_inputs(plan.index.values())))  # validates every point
    command = command if command is not None else "hipslip sweep (Python API)"
    delay = delay_from_environment()

    # the scheduler is contacted and checked before the journal exists: a cluster failure writes nothing
    ex = make_executor(workers, scheduler, scheduler_timeout)
    ok = False
    try:
        journal = Journal(journal_path(out_dir), spec, command)
        records: Dict[int, Dict[str, Any]] = {}
        try:
            journaled = _journaled(journal, plan, inputs)
            # a point an earlier run recovered by a retry failed on its chain: so it does there again (not a warm
            # start for its successors), and its journaled gait is verified again in its retry round
            recovered_j = {pid: (journaled[pid], rec) for pid, rec in journal.existing.items()
                           if RETRY_FIELD in rec}
            first_pass = {pid: (None if pid in recovered_j else c) for pid, c in journaled.items()}
            resumed, rejected = _execute(plan, inputs, records, first_pass, journal, ex, delay, progress, t_start)
            retries = _retry(plan, inputs, records, recovered_j, journal, ex, progress, t_start)
            resumed, rejected = resumed + retries.reverified, rejected + retries.rejected
            computed = len(plan.order) - resumed  # a recovery verified again was solved on its chain, not counted
        finally:
            journal.close()
        ok = True
    finally:
        if not ok:
            ex.close(cancel=True)  # on an interrupt or an error the workers are stopped at once
    try:
        ex.release()  # every point is done: the workers exit while the results are rendered
        rows = sweep_rows(spec, plan, records, ref_index, inputs, retries.attempts)
        files = render(spec, rows, ref_index, hm, provenance(command), resumed, computed,
                       time.perf_counter() - t_start, figures)
        written = write_files(out_dir, files)  # carries the journal over; a kill before the next line resumes
        remove_journal(journal.path)
    finally:
        ex.close()
    failed = _n_failed(records)
    return SweepResult(spec, tuple(records[i] for i in sorted(records)), tuple(rows), ref_index, tuple(written),
                       resumed, computed, failed, time.perf_counter() - t_start, rejected,
                       len(retries.attempts), sum(retries.attempts.values()), retries.recovered)


def _check_run_arguments(spec, workers, scheduler, scheduler_timeout):
    """ParameterError unless :func:`run_sweep`'s spec, workers, scheduler and scheduler_timeout are valid."""
    if not isinstance(spec, SweepSpec):
        raise ParameterError(f"spec must be a SweepSpec, got {type(spec).__name__}")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise ParameterError(f"workers must be an integer in [1, 256], got {workers!r}")
    if scheduler is not None and workers != 1:
        raise ParameterError("give either workers (local processes) or scheduler (a Dask cluster), not both")
    if scheduler_timeout is not None:
        if isinstance(scheduler_timeout, bool) or not isinstance(scheduler_timeout, (int, float)) or not (
                0 < scheduler_timeout <= 600):
            raise ParameterError(
                f"scheduler_timeout must be a number of seconds in (0, 600], got {scheduler_timeout!r}")


def _journaled(journal, plan, inputs):
    """The points an earlier run journaled, checked against the grid and their inputs:
    ``{id: journal_candidate(record)}`` (ParameterError for a point outside the grid or a record that does not
    match)."""
    journaled = {}
    for pid, rec in journal.existing.items():
        if pid not in plan.index:
            raise ParameterError(f"journal {str(journal.path)!r} has point {pid} outside the grid; "
                                 "delete its .partial folder to start over")
        check_record(rec, inputs[pid], journal.path)
        journaled[pid] = journal_candidate(rec)
    return journaled


#: A task solves consecutive points of one line, about this long (s), so that the parent's per-task
#: cost (inter-process transfer, journal write) stays small against the solves of the fast path.
TASK_SECONDS = 0.05
MAX_TASK_POINTS = 256
#: A spine task is this many times shorter than a line task: its points release the lines behind it.
SPINE_TASK_DIVISOR = 4


class _Tasks:
    """Which points run next, and as what tasks: chains of consecutive points along a line (or the spine),
    sized from the points' measured solve times, with the warm start handed on by the task before."""

    def __init__(self, plan, inputs, journaled, delay):
        self.plan, self.inputs, self.journaled, self.delay = plan, inputs, journaled, delay
        self.rank = {pid: k for k, pid in enumerate(plan.order)}
        # id -> (GaitResult or None, its id or None): the last success on the chain up to and with id, handed on
        # by the task that ran id for each point with successors outside its task (a task is only started after
        # its first point's predecessor, so its warm start is here)
        self.warm = {}

    def priority(self, pid):
        return (0 if pid in self.plan.spine else 1, self.rank[pid])

    def chain_next(self, pid):
        """The next point of pid's kind: on its line (its child that is not a spine point) or, for a spine
        point, the next spine point; None at the end."""
        on_spine = pid in self.plan.spine
        for c in self.plan.children[pid]:
            if (c in self.plan.spine) == on_spine:
                return c
        return None

    def chain(self, pid, records, n_timed, time_sum, capacity):
        """The run of consecutive points from ``pid`` that one task solves."""
        # extend along the line (or the spine): a run of consecutive points, one task. The spine too, on
        # parallel executors: one task a spine point made the spine a chain of round trips, each queued
        # behind the line tasks in flight; inline (capacity 1) there is no queue, and a spine point stays a
        # task of its own
        size = 1 if n_timed == 0 else int(min(MAX_TASK_POINTS, max(1, TASK_SECONDS * n_timed / max(time_sum, 1e-9))))
        if pid in self.plan.spine:
            size = max(1, size // SPINE_TASK_DIVISOR) if capacity > 1 else 1
        chain = [pid]
        nxt = self.chain_next(pid)
        while nxt is not None and nxt not in records and len(chain) < size:
            chain.append(nxt)
            nxt = self.chain_next(nxt)
        return chain

    def task(self, chain):
        """The :class:`~hipslip_casadi.sweep.executors.SweepTask` of ``chain``."""
        plan, pid = self.plan, chain[0]
        p = plan.pred[pid]
        w_gait, w_id = self.warm[p] if p is not None else (None, None)
        handover = frozenset(chain[:-1]) if pid in plan.spine else frozenset()  # spine points start lines
        return SweepTask(points=tuple((q, *self.inputs[q]) for q in chain), warm=w_gait, warm_id=w_id,
                         backend=plan.spec.backend, equations=plan.spec.equations, delay=self.delay,
                         handover=handover,
                         # the warm start is not the predecessor: it failed
                         predecessor_failed=p is not None and w_id != p,
                         journaled={q: self.journaled[q] for q in chain if q in self.journaled})


def _lost_worker(err, chains, records, journal):
    """The SweepError of a worker process lost while the points of ``chains`` were held."""
    held = sorted(q for c in chains for q in c)
    return SweepError(
        f"a worker process of the sweep was lost (killed or crashed: {err}); no point failed: the "
        f"{len(held)} points the workers held (point {_ids_text(held)}) are solved when the same command "
        f"is run again, and the {len(records)} finished points are kept in {str(journal.path)!r}"
    )


def _task_result(fut, chain, in_flight, records, journal, plan, retry=False):
    """What a finished task returned (a chain's: (entries, handed warm starts); with ``retry``, a retry
    task's entries); its failure as a SweepError (an interrupt and a ParameterError or
    SweepError of its own stay what they are)."""
    try:
        result = fut.result()
    except (ParameterError, SweepError, KeyboardInterrupt):  # an Interrupted (or Ctrl-C) stays an interrupt
        raise
    except BrokenProcessPool as err:  # a worker process died (killed, out of memory): no point failed
        raise _lost_worker(err, [chain, *in_flight.values()], records, journal) from err
    except Exception as err:
        raise SweepError(
            f"point {chain[0]} {_point_text(plan, chain[0])} stopped the sweep with {type(err).__name__}: "
            f"{err}; the {len(records)} finished points are kept in {str(journal.path)!r}"
        ) from err
    entries = result if retry else result[0]
    if [e[0] for e in entries] != chain:  # pragma: no cover - defensive
        raise SweepError(f"a task returned points {[e[0] for e in entries]}, expected {chain}")
    return result


def _submit(ex, fn, task, n, done_q, in_flight, records, journal):
    """Submit ``fn(task)`` to ``ex`` as task number ``n`` (its points already in ``in_flight``): its future is
    put on ``done_q`` when done; a pool whose worker died is a SweepError naming the points held."""
    try:
        fut = ex.submit(fn, task)
    except BrokenProcessPool as err:  # a worker died before the pool took this task
        raise _lost_worker(err, in_flight.values(), records, journal) from err
    fut.add_done_callback(lambda f: done_q.put((n, f)))


def _finished(done_q, journal):
    """(task number, future) of the next finished task, or None after :data:`FSYNC_INTERVAL` s without one
    (the journal is then flushed to disk)."""
    try:
        return done_q.get(timeout=FSYNC_INTERVAL)
    except queue.Empty:
        journal.sync()
        return None


def _append_records(journal, entries):
    """Journal the records of a finished chain task's entries (one block, one write).

    A point an earlier run journaled and this run solved again (a journaled failure, a journaled gait that
    failed its verification again, a recovery that its chain now solves) gets a replacement record when its
    outcome differs from the journaled one (:func:`~hipslip_casadi.sweep.journal.needs_replacement`): the
    next resume then verifies what this run publishes instead of solving the point once more.
    """
    new = []
    for pid, _ok, _t, packed, rec, _state in entries:
        if packed is None:  # a journaled gait verified again: the journal has it
            continue
        old = journal.existing.get(pid)
        if old is None:
            new.append(packed)
        elif needs_replacement(old, rec):
            new.append(replacement(packed))
    journal.append(new)


def _execute(plan, inputs, records, journaled, journal, ex, delay, progress, t_start):
    """Run every point in dependency order on executor ``ex``; journal each new one as its task finishes.

    ``records`` (empty on entry) gets every point's record; ``journaled`` holds
    :func:`~hipslip_casadi.sweep.executors.journal_candidate` of each point an earlier run journaled: its gait is
    verified again where the point's task runs (a failure, or a gait that does not pass, is solved), and
    what it journaled is replaced only where this run's outcome differs (:func:`_append_records`). ``delay`` is
    the test-only sleep per point (s). Returns (journaled gaits verified again, journaled gaits that failed their
    verification), counted from the states the tasks return.
    """
    total = len(plan.order)
    tasks = _Tasks(plan, inputs, journaled, delay)
    heap = [(tasks.priority(p), p) for p in plan.order if plan.pred[p] is None or plan.pred[p] in records]
    heapq.heapify(heap)
    done_q = queue.Queue()
    in_flight = {}  # task number -> list of point ids
    n_failed = 0
    resumed, rejected, task_no, n_timed, time_sum = 0, 0, 0, 0, 0.0  # n_timed points took time_sum s in tasks
    while heap or in_flight:
        while heap and len(in_flight) < ex.capacity:
            _, pid = heapq.heappop(heap)
            chain = tasks.chain(pid, records, n_timed, time_sum, ex.capacity)
            task_no += 1
            in_flight[task_no] = chain
            _submit(ex, solve_task, tasks.task(chain), task_no, done_q, in_flight, records, journal)
        finished = _finished(done_q, journal)
        if finished is None:
            continue
        n, fut = finished
        chain = in_flight.pop(n)
        entries, handed = _task_result(fut, chain, in_flight, records, journal, plan)
        _append_records(journal, entries)
        for pid, success, t, _packed, rec, state in entries:
            records[pid] = rec  # the record the worker packed, as a dict (not read back)
            resumed += state == REVERIFIED
            rejected += state == REJECTED
            n_timed += 1
            time_sum += t
            n_failed += not success
        for q, handed_warm in handed.items():  # the points of the run with successors outside it
            tasks.warm[q] = handed_warm
            for c in plan.children[q]:
                if c not in records and c not in chain:
                    heapq.heappush(heap, (tasks.priority(c), c))
        if progress is not None:
            progress(len(records), total, n_failed, time.perf_counter() - t_start)
    return resumed, rejected


def _n_failed(records):
    return sum(1 for r in records.values() if r["status"] != "ok")


def _ids_text(ids, shown=8):
    """Point ids for a message: the first ``shown`` of them, then how many more."""
    more = len(ids) - shown
    return ", ".join(map(str, ids[:shown])) + (f" and {more} more" if more > 0 else "")


def _point_text(plan, pid):
    spec = plan.spec
    return "(" + ", ".join(f"{a.name}={a.values[i]:g}" for a, i in zip(spec.axes, plan.index[pid])) + ")"




# --------------------------------------------------------------------------- retries


def _neighbours(plan, pid):
    """The grid neighbours of ``pid``, axis by axis in the spec's order, the lower one first."""
    idx, shape = plan.index[pid], plan.spec.shape
    out = []
    for a, n in enumerate(shape):
        for d in (-1, 1):
            j = idx[a] + d
            if 0 <= j < n:
                out.append(int(np.ravel_multi_index(idx[:a] + (j,) + idx[a + 1:], shape)))
    return out


@dataclass(frozen=True)
class _Retries:
    """What :func:`_retry` did: the starts tried by point (the points retried), how many were recovered, and
    how many journaled recoveries were verified again and how many failed that verification."""

    attempts: dict
    recovered: int
    reverified: int
    rejected: int


#: Retry tasks per task slot of the executor in a round (the points of a round are independent: several
#: tasks a slot balance the workers).
RETRY_TASKS_PER_SLOT = 2


def _retry(plan, inputs, records, recovered_j, journal, ex, progress, t_start):
    """Retry every point the continuation left without a gait, in rounds, on executor ``ex``.

    Round 1 retries each such point from each of its verified grid neighbours (any axis, both directions; its
    chain's warm start excluded: that solve was made) and then from the reference gait (walked to as after a
    failed predecessor, :data:`~hipslip_casadi.sweep.executors.NEIGHBOUR_FAILED_MIN_STEP` on a fast backend;
    not when the chain's start was the reference gait: no finer walk than that one); each later round
    retries the points still without a gait from the neighbours recovered in the round before. The first
    verified result wins and is journaled (it replaces the failure). The starts of a round are fixed before
    it runs, so the result does not depend on the executor. ``recovered_j`` is ``{id: (journal candidate,
    record)}`` of the points an earlier run recovered: verified again in their round instead of solved; one
    that fails that verification and is not recovered again gets its chain failure journaled as a replacement.
    """
    failed = [pid for pid in plan.order if records[pid]["status"] != "ok"]
    tried = {pid: {records[pid]["warm_start"]} for pid in failed}
    attempts = {}
    recovered, reverified, rejected, r, total = 0, 0, 0, 0, len(plan.order)
    equations = plan.spec.equations
    while failed:
        r += 1
        points, journaled = [], {}
        for pid in failed:
            starts = [(records[n]["gait"], n) for n in _neighbours(plan, pid)
                      if n not in tried[pid] and records[n]["status"] == "ok"]
            if r == 1 and records[pid]["warm_start"] is not None:  # the reference gait (unless it was the start)
                starts.append((None, None))
            pending = recovered_j.get(pid)
            if pending is not None and pending[1][RETRY_FIELD]["round"] == r:
                journaled[pid] = pending
            elif pending is not None and pending[1][RETRY_FIELD]["round"] > r:
                starts = []  # recovered in a later round: what it tried before that failed then
            if starts or pid in journaled:
                tried[pid].update(n for _, n in starts)
                points.append((pid, *inputs[pid], tuple(starts), attempts.get(pid, 0)))
        if not points:
            later = [c[1][RETRY_FIELD]["round"] for pid, c in recovered_j.items() if pid in failed]
            later = [k for k in later if k > r]
            if not later:
                break
            r = min(later) - 1  # nothing to try before a journaled recovery's round: go to it
            continue
        size = max(1, -(-len(points) // (RETRY_TASKS_PER_SLOT * ex.capacity)))
        chunks = [points[i:i + size] for i in range(0, len(points), size)]
        done_q = queue.Queue()
        in_flight = {}
        for k, chunk in enumerate(chunks):
            task = RetryTask(points=tuple(chunk), backend=plan.spec.backend, equations=equations, round=r,
                             journaled={q[0]: journaled[q[0]] for q in chunk if q[0] in journaled})
            in_flight[k] = [q[0] for q in chunk]
            _submit(ex, retry_task, task, k, done_q, in_flight, records, journal)
        while in_flight:
            finished = _finished(done_q, journal)
            if finished is None:
                continue
            n, fut = finished
            chain = in_flight.pop(n)
            entries = _task_result(fut, chain, in_flight, records, journal, plan, retry=True)
            # a recovery's record replaces the failure's; a journaled recovery that failed its verification
            # and was not recovered again is replaced by this run's chain failure
            journal.append([e[3] if e[1] else pack_record(records[e[0]], replaces=True) for e in entries
                            if e[3] is not None or (e[6] == REJECTED and not e[1])])
            for pid, success, _t, _packed, rec, n_att, state in entries:
                attempts[pid] = n_att
                reverified += state == REVERIFIED
                rejected += state == REJECTED
                if success:
                    records[pid] = rec
                    recovered += 1
            if progress is not None:
                progress(len(records), total, _n_failed(records), time.perf_counter() - t_start)
        failed = [pid for pid in failed if records[pid]["status"] != "ok"]
    return _Retries(attempts, recovered, reverified, rejected)
