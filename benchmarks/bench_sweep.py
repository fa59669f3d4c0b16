"""Speed of a 10,000-point sweep with two worker processes (a script, not a test).

    python3 benchmarks/bench_sweep.py [--backend compiled|cvodes] [--workers 2] [--no-split]

Runs ``hipslip sweep`` over Krel 10-30 (25 values) x gravity 0.2-1.5 g0 (20)
x mass 0.8-1.5 m0 (20), k = m g Krel / l0, 3 m/s, c = 20,000 Ns/m^2 bilinear,
into a temporary folder, end to end: worker start-up, every point solved,
verified and journaled, the CSV, heatmaps and report written. Prints the wall
time and points per second. Goal (issue 12): <= 3 s with --workers 2 on the
compiled fast path, the independent verification included (the default backend
when hipslip_casadi.backends.compiled is importable and its C code builds;
otherwise the CVODES path is timed and said so).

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
would take with no other Python at all), and for the gaits the compiled check
hands to the CVODES re-simulation how its step-doubling estimate compares with
the model residual the re-simulation finds.
"""

import argparse
import collections
import io
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

from hipslip_casadi.cli import main as hipslip

GRID = ["relative_stiffness=10:30:25", "gravity=0.2g0:1.5g0:20", "mass=0.8m0:1.5m0:20"]
GOAL_S = 3.0
#: The compiled functions a solve calls (CompiledGaitFunctions methods), timed and counted in the split.
COMPILED_CALLS = ("newton_step", "residual", "evaluate", "step_doubling")


def default_backend():
    try:
        from hipslip_casadi.backends.compiled import compiled_gait_functions

        compiled_gait_functions("bilinear")
    except Exception as err:  # ImportError, CompilationError: time the reference path instead
        print(f"compiled fast path not available ({type(err).__name__}: {err}); timing the CVODES path")
        return "cvodes"
    return "compiled"


def _argv(backend, workers, out):
    return ["sweep", *[x for g in GRID for x in ("--grid", g)], "--workers", str(workers), "--backend", backend,
            "--out", str(out)]


def split(backend):
    """The sweep inline in this process with its time split by where it goes.

    Returns (wall s, seconds by part, calls and points by kind, hand-over evidence): the last is, for every
    gait the compiled check handed to the CVODES re-simulation, (the step-doubling estimate of its model
    residual, the re-simulation's model residual), empty on the CVODES path.
    """
    import hipslip_casadi.backends as backends
    from hipslip_casadi.exceptions import GaitNotFoundError
    from hipslip_casadi.sweep import executors, runner, spec

    seconds, count = collections.Counter(), collections.Counter()
    saved, handed, doublings = [], [], []

    def timed(owner, name, part, counted=False, seen=None):
        """Time owner.name into seconds[part] (and count its calls by name in ``count``; pass each result to
        ``seen``)."""
        real = getattr(owner, name)
        saved.append((owner, name, real))

        def wrapper(*a, **kw):
            if counted:
                count[name] += 1
            t = time.perf_counter()
            try:
                out = real(*a, **kw)
            finally:
                seconds[part] += time.perf_counter() - t
            if seen is not None:
                seen(out)
            return out

        setattr(owner, name, wrapper)

    real_solver = executors._solver

    def solver(name):
        solve = real_solver(name)

        def point(*a, **kw):
            t = time.perf_counter()
            try:
                g = solve(*a, **kw)
            except GaitNotFoundError:
                seconds["points without a gait (whole solve)"] += time.perf_counter() - t
                count["failed"] += 1
                raise
            seconds["verified points (whole solve)"] += time.perf_counter() - t
            count["ok"] += 1
            return g

        return point

    timed(backends, "find_unknowns", "solve: continuation + Newton")
    timed(backends, "verify", "verify: all")
    if backend == "compiled":
        from hipslip_casadi.backends.compiled import backend as compiled

        from hipslip_casadi.backends.compiled import build

        timed(compiled.CompiledBackend, "_step_doubling_check", "verify: compiled step doubling")
        # a hand-over's estimate is that of the step doubling just before it (the same gait)
        timed(compiled, "check_model_rules", "verify: CVODES hand-over",
              seen=lambda check: handed.append((doublings[-1].model_residual, check.model_residual)))
        for name in COMPILED_CALLS:  # the generated C code itself (through CasADi's buffer interface)
            timed(build.CompiledGaitFunctions, name, "compiled calls", counted=True,
                  seen=doublings.append if name == "step_doubling" else None)
    timed(executors, "gait_record", "journal: records")
    timed(executors, "record_line", "journal: records")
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
    return wall, seconds, count, handed


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", choices=["compiled", "cvodes"], default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-split", action="store_true", help="only the end-to-end run")
    a = ap.parse_args()
    backend = a.backend or default_backend()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sweep"
        argv = _argv(backend, a.workers, out)
        t = time.perf_counter()
        buf = io.StringIO()
        with redirect_stdout(buf):
            code = hipslip(argv)
        wall = time.perf_counter() - t
        if code != 0:
            raise SystemExit(f"hipslip sweep failed with exit code {code}")
        summary = buf.getvalue().splitlines()[0]
        rows = (out / "sweep.csv").read_text().count("\n") - 1
    print(f"hipslip {' '.join(argv[:-2])}")
    print(f"  {summary}")
    verdict = ("met" if wall <= GOAL_S else "not met") if backend == "compiled" else "n/a"
    print(f"10,000-point sweep ({rows} rows), backend {backend}, --workers {a.workers}: {wall:6.1f} s wall, "
          f"{rows / wall:6.0f} points/s  (goal <= {GOAL_S:g} s on 2 workers, compiled path, verification "
          f"included: {verdict})")
    if a.no_split:
        return
    inline, seconds, count, handed = split(backend)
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
    for part in ("verify: compiled step doubling", "verify: CVODES hand-over"):
        if part in seconds:
            print(f"  {'  ' + part:56s} {seconds[part]:6.2f} s")
    rest = ok + failed - solve - verify
    print(f"  {'(all points) the rest of a solve (input checks, set-up)':56s} {rest:6.2f} s")
    for part in ("journal: records", "parent: point inputs", "parent: CSV, heatmaps, report"):
        print(f"  {part:56s} {seconds[part]:6.2f} s")
    other = inline - ok - failed - sum(seconds[p] for p in ("journal: records", "parent: point inputs",
                                                             "parent: CSV, heatmaps, report"))
    print(f"  {'other (plan, journal writes, start-up, the sweep loop)':56s} {other:6.2f} s")
    if "compiled calls" not in seconds:
        return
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
    if handed:
        from hipslip_casadi.backends.compiled import FastOptions
        from hipslip_casadi.backends.compiled.backend import STEP_DOUBLING_MARGIN

        tol = FastOptions().model_tolerance
        est = [e for e, _ in handed]
        ratio = [m / e for e, m in handed]
        print(f"the {len(handed)} gaits handed to the CVODES re-simulation (the step-doubling estimate of their model "
              f"residual above {STEP_DOUBLING_MARGIN * tol:g} = {STEP_DOUBLING_MARGIN:g} of model_tolerance): "
              f"estimate {min(est) / tol:.3f}-"
              f"{max(est) / tol:.3f} of model_tolerance, the re-simulated model residual {min(ratio):.3f}-"
              f"{max(ratio):.3f} of the estimate")


if __name__ == "__main__":
    main()
