"""Speed of a 10,000-point sweep with two worker processes (a script, not a test).

    python3 benchmarks/bench_sweep.py [--backend compiled|cvodes] [--workers 2] [--no-split]
                                      [--no-batched] [--rounds 1] [--jax | --no-jax] [--jax-steps 10]

Runs ``hipslip sweep`` (``python -m hipslip_casadi``, a process of its own) over
Krel 10-30 (25 values) x gravity 0.2-1.5 g0 (20) x mass 0.8-1.5 m0 (20),
k = m g Krel / l0, 3 m/s, c = 20,000 Ns/m^2 bilinear, into a temporary folder,
end to end: process start and imports, worker start-up, every point solved,
verified and journaled, the CSV, heatmaps and report written. Prints the wall
time, the CPU time of the whole process tree (the workers included: less
sensitive to the machine's load than the wall), the points per second, and
where the whole process goes outside the sweep's own time (python start and
imports; a process started as a worker starts: imports and the backend's
libraries). Goal (issue 12): <= 3 s with --workers 2 on the
compiled fast path, the independent verification included (the default backend
when hipslip_casadi.backends.compiled is importable and its C code builds;
otherwise the CVODES path is timed and said so).

On the compiled path (unless --no-batched) the same sweep on the batched backend too (``--backend batched``:
each chain's runs of points solved as lines in lock step, the lanes that fail solved alone), its whole
process alternating with the compiled one's, ``--rounds`` times each (the medians printed): its wall and CPU
time, its ratios to the compiled sweep's (and to JAX's, below, when it runs), and whether the two found the
same set of verified gaits, with the largest torque difference on them.

Then (unless --no-split) the same sweep once more in this process (one worker:
the sum of what the workers do), with the time split by where it goes: the
continuation and Newton solves of the verified points, their verification (the
compiled step-doubling check, the CVODES hand-over, the rest: evaluation,
multipliers, GaitResult), the points without a gait, the journal records, and
the parent's share (point inputs, the files written); on the compiled path also
the time in the compiled calls themselves, what the goal leaves for the
points on two workers once the parent's serial work is done against what they
take, the floor of this design (the parent's serial work plus half of the
compiled calls, the CVODES hand-over and the journal records: what two workers
would take with no other Python at all), how many thin step-doubling margins the
third level (4N steps) decided, and for the gaits the compiled check still
hands to the CVODES re-simulation how its estimate compares with the model
residual the re-simulation finds. With the batched sweep, that sweep inline too, its time split the same way
(:func:`report_batched_split`): its continuation + Newton is the lines' lock-step Newton, the lock-step solves
and residuals (retry rounds, failed lanes), the steps' Python between the lock-step calls and the solves made
one by one, and it is what the batched solve's ratio to JAX's solve is measured with.

Then (by default when JAX is importable, ``--jax`` to insist, ``--no-jax`` to skip) the JAX competitor
of issue 22 (``benchmarks/jax_competitor.py``: the same model and grid in JAX, fixed-step RK8, Newton
with jacfwd, vmap and scan, 2 CPU devices) against the package, in the same run: both as whole
processes (``python -m hipslip_casadi sweep`` on the workers, ``python benchmarks/jax_competitor.py``:
process start, imports and JAX's compilation count; JAX once with its persistent compilation cache cold
before the package's sweeps, then warm once in each of their ``--rounds`` rounds, so that the machine's drift
is shared, the median printed), JAX's compilation and solve apart (wall and CPU seconds), the ratios (the solve's with the
package's continuation and Newton time of the split over the workers, when the split ran), and
the results compared on the grid (the points each finds, the largest torque difference on the shared
gaits, up to 10 of the gaits JAX finds that the package does not verify); first a cheap check that
the JAX model agrees with ``solve_gait`` on the nominal gait (3 m/s, Table 1, k = 10 kN/m) to
:data:`JAX_AGREEMENT` relative. The whole processes' ratios are printed in wall and in CPU seconds.
Absolute times differ 2-4x between machines and with their load: the ratios in one run are what counts.
Before anything is timed, the package's modules are compiled to bytecode, as ``pip install`` compiles an
installed package's (and JAX's): a checkout run under ``PYTHONDONTWRITEBYTECODE=1`` would compile them again
in every process.

How to run the comparison (JAX is a benchmark-only extra, not a dependency of the package or its tests)::

    pip install -e ".[jax]"          # or: pip install jax  (CPU wheels; the competitor runs on the CPU)
    nice python3 benchmarks/bench_sweep.py --jax > bench.log 2>&1

from the checkout (``benchmarks/`` on ``sys.path``: the script imports ``jax_competitor`` beside it). The
competitor sets ``XLA_FLAGS=--xla_force_host_platform_device_count=<workers>``, float64 and
``JAX_PLATFORMS=cpu`` itself, in its own process. The whole run takes a few minutes on 2 cores (two
package sweeps, one inline; JAX once cold and ``--rounds`` times warm, its first compilation the longest
part); run it on an otherwise
quiet machine, or read the CPU-s ratios. ``--no-split`` skips the inline sweep (then no solve ratio).
"""

