"""Speed of the pseudo-arclength continuation: cost per verified point (a script, not a test).

    python3 benchmarks/bench_continuation.py

The family of the README's example (``results/continuation-example``: k = 15
kN/m, speed from 3 m/s towards 1.5 m/s, ``--max-step 0.005 --points 400``,
through its period doubling and fold near 2.03 m/s to the end of the family,
every special point located), once the functions are built, best of 3:

* on CVODES (``ContinuationOptions()``; goal <= 20 ms per verified point),
* on the compiled backend (``ContinuationOptions(solver=FastOptions(steps=COMPILED_STEPS))``;
  goal <= 5 ms per verified point). 80 steps: with the default 40 the discrete
  family's fixed points near the fold are 1e-7 m/s from the model's (the
  verification says so and the family stops there), with 80 they are within
  2e-9 and the family ends where the CVODES one does.

Every point of both is a verified GaitResult; the special points of the two
are printed side by side. Also the nominal family in gravity from 1 g (CVODES).
"""

import time

from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.backends.compiled import FastOptions, solve_gait_fast
from hipslip_casadi.continuation import COMPILED_STEPS, ContinuationOptions, continue_gait
from hipslip_casadi.gait import ModelCheck


def _best(start, parameter, to, options, max_points, step=None, runs=3):
    continue_gait(start, parameter, to, max_points=5, step=step, options=options)  # builds the functions
    times, res = [], None
    for _ in range(runs):
        t = time.perf_counter()
        res = continue_gait(start, parameter, to, max_points=max_points, step=step, options=options)
        times.append(time.perf_counter() - t)
    return min(times), res


def _line(label, best, res, goal_ms):
    n = len(res.points)
    ok = all(isinstance(p.gait.verification, ModelCheck) for p in res.points)
    methods = sorted({p.gait.verification.method.split(",")[0] for p in res.points})
    per = 1e3 * best / n
    print(f"{label}: {n} points ({'all' if ok else 'NOT all'} verified: {'; '.join(methods)}), "
          f"{res.rejected_steps} rejected steps, best of 3 {best:5.2f} s = {per:5.1f} ms per verified point "
          f"(goal <= {goal_ms:g} ms: {'met' if per <= goal_ms else 'NOT met'})")
    print(f"    {res.stop_reason[:160]}")
    print("    special points: " + ", ".join(f"{s.type} at {s.parameter_value:.6f}" for s in res.special_points))


def main():
    p = Parameters(stiffness=15_000.0)
    example = ContinuationOptions(max_step=0.005)
    best, res = _best(solve_gait(p, 3.0), "speed", 1.5, example, 400)
    _line("README example family (k = 15 kN/m, speed), CVODES", best, res, 20)
    fast = ContinuationOptions(max_step=0.005, solver=FastOptions(steps=COMPILED_STEPS))
    best, res = _best(solve_gait_fast(p, 3.0, options=fast.solver), "speed", 1.5, fast, 400)
    _line(f"the same family, compiled ({COMPILED_STEPS} steps)", best, res, 5)
    best, res = _best(solve_gait(Parameters(), 3.0), "gravity", 0.5, ContinuationOptions(max_step=0.01), 200,
                      step=0.01)
    _line("nominal gravity family, CVODES", best, res, 20)


if __name__ == "__main__":
    main()
