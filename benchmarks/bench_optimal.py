"""Speed figures of the optimal hip-torque solver (a script, not a test).

    python3 benchmarks/bench_optimal.py [--skip-study]

Prints, in one run:

* the nominal optimum with N = 40 piecewise-constant intervals once the NLP is
  built: IPOPT's time (goal <= 0.4 s), its iterations and where IPOPT's time
  goes (Hessian of the Lagrangian, constraint Jacobian, the rest), with the
  NLP's stance by fixed-step RK6 in SX (the default; exact Hessians) serially
  and on 2 threads, and by CVODES (``OptimizerOptions(stance="cvodes")``, the
  previous default) for comparison, with the positive work of each verified
  optimum (the RK6 NLP agrees with a CVODES NLP at 1e-12 to ~1e-10 relative;
  CVODES at its default 1e-10 is ~1e-8 off);
* what the independent re-simulation with event-located liftoff costs;
* the whole study ``hipslip study teunissen2007-optimal`` (40 constant-torque
  gaits and optima, the mesh study N = 10-160, the sensitivity cases, files
  and figures) into a temporary folder (goal <= 30 s on 2 cores).
"""

import argparse
import contextlib
import io
import os
import statistics
import tempfile
import time

from hipslip_casadi import IntegratorSettings, Parameters, solve_gait
from hipslip_casadi.optimal_control import (
    OptimalGaitProblem,
    OptimizerOptions,
    get_transcription,
    solve_optimal_gait,
)
from hipslip_casadi.optimal_control.verification import verify_optimum


def _nominal(problem, gait, options, label, repeats=3):
    solve_optimal_gait(problem, warm_start=gait, options=options)  # builds the NLP
    times, ipopt = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        opt = solve_optimal_gait(problem, warm_start=gait, options=options)
        times.append(time.perf_counter() - t)
        ipopt.append(opt.ipopt_time)
    tr = get_transcription(problem.model, problem.intervals, problem.profile,
                           problem.objective, options)
    st = tr.solver.stats()
    hess, jac = st.get("t_wall_nlp_hess_l", 0.0), st.get("t_wall_nlp_jac_g", 0.0)
    t_ip = statistics.median(ipopt)
    print(f"  {label:34s} IPOPT {t_ip:6.3f} s ({opt.iterations} iterations: Hessian {hess:5.3f} s, constraint "
          f"Jacobian {jac:5.3f} s, rest {max(ipopt[-1] - hess - jac, 0.0):5.3f} s), "
          f"total with start and verification {statistics.median(times):6.3f} s, W = {opt.positive_work:.10f} J")
    return opt, t_ip, statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-study", action="store_true", help="leave out the whole study (about 20 s)")
    a = ap.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start (shared machine: medians)")
    problem = OptimalGaitProblem(Parameters(), 3.0, intervals=40)
    gait = solve_gait(Parameters())
    t = time.perf_counter()
    solve_optimal_gait(problem, warm_start=gait)
    print(f"first nominal optimum (builds the NLP): {time.perf_counter() - t:6.2f} s")
    print("nominal optimum, N = 40 piecewise-constant intervals, NLP built (median of 3):")
    opt, t_rk, total = _nominal(problem, gait, OptimizerOptions(), "RK6 stance in SX, serial (default)")
    _, t_rk2, _ = _nominal(problem, gait, OptimizerOptions(parallel="thread"), "RK6 stance, intervals on 2 threads")
    _, t_cv, _ = _nominal(problem, gait, OptimizerOptions(stance="cvodes"), "CVODES stance 1e-10 (before)", 1)
    _nominal(problem, gait, OptimizerOptions(stance="cvodes", integrator=IntegratorSettings(reltol=1e-12,
                                                                                           abstol=1e-12)),
             "CVODES stance 1e-12 (reference)", 1)
    print(f"  N = 40 solver time: {t_rk:.3f} s serial, {t_rk2:.3f} s on 2 threads (goal <= 0.4 s: "
          f"{'met' if min(t_rk, t_rk2) <= 0.4 else 'NOT met'}); {t_cv / t_rk:.1f}x faster than the CVODES NLP")
    check = []
    for _ in range(5):
        t = time.perf_counter()
        verify_optimum(problem, opt.torque_profile, opt.touchdown_velocity, opt.nlp_positive_work,
                       OptimizerOptions(), opt.status, opt.iterations)
        check.append(time.perf_counter() - t)
    v = statistics.median(check)
    print(f"its re-simulation with event-located liftoff (CVODES BDF 1e-12, 400+ points, Newton refinement): "
          f"median {1e3 * v:6.1f} ms = {100 * v / total:4.1f}% of the solve")
    if a.skip_study:
        return
    from hipslip_casadi.cli import main as hipslip

    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
        t = time.perf_counter()
        code = hipslip(["study", "teunissen2007-optimal", "--out", os.path.join(tmp, "out")])
        dt = time.perf_counter() - t
    print(f"hipslip study teunissen2007-optimal (40 gaits and optima, mesh N = 10-160, sensitivity cases, files): "
          f"{dt:6.1f} s, exit {code}  (goal <= 30 s: {'met' if dt <= 30 and code == 0 else 'NOT met'})")


if __name__ == "__main__":
    main()