import argparse
import collections
import csv
import importlib.util
import io
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

import jax_competitor  # benchmarks/jax_competitor.py (this script's folder is on sys.path); imports without jax
from hipslip_casadi.cli import main as hipslip
from hipslip_casadi.schema import VERIFIED

GRID = ["relative_stiffness=10:30:25", "gravity=0.2g0:1.5g0:20", "mass=0.8m0:1.5m0:20"]
GOAL_S = 3.0
#: The compiled functions a solve calls (CompiledGaitFunctions methods), timed and counted in the split.
COMPILED_CALLS = ("newton_step", "residual", "evaluate", "step_doubling")
#: The JAX competitor (a script run in its own process).
JAX_SCRIPT = Path(jax_competitor.__file__)
#: The JAX model (RK8, 10 steps) and solve_gait agree on the nominal gait's torque to this, relative.
JAX_AGREEMENT = 1e-7


def default_backend():
    try:
        from hipslip_casadi.backends.compiled import compiled_gait_functions

        compiled_gait_functions()
    except Exception as err:  # ImportError, CompilationError: time the reference path instead
        print(f"compiled fast path not available ({type(err).__name__}: {err}); timing the CVODES path")
        return "cvodes"
    return "compiled"


def _argv(backend, workers, out):
    return ["sweep", *[x for g in GRID for x in ("--grid", g)], "--workers", str(workers), "--backend", backend,
            "--out", str(out)]


def split(backend):
    """The sweep inline in this process with its time split by where it goes.

    Returns (wall s, seconds by part, calls and points by kind, hand-over evidence, third levels): the fourth is,
    for every gait the compiled check handed to the CVODES re-simulation, (the last comparison's estimate of its
    model residual, the re-simulation's model residual), empty on the CVODES path; the last the ModelCheck (or
    None: handed on) of every thin margin the third level (4N steps) was asked to decide.
    """
    import importlib

    from hipslip_casadi.exceptions import GaitNotFoundError
    from hipslip_casadi.sweep import executors, runner, spec

    seconds, count = collections.Counter(), collections.Counter()
    saved, handed, doublings, third = [], [], [], []

    def timed(owner, name, part, counted=False, seen=None, cpu=False):
        """Time owner.name into seconds[part] (and count its calls by name in ``count``; pass each result to
        ``seen``; with ``cpu`` its CPU time too, into seconds[part + " (CPU)"])."""
        real = getattr(owner, name)
        saved.append((owner, name, real))

        def wrapper(*a, **kw):
            if counted:
                count[name] += 1
            t, c = time.perf_counter(), time.process_time() if cpu else 0.0
            try:
                out = real(*a, **kw)
            finally:
                seconds[part] += time.perf_counter() - t
                if cpu:
                    seconds[part + " (CPU)"] += time.process_time() - c
            if seen is not None:
                seen(out)
            return out

        setattr(owner, name, wrapper)

    inside = collections.Counter()  # part -> calls of it running now (the batched split's outer calls only)

    def timed_outer(owner, name, part):
        """Time owner.name into seconds[part] (and its CPU time into seconds[part + " (CPU)"]) where no other call
        timed into ``part`` is running: a part's entry points that call each other are counted once."""
        real = getattr(owner, name)
        saved.append((owner, name, real))

        def wrapper(*a, **kw):
            if inside[part]:
                return real(*a, **kw)
            inside[part] += 1
            t, c = time.perf_counter(), time.process_time()
            try:
                return real(*a, **kw)
            finally:
                inside[part] -= 1
                seconds[part] += time.perf_counter() - t
                seconds[part + " (CPU)"] += time.process_time() - c

        setattr(owner, name, wrapper)

    def timed_steps(owner, name, part):
        """Time the steps owner.name returns (a generator: its backend calls are made by the driver between
        its yields) from their first step to their end into seconds[part], its CPU time into seconds[part + " (CPU)"];
        not those driven in lock step (their lives overlap: the batched split times their calls instead)."""
        real = getattr(owner, name)
        saved.append((owner, name, real))

        def wrapper(*a, **kw):
            if inside["lock step"]:
                return (yield from real(*a, **kw))
            t, c = time.perf_counter(), time.process_time()
            try:
                return (yield from real(*a, **kw))
            finally:
                seconds[part] += time.perf_counter() - t
                seconds[part + " (CPU)"] += time.process_time() - c

        setattr(owner, name, wrapper)

    real_solver = executors._solver

    def counted(ok, t):
        """Count a point's whole solve, begun at ``t``: verified or without a gait."""
        seconds["verified points (whole solve)" if ok else "points without a gait (whole solve)"] += \
            time.perf_counter() - t
        count["ok" if ok else "failed"] += 1

    def solver(name):
        solve = real_solver(name)

        def point(*a, **kw):
            t = time.perf_counter()
            try:
                g = solve(*a, **kw)
            except GaitNotFoundError:
                counted(False, t)
                raise
            counted(True, t)
            return g

        return point

    doors = importlib.import_module("hipslip_casadi.backends")  # the retries' solves, as steps
    real_steps = doors.solve_gait_steps

    def point_steps(*a, **kw):
        t = time.perf_counter()
        try:
            g = yield from real_steps(*a, **kw)
        except GaitNotFoundError:
            counted(False, t)
            raise
        counted(True, t)
        return g

    saved.append((doors, "solve_gait_steps", real_steps))
    doors.solve_gait_steps = point_steps

    solving = importlib.import_module("hipslip_casadi.gait.backend")  # where a backend's solve calls them
    timed_steps(solving, "find_unknowns_steps", "solve: continuation + Newton")
    if backend == "batched":
        batched_parts(timed_outer, saved, seconds, inside)
    else:
        timed(solving, "verify", "verify: all")
    if backend == "compiled":
        from hipslip_casadi.backends.compiled import backend as compiled

        from hipslip_casadi.backends.compiled import build

        timed(compiled.CompiledBackend, "_step_doubling_check", "verify: compiled step doubling")
        timed(compiled.CompiledBackend, "_three_level_check", "verify: third level (4N steps)",
              seen=lambda check: third.append(check))
        # a hand-over's estimate is that of the step doubling just before it (the same gait)
        timed(compiled, "check_model_rules", "verify: CVODES hand-over",
              seen=lambda check: handed.append((doublings[-1].model_residual, check.model_residual)))
        for name in COMPILED_CALLS:  # the generated C code itself (through CasADi's buffer interface)
            timed(build.CompiledGaitFunctions, name, "compiled calls", counted=True,
                  seen=doublings.append if name == "step_doubling" else None)
    timed(executors, "gait_record", "journal: records")
    timed(executors, "pack_record", "journal: records")
    timed(spec.SweepSpec, "grid_inputs", "parent: point inputs")
    timed(runner, "render", "parent: CSV, heatmaps, report")
    executors._solver = solver
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            with redirect_stdout(io.StringIO()):
                code = hipslip(_argv(backend, 1, Path(tmp) / "sweep"))
            wall = time.perf_counter() - t
    finally:
        executors._solver = real_solver
        for owner, name, real in reversed(saved):
            setattr(owner, name, real)
    if code != 0:
        raise SystemExit(f"hipslip sweep (inline) failed with exit code {code}")
    return wall, seconds, count, handed, third


