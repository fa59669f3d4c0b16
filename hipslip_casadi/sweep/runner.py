"""Running a sweep: the continuation plan (lines, spine, snake order), task sizing and warm starts, :func:`run_sweep`."""

from __future__ import annotations

import heapq
import math
import pickle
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
from ..validation import check_instance
from .executors import (
    REJECTED,
    REVERIFIED,
    RetryTask,
    SweepTask,
    WarmUp,
    delay_from_environment,
    draw_figures,
    journal_candidate,
    make_executor,
    prepare_backend,
    retry_task,
    solve_task,
    solve_tasks,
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
from .outputs import figure_rows, heatmap_axes, render, write_rows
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


def _snake_rank(idx, shape):
    """The position of the index tuple ``idx`` in :func:`_snake` of ``shape``, worked out (no list)."""
    r, flip, rest = 0, False, math.prod(shape)
    for i, n in zip(idx, shape):
        rest //= n
        r += (n - 1 - i if flip else i) * rest
        flip = flip != (i % 2 == 1)
    return r


def _snake_index(r, shape):
    """The index tuple at position ``r`` of :func:`_snake` of ``shape`` (the inverse of :func:`_snake_rank`)."""
    out, flip, rest = [], False, math.prod(shape)
    for n in shape:
        rest //= n
        k, r = divmod(r, rest)
        i = n - 1 - k if flip else k
        out.append(i)
        flip = flip != (i % 2 == 1)
    return tuple(out)


class _Plan:
    """The continuation plan of a sweep, worked out point by point from the grid's shape (nothing held a point).

    Point ids are flat C-order grid indices. The grid is cut into lines along its last axis, visited in snake
    order over the leading axes (:func:`_snake`); a point's predecessor is the point before it on its line, a
    line's first point's (a *spine* point) the previous line's first point.
    """

    def __init__(self, spec):
        self.spec = spec
        self.shape = tuple(spec.shape)
        self.lead, self.n_last = self.shape[:-1], self.shape[-1]
        self.size = math.prod(self.shape)
        self._inputs = None  # every point's (Parameters, target), kept by check_inputs for a small sweep

    def check_inputs(self):
        """ParameterError unless every point's inputs are valid (:meth:`SweepSpec.grid_inputs`), checked a chunk at
        a time; kept for a sweep of at most :data:`KEEP_INPUTS_MAX` points (a task and a row take them from
        :meth:`inputs`), else built again where a task or a row needs them (the parent's memory stays bounded)."""
        kept = [] if self.size <= KEEP_INPUTS_MAX else None
        for start in range(0, self.size, INPUT_CHUNK):
            chunk = self.spec.grid_inputs([self.index(q) for q in range(start, min(self.size, start + INPUT_CHUNK))])
            if kept is not None:
                kept += chunk
        self._inputs = kept

    def inputs(self, ids):
        """``(Parameters, target)`` of each point id in ``ids`` (:meth:`SweepSpec.grid_inputs`: the same objects'
        values; kept from the check of every point's inputs where the sweep is small, else built again)."""
        if self._inputs is not None:
            return [self._inputs[q] for q in ids]
        return self.spec.grid_inputs([self.index(q) for q in ids])

    def index(self, pid):
        """The per-axis index tuple of point ``pid``."""
        out = []
        for n in reversed(self.shape):
            pid, i = divmod(pid, n)
            out.append(i)
        return tuple(reversed(out))

    def line(self, pid):
        """The line number of ``pid``: the position of its line in snake order."""
        return _snake_rank(self.index(pid // self.n_last * self.n_last)[:-1], self.lead)

    def first(self, line):
        """The first point of line number ``line``."""
        lead = _snake_index(line, self.lead)
        pid = 0
        for i, n in zip(lead, self.lead):
            pid = pid * n + i
        return pid * self.n_last

    def on_spine(self, pid):
        return pid % self.n_last == 0

    def pred(self, pid):
        """The continuation predecessor of ``pid`` (None for the very first point)."""
        if pid % self.n_last:
            return pid - 1
        li = self.line(pid)
        return None if li == 0 else self.first(li - 1)

    def children(self, pid):
        """The points continued from ``pid``: the next on its line, then (a spine point's) the next line's first."""
        out = [pid + 1] if pid % self.n_last < self.n_last - 1 else []
        if self.on_spine(pid):
            li = self.line(pid)
            if li + 1 < self.size // self.n_last:
                out.append(self.first(li + 1))
        return out

    def rank(self, pid):
        """The position of ``pid`` in the plan's order: lines in snake order, each along its last axis."""
        return self.line(pid) * self.n_last + pid % self.n_last

    def order(self):
        """Every point id, in :meth:`rank` order (a generator)."""
        for li in range(self.size // self.n_last):
            f = self.first(li)
            yield from range(f, f + self.n_last)


def _plan(spec):
    return _Plan(spec)


#: Points whose inputs are built at a time (the up-front validation, a task's points, the rows).
INPUT_CHUNK = 4096


#: The largest sweep whose points' inputs the parent keeps once checked (about 0.5 kB a point), instead of building
#: them again for its tasks, rows and figures (some 25 us a point each time).
KEEP_INPUTS_MAX = 50_000


#: A point's state in :class:`_State`: not done yet, a verified gait, no gait.
_TODO, _OK, _FAILED = 0, 1, 2


class _State:
    """What the parent holds of each point while a sweep runs: arrays of the grid's size (a byte and an integer
    a point), not the records (they are in the journal, read back where needed)."""

    def __init__(self, size):
        self.status = np.zeros(size, dtype=np.int8)
        self.warm_start = np.full(size, -1, dtype=np.int64)  # -1: the reference gait
        self.done = 0
        self.failed = 0

    def set(self, pid, ok, warm_start):
        if self.status[pid] == _TODO:
            self.done += 1
        elif self.status[pid] == _FAILED:
            self.failed -= 1
        self.status[pid] = _OK if ok else _FAILED
        self.failed += not ok
        self.warm_start[pid] = -1 if warm_start is None else warm_start

    def is_done(self, pid):
        return self.status[pid] != _TODO

    def ok(self, pid):
        return self.status[pid] == _OK

    def warm(self, pid):
        w = int(self.warm_start[pid])
        return None if w < 0 else w


# --------------------------------------------------------------------------- running

#: A sweep of at most this many points keeps its records and rows in its :class:`SweepResult` unless asked not to
#: (``keep_rows``); a larger one's are in ``sweep.csv`` only (about 3 kB a point in memory, 0.7 kB on disk).
KEEP_ROWS_MAX = 50_000


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    spec : SweepSpec
    records : tuple of dict
        One journal record per point, by point id, read back from the journal; empty unless the rows were kept
        (``run_sweep(keep_rows=...)``; by default for sweeps of at most :data:`KEEP_ROWS_MAX` points).
    rows : tuple of dict
        The CSV rows, by point id, as written to ``sweep.csv``; empty unless kept (as ``records``):
        :func:`hipslip_casadi.loaders.load_sweep` reads the rows of any sweep back from its folder.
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
        reads back from sweep.csv (:func:`hipslip_casadi.frames.sweep_frame`; needs pandas). Needs the rows
        kept (``rows``); otherwise load them from sweep.csv."""
        return sweep_frame(self.rows, self.spec)


#: The file in ``.partial/`` the rows are streamed into before the result set is swapped into place.
ROWS_FILE = "rows.csv"


def run_sweep(spec: SweepSpec, out_dir: PathLike, *, workers: int = 1, scheduler: Any = None,
              reference: Optional[Mapping[str, float]] = None, heatmap: Optional[Tuple[str, str]] = None,
              progress: Optional[Callable[[int, int, int, float], None]] = None, command: Optional[str] = None,
              scheduler_timeout: Optional[float] = None,
              figures: Optional[Callable[[SweepSpec, List[Row], Tuple[int, ...], Optional[Tuple[str, str]]],
                                         Mapping[str, bytes]]] = None,
              keep_rows: Optional[bool] = None, parent_helps: bool = True) -> SweepResult:
    """Solve every point of a sweep (resuming its journal) and write the results to ``out_dir``.

    Memory: the parent holds a few bytes a point (its state and where its record is in the journal), the warm
    starts of the chains in flight and the records of the points retried in a round; every record is in the
    journal on disk, and the rows are streamed from it into ``sweep.csv`` in point order at the end, one
    chunk at a time (:func:`~hipslip_casadi.sweep.outputs.write_rows`).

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
        of ``hipslip sweep``. ``rows`` are those the figures show: every row of a one-axis sweep (or with the
        rows kept), else the rows at the reference point's values of the axes other than the heatmap's. On
        workers a worker draws them while this process writes the rows (a figure function with a
        ``parts(spec, heatmap_axes)`` method returning figure functions of disjoint subsets of its files has each
        part drawn by a worker of its own); the modules named by the function's
        ``modules`` attribute, where it has one, are imported by the pool's forkserver before it starts the
        workers (the worker that draws has them then). Default None: the data alone (the rows, summary and
        report).
    keep_rows : bool, optional
        Keep every record and row in the result (:attr:`SweepResult.rows`); default None: for sweeps of at most
        :data:`KEEP_ROWS_MAX` points.
    parent_helps : bool
        With ``workers`` > 1: this process solves the sweep's tasks itself until a worker is warm (the pool's
        start, about a second in which it would wait), journaling them once every worker has started; False: every
        task goes to the workers. The rows are the same either way. Default True.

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
    check_instance("parent_helps", parent_helps, bool)
    if keep_rows is not None and not isinstance(keep_rows, bool):
        raise ParameterError(f"keep_rows must be True, False or None, got {keep_rows!r}")
    keep = spec.size <= KEEP_ROWS_MAX if keep_rows is None else keep_rows
    ref_index = spec.reference_index(reference)
    hm = heatmap_axes(spec, heatmap)
    out_dir = check_output_dir(out_dir)  # before any work: writable (a probe file), not "", not the current folder
    plan = _plan(spec)
    plan.check_inputs()  # every point, before any work
    command = command if command is not None else "hipslip sweep (Python API)"
    delay = delay_from_environment()

    # the scheduler is contacted and checked before the journal exists: a cluster failure writes nothing. A pool's
    # workers start (and load the backend) while this process prepares it
    ex = make_executor(workers, scheduler, scheduler_timeout, WarmUp(spec.backend, spec.equations),
                       getattr(figures, "modules", ()))
    done = False
    try:
        prepare_backend(spec)  # fails early (and builds the compiled code once, for every worker)
        path = journal_path(out_dir)
        journal = Journal(path, spec, command, check=_CheckFor(spec, plan, path))
        rows_path = journal.path.with_name(ROWS_FILE)
        try:
            state = _State(plan.size)
            # a point an earlier run recovered by a retry failed on its chain: so it does there again (not a warm
            # start for its successors), and its journaled gait is verified again in its retry round
            recovered_j = {pid: (journal_candidate(rec), rec) for pid, rec in journal.index.recovered.items()}
            resumed, rejected, chain_failures = _execute(plan, state, recovered_j, journal, ex, delay, progress,
                                                         t_start, parent_helps)
            retries = _retry(plan, state, recovered_j, chain_failures, journal, ex, progress, t_start, parent_helps)
            resumed, rejected = resumed + retries.reverified, rejected + retries.rejected
            computed = plan.size - resumed  # a recovery verified again was solved on its chain, not counted
            done = True
            # every point is done: a worker draws the figures while this process writes the rows, and the others
            # exit (a figure function that cannot be sent, or the sweep in this process: drawn here after)
            drawing = _draw_elsewhere(ex, figures, spec, plan, journal.read, ref_index, hm, retries.attempts)
            ex.release()
            tally, kept = write_rows(rows_path, spec, plan, journal.read, ref_index, hm, retries.attempts, keep)
            drawn = _drawn(drawing)
        finally:
            journal.close()
        files = {"sweep.csv": rows_path, **render(spec, tally, ref_index, hm, provenance(command), resumed, computed,
                                                   time.perf_counter() - t_start, figures, drawn)}
        written = write_files(out_dir, files)  # carries the journal over; a kill before the next lines resumes
        _unlink(rows_path)
        remove_journal(journal.path)
    finally:
        ex.close(cancel=not done)  # on an interrupt or an error the workers are stopped at once
    records = tuple(r for r, _ in kept) if keep else ()
    return SweepResult(spec, records, tuple(row for _, row in kept) if keep else (), ref_index, tuple(written),
                       resumed, computed, state.failed, time.perf_counter() - t_start, rejected,
                       len(retries.attempts), sum(retries.attempts.values()), retries.recovered)


def _draw_elsewhere(ex, figures, spec, plan, read, ref_index, hm, retries):
    """The futures of the figures drawn by the workers of ``ex`` from their rows (:func:`.outputs.figure_rows`):
    one for each of ``figures.parts(spec, heatmap)`` where the figure function has ``parts`` (figure functions
    of disjoint subsets of its files, drawn side by side), else one for ``figures``; or None: no figures, a sweep
    in this process (its one "worker" is this process), or a figure function that cannot be pickled to a worker
    (it is then called here, on the tally's rows, as before)."""
    if figures is None or ex.in_process:
        return None
    parts = getattr(figures, "parts", None)
    jobs = list(parts(spec, hm)) if callable(parts) else [figures]
    try:
        pickle.dumps(jobs)
    except Exception:  # a closure or a lambda of the caller's: drawn in this process
        return None
    rows = figure_rows(spec, plan, read, ref_index, hm, retries)
    return [ex.submit(draw_figures, (job, spec, rows, ref_index, hm)) for job in jobs]


def _drawn(drawing):
    """The figure files the workers drew (every part's, merged), or None (then they are all drawn here): no worker
    drew them, or a worker or its cluster failed (a figure function's own error is raised again when it is called
    here)."""
    if drawing is None:
        return None
    files = {}
    try:
        for fut in drawing:
            files.update(fut.result())
    except Exception:  # a lost worker or connection; an interrupt (BaseException) stays one
        return None
    return files


def _unlink(path):
    try:
        path.unlink()
    except FileNotFoundError:
        pass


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


class _CheckFor:
    """``check(record)`` for the journal's reading of an earlier run's records: the record matches its point's
    inputs (:func:`~hipslip_casadi.sweep.journal.check_record`; ParameterError otherwise; a point outside the
    grid is the journal's own refusal)."""

    def __init__(self, spec, plan, path):
        self.spec, self.plan, self.path = spec, plan, path

    def __call__(self, rec):
        pid = rec["id"]
        if pid < self.plan.size:  # one outside the grid: the journal's own message
            check_record(rec, self.plan.inputs([pid])[0], self.path)


#: A task solves consecutive points of one line, about this long (s), so that the parent's per-task
#: cost (inter-process transfer, journal write) stays small against the solves of the fast path.
TASK_SECONDS = 0.05
MAX_TASK_POINTS = 256
#: A spine task is this many times shorter than a line task: its points release the lines behind it.
SPINE_TASK_DIVISOR = 4
#: Most lines a task on a backend that solves lines (ready lines taken together: their chunks share each round's
#: batch, and the parent sends and receives one task for them).
LINES_PER_TASK = 4
#: The spine runs ahead of the lines by at most this many lines a task slot of the executor (each such line
#: waits with its warm start held): the parent holds a few warm starts, not one a line of the grid.
WAITING_LINES_PER_SLOT = 4


class _Tasks:
    """Which points run next, and as what tasks: chains of consecutive points along a line (or the spine),
    sized from the points' measured solve times, with the warm start handed on by the task before."""

    def __init__(self, plan, journal, skip, delay):
        from ..backends import line_solver

        self.plan, self.journal, self.skip, self.delay = plan, journal, skip, delay
        # a backend that solves lines gets each line whole (up to MAX_TASK_POINTS): its lanes' predictors and
        # chunks follow the line, so a task cut by the measured times (run to run, worker count to worker count)
        # would move the gaits in their last digits
        self.whole_lines = line_solver(plan.spec.backend, equations=plan.spec.equations) is not None
        # id -> (GaitResult or None, its id or None): the last success on the chain up to and with id, handed on
        # by the task that ran id for each point with successors outside its task (a task is only started after
        # its first point's predecessor, so its warm start is here); dropped once every such successor's task
        # has taken it (``waiting``: how many have not yet)
        self.warm = {}
        self.waiting = {}

    def priority(self, pid):
        return (0 if self.plan.on_spine(pid) else 1, self.plan.rank(pid))

    def chain_next(self, pid):
        """The next point of pid's kind: on its line (its child that is not a spine point) or, for a spine
        point, the next spine point; None at the end."""
        plan = self.plan
        on_spine = plan.on_spine(pid)
        for c in plan.children(pid):
            if plan.on_spine(c) == on_spine:
                return c
        return None

    def chain(self, pid, state, n_timed, time_sum, capacity):
        """The run of consecutive points from ``pid`` that one task solves."""
        # extend along the line (or the spine): a run of consecutive points, one task. The spine too, on
        # parallel executors: one task a spine point made the spine a chain of round trips, each queued
        # behind the line tasks in flight; inline (capacity 1) there is no queue, and a spine point stays a
        # task of its own
        size = 1 if n_timed == 0 else int(min(MAX_TASK_POINTS, max(1, TASK_SECONDS * n_timed / max(time_sum, 1e-9))))
        if self.whole_lines and not self.plan.on_spine(pid):
            size = MAX_TASK_POINTS
        if self.plan.on_spine(pid):
            size = max(1, size // SPINE_TASK_DIVISOR) if capacity > 1 else 1
        chain = [pid]
        nxt = self.chain_next(pid)
        while nxt is not None and not state.is_done(nxt) and len(chain) < size:
            chain.append(nxt)
            nxt = self.chain_next(nxt)
        return chain

    def hand_on(self, q, warm, successors):
        """Keep ``q``'s warm start for the tasks of its ``successors`` (a count) outside its own task."""
        if successors:
            self.warm[q], self.waiting[q] = warm, successors

    def task(self, chain):
        """The :class:`~hipslip_casadi.sweep.executors.SweepTask` of ``chain``."""
        plan, pid = self.plan, chain[0]
        p = plan.pred(pid)
        if p is not None:
            w_gait, w_id = self.warm[p]
            self.waiting[p] -= 1
            if not self.waiting[p]:  # every successor's task has it
                del self.warm[p], self.waiting[p]
        else:
            w_gait, w_id = None, None
        handover = frozenset(chain[:-1]) if plan.on_spine(pid) else frozenset()  # spine points start lines
        journaled = {}
        index = self.journal.index
        for q in chain:  # an earlier run's gaits, read back: candidates verified again where the task runs
            if index.journaled[q] and index.ok[q] and q not in self.skip:
                journaled[q] = journal_candidate(self.journal.read(q))
        inputs = plan.inputs(chain)
        return SweepTask(points=tuple((q, *x) for q, x in zip(chain, inputs)), warm=w_gait, warm_id=w_id,
                         backend=plan.spec.backend, equations=plan.spec.equations, delay=self.delay,
                         handover=handover,
                         # the warm start is not the predecessor: it failed
                         predecessor_failed=p is not None and w_id != p,
                         journaled=journaled, line=not plan.on_spine(pid))


def _lost_worker(err, chains, state, journal):
    """The SweepError of a worker process lost while the points of ``chains`` were held."""
    held = sorted(q for c in chains for q in c)
    return SweepError(
        f"a worker process of the sweep was lost (killed or crashed: {err}); no point failed: the "
        f"{len(held)} points the workers held (point {_ids_text(held)}) are solved when the same command "
        f"is run again, and the {state.done} finished points are kept in {str(journal.path)!r}"
    )


def _task_result(fut, chain, in_flight, state, journal, plan, retry=False):
    """What a finished task returned (a chain's: (entries, handed warm starts); with ``retry``, a retry
    task's entries); its failure as a SweepError (an interrupt and a ParameterError or
    SweepError of its own stay what they are)."""
    try:
        result = fut.result()
    except (ParameterError, SweepError, KeyboardInterrupt):  # an Interrupted (or Ctrl-C) stays an interrupt
        raise
    except BrokenProcessPool as err:  # a worker process died (killed, out of memory): no point failed
        raise _lost_worker(err, [chain, *in_flight.values()], state, journal) from err
    except Exception as err:
        raise SweepError(
            f"point {chain[0]} {_point_text(plan, chain[0])} stopped the sweep with {type(err).__name__}: "
            f"{err}; the {state.done} finished points are kept in {str(journal.path)!r}"
        ) from err
    entries = result if retry else result[0]
    if [e[0] for e in entries] != chain:  # pragma: no cover - defensive
        raise SweepError(f"a task returned points {[e[0] for e in entries]}, expected {chain}")
    return result


def _submit(ex, fn, task, n, done_q, in_flight, state, journal, helped=False):
    """Submit ``fn(task)`` to ``ex`` as task number ``n`` (its points already in ``in_flight``): its future is
    put on ``done_q`` when done; a pool whose worker died is a SweepError naming the points held. With
    ``helped``, a pool whose workers are not warm yet has this process solve the task: a task's results do not
    depend on where it runs."""
    try:
        fut = ex.submit(fn, task, helped=helped)
    except BrokenProcessPool as err:  # a worker died before the pool took this task
        raise _lost_worker(err, in_flight.values(), state, journal) from err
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
    next resume then verifies what this run publishes instead of solving the point once more. A journaled gait
    verified again is journaled again only where what the verification rebuilt differs from the record
    (an edited record sealed again): the journal holds what is published.
    """
    new = []
    for pid, _ok, _t, packed, rec, state in entries:
        if state == REVERIFIED:
            if not journal.holds(pid, packed):
                new.append(replacement(packed))
            continue
        old = journal.read(pid) if journal.index.journaled[pid] else None
        if old is None:
            new.append(packed)
        elif needs_replacement(old, rec):
            new.append(replacement(packed))
    journal.append(new)


def _execute(plan, state, skip, journal, ex, delay, progress, t_start, helped=False):
    """Run every point in dependency order on executor ``ex``; journal each new one as its task finishes.

    ``state`` (every point to do on entry) gets every point's outcome; the journaled gaits of an earlier run
    (but those in ``skip``: recoveries of a retry, solved on their chain) are verified again where the point's
    task runs (a failure, or a gait that does not pass, is solved), and what it journaled is replaced only
    where this run's outcome differs (:func:`_append_records`). ``delay`` is the test-only sleep per point (s);
    ``helped``: this process may solve tasks while the executor's workers start (:func:`_submit`).
    Returns (journaled gaits verified again, journaled gaits that failed their verification, counted from the
    states the tasks return; the chain failures' records of the points in ``skip``, not journaled: the journal
    holds their recovery, verified again in its retry round).
    """
    total = plan.size
    tasks = _Tasks(plan, journal, skip, delay)
    first = plan.first(0)  # the only point without a predecessor
    # the points whose predecessor is done, in two queues: spine points go first (each releases a line), but not
    # while WAITING_LINES_PER_SLOT x the executor's slots of lines wait for their tasks with their warm starts
    # held (there are line tasks to run instead): the spine then stays a few lines ahead, not the whole grid
    spine, lines = [], []
    heapq.heappush(spine if plan.on_spine(first) else lines, (tasks.priority(first), first))
    max_waiting = WAITING_LINES_PER_SLOT * ex.capacity
    done_q = queue.Queue()
    in_flight = {}  # task number -> list of point ids
    resumed, rejected, task_no, n_timed, time_sum = 0, 0, 0, 0, 0.0  # n_timed points took time_sum s in tasks
    chain_failures = {}
    # the finished tasks' entries not journaled yet: while a pool's workers start, this process solves the first
    # tasks itself (_submit), and journals them (and says the progress) once every worker has started, so a
    # journaled point still means that the workers run (a parent killed after it leaves them nothing to clean up)
    held = []

    def settle():
        settled = held[:]
        held.clear()  # before the progress callback, which may raise (an interrupt): each is journaled once
        for finished_entries in settled:
            _append_records(journal, finished_entries)
        if settled and progress is not None:
            progress(state.done, total, state.failed, time.perf_counter() - t_start)

    try:
        while spine or lines or in_flight:
            while (spine or lines) and len(in_flight) < ex.capacity:
                from_spine = bool(spine and (len(tasks.warm) < max_waiting or not lines))
                _, pid = heapq.heappop(spine if from_spine else lines)
                chains = [tasks.chain(pid, state, n_timed, time_sum, ex.capacity)]
                # a backend that solves lines takes several ready lines a task: one batch of all their chunks a
                # round
                while tasks.whole_lines and not from_spine and lines and len(chains) < LINES_PER_TASK:
                    chains.append(tasks.chain(heapq.heappop(lines)[1], state, n_timed, time_sum, ex.capacity))
                task_no += 1
                in_flight[task_no] = [q for c in chains for q in c]
                if len(chains) == 1:
                    _submit(ex, solve_task, tasks.task(chains[0]), task_no, done_q, in_flight, state, journal,
                            helped)
                else:
                    _submit(ex, solve_tasks, tuple(tasks.task(c) for c in chains), task_no, done_q, in_flight,
                            state, journal, helped)
            finished = _finished(done_q, journal)
            if finished is None:
                continue
            n, fut = finished
            chain = in_flight.pop(n)
            entries, handed = _task_result(fut, chain, in_flight, state, journal, plan)
            held.append(entries)
            for pid, success, t, _packed, rec, st in entries:
                state.set(pid, success, rec["warm_start"])
                if pid in skip and not success:
                    chain_failures[pid] = rec
                resumed += st == REVERIFIED
                rejected += st == REJECTED
                n_timed += 1
                time_sum += t
            in_chain = set(chain)
            for q, handed_warm in handed.items():  # the points of the run with successors outside it
                successors = [c for c in plan.children(q) if not state.is_done(c) and c not in in_chain]
                tasks.hand_on(q, handed_warm, len(successors))
                for c in successors:
                    heapq.heappush(spine if plan.on_spine(c) else lines, (tasks.priority(c), c))
            if ex.started():
                settle()
    except BaseException:
        settle()  # this process is alive (an error, an interrupt): what it solved is kept, as the messages say
        raise
    ex.ready()
    settle()
    return resumed, rejected, chain_failures


def _ids_text(ids, shown=8):
    """Point ids for a message: the first ``shown`` of them, then how many more."""
    more = len(ids) - shown
    return ", ".join(map(str, ids[:shown])) + (f" and {more} more" if more > 0 else "")


def _point_text(plan, pid):
    spec = plan.spec
    return "(" + ", ".join(f"{a.name}={a.values[i]:g}" for a, i in zip(spec.axes, plan.index(pid))) + ")"


# --------------------------------------------------------------------------- retries


def _neighbours(plan, pid):
    """The grid neighbours of ``pid``, axis by axis in the spec's order, the lower one first."""
    idx, shape = plan.index(pid), plan.shape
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
#: Most points of one retry task: a round's tasks are built (their starts' gaits read back from the journal)
#: as they are submitted, at most :data:`RETRY_TASKS_PER_SLOT` a slot in flight, so a round of many points
#: holds the starts of a few tasks, not of the round.
MAX_RETRY_TASK_POINTS = 64


def _retry(plan, state, recovered_j, chain_failures, journal, ex, progress, t_start, helped=False):
    """Retry every point the continuation left without a gait, in rounds, on executor ``ex``.

    Round 1 retries each such point from each of its verified grid neighbours (any axis, both directions; its
    chain's warm start excluded: that solve was made) and then from the reference gait (walked to as after a
    failed predecessor, :data:`~hipslip_casadi.sweep.executors.NEIGHBOUR_FAILED_MIN_STEP` on a fast backend;
    not when the chain's start was the reference gait: no finer walk than that one); each later round
    retries the points still without a gait from the neighbours recovered in the round before. The first
    verified result wins and is journaled (it replaces the failure). The starts of a round are fixed before
    it runs (as point ids; their gaits are read back from the journal as each task is built), so the result
    does not depend on the executor. ``recovered_j`` is ``{id: (journal candidate, record)}`` of the points an
    earlier run recovered: verified again in their round instead of solved; one that fails that verification
    and is not recovered again gets its chain failure (``chain_failures``, by id) journaled as a replacement.
    ``helped``: as in :func:`_execute`.
    """
    failed = sorted((int(p) for p in np.flatnonzero(state.status == _FAILED)), key=plan.rank)
    tried = {pid: {state.warm(pid)} for pid in failed}
    attempts = {}
    recovered, reverified, rejected, r, total = 0, 0, 0, 0, plan.size
    while failed:
        r += 1
        points, journaled = [], {}
        for pid in failed:
            starts = [n for n in _neighbours(plan, pid) if n not in tried[pid] and state.ok(n)]
            if r == 1 and state.warm(pid) is not None:  # the reference gait (unless it was the start)
                starts.append(None)
            pending = recovered_j.get(pid)
            if pending is not None and pending[1][RETRY_FIELD]["round"] == r:
                journaled[pid] = pending
            elif pending is not None and pending[1][RETRY_FIELD]["round"] > r:
                starts = []  # recovered in a later round: what it tried before that failed then
            if starts or pid in journaled:
                tried[pid].update(starts)
                points.append((pid, tuple(starts), attempts.get(pid, 0)))
        if not points:
            later = [c[1][RETRY_FIELD]["round"] for pid, c in recovered_j.items() if pid in failed]
            later = [k for k in later if k > r]
            if not later:
                break
            r = min(later) - 1  # nothing to try before a journaled recovery's round: go to it
            continue
        size = max(1, min(MAX_RETRY_TASK_POINTS, -(-len(points) // (RETRY_TASKS_PER_SLOT * ex.capacity))))
        chunks = [points[i:i + size] for i in range(0, len(points), size)]
        done_q = queue.Queue()
        in_flight = {}
        k_next = 0
        while k_next < len(chunks) or in_flight:
            while k_next < len(chunks) and len(in_flight) < RETRY_TASKS_PER_SLOT * ex.capacity:
                chunk = chunks[k_next]
                task = _retry_task(plan, chunk, journal, r, journaled)
                in_flight[k_next] = [q[0] for q in chunk]
                _submit(ex, retry_task, task, k_next, done_q, in_flight, state, journal, helped)
                k_next += 1
            finished = _finished(done_q, journal)
            if finished is None:
                continue
            n, fut = finished
            chain = in_flight.pop(n)
            entries = _task_result(fut, chain, in_flight, state, journal, plan, retry=True)
            # a recovery's record replaces the failure's; a journaled recovery verified again is journaled again
            # where the verification rebuilt something else; one that failed its verification and was not
            # recovered again is replaced by this run's chain failure
            new = []
            for pid, success, _t, packed, _rec, _n, st in entries:
                if st == REVERIFIED:
                    if not journal.holds(pid, packed):
                        new.append(replacement(packed))
                elif success:
                    new.append(packed)
                elif st == REJECTED:
                    new.append(pack_record(chain_failures[pid], replaces=True))
            journal.append(new)
            for pid, success, _t, _packed, rec, n_att, st in entries:
                attempts[pid] = n_att
                reverified += st == REVERIFIED
                rejected += st == REJECTED
                if success:
                    state.set(pid, True, rec["warm_start"])
                    recovered += 1
            if progress is not None:
                progress(state.done, total, state.failed, time.perf_counter() - t_start)
        failed = [pid for pid in failed if not state.ok(pid)]
    return _Retries(attempts, recovered, reverified, rejected)


def _retry_task(plan, chunk, journal, r, journaled):
    """The :class:`~hipslip_casadi.sweep.executors.RetryTask` of ``chunk`` ((id, start ids, attempts before) of
    each point): its inputs built and its starts' gaits read back from the journal now."""
    inputs = plan.inputs([q[0] for q in chunk])
    points = tuple((pid, *x, tuple((None, None) if n is None else (journal.read(n)["gait"], n) for n in starts),
                    before) for (pid, starts, before), x in zip(chunk, inputs))
    return RetryTask(points=points, backend=plan.spec.backend, equations=plan.spec.equations, round=r,
                     journaled={q[0]: journaled[q[0]] for q in chunk if q[0] in journaled})
