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
    its lanes in SIMD registers (``BatchedOptions.simd``, the default), and
(c) the same with the lanes one at a time (``simd=False``: the mapped scalar code, the backend before the
    vector library),

alternately, ``--rounds`` times (the compiled backend's memoised evaluations forgotten before each run).
Prints the times (median of the rounds), the ratios (b)/(a), (c)/(a) and (b)/(c) (medians of the rounds'
ratios: measured side by side), the share of (b) that is the single-gait verification (each of its gaits
verified again alone), the mapped calls, whether (b) and (c) found the same gaits bit for bit (they must),
the largest torque difference of the points (a) and (b) verify (relative; it must be at most 1e-8), and the
Newton function of ``--lanes`` lanes alone (residual, Jacobian and step at the line's gaits) in one call of
the vector code, in one of the mapped scalar code, and as ``--lanes`` calls of the compiled backend.
"""

import argparse
import statistics
import time
import timeit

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
    scalar = backend_for(BatchedOptions(lanes=args.lanes, simd=False))
    compiled = backend_for("compiled")
    seed = solve_gait(grid[0][0], 3.0, backend="compiled")
    print(f"libraries built or loaded in {time.perf_counter() - t0:.2f} s ({batched.mapped.lanes_a_register} lanes "
          f"a SIMD register; the scalar code's mapped widths {scalar.mapped.widths})")
    if batched.mapped.lanes_a_register == 1:
        print("  (the vector library did not build here: (b) is the mapped scalar code too)")

    ta, tb, tc, ratios, ratios_c = [], [], [], [], []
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
        new = {k: v - calls.get(k, 0) for k, v in batched.mapped.calls.items()}
        compiled.clear_cache()
        t = time.perf_counter()
        c = scalar.solve_lines(grid, 3.0, seed)
        tc.append(time.perf_counter() - t)
        ratios.append(tb[-1] / ta[-1])
        ratios_c.append(tc[-1] / ta[-1])
    c_gaits = [g for sol in c for g in sol.gaits]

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
    print(f"(c) lock step, batched, scalar lanes:   {1e3 * statistics.median(tc):8.1f} ms "
          f"({1e6 * statistics.median(tc) / n:6.0f} us a point), {sum(g is not None for g in c_gaits)} verified")
    print(f"ratio (b)/(a): {statistics.median(ratios):.3f} (rounds: {', '.join(f'{r:.3f}' for r in ratios)})")
    print(f"ratio (c)/(a): {statistics.median(ratios_c):.3f} (rounds: {', '.join(f'{r:.3f}' for r in ratios_c)})")
    print(f"ratio (b)/(c): {statistics.median([x / y for x, y in zip(tb, tc)]):.3f} (the vector lanes against the "
          "scalar lanes)")
    same = all((x is None) == (y is None) and (x is None or np.array_equal(x.unknowns(), y.unknowns()))
               for x, y in zip(b_gaits, c_gaits))
    print(f"(b) and (c) the same gaits bit for bit: {'yes' if same else 'NO'}")
    print(f"the single-gait verification of (b)'s gaits alone: {1e3 * t_verify:.1f} ms "
          f"({100 * t_verify / statistics.median(tb):.0f}% of (b))")
    print(f"mapped calls in (b): {new.get('newton', 0)} Newton ({new.get('newton lanes', 0)} lanes), "
          f"{new.get('residual', 0)} residual ({new.get('residual lanes', 0)} lanes)")
    print(f"largest torque difference on the {len(both)} points both verify: {diff:.2e} relative "
          f"(at most {TORQUE_RTOL:g})")
    newton_alone(batched, scalar, [g for g in b_gaits if g is not None], args.lanes)
    if diff > TORQUE_RTOL:
        raise SystemExit(f"the torques differ by {diff:.2e} relative, more than {TORQUE_RTOL:g}")
    if not same:
        raise SystemExit("the vector lanes and the scalar lanes found different gaits")


def newton_alone(batched, scalar, gaits, lanes):
    """The Newton function of ``lanes`` lanes (at the first verified gaits) alone: one call of the vector code, one
    of the mapped scalar code, ``lanes`` calls of the compiled backend (best of 5 repeats, microseconds)."""
    gaits = (gaits * lanes)[:lanes]
    model = batched.equations.model
    W = np.array([g.unknowns() for g in gaits], float)
    P = np.array([model.vector(g.parameters) for g in gaits])
    S = np.full(lanes, 3.0)
    funcs = batched.compiled.funcs
    number = max(1, 200 // lanes)

    def best(f):
        return 1e6 * min(timeit.repeat(f, number=number, repeat=5)) / number

    t_vec = best(lambda: batched.mapped.newton_step(W, P, S))
    t_map = best(lambda: scalar.mapped.newton_step(W, P, S))
    t_one = best(lambda: [funcs.newton_step(W[i], P[i], 3.0) for i in range(lanes)])
    print(f"the Newton function of {lanes} lanes alone: vector code {t_vec:.0f} us, mapped scalar code {t_map:.0f} us, "
          f"{lanes} compiled calls {t_one:.0f} us ({t_one / lanes:.1f} us a call): a batch costs "
          f"{t_vec * lanes / t_one:.2f} single-lane calls (ratio compiled/vector {t_one / t_vec:.2f}, "
          f"mapped scalar/vector {t_map / t_vec:.2f})")


if __name__ == "__main__":
    main()
