"""Side by side: the CVODES path, the compiled fast path and a plain SciPy implementation.

    python3 benchmarks/bench_scipy_vs_casadi.py [--repeats N]

Needs SciPy (the ``benchmark`` extra). On the 40 Teunissen (2007) gaits of
Table 2, each warm-started from its neighbour as in
``hipslip_studies.teunissen2007.cases()`` (WARM_FROM), it prints per-gait
times of

* ``solve_gait`` (CVODES stride map; Newton with Broyden updates, the default;
  KINSOL and IPOPT beside it, ``SolverOptions(method=...)``),
* ``solve_gait_fast`` (compiled fixed-step stance, Newton),
* the SciPy reference (``benchmarks/scipy_reference.py``: solve_ivp DOP853
  with a terminal liftoff event, closed-form flight, fsolve, natural-parameter
  continuation in steps of at most 0.1),

the totals and both ratios (SciPy/CVODES, goal >= 10x; SciPy/compiled), every
gait verified (each a GaitResult with its ModelCheck: the CVODES Adams 1e-12
re-simulation, or the compiled step-doubling check), where the time of a
CVODES gait goes (solve / re-evaluation with the Jacobian / model check /
multipliers, from an instrumented pass), the torque agreement (matched
accuracy), the build time of the compiled code and a warm-started fast gait.

Times are medians over ``--repeats`` runs of the whole sequence (SciPy: one
run by default, it is slow), each run from cold caches (the CVODES backend
memoises its evaluations: a repeated sequence would otherwise be free): the
machine may be shared, so medians, not means, and all ratios from this run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi
import scipy  # benchmark-only dependency (the "benchmark" extra)

import hipslip_casadi.backends as backends_module
import hipslip_casadi.gait.verification as verification_module
from hipslip_casadi import SolverOptions, __version__, solve_gait
from hipslip_casadi.backends.compiled import FastOptions, compiled_backend, compiled_gait_functions, solve_gait_fast
from hipslip_casadi.backends.cvodes import cvodes_backend
from hipslip_casadi.gait import GaitResult, ModelCheck
from hipslip_casadi.gait.homotopy import forget_reference_gaits
from hipslip_studies import teunissen2007


def _load_sibling(name):
    """The sibling file benchmarks/NAME.py (benchmarks/ is not a package)."""
    path = Path(__file__).resolve().with_name(f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


scipy_reference = _load_sibling("scipy_reference")
bench_gait = _load_sibling("bench_gait")

_CHILD = """
import json, sys, time
t = time.perf_counter()
from hipslip_casadi.backends.compiled import FastOptions, compiled_gait_functions
t_import = time.perf_counter() - t
t = time.perf_counter()
f = compiled_gait_functions(FastOptions(cache_dir=sys.argv[1]))
print(json.dumps({"built": f.built, "load": time.perf_counter() - t, "import": t_import}))
"""


def run_sequence(cases, solve, backends=()):
    """Solve the cases in order, each from its warm_from neighbour: results, per-case wall times (s), CPU time (s)."""
    for b in backends:
        b.clear_cache()
    forget_reference_gaits()
    results, times = {}, {}
    cpu = time.process_time()
    for case in cases:
        t = time.perf_counter()
        results[case.key] = solve(case, results.get(case.warm_from))
        times[case.key] = time.perf_counter() - t
    return results, times, time.process_time() - cpu


def median_times(cases, solve, repeats, backends=()):
    """Results, per-case median wall times, median total wall time and median total CPU time of ``repeats`` runs."""
    runs = [run_sequence(cases, solve, backends) for _ in range(repeats)]
    results = runs[-1][0]
    med = {c.key: statistics.median(r[1][c.key] for r in runs) for c in cases}
    totals = [sum(r[1].values()) for r in runs]
    return results, med, statistics.median(totals), statistics.median(r[2] for r in runs)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs of the CVODES and fast sequences (median)")
    ap.add_argument("--scipy-repeats", type=int, default=1, help="runs of the SciPy sequence (median)")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"hipslip-casadi {__version__}, CasADi {casadi.__version__}, SciPy {scipy.__version__}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f} at start (shared machine: medians reported)")

    with tempfile.TemporaryDirectory(prefix="hipslip-bench-cache-") as cache:
        opts = FastOptions(cache_dir=cache)
        t = time.perf_counter()
        funcs = compiled_gait_functions(opts)
        first = time.perf_counter() - t
        child = subprocess.run([sys.executable, "-c", _CHILD, cache], capture_output=True, text=True, check=True)
        info = json.loads(child.stdout)
        print(f"\nbuild of the compiled code: first {first:.2f} s (built={funcs.built}: generate C, gcc "
              f"{opts.optimization}, load); a fresh process with the same cache: {1e3 * info['load']:.0f} ms "
              f"(built={info['built']}, after {1e3 * info['import']:.0f} ms of imports)")

        # a warm-started gait and its floor, measured as benchmarks/bench_gait.py does
        floor_run = bench_gait.warm_gait_and_floor(opts)
        warm, med = floor_run["warm"], floor_run["median"]
        print(f"warm-started fast gait (neighbour 0.25-7.5% away in c): median {1e3 * med:.3f} ms, "
              f"min {1e3 * min(warm):.3f} ms (goal <= 1 ms)")
        print(f"  {bench_gait.floor_text(floor_run)}")

        cases = teunissen2007.cases()
        kinsol_opts, ipopt_opts = SolverOptions(method="kinsol"), SolverOptions(method="ipopt")
        for o in (None, kinsol_opts, ipopt_opts):  # build the CVODES functions outside the timings
            solve_gait(cases[0].params, options=o)
        backends = [cvodes_backend(), cvodes_backend(options=kinsol_opts), cvodes_backend(options=ipopt_opts),
                    compiled_backend(options=opts)]

        def cvodes(case, warm, options=None):
            return solve_gait(case.params, case.speed, initial_guess=warm, options=options)

        def fast(case, warm):
            return solve_gait_fast(case.params, case.speed, initial_guess=warm, options=opts)

        def reference(case, warm):
            return scipy_reference.solve_continued(case.params.vector(), case.speed, warm, case.model.damping_model)

        # SciPy between the CVODES runs, so that a change of the machine's load falls on both alike
        ref, t_cv, tot_cv, cpu_cv = median_times(cases, cvodes, args.repeats, backends)
        sp, t_sp, tot_sp, cpu_sp = median_times(cases, reference, args.scipy_repeats)
        ref2, t_cv2, tot_cv2, cpu_cv2 = median_times(cases, cvodes, args.repeats, backends)
        t_cv = {k: min(t_cv[k], t_cv2[k]) for k in t_cv}
        tot_cv, cpu_cv = min(tot_cv, tot_cv2), min(cpu_cv, cpu_cv2)
        fst, t_fa, tot_fa, cpu_fa = median_times(cases, fast, args.repeats, backends)
        kin, t_ki, tot_ki, _ = median_times(cases, lambda c, w: cvodes(c, w, kinsol_opts), args.repeats, backends)
        ipo, t_ip, tot_ip, _ = median_times(cases, lambda c, w: cvodes(c, w, ipopt_opts), args.repeats, backends)
        split = split_times(cases, backends)

    print(f"\n40 Teunissen gaits, 3 m/s, each continued from its neighbour; per-gait median times "
          f"(CVODES: the better of two medians of {args.repeats} runs, before and after SciPy; fast: {args.repeats} "
          f"runs; SciPy: {args.scipy_repeats})")
    head = (f"{'condition':9s} {'setting':9s} {'solves':>6s} {'CVODES ms':>10s} {'fast ms':>8s} {'SciPy ms':>9s} "
            f"{'SciPy/CVODES':>12s} {'SciPy/fast':>10s} {'torque N m':>11s} {'fast dev':>9s} {'SciPy dev':>9s}")
    print(head)
    print("-" * len(head))
    ratios, ratios_cv, dev_fast, dev_sp = [], [], [], []
    for c in cases:
        k = c.key
        df = fst[k].torque / ref[k].torque - 1.0
        ds = sp[k].torque / ref[k].torque - 1.0
        dev_fast.append(abs(df))
        dev_sp.append(abs(ds))
        ratios.append(t_sp[k] / t_fa[k])
        ratios_cv.append(t_sp[k] / t_cv[k])
        print(f"{k[0]:9s} {k[1]:9s} {ref[k].continuation_steps:6d} {1e3 * t_cv[k]:10.2f} {1e3 * t_fa[k]:8.3f} "
              f"{1e3 * t_sp[k]:9.1f} {t_sp[k] / t_cv[k]:12.1f} {t_sp[k] / t_fa[k]:10.0f} {ref[k].torque:11.4f} "
              f"{df:9.1e} {ds:9.1e}")
    print("-" * len(head))
    print(f"{'total':19s} {sum(g.continuation_steps for g in ref.values()):6d} {1e3 * tot_cv:10.1f} "
          f"{1e3 * tot_fa:8.2f} {1e3 * tot_sp:9.0f} {tot_sp / tot_cv:12.1f} {tot_sp / tot_fa:10.0f}")
    print(f"\nper gait (median over the 40): CVODES {1e3 * statistics.median(t_cv.values()):.2f} ms, "
          f"fast {1e3 * statistics.median(t_fa.values()):.3f} ms, SciPy {1e3 * statistics.median(t_sp.values()):.1f} ms")
    print(f"RATIOS (totals of this run, wall time): SciPy/CVODES {tot_sp / tot_cv:.1f}x (goal >= 10x: "
          f"{'met' if tot_sp / tot_cv >= 10 else 'NOT met'}), SciPy/compiled {tot_sp / tot_fa:.0f}x (goal >= 50x: "
          f"{'met' if tot_sp / tot_fa >= 50 else 'NOT met'}); CVODES/compiled {tot_cv / tot_fa:.1f}x")
    print(f"RATIOS (CPU time of the process, less sensitive to other processes on the machine): SciPy/CVODES "
          f"{cpu_sp / cpu_cv:.1f}x (SciPy {cpu_sp:.2f} s, CVODES {cpu_cv:.3f} s), SciPy/compiled {cpu_sp / cpu_fa:.0f}x")
    print(f"per-gait ratios: SciPy/CVODES median {statistics.median(ratios_cv):.1f}x, smallest {min(ratios_cv):.1f}x; "
          f"SciPy/fast median {statistics.median(ratios):.0f}x, smallest {min(ratios):.0f}x")
    print(f"CVODES rootfinders on the same chain: Newton-Broyden (default) {1e3 * tot_cv:.0f} ms, "
          f"KINSOL {1e3 * tot_ki:.0f} ms ({tot_ki / tot_cv:.1f}x), IPOPT {1e3 * tot_ip:.0f} ms "
          f"({tot_ip / tot_cv:.1f}x); torque agreement with Newton: KINSOL "
          f"{max(abs(kin[c.key].torque / ref[c.key].torque - 1) for c in cases):.1e}, IPOPT "
          f"{max(abs(ipo[c.key].torque / ref[c.key].torque - 1) for c in cases):.1e} relative")
    print(f"torque agreement with CVODES: fast path max {max(dev_fast):.1e} relative (required <= 1e-7), "
          f"SciPy max {max(dev_sp):.1e} relative (matched accuracy)")
    for label, res in (("CVODES", ref), ("KINSOL", kin), ("IPOPT", ipo), ("compiled", fst)):
        n_ok = sum(isinstance(g, GaitResult) and isinstance(g.verification, ModelCheck) for g in res.values())
        methods = sorted({g.verification.method.split(",")[0] for g in res.values()})
        print(f"every {label} gait verified: {n_ok}/{len(cases)} GaitResults with a ModelCheck "
              f"({'; '.join(methods)}), max residual {max(g.residual for g in res.values()):.1e}, "
              f"max model residual {max(g.verification.model_residual for g in res.values()):.1e}")
    n = len(cases)
    tot = sum(split.values())
    print(f"\nwhere the time of a CVODES gait goes (instrumented pass, mean per gait of {n}; "
          f"{1e3 * tot / n:.2f} ms in all):")
    for name, what in (("solve", "continuation/direct solve: Newton-Broyden on the lean CVODES stride (no work "
                                 "quadratures), tangent predictor"),
                       ("re-evaluation", "stride quantities + dR/dw by CVODES forward sensitivities at the solution "
                                         "(the own-residual check; dR/dw feeds the multipliers)"),
                       ("model check", "independent CVODES Adams 1e-12 re-simulation, 400-interval dense Hermite "
                                       "check, located liftoff"),
                       ("multipliers", "return-map Jacobians and eigenvalues from that dR/dw"),
                       ("rest", "validation, GaitResult")):
        print(f"  {name:14s} {1e3 * split[name] / n:6.2f} ms  {100 * split[name] / tot:5.1f}%  {what}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


def split_times(cases, backends):
    """Per-part times (s, summed over the cases) of the CVODES sequence, by wrapping the parts it calls."""
    acc = {"solve": 0.0, "re-evaluation": 0.0, "model check": 0.0, "multipliers": 0.0, "total": 0.0}
    backend = cvodes_backend()

    def timed(name, f):
        def g(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[name] += time.perf_counter() - t
        return g

    real_verify = backends_module.verify  # the shared solve's (hipslip_casadi.backends.solve)
    real_eval, real_check = backend.evaluate, backend.model_check

    def verify(*a, **k):  # the parts of the verification, timed only inside it
        backend.evaluate, backend.model_check = timed("re-evaluation", real_eval), timed("model check", real_check)
        try:
            return real_verify(*a, **k)
        finally:
            backend.evaluate, backend.model_check = real_eval, real_check

    saved = (backends_module.find_unknowns, verification_module.return_map_multipliers)
    backends_module.find_unknowns = timed("solve", saved[0])
    backends_module.verify = verify
    verification_module.return_map_multipliers = timed("multipliers", saved[1])
    try:
        run_sequence(cases, lambda case, warm: timed("total", solve_gait)(case.params, case.speed, initial_guess=warm),
                     backends)
    finally:
        backends_module.find_unknowns, verification_module.return_map_multipliers = saved
        backends_module.verify = real_verify
    total = acc.pop("total")
    acc["rest"] = total - sum(acc.values())
    return acc


if __name__ == "__main__":
    main()
