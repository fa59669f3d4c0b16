"""Speed of the pseudo-arclength continuation (a script, not a test).

    python3 benchmarks/bench_continuation.py

Prints the time of a 200-point continuation once the CasADi functions are
built (goal <= 10 s on 2 cores): the k = 15 kN/m family in speed from 3 m/s
through its period doubling and fold near 2.03 m/s (every special point
located), and the nominal family in gravity from 1 g down, both at a fixed
small step so that each run has 200 verified points.
"""

import time

from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.continuation import ContinuationOptions, continue_gait


def _run(start, parameter, to, step, runs=3):
    opts = ContinuationOptions(max_step=step)
    continue_gait(start, parameter, to, max_points=5, step=step, options=opts)  # builds the functions
    times, res = [], None
    for _ in range(runs):
        t = time.perf_counter()
        res = continue_gait(start, parameter, to, max_points=200, step=step, options=opts)
        times.append(time.perf_counter() - t)
    return min(times), res


def main():
    t0 = time.perf_counter()
    k15 = solve_gait(Parameters(stiffness=15_000.0), 3.0)
    continue_gait(k15, "speed", 2.9, max_points=3)
    print(f"start gait and the continuation functions built: {time.perf_counter() - t0:6.2f} s")

    best, res = _run(k15, "speed", 1.5, step=0.0063)
    specials = ", ".join(f"{s.type} at {s.parameter_value:.5f}" for s in res.special_points)
    print(f"k=15 kN/m speed family: {len(res.points)} points, {res.rejected_steps} rejected steps, "
          f"best of 3 {best:6.2f} s ({1e3 * best / len(res.points):.1f} ms/point)  (goal <= 10 s)")
    print(f"    {res.stop_reason}")
    print(f"    special points: {specials}")

    nominal = solve_gait(Parameters(), 3.0)
    best, res = _run(nominal, "gravity", 0.5, step=0.01)
    print(f"nominal gravity family:  {len(res.points)} points, {res.rejected_steps} rejected steps, "
          f"best of 3 {best:6.2f} s ({1e3 * best / len(res.points):.1f} ms/point)  (goal <= 10 s); "
          f"down to g = {res.points[-1].parameter_value:.3f} m/s^2")


if __name__ == "__main__":
    main()
