"""Cost of resuming a sweep: re-verifying N journaled gaits against solving them fresh (a script, not a test).

    python3 benchmarks/bench_resume.py [--backend cvodes|compiled|both] [--points N]

A journal is a cache of candidates, never of results: on resume every journaled
gait is verified again (at the spec's parameters, with the sweep's backend)
before it is published. This script runs a sweep of N points (speed x damping
around the paper's nominal gait, every point a verified gait) in this process,
stops it once every point is journaled (the journal is kept, nothing published),
then resumes it: every point is then a journaled gait, verified again and not
solved. It prints both times, taken when the last point is done (before the
files are written, which is the same work in both runs), their ratio, the share
of the resume spent reading (and checking) the journal, and whether the resumed
rows equal the fresh ones.
"""

import argparse
import tempfile
import time
from pathlib import Path

from hipslip_casadi.sweep import SweepSpec, journal_path, parse_axis, read_journal, run_sweep


class _Stop(KeyboardInterrupt):
    """Raised once every point is journaled: the sweep stops there and keeps its journal."""


def _grid(n):
    speeds = max(2, n // 8)
    return (f"damping=18000:24000:{max(2, n // speeds)}", f"speed=2.8:3.4:{speeds}")


def measure(backend, n):
    """(fresh s, resumed s, points, resumed, computed, resumed run end to end s, whether the rows are equal, s to
    read the journal) of a sweep of about ``n`` points with ``backend``."""
    spec = SweepSpec(tuple(parse_axis(g) for g in _grid(n)), backend=backend)
    done_at = {}

    def stop_at_end(done, total, failed, elapsed):
        if done == total:
            done_at["fresh"] = elapsed
            raise _Stop

    def time_end(done, total, failed, elapsed):
        if done == total:
            done_at["resumed"] = elapsed

    with tempfile.TemporaryDirectory() as tmp:
        run_sweep(spec, Path(tmp) / "warmup-not-timed", progress=None)  # imports, the compiled library, caches
        out = Path(tmp) / "out"
        try:
            run_sweep(spec, out, progress=stop_at_end)
        except _Stop:
            pass
        fresh_rows = run_sweep(spec, Path(tmp) / "fresh").rows
        t0 = time.perf_counter()
        read_journal(journal_path(out), gaits=True, equations=spec.equations)  # the resume's reading, alone
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = run_sweep(spec, out, progress=time_end)
        wall = time.perf_counter() - t0
        same = list(res.rows) == list(fresh_rows)  # the rows have no timing: a resumed sweep's are the same
    return done_at["fresh"], done_at["resumed"], spec.size, res.resumed, res.computed, wall, same, t_read


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", choices=["cvodes", "compiled", "both"], default="both")
    ap.add_argument("--points", type=int, default=80, help="about this many grid points (default 80)")
    args = ap.parse_args()
    backends = ["cvodes", "compiled"] if args.backend == "both" else [args.backend]
    for backend in backends:
        try:
            fresh, resumed, n, n_resumed, n_computed, wall, same, t_read = measure(backend, args.points)
        except Exception as err:  # the compiled path without a compiler: say so and go on
            print(f"{backend}: not measured ({type(err).__name__}: {err})")
            continue
        print(f"{backend}: {n} points, fresh {fresh:.3f} s ({1e3 * fresh / n:.2f} ms a point); resumed "
              f"{resumed:.3f} s ({1e3 * resumed / n:.2f} ms a point: {n_resumed} gaits verified again, "
              f"{n_computed} solved; of it {1e3 * t_read / n:.2f} ms reading the journal); "
              f"resume / fresh = {resumed / fresh:.2f}; "
              f"rows equal to the fresh sweep's: {same}; resumed run end to end {wall:.2f} s")


if __name__ == "__main__":
    main()
