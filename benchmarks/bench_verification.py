"""What the check under the model's own rules costs per gait, on each backend (a script, not a test).

    python3 benchmarks/bench_verification.py

On the 40 Teunissen gaits (already solved), it times, per gait and in one run:

* CVODES: the whole verification (:func:`hipslip_casadi.verify_gait`), and in it
  the event-located re-simulation alone (:func:`hipslip_casadi.gait.verification.check_model_rules`);
* compiled: the whole verification (:func:`hipslip_casadi.backends.compiled.verify_gait_fast`)
  and its share beyond re-evaluating the 40-step stride (the step-doubling check),
  and how many gaits the compiled check passed on to the CVODES re-simulation.
"""

import statistics
import time

import numpy as np

from hipslip_casadi import solve_gait_fast
from hipslip_casadi.backends.compiled import compiled_gait_functions, verify_gait_fast
from hipslip_casadi.backends.cvodes import verify_gait
from hipslip_casadi.study import solve_cases
from hipslip_casadi.gait import check_model_rules
from hipslip_studies import teunissen2007

REPEAT = 5


def _median_ms(fn, repeat=REPEAT):
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main():
    cases = teunissen2007.cases()
    cvodes = solve_cases(cases)
    fast = {}
    for case in cases:
        fast[case.key] = solve_gait_fast(case.params, case.speed, initial_guess=fast.get(case.warm_from))
    funcs = compiled_gait_functions()

    rows = []
    for case in cases:
        g, gf = cvodes[case.key], fast[case.key]
        p, v = case.params, case.speed
        rows.append((
            _median_ms(lambda: verify_gait(p, v, g.unknowns())),
            _median_ms(lambda: check_model_rules(p, v, g.unknowns())),
            _median_ms(lambda: verify_gait_fast(p, v, gf.unknowns())),
            _median_ms(lambda: funcs.evaluate(gf.unknowns(), np.array(p.vector()), v), repeat=50),
        ))
    a = np.array(rows)
    fell_back = sum(not gf.verification.method.startswith("compiled") for gf in fast.values())
    print(f"40 Teunissen gaits, median over gaits of the median of {REPEAT} runs")
    print(f"CVODES    verify_gait {np.median(a[:, 0]):6.2f} ms per gait, of which the event-located "
          f"re-simulation {np.median(a[:, 1]):6.2f} ms ({100 * np.median(a[:, 1] / a[:, 0]):4.1f}%)")
    print(f"compiled  verify_gait_fast {np.median(a[:, 2]):6.3f} ms per gait, of which beyond re-evaluating the "
          f"stride {np.median(a[:, 2] - a[:, 3]):6.3f} ms (step doubling + dense check); "
          f"{fell_back} of 40 passed on to the CVODES re-simulation")
    print(f"worst model residual: CVODES {max(g.verification.model_residual for g in cvodes.values()):.2e} m/s, "
          f"compiled {max(g.verification.model_residual for g in fast.values()):.2e} m/s (tolerance 1e-7)")


if __name__ == "__main__":
    main()
