"""Speed figures of the gait solver (a script, not a test).

    python3 benchmarks/bench_gait.py

Prints the time to build the CasADi functions, of a warm-started gait (goal
<= 10 ms) and of the 40-gait Teunissen table once the functions are built
(goal <= 2 s); then the compiled warm gait against its floor, measured in the
same run (issue 12: within 2x of the compiled calls it cannot do without).
"""

import math
import statistics
import time

from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.study import solve_cases
from hipslip_studies import teunissen2007


def main():
    t0 = time.perf_counter()
    nominal = solve_gait(Parameters())
    print(f"first gait (builds the CasADi functions): {1e3 * (time.perf_counter() - t0):8.1f} ms")

    times = []
    for i in range(30):
        p = Parameters(damping=20_000.0 - 50.0 * (i + 1))
        t = time.perf_counter()
        g = solve_gait(p, initial_guess=nominal)
        times.append(time.perf_counter() - t)
        assert g.continuation_steps == 1
    print(f"warm-started gait (neighbour 0.25-7.5% away in c): median {1e3 * statistics.median(times):6.2f} ms, "
          f"min {1e3 * min(times):6.2f} ms  (goal <= 10 ms)")

    # issue 3: the Floquet multipliers (return-map Jacobians) add at most 50% to a gait solve
    from hipslip_casadi import get_stride_map
    from hipslip_casadi.gait import multipliers_of, return_map_jacobians

    sm = get_stride_map()
    w, p = g.unknowns(), g.parameters.vector()
    t = time.perf_counter()
    for _ in range(30):
        multipliers_of(return_map_jacobians(sm.jacobian(w, p, 3.0)[1])[0])
    t_mult = (time.perf_counter() - t) / 30
    t_gait = statistics.median(times)
    print(f"multipliers (Jacobian by CVODES sensitivities, return map, eigenvalues): {1e3 * t_mult:6.2f} ms per gait, "
          f"{100 * t_mult / t_gait:5.1f}% of a warm gait (the verification's one evaluation gives the Jacobian with the "
          "stride: it is not computed twice)")

    cases = teunissen2007.cases()
    solve_cases(cases)  # builds everything the study needs
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        gaits = solve_cases(cases)
        runs.append(time.perf_counter() - t)
    steps = sum(g.continuation_steps for g in gaits.values())
    print(f"40-gait Teunissen table (functions built): best {min(runs):6.2f} s, "
          f"{steps} rootfinder solves in all  (goal <= 2 s)")
    compiled_floor()


def warm_gait_and_floor(options=None, rounds=5):
    """The compiled warm gait (as above: 30 neighbours in c) and its floor, measured side by side.

    The floor: the compiled calls the solve makes, each at its own cost -- the Newton function (residual,
    Jacobian and step), the residual alone (the tangent's rate and each Newton trial), the verification's details
    at N steps and the step doubling (the details at 2N with the comparison and the dense check, in one call).
    The calls are counted on one untimed pass over the 30 gaits (``calls``: per gait, by function); each
    round then times the 30 gaits (their median) and each call (the best of five short runs), so that a change
    of the machine's load falls on both alike; the round with the median ratio is reported (the best-of for the
    calls and the median for the gaits make the ratio, if anything, too large). Returns a dict: ``warm``
    (seconds per gait, all rounds), ``median``, ``iterations`` (mean), ``calls``, ``cost`` (seconds per call, by
    function), ``floor`` and ``ratio`` (of that round). Raises RuntimeError if a gait took more than one Newton
    solve.
    """
    from hipslip_casadi.backends.compiled import compiled_backend, solve_gait_fast

    fb = compiled_backend(options=options)
    nominal = solve_gait_fast(Parameters(), options=options)
    w, p0 = nominal.unknowns(), Parameters().vector()
    coarse, weight = fb.funcs.evaluate(w, p0, 3.0), Parameters().mass * Parameters().gravity
    gaits = [Parameters(damping=20_000.0 - 50.0 * (i + 1)) for i in range(30)]
    calls = {"newton_step": 0, "residual": 0, "evaluate": 0, "step_doubling": 0}

    def counted(funcs, name):
        real = getattr(funcs, name)

        def call(*args, **kwargs):
            calls[name] += 1
            return real(*args, **kwargs)
        return call

    fb.clear_cache()
    owners = {"newton_step": fb.funcs, "residual": fb.funcs, "evaluate": fb.funcs, "step_doubling": fb.fine}
    for name, funcs in owners.items():  # instance attributes over the methods, for this pass only
        setattr(funcs, name, counted(funcs, name))
    try:
        for p in gaits:
            solve_gait_fast(p, initial_guess=nominal, options=options)
    finally:
        for name, funcs in owners.items():
            delattr(funcs, name)
    calls = {name: n / len(gaits) for name, n in calls.items()}

    def per_call(f, n=50, repeats=5):  # the best of a few short runs: the call's own cost, not the machine's load
        best = math.inf
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(n):
                f()
            best = min(best, (time.perf_counter() - t) / n)
        return best

    warm, runs = [], []
    for _ in range(rounds):
        fb.clear_cache()
        times, its = [], []
        for p in gaits:
            t = time.perf_counter()
            g = solve_gait_fast(p, initial_guess=nominal, options=options)
            times.append(time.perf_counter() - t)
            its.append(g.iterations)
            if g.continuation_steps != 1:
                raise RuntimeError("the warm-start benchmark expects one Newton solve per gait")
        warm += times
        cost = {"newton_step": per_call(lambda: fb.funcs.newton_step(w, p0, 3.0)),
                "residual": per_call(lambda: fb.funcs.residual(w, p0, 3.0)),
                "evaluate": per_call(lambda: fb.funcs.evaluate(w, p0, 3.0)),
                "step_doubling": per_call(lambda: fb.fine.step_doubling(w, p0, 3.0, coarse["residual"],
                                                                        coarse["node_liftoff_force"], weight))}
        r = {"median": statistics.median(times), "iterations": statistics.mean(its), "calls": calls, "cost": cost,
             "floor": sum(calls[name] * cost[name] for name in calls)}
        r["ratio"] = r["median"] / r["floor"]
        runs.append(r)
    runs.sort(key=lambda r: r["ratio"])
    return dict(runs[len(runs) // 2], warm=warm)


def floor_text(r):
    """The floor of a :func:`warm_gait_and_floor` result and the warm gait's ratio to it, as printed."""
    med, floor, calls, cost = r["median"], r["floor"], r["calls"], r["cost"]
    labels = {"newton_step": "residual+Jacobian+step", "residual": "residual alone", "evaluate": "details",
              "step_doubling": "step doubling at 2x the steps"}
    terms = " + ".join(f"{labels[name]} {1e6 * cost[name]:.0f} us x {calls[name]:.2f}" for name in calls)
    return (f"its floor, the compiled calls it makes a gait ({r['iterations']:.1f} Newton iterations), "
            f"{1e6 * floor:.0f} us ({terms}): {med / floor:.2f}x its floor  "
            f"(goal <= 2x: {'met' if med <= 2 * floor else 'not met'}; the rest is Python: continuation "
            "bookkeeping, multipliers, GaitResult)")


def compiled_floor():
    """Print the compiled warm gait against its floor (:func:`warm_gait_and_floor`)."""
    try:
        r = warm_gait_and_floor()
    except Exception as err:  # ImportError, CompilationError
        print(f"compiled fast path not available ({type(err).__name__}: {err})")
        return
    print(f"compiled warm gait (the round of median ratio of 5): median {1e3 * r['median']:.3f} ms; {floor_text(r)}")


if __name__ == "__main__":
    main()
