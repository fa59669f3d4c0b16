"""Speed figures of the exact parameter sensitivities (a script, not a test).

    python3 benchmarks/bench_sensitivities.py

Prints the time to build the sensitivity functions (first call), of one
gait's sensitivities once built (first and second order; compare with a warm
gait solve), and of differentiating the 40 Teunissen gaits.
"""

import statistics
import time

from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.sensitivities import gait_sensitivities
from hipslip_casadi.study import solve_cases
from hipslip_studies import teunissen2007


def main():
    nominal = solve_gait(Parameters())
    t0 = time.perf_counter()
    gait_sensitivities(nominal)
    print(f"first sensitivities (builds the CasADi functions): {1e3 * (time.perf_counter() - t0):8.1f} ms")

    sens, solves = [], []
    for i in range(20):
        p = Parameters(damping=20_000.0 - 50.0 * (i + 1))
        t = time.perf_counter()
        g = solve_gait(p, initial_guess=nominal)
        solves.append(time.perf_counter() - t)
        t = time.perf_counter()
        gait_sensitivities(g)
        sens.append(time.perf_counter() - t)
    print(f"one gait's sensitivities (7 parameters, 12 outputs, 4 multipliers): median "
          f"{1e3 * statistics.median(sens):6.1f} ms; warm gait solve median {1e3 * statistics.median(solves):6.1f} ms")

    gaits = solve_cases(teunissen2007.cases())
    t = time.perf_counter()
    for g in gaits.values():
        gait_sensitivities(g)
    print(f"sensitivities of the 40 Teunissen gaits: {time.perf_counter() - t:6.2f} s")


if __name__ == "__main__":
    main()
