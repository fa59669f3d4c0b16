"""Parameter sweeps: a grid of gaits, continued along grid lines, in parallel, resumable.

A sweep is a rectangular grid over any gait parameters (:data:`AXES`): every
combination of the axis values is one point, solved with
:func:`hipslip_casadi.solve_gait` (or the compiled fast path) and verified.

Continuation order
    The grid is cut into *lines* along its **last** axis. Each line is swept
    from its first value on, every point continued from its predecessor on
    the line (``initial_guess=`` the neighbour's :class:`GaitResult`). The
    first points of the lines form the *spine*: the lines are visited in
    boustrophedon ("snake") order over the leading axes, so consecutive lines
    are grid neighbours, and the first point of each line is continued from
    the first point of the previous line. The very first point starts from
    the package's reference gait. A point without a verified gait is recorded
    (status ``"failed"``, with the reason) and the next point on its chain is
    continued from the last success on that chain, or from the reference
    gait when there is none. The warm start of every point therefore depends
    only on the grid, never on the scheduling: serial, ``workers=N``
    processes and a Dask cluster give the same results.

Walking gaits
    A sweep of a model with the walking mode sequence
    (:class:`~hipslip_casadi.model.SpringMassWalking`, :attr:`SweepSpec.walking`) goes through the same
    door: every point is a :class:`~hipslip_casadi.gait.WalkingGait` of given energy, solved and verified by
    the walking equations (:class:`~hipslip_casadi.gait.WalkingEquations`), continued, retried and
    journaled (its own record layout) as above; the parameters not given take the model's preset
    (:meth:`~hipslip_casadi.model.GaitModel.reference_start`, 816 J included), a speed or a damping other
    than 0 is refused, and the rows have the walking columns (schema ``"walking_sweep_row"``).

Retries
    Once every chain is done, each point without a gait is retried, in
    rounds: in round 1 from each of its verified grid neighbours (any axis,
    both directions, its chain's warm start excluded) and then from the
    reference gait (walked from as after a failed predecessor); in each later
    round from the neighbours recovered in the round before. The first
    verified result wins; its record (with ``retry``: the round and the
    solves tried) is journaled after the failure's and replaces it. The
    starts of a round are fixed before it runs, so the retries too are the
    same on every executor; on resume a journaled recovery is verified again
    in its round, and does not continue its chain (it failed there).

Resumability
    The output folder is checked before any work
    (:func:`hipslip_casadi.io.check_output_dir`: created, a probe file
    written and removed). The points of each finished task are appended to
    ``DIR/.partial/journal.bin`` as one block of packed records (their
    numbers float64, their text UTF-8; :mod:`.journal` gives the layout),
    written by a single ``write`` call (a killed process leaves either the
    whole block or nothing; a torn last block after a power cut is dropped on
    resume; a failed write, a full disk, is cut back) and flushed to disk with
    ``fsync`` at least every 0.1 s. The journal's first block holds the
    sweep's spec hash, the hipslip_casadi and CasADi versions and the
    fingerprint of the gait code (:func:`code_fingerprint`: a hash of the
    sources of ``dynamics``, ``parameters`` and the ``model``, ``gait`` and
    ``backends`` packages, and of the CasADi version): rerunning the same
    sweep with the same code continues from the journal, without duplicates;
    a different sweep in the same folder, or a journal written by other code,
    is refused. A journal is a cache of candidates, never of results: on
    resume every journaled gait is verified again, at the point's parameters
    from the spec, with the sweep's backend, and what is published is the
    GaitResult that verification builds (none of the record's numbers; the
    solver's own report -- status, iterations, continuation steps, solve
    time -- is carried over, as :func:`~hipslip_casadi.gait.verify` records
    any solver's report without trusting it). A journaled gait that does not
    pass, and a journaled failure (nothing about it can be checked), is
    solved again from the point's warm start on its chain, as in a sweep
    never interrupted: a resumed sweep publishes what a fresh one would. What
    that solve finds is journaled as a replacement of the point's record
    when it differs from it (a new gait always does, the same failure does
    not), so the next resume verifies it instead of solving the point once
    more. The verification costs a fraction of a solve
    (``benchmarks/bench_resume.py`` prints the ratio; ``bench_journal.py``
    the journal's own cost a point). The result files are rendered from the
    journal and swapped into place as one set
    (:func:`hipslip_casadi.io.write_files`) only once every point is done;
    the journal is then removed. The JSON-lines journal of earlier versions
    (``journal.jsonl``) is not resumed: the sweep refuses it, saying to
    finish it with the version that wrote it or to delete ``.partial``.

Memory
    The parent does not hold the sweep's records: it keeps a byte and an
    integer a point (whether it is done and has a gait, its warm start's
    id) and, for the journal, where each point's latest record is (an
    offset, a length and two flags a point: about 25 bytes a point in all).
    The plan (lines, spine, predecessors) is worked out from the grid's
    shape, a point's inputs built where a task needs them. The warm start a
    task hands on is kept until every task it starts has taken it, and the
    spine runs at most 4 lines a task slot ahead of the lines (so a few
    warm starts wait, not one a line); a journaled gait to verify again, and a retry's
    starts, are read back from the journal as the task is built. Once every
    point is done, the rows are read back from the journal in point order
    and streamed into ``sweep.csv``, 4096 at a time; the summary and the
    report are gathered row by row, and the figures get only the rows they
    show (the heatmap axes at the reference point). A 10^6-point sweep
    writes a journal and a ``sweep.csv`` of about 0.7 GB each.
    :attr:`SweepResult.rows` holds every row only for sweeps of at most
    50,000 points (``run_sweep(keep_rows=...)``).

Integrity
    Every block is sealed with the SHA-256 of its bytes and of the previous
    block's seal, and its head carries a check of its own (so a damaged
    length is damage, not a torn write). On resume a block that fails its
    check or its seal (a flipped bit, an edit, a block dropped, repeated or
    moved), a record its layout does not hold (numbers or text missing or
    left over, a non-integer id, unknown flags, a failure without its type,
    a gait that is not a GaitResult's, a duplicate ...) or one that does not
    belong to the grid makes the sweep refuse the journal with one line
    ("journal ... is corrupted (block k at byte b: ...)"). The seal is
    unkeyed: it catches damage but anyone can seal an edited block again, so
    it is not what keeps an edit out of the results: the verification on
    resume is (a resealed edit of a gait's numbers is rebuilt by it, or fails
    it and the point is solved again).

Interrupts and workers
    SIGINT and SIGTERM stop a sweep promptly: the running tasks are
    abandoned (their points are recomputed on resume), every finished point
    stays journaled, and nothing is ever journaled because of an interrupt
    (a failed solve during which a signal arrived is an interrupt, not a
    failure). Worker processes ignore SIGINT (the terminal sends it to the
    whole group; the parent stops them) and watch a pipe held by the parent:
    when the parent ends, even by SIGKILL, they exit, and with them the
    forkserver and multiprocessing's resource tracker, after unlinking the
    pool's named semaphores (no "leaked semaphore" warning). A worker process
    that dies (killed, out of memory) stops the sweep with SweepError "a
    worker process of the sweep was lost": no point is blamed or journaled
    as failed, and the points it held are solved on resume.

Dask
    A worker process killed mid-way is restarted by its nanny and the
    scheduler runs the tasks it held again (a task is a pure function of its
    points and warm start): the sweep carries on. A scheduler address is probed first: connecting and distributed's comm
    handshake must complete within 2 x ``scheduler_timeout`` (default 5 s),
    so an address on which something else listens (an HTTP server) is
    refused instead of hanging; then the cluster is checked (workers
    present, same versions and gait code) before the journal is created: an
    unusable cluster writes nothing.

Testing
    The environment variable ``HIPSLIP_SWEEP_TEST_DELAY`` (seconds, in
    [0, 10]) adds a sleep to every point's solve. It exists for the tests
    only (a subprocess sweep must still be running when the test kills it);
    leave it unset.

Percent positive work
    ``percent_positive_work = 100 W / W_ref``, where ``W_ref`` is the
    positive work per stride at the *reference point*: by default the grid
    point whose every coordinate is the grid value closest (relatively) to
    the sweep's fixed value of that parameter (the gait options, default
    Table 1: 63.3 kg, 9.81 m/s^2, k = 10 kN/m, c = 20,000 Ns/m^2, 65 deg,
    1 m, 3 m/s); ``reference=`` chooses other grid values.

Layout
    :mod:`.spec` (axes, :class:`SweepSpec`, grid parsing, TOML files),
    :mod:`.journal` (the journal), :mod:`.executors` (the solve task and where
    it runs), :mod:`.runner` (the plan and :func:`run_sweep`), :mod:`.outputs`
    (rows, summary, report; the figures the caller hands in); :class:`SweepError` is in
    :mod:`hipslip_casadi.exceptions`.
"""

# re-exports: the public API below, plus the constants and the record helpers that tests and tools use
from ..exceptions import SweepError
from .journal import (  # noqa: F401
    FSYNC_INTERVAL,
    GAIT_CODE,
    code_fingerprint,
    gait_from_record,
    gait_record,
    journal_path,
    pack_record,
    read_journal,
)
from .outputs import CSV_COLUMNS, sweep_rows
from .runner import MAX_TASK_POINTS, TASK_SECONDS, SweepResult, run_sweep  # noqa: F401
from .spec import (  # noqa: F401
    AXES,
    BACKENDS,
    JOURNAL_FORMAT,
    MAX_AXIS_VALUES,
    MAX_POINTS,
    Axis,
    SweepSpec,
    canonical_name,
    load_config,
    parse_assignments,
    parse_axis,
)

__all__ = [
    "AXES",
    "BACKENDS",
    "CSV_COLUMNS",
    "Axis",
    "SweepSpec",
    "SweepError",
    "SweepResult",
    "parse_axis",
    "parse_assignments",
    "load_config",
    "run_sweep",
    "read_journal",
    "journal_path",
    "code_fingerprint",
    "sweep_rows",
]