def batched_parts(timed_outer, saved, seconds, inside):
    """The batched split's timers (see :func:`split`): the lines' lock-step Newton, the lock-step solves' and
    residuals' calls and the steps' Python between the lock-step calls (all three continuation + Newton, with the
    one-by-one solves' continuation), every entry point of the verification (counted once where they call each
    other: the single and the lanes' verification, the lanes' evaluations), the tasks."""
    from hipslip_casadi.backends.batched import line
    from hipslip_casadi.backends.batched.backend import BatchedBackend
    from hipslip_casadi.gait import backend as solving
    from hipslip_casadi.gait import lockstep
    from hipslip_casadi.sweep import runner

    timed_outer(line, "newton_lanes", "solve: lines' lock-step Newton")
    for owner, name in ((solving, "verify"), (line, "verify_lanes"), (lockstep, "verify_lanes"),
                        (BatchedBackend, "evaluate_lanes")):
        timed_outer(owner, name, "verify: all")
    for name in ("solve_task", "solve_tasks", "retry_task"):  # inline: the runner calls them itself
        timed_outer(runner, name, "tasks: all")
    real_make, real_drive = lockstep._make, lockstep.drive_lanes
    saved.extend([(lockstep, "_make", real_make), (lockstep, "drive_lanes", real_drive)])

    def make(backend, kind, calls, ks):
        t = time.perf_counter()
        try:
            return real_make(backend, kind, calls, ks)
        finally:
            dt = time.perf_counter() - t
            seconds["lock step: the calls"] += dt
            if (calls[0].kind if kind == "one" else kind) in ("solve", "residual"):
                seconds["solve: lock-step solves and residuals"] += dt

    def drive(items):
        inside["lock step"] += 1
        t = time.perf_counter()
        try:
            return real_drive(items)
        finally:
            inside["lock step"] -= 1
            seconds["lock step: all"] += time.perf_counter() - t

    lockstep._make, lockstep.drive_lanes = make, drive


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", choices=["compiled", "cvodes"], default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-split", action="store_true", help="only the end-to-end run")
    ap.add_argument("--no-batched", action="store_true", help="no sweep on the batched backend")
    ap.add_argument("--rounds", type=int, default=1,
                    help="whole-process sweeps of each backend, alternating (the medians printed; default 1)")
    jax_opt = ap.add_mutually_exclusive_group()
    jax_opt.add_argument("--jax", action="store_true", default=None,
                         help="compare with the JAX competitor (default: when jax is importable)")
    jax_opt.add_argument("--no-jax", dest="jax", action="store_false", help="skip the JAX competitor")
    ap.add_argument("--jax-steps", type=int, default=jax_competitor.STEPS,
                    help=f"the JAX competitor's RK8 steps over the stance (default {jax_competitor.STEPS})")
    a = ap.parse_args()
    global SUBREAPER
    SUBREAPER = _subreaper()
    _bytecode()
    backend = a.backend or default_backend()
    jax = importlib.util.find_spec("jax") is not None
    if a.jax and not jax:
        raise SystemExit("--jax: jax is not importable (pip install 'hipslip-casadi[jax]')")
    backends = [backend] + (["batched"] if backend == "compiled" and not a.no_batched else [])
    runs = {b: [] for b in backends}
    competitor = JaxRuns(a.workers, a.jax_steps) if a.jax is not False and jax else None
    if competitor is not None:
        competitor.run()  # its compilation cache cold: the first run
    for _ in range(max(1, a.rounds)):  # alternating: the machine's load drifts alike over all
        for b in backends:
            runs[b].append(sweep_process(b, a.workers))
        if competitor is not None:
            competitor.run()  # its compilation cache warm
    wall, cpu, summary, rows = _median(runs[backend])
    batched = _median(runs["batched"]) if "batched" in runs else None
    print(f"hipslip {' '.join(_argv(backend, a.workers, '')[:-2])}")
    print(f"  {summary}")
    verdict = ("met" if wall <= GOAL_S else "not met") if backend == "compiled" else "n/a"
    print(f"10,000-point sweep ({len(rows)} rows), backend {backend}, --workers {a.workers}: {wall:6.1f} s wall "
          f"(the whole process: python start and imports included), {cpu:.1f} CPU-s (the workers' included), "
          f"{len(rows) / wall:6.0f} points/s  (goal <= {GOAL_S:g} s on 2 workers, compiled path, verification "
          f"included: {verdict})")
    report_whole_process(backend, wall, summary)
    if batched is not None:
        report_batched((wall, cpu, rows), batched, a.workers, len(runs[backend]))
    inline_split = batched_split = None
    if not a.no_split:
        inline_split = report_split(backend)
        if batched is not None:
            batched_split = report_batched_split()
    if a.jax is False:
        return
    if not jax:
        print("JAX competitor skipped: jax is not importable (pip install 'hipslip-casadi[jax]' to compare)")
        return
    try:
        compare_jax(backend, a.workers, (wall, cpu), rows, inline_split, competitor,
                    None if batched is None else batched[:2], batched_split)
    finally:
        competitor.close()


