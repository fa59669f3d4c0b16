"""A line of gaits in lock step against point by point (a script, not a test).

    python3 benchmarks/bench_batched.py [--points 100] [--lanes 16] [--rounds 5] [--lines 1]

One line of the sweep benchmark's grid: Krel 10-30 at g0 and m0 (k = m g Krel / l0), c = 20,000 Ns/m^2
bilinear, 3 m/s, from the compiled gait at its first point (with ``--lines L``: L such lines at gravities
from 0.8 to 1.2 g0, each started from that gait). Solved

(a) point by point with the compiled backend, each solve warm-started from the gait before it
    (``solve_gait(p, 3.0, initial_guess=previous, backend="compiled")``: the continuation's tangent and Newton,
    then the verification), and
(b) in lock step by the batched backend (``BatchedBackend.solve_lines``: chunks of ``--lanes`` points of every
    line in one batch, Newton on arrays from the secant predictor, then each gait verified as (a) verifies it),

alternately, ``--rounds`` times (the compiled backend's memoised evaluations forgotten before each run).
Prints both times (median of the rounds), the ratio (b)/(a) (the median of the rounds' ratios: both measured
side by side), the share of (b) that is the single-gait verification (each of its gaits verified again
alone), the mapped calls, and the largest torque difference of the points both verify (relative; it must be
at most 1e-8).
"""

import argparse
import statistics
import time

import numpy as np

from hipslip_casadi import Parameters, backend_for, solve_gait, verify_gait
from hipslip_casadi.backends.batched import BatchedOptions

TORQUE_RTOL = 1e-8


def lines(points, count):
    g0 = Parameters().gravity
    return [[Parameters.from_relative_stiffness(k, damping=20_000.0, gravity=g * g0)
             for k in np.linspace(10.0, 30.0, points)] for g in (np.linspace(0.8, 1.2, count) if count > 1 else [1.0])]


def point_by_point(grid, seed):
    gaits = []
    for line in grid:
        prev = seed
        for p in line:
            try:
                prev = solve_gait(p, 3.0, initial_guess=prev, backend="compiled")
                gaits.append(prev)
            except Exception:  # a point without a gait: the next starts from the last gait
                gaits.append(None)
    return gaits


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=100)
    ap.add_argument("--lanes", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--lines", type=int, default=1)
    args = ap.parse_args()
    grid = lines(args.points, args.lines)
    t0 = time.perf_counter()
    batched = backend_for(BatchedOptions(lanes=args.lanes))
    batched.prepare()
    compiled = backend_for("compiled")
    seed = solve_gait(grid[0][0], 3.0, backend="compiled")
    print(f"libraries built or loaded in {time.perf_counter() - t0:.2f} s (mapped widths {batched.mapped.widths})")

    ta, tb, ratios = [], [], []
    for _ in range(args.rounds):
        compiled.clear_cache()
        t = time.perf_counter()
        a = point_by_point(grid, seed)
        ta.append(time.perf_counter() - t)
        compiled.clear_cache()
        calls = dict(batched.mapped.calls)
        t = time.perf_counter()
        b = batched.solve_lines(grid, 3.0, seed)
        tb.append(time.perf_counter() - t)
        ratios.append(tb[-1] / ta[-1])
    new = {k: v - calls.get(k, 0) for k, v in batched.mapped.calls.items()}

    b_gaits = [g for sol in b for g in sol.gaits]
    compiled.clear_cache()
    t = time.perf_counter()
    for g in b_gaits:
        if g is not None:
            verify_gait(g.parameters, 3.0, g.unknowns(), options=batched.options.compiled_options(),
                        backend="compiled")
    t_verify = time.perf_counter() - t

    both = [(x, y) for x, y in zip(a, b_gaits) if x is not None and y is not None]
    diff = max(abs(y.torque - x.torque) / abs(x.torque) for x, y in both)
    n = args.points * args.lines
    where = "at g0" if args.lines == 1 else f"at {args.lines} gravities 0.8-1.2 g0"
    print(f"{args.lines} line(s) of {args.points} points, Krel 10-30 {where}, m0, 3 m/s; {args.rounds} alternating "
          "rounds")
    print(f"(a) point by point, compiled, warm-started: {1e3 * statistics.median(ta):8.1f} ms "
          f"({1e6 * statistics.median(ta) / n:6.0f} us a point), {sum(g is not None for g in a)} verified")
    print(f"(b) lock step, batched, {args.lanes} lanes:      {1e3 * statistics.median(tb):8.1f} ms "
          f"({1e6 * statistics.median(tb) / n:6.0f} us a point), {sum(g is not None for g in b_gaits)} verified, "
          f"{sum(sol.chunks for sol in b)} chunks, {max(sol.rounds for sol in b)} Newton rounds")
    print(f"ratio (b)/(a): {statistics.median(ratios):.3f} (rounds: {', '.join(f'{r:.3f}' for r in ratios)})")
    print(f"the single-gait verification of (b)'s gaits alone: {1e3 * t_verify:.1f} ms "
          f"({100 * t_verify / statistics.median(tb):.0f}% of (b))")
    print(f"mapped calls in (b): {new.get('newton', 0)} Newton ({new.get('newton lanes', 0)} lanes), "
          f"{new.get('residual', 0)} residual ({new.get('residual lanes', 0)} lanes)")
    print(f"largest torque difference on the {len(both)} points both verify: {diff:.2e} relative "
          f"(at most {TORQUE_RTOL:g})")
    if diff > TORQUE_RTOL:
        raise SystemExit(f"the torques differ by {diff:.2e} relative, more than {TORQUE_RTOL:g}")


if __name__ == "__main__":
    main()