class JaxRuns:
    """The JAX competitor's whole processes (``python benchmarks/jax_competitor.py``) with one persistent
    compilation cache and results file, in a temporary folder: the first :meth:`run` with the cache cold, the
    others warm (run between the package's sweeps, so that the machine's drift is shared)."""

    def __init__(self, workers, steps):
        self.workers, self.steps = workers, steps
        self._tmp = tempfile.TemporaryDirectory()
        self.npz = Path(self._tmp.name) / "jax.npz"
        self.runs = []  # (wall s, CPU s, its summary dict)

    def run(self):
        wall, cpu, stdout = _whole_process([sys.executable, str(JAX_SCRIPT), "--out", str(self.npz), "--devices",
                                            str(self.workers), "--steps", str(self.steps), "--cache",
                                            str(Path(self._tmp.name) / "cache")])
        self.runs.append((wall, cpu, json.loads(stdout.splitlines()[-1])))

    def results(self):
        """The arrays of the last run's results (the same grid every run)."""
        import numpy as np

        return dict(np.load(self.npz))

    def close(self):
        self._tmp.cleanup()


def _bytecode():
    """Compile the package's modules to bytecode (``__pycache__``) before anything is timed, as ``pip install``
    does for an installed package (and for JAX, NumPy and matplotlib here): an editable checkout run under
    ``PYTHONDONTWRITEBYTECODE=1`` would otherwise compile every module again in every process it starts."""
    import compileall

    import hipslip_casadi

    folder = Path(hipslip_casadi.__file__).parent
    if not compileall.compile_dir(str(folder), quiet=1):
        print(f"could not compile {folder} to bytecode: the package's processes compile their modules as they start")


def sweep_process(backend, workers):
    """(wall s, CPU s, summary line, CSV rows) of the sweep on ``backend`` as a whole process
    (``python -m hipslip_casadi sweep``, :func:`_whole_process`), its CSV checked against its summary."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sweep"
        wall, cpu, stdout = _whole_process([sys.executable, "-m", "hipslip_casadi", *_argv(backend, workers, out)])
        summary = stdout.splitlines()[0]
        rows = _package_rows(out / "sweep.csv")
    said = re.search(r"([0-9]+) verified gaits", summary)
    read = sum(ok for ok, _, _ in rows.values())
    if said is None or int(said.group(1)) != read:  # the CSV read with another vocabulary than the sweep's
        raise SystemExit(f"the sweep's CSV has {read} rows with status {VERIFIED!r}; its summary says: {summary}")
    return wall, cpu, summary, rows


def _median(runs):
    """The run of median wall time (the first of the two middle ones for an even count)."""
    return sorted(runs, key=lambda r: r[0])[(len(runs) - 1) // 2]


def report_batched(compiled, batched, workers, rounds):
    """Print the batched backend's sweep (wall s, CPU s, summary, rows: :func:`sweep_process`) against the
    compiled one's ((wall s, CPU s, rows)): times, ratios, the verified gaits of each and their torques."""
    c_wall, c_cpu, c_rows = compiled
    b_wall, b_cpu, summary, b_rows = batched
    c_ok = {k for k, (ok, _, _) in c_rows.items() if ok}
    b_ok = {k for k, (ok, _, _) in b_rows.items() if ok}
    shared = c_ok & b_ok
    d, rel = max(((abs(c_rows[k][1] - b_rows[k][1]), abs(c_rows[k][1] - b_rows[k][1]) / abs(c_rows[k][1]))
                  for k in shared), default=(float("nan"), float("nan")))
    print(f"  backend batched: {summary}")
    runs = f"the medians of {rounds} alternating runs each" if rounds > 1 else "one run each, alternating"
    print(f"10,000-point sweep, backend batched, --workers {workers}: {b_wall:6.1f} s wall (the whole process), "
          f"{b_cpu:.1f} CPU-s, {len(b_rows) / b_wall:6.0f} points/s; batched / compiled: {b_wall / c_wall:.2f} in "
          f"wall, {b_cpu / c_cpu:.2f} in CPU-s ({runs})")
    same = "the same set" if b_ok == c_ok else (f"NOT the same set: compiled only {len(c_ok - b_ok)}, batched only "
                                                 f"{len(b_ok - c_ok)}")
    print(f"  verified gaits: compiled {len(c_ok):,}, batched {len(b_ok):,}: {same}; largest torque difference on "
          f"the {len(shared):,} shared: {d:.2e} N m ({rel:.1e} relative)")


def report_whole_process(backend, wall, summary):
    """Print where the sweep's whole process goes outside the sweep itself: the sweep's own time (the end of its
    summary line), a process that only starts and imports the command line, and one that starts as a worker does
    (the command line's imports, then the backend's libraries loaded: :func:`~hipslip_casadi.sweep.executors.prepare_backend`)."""
    found = re.search(r"([0-9.]+) s$", summary)
    own = float(found.group(1)) if found else float("nan")
    start, start_cpu, _ = _whole_process([sys.executable, "-c", "import hipslip_casadi.cli"])
    worker, worker_cpu, _ = _whole_process([sys.executable, "-c", WORKER_START.format(backend=backend)])
    print(f"  the whole process {wall:.2f} s: the sweep's own time {own:.2f} s (its summary: plan, worker start-up, "
          f"points, journal, outputs), the rest {wall - own:.2f} s (python start, imports, exit); a process that "
          f"only imports the command line takes {start:.2f} s ({start_cpu:.2f} CPU-s), one that starts as a worker "
          f"(imports and the backend's libraries) {worker:.2f} s ({worker_cpu:.2f} CPU-s)")


#: A process that starts as a sweep worker does: the package's imports and the backend prepared (its libraries).
WORKER_START = ("import hipslip_casadi.cli; from hipslip_casadi.sweep import executors; "
                "from hipslip_casadi.backends import backend_for; backend_for({backend!r}).prepare()")


def report_split(backend):
    """Print where the time of the sweep inline goes; returns its (continuation + Newton wall s, its CPU s, points)."""
    inline, seconds, count, handed, third = split(backend)
    print(f"where the time goes (the same sweep inline in this process, {inline:.1f} s wall, "
          f"{count['ok']} verified points, {count['failed']} without a gait):")
    ok, failed = seconds["verified points (whole solve)"], seconds["points without a gait (whole solve)"]
    solve, verify = seconds["solve: continuation + Newton"], seconds["verify: all"]
    # find_unknowns and verify run inside both kinds of point: their lines below are over all points
    for label, value, n in (("verified points (the whole solve)", ok, count["ok"]),
                            ("points without a gait (continuation to the failure)", failed, count["failed"])):
        print(f"  {label:56s} {value:6.2f} s  {1e3 * value / max(n, 1):6.3f} ms a point")
    print(f"  {'(all points) continuation + Newton':56s} {solve:6.2f} s")
    print(f"  {'(all points) verification':56s} {verify:6.2f} s")
    for part in ("verify: compiled step doubling", "verify: third level (4N steps)", "verify: CVODES hand-over"):
        if part in seconds:
            print(f"  {'  ' + part:56s} {seconds[part]:6.2f} s")
    rest = ok + failed - solve - verify
    print(f"  {'(all points) the rest of a solve (input checks, set-up)':56s} {rest:6.2f} s")
    for part in ("journal: records", "parent: point inputs", "parent: CSV, heatmaps, report"):
        print(f"  {part:56s} {seconds[part]:6.2f} s")
    other = inline - ok - failed - sum(seconds[p] for p in ("journal: records", "parent: point inputs",
                                                             "parent: CSV, heatmaps, report"))
    print(f"  {'other (plan, journal writes, start-up, the sweep loop)':56s} {other:6.2f} s")
    result = (solve, seconds["solve: continuation + Newton (CPU)"], count["ok"] + count["failed"])
    if "compiled calls" not in seconds:
        return result
    c, handover = seconds["compiled calls"], seconds["verify: CVODES hand-over"]
    calls = ", ".join(f"{name} {count[name] / 1e4:.2f}" for name in COMPILED_CALLS)
    print(f"  {'(all points) in the compiled calls (C, buffers set)':56s} {c:6.2f} s  (calls a point: {calls})")
    serial = seconds["parent: point inputs"] + seconds["parent: CSV, heatmaps, report"] + other
    budget = 2 * (GOAL_S - serial)
    python = ok + failed + seconds["journal: records"] - c - handover
    print(f"what {GOAL_S:g} s on 2 workers leaves for the points: 2 x ({GOAL_S:g} s - {serial:.2f} s of the parent's "
          f"serial work, measured inline) = {budget:.2f} CPU-s; they take {c:.2f} s in the compiled calls, {handover:.2f} s in "
          f"the CVODES hand-over and {python:.2f} s of Python (continuation, verification, GaitResult, journal "
          f"records), {c + handover + python:.2f} s in all")
    records = seconds["journal: records"]
    floor = serial + (c + handover + records) / 2
    left = max(0.0, 2 * (GOAL_S - floor))
    points = count["ok"] + count["failed"]
    print(f"the floor of this design on 2 workers: the parent's serial {serial:.2f} s + (compiled calls {c:.2f} + "
          f"hand-over {handover:.2f} + journal records {records:.2f}) / 2 = {floor:.2f} s before any continuation, "
          f"verification or GaitResult Python and the workers' start-up; {GOAL_S:g} s leaves "
          f"{left:.2f} CPU-s ({1e6 * left / points:.0f} us a point) "
          f"for them, against {python - records:.2f} s now")
    if third:
        from hipslip_casadi.backends.compiled import FastOptions

        tol = FastOptions().model_tolerance
        decided = [c.model_residual / tol for c in third if c is not None]
        print(f"the {len(third)} gaits the step doubling left to the third level (4N steps): {len(decided)} decided "
              + (f"there (estimate {min(decided):.3f}-{max(decided):.3f} of model_tolerance)" if decided else "there")
              + f", {len(third) - len(decided)} handed on to CVODES")
    if handed:
        from hipslip_casadi.backends.compiled import FastOptions
        from hipslip_casadi.backends.compiled.backend import STEP_DOUBLING_MARGIN

        tol = FastOptions().model_tolerance
        est = [e for e, _ in handed]
        ratio = [m / e for e, m in handed]
        print(f"the {len(handed)} gaits handed to the CVODES re-simulation (the last comparison's estimate of their model "
              f"residual above {STEP_DOUBLING_MARGIN * tol:g} = {STEP_DOUBLING_MARGIN:g} of model_tolerance): "
              f"estimate {min(est) / tol:.3f}-"
              f"{max(est) / tol:.3f} of model_tolerance, the re-simulated model residual {min(ratio):.3f}-"
              f"{max(ratio):.3f} of the estimate")
    return result


def report_batched_split():
    """Print where the time of the batched sweep inline goes; returns its (continuation + Newton wall s, the same
    as CPU s: one process, no waits, points)."""
    inline, seconds, count, _, third = split("batched")
    parts = (("the lines' lock-step Newton (each chain's line, a chunk a batch)", seconds["solve: lines' lock-step Newton"]),
             ("the lock-step solves and residuals (retry rounds, failed lanes)",
              seconds["solve: lock-step solves and residuals"]),
             ("the steps' Python between the lock-step calls", seconds["lock step: all"] - seconds["lock step: the calls"]),
             ("the solves one by one (continuation and Newton)", seconds["solve: continuation + Newton"]))
    solve = sum(v for _, v in parts)
    tasks, verify, records = seconds["tasks: all"], seconds["verify: all"], seconds["journal: records"]
    points = 10_000
    print(f"where the time goes, batched (the same sweep inline in this process, {inline:.1f} s wall):")
    print(f"  {'the tasks (every point solved, verified and journaled)':66s} {tasks:6.2f} s  "
          f"{1e6 * tasks / points:5.0f} us a point")
    print(f"  {'(all points) continuation + Newton':66s} {solve:6.2f} s  {1e6 * solve / points:5.0f} us a point")
    for label, value in parts:
        print(f"  {'  ' + label:66s} {value:6.2f} s")
    print(f"  {'(all points) verification (the evaluations in lanes included)':66s} {verify:6.2f} s")
    print(f"  {'journal: records':66s} {records:6.2f} s")
    print(f"  {'the rest of the tasks (inputs, set-up, the lines predictors, outcomes)':66s} "
          f"{tasks - solve - verify - records:6.2f} s")
    for part in ("parent: point inputs", "parent: CSV, heatmaps, report"):
        print(f"  {part:66s} {seconds[part]:6.2f} s")
    other = inline - tasks - seconds["parent: point inputs"] - seconds["parent: CSV, heatmaps, report"]
    print(f"  {'other (plan, journal writes, start-up, the sweep loop)':66s} {other:6.2f} s")
    return solve, solve, points


def _package_rows(csv_path):
    """(i_relative_stiffness, i_gravity, i_mass) -> (verified?, torque, (Krel, g / g0, m / m0)) of a sweep's CSV."""
    rows = {}
    with open(csv_path, newline="") as f:
        for r in csv.DictReader(f):
            key = (int(r["i_relative_stiffness"]), int(r["i_gravity"]), int(r["i_mass"]))
            ok = r["status"] == VERIFIED
            rows[key] = (ok, float(r["torque"]) if ok else float("nan"),
                         (float(r["relative_stiffness"]), float(r["gravity_factor"]), float(r["mass_factor"])))
    return rows


def _children_cpu():
    """User + system CPU s of this process's finished children (and the descendants they waited for)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _subreaper():
    """Make this process the reaper of its orphaned descendants (Linux ``PR_SET_CHILD_SUBREAPER``); True if it is.

    The sweep's workers are children of multiprocessing's forkserver, which reaps them but is itself not waited
    for by the sweep: it outlives it for a moment and would be reaped by init, its CPU time (and its workers')
    lost. As the subreaper this process reaps it (:func:`_reap_orphans`) and so counts their CPU time.
    """
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0) == 0  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):  # not Linux
        return False


#: Set by :func:`main` (True where this process is the subreaper; not on import: a test importing the module
#: would become the reaper of its orphans).
SUBREAPER = False


def _reap_orphans(timeout=10.0):
    """Wait (up to ``timeout`` s) for the descendants left to this process (the forkserver, the resource tracker)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            time.sleep(0.01)


def _whole_process(argv):
    """(wall s, CPU s, stdout) of ``argv`` run as its own process; SystemExit with its last stderr line on failure.

    The CPU s are those of the process and of all its descendants (the sweep's workers included, see
    :func:`_subreaper`; NaN where this process cannot be their reaper): every core, less sensitive to the
    machine's load than the wall time. The wall time ends when the process exits.
    """
    t, c = time.perf_counter(), _children_cpu()
    run = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - t
    _reap_orphans()
    cpu = _children_cpu() - c if SUBREAPER else float("nan")
    if run.returncode != 0:
        last = (run.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise SystemExit(f"{Path(argv[1]).name if argv[1] != '-m' else argv[2]} failed "
                         f"(exit {run.returncode}): {last}")
    return wall, cpu, run.stdout


def check_jax_model(steps):
    """The JAX model's nominal gait (RK8 with ``steps`` steps) against solve_gait's: (JAX torque, package torque,
    relative difference)."""
    from hipslip_casadi import Parameters, solve_gait

    _, _, out = _whole_process([sys.executable, str(JAX_SCRIPT), "--check", "--devices", "1", "--steps", str(steps)])
    jax_torque = json.loads(out.splitlines()[-1])["torque"]
    torque = solve_gait(Parameters(), 3.0).torque
    return jax_torque, torque, abs(jax_torque / torque - 1)


def _jax_verdict(res, key):
    """Why the JAX competitor's point ``key`` is not valid (its arrays ``res``), in a few words."""
    if not res["converged"][key]:
        return f"JAX did not converge (residual {res['residual'][key]:.2g})"
    reasons = []
    if not res["flight_time"][key] >= jax_competitor.MIN_FLIGHT_TIME:
        reasons.append(f"JAX flight time {res['flight_time'][key]:.3g} s < {jax_competitor.MIN_FLIGHT_TIME:g} s")
    if not res["clearance"][key] >= 0:
        reasons.append(f"liftoff {-res['clearance'][key]:.3g} m below the touchdown height")
    if not res["min_inner_vertical_force"][key] > 0:
        reasons.append("F_y <= 0 inside the stance")
    return ", ".join(reasons) or "?"


def compare_jax(backend, workers, package, rows, inline_split, competitor, batched=None, batched_split=None):
    """Print the package's sweep (its whole process's (wall s, CPU s) and CSV rows, :func:`_package_rows`) against
    the JAX competitor's whole processes (``competitor``, a :class:`JaxRuns`: once with its compilation cache cold,
    then warm between the package's sweeps, the median printed) and their results on the grid; ``batched``: the
    batched backend's sweep's (wall s, CPU s) too, or None; ``inline_split`` and ``batched_split``: the solve's
    (wall s, CPU s, points) of each split (:func:`report_split`, :func:`report_batched_split`), or None."""
    pkg_wall, pkg_cpu = package
    runs, steps = competitor.runs, competitor.steps

    jt, pt, rel = check_jax_model(steps)
    verdict = "agrees" if rel <= JAX_AGREEMENT else "DOES NOT AGREE"
    print(f"JAX model check, nominal gait (Table 1, k = 10 kN/m, 3 m/s): torque {jt:.9f} N m (JAX, RK8 x {steps} "
          f"steps) vs {pt:.9f} N m (solve_gait), {rel:.1e} relative: {verdict} (<= {JAX_AGREEMENT:g})")
    res = competitor.results()
    (jax_wall, jax_cpu, info), (warm_wall, warm_cpu, warm) = runs[0], _median(runs[1:])
    solve_s = info["solve_s"]
    points = len(rows)
    print(f"the package against the JAX competitor ({points:,} points, all whole processes in this run; "
          f"{workers} workers / {info['devices']} JAX CPU devices; wall s, CPU s of the process in parentheses):")
    print(f"  {'':44s} {'whole process':>17s} {'compile':>16s} {'solve':>16s} {'us a point':>11s}")
    print(f"  {'hipslip sweep, backend ' + backend:44s} {pkg_wall:6.2f} s ({pkg_cpu:6.2f}) {'-':>16s} {'-':>16s} "
          f"{1e6 * pkg_wall / points:11.0f}")
    if batched is not None:
        print(f"  {'hipslip sweep, backend batched':44s} {batched[0]:6.2f} s ({batched[1]:6.2f}) {'-':>16s} "
              f"{'-':>16s} {1e6 * batched[0] / points:11.0f}")
    for label, wall, cpu, i in ((f"JAX, RK8 x {steps}, Newton jacfwd, vmap", jax_wall, jax_cpu, info),
                                ("JAX again, its compilation cache warm" + (f" ({len(runs) - 1} runs' median)"
                                                                            if len(runs) > 2 else ""),
                                 warm_wall, warm_cpu, warm)):
        print(f"  {label:44s} {wall:6.2f} s ({cpu:6.2f}) {i['compile_s']:6.2f} s ({i['compile_cpu_s']:5.2f}) "
              f"{i['solve_s']:6.2f} s ({i['solve_cpu_s']:5.2f}) {1e6 * i['solve_s'] / points:11.0f}")
    print(f"  JAX's compile: tracing and lowering {info['lower_s']:.2f} s, then XLA's compiler "
          f"{info['compile_s'] - info['lower_s']:.2f} s (cache cold) / the cache's load "
          f"{warm['compile_s'] - warm['lower_s']:.2f} s (warm)")
    print(f"  whole process, package / JAX: {pkg_wall / jax_wall:.2f} (cache warm: {pkg_wall / warm_wall:.2f})  "
          f"(the goal of issue 22: <= 1); in CPU-s {pkg_cpu / jax_cpu:.2f} (cache warm: {pkg_cpu / warm_cpu:.2f})")
    if batched is not None:
        print(f"  whole process, batched / JAX: {batched[0] / jax_wall:.2f} (cache warm: {batched[0] / warm_wall:.2f}); "
              f"in CPU-s {batched[1] / jax_cpu:.2f} (cache warm: {batched[1] / warm_cpu:.2f})")
    for label, what, measured in (("package", "the package's continuation + Newton", inline_split),
                                  ("batched", "the batched sweep's continuation + Newton", batched_split)):
        if measured is None:
            continue
        solve, solve_cpu, n = measured
        per_worker = solve / workers
        print(f"  solve, {label} / JAX: {per_worker / solve_s:.2f}  ({what} measured inline, {solve:.2f} s over "
              f"{n:,} points, / {workers} workers = {per_worker:.2f} s, against JAX's solve; goal <= 2); in CPU-s "
              f"{solve_cpu / info['solve_cpu_s']:.2f} (cache warm: {solve_cpu / warm['solve_cpu_s']:.2f}; "
              f"{solve_cpu:.2f} CPU-s against JAX's on all its devices)")
    valid = res["valid"]
    torque = res["unknowns"][..., 0]
    both, jax_only, pkg_only = [], [], []
    for key, (ok, t, prm) in rows.items():
        j = bool(valid[key])
        if ok and j:
            both.append((abs(t - torque[key]), abs(t - torque[key]) / abs(t), key))
        elif j:
            jax_only.append((key, prm, float(torque[key]), float(res["flight_time"][key])))
        elif ok:
            pkg_only.append((key, prm))
    print(f"  gaits: JAX finds {int(valid.sum()):,} valid (residual < {jax_competitor.RESIDUAL_TOLERANCE:g}, "
          f"flight time >= {jax_competitor.MIN_FLIGHT_TIME:g} s, F_y > 0 on the RK nodes inside the stance), "
          f"the package verifies "
          f"{sum(ok for ok, _, _ in rows.values()):,}; both {len(both):,}, JAX only {len(jax_only)}, "
          f"package only {len(pkg_only)}")
    if both:
        d, r, key = max(both)
        above = sum(b[1] > JAX_AGREEMENT for b in both)
        print(f"  torque on the {len(both):,} shared gaits: max |difference| {d:.2e} N m ({max(b[1] for b in both):.1e}"
              f" relative) at Krel {rows[key][2][0]:g}, g {rows[key][2][1]:.4g} g0, m {rows[key][2][2]:.4g} m0; "
              f"{above} above {JAX_AGREEMENT:g} relative")
    for key, (krel, g, m), t, t_f in jax_only[:10]:
        print(f"    JAX only: Krel {krel:g}, g {g:.4g} g0, m {m:.4g} m0: torque {t:.6f} N m, flight time {t_f:.4g} s")
    if len(jax_only) > 10:
        print(f"    ... and {len(jax_only) - 10} more")
    for key, (krel, g, m) in pkg_only[:10]:
        print(f"    package only: Krel {krel:g}, g {g:.4g} g0, m {m:.4g} m0: {_jax_verdict(res, key)}")


if __name__ == "__main__":
    main()
