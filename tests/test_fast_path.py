"""The compiled fast path: cross-validated against the CVODES path, its disk cache, its failure paths."""

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from hipslip_casadi.model import HipSlip
from hipslip_casadi import (
    GaitEquations,
    GaitGuess,
    GaitNotFoundError,
    HipSlipError,
    InvalidGaitError,
    NonConvergenceError,
    ParameterError,
    Parameters,
    ResidualNaNError,
    ResidualToleranceError,
    solve_gait,
)
from hipslip_casadi.backends.compiled import (
    CompilationError,
    FastOptions,
    generate_source,
    compiled_gait_functions,
    solve_gait_fast,
    verify_gait_fast,
)
from hipslip_casadi.study import solve_cases
from hipslip_studies import teunissen2007

TORQUE_RTOL = 1e-7  # issue 5: on every Table 2 gait
# the CVODES path's own error (1e-10 tolerances) is ~2e-8 relative; the fast path's (40 steps of a
# 6th-order method) is smaller, so 1e-7 on the other quantities of the gait as well
RTOL = 1e-7
MULTIPLIER_ATOL = 1e-6  # derivatives: CVODES sensitivities are not error-controlled in the gait solver
# the CVODES path takes the peak vertical force as the largest of 401 samples (it underestimates the
# true peak by up to ~3e-5 relative); the fast path interpolates its nodes (cubic Hermite)
PEAK_RTOL = 1e-4


@pytest.fixture(scope="module")
def cache(tmp_path_factory, c_compiler):
    """This module's cache folder; every fixture that builds comes from it, so it skips where no C compiler works."""
    return tmp_path_factory.mktemp("fast-cache")


@pytest.fixture(scope="module")
def options(cache):
    return FastOptions(cache_dir=str(cache))


@pytest.fixture(scope="module")
def funcs(options):
    return compiled_gait_functions(options)


@pytest.fixture(scope="module")
def table(options, funcs):
    """The 40 Table 2 gaits both ways, each warm-started from its neighbour (WARM_FROM)."""
    cases = teunissen2007.cases()
    cvodes = solve_cases(cases)
    fast = {}
    for case in cases:
        fast[case.key] = solve_gait_fast(case.params, case.speed, initial_guess=fast.get(case.warm_from),
                                         options=options)
    return cases, cvodes, fast


def test_torque_agrees_with_cvodes_on_every_table2_gait(table):
    cases, cvodes, fast = table
    assert len(cases) == 40
    dev = {k: abs(fast[k].torque / cvodes[k].torque - 1.0) for k in cvodes}
    worst = max(dev, key=dev.get)
    assert dev[worst] <= TORQUE_RTOL, (worst, dev[worst])


def test_table2_gaits_hold_under_the_model_rules_with_margin(table):
    """The measurement behind verification.MODEL_TOLERANCE: both backends' Table 2 gaits re-simulate (event-located
    liftoff, another discretisation) to well below 1e-7 m/s; the compiled check decides them by step doubling."""
    from hipslip_casadi.gait import MODEL_TOLERANCE

    _, cvodes, fast = table
    worst = {name: max(g.verification.model_residual for g in gaits.values())
             for name, gaits in (("cvodes", cvodes), ("compiled", fast))}
    assert worst["cvodes"] <= MODEL_TOLERANCE / 5 and worst["compiled"] <= MODEL_TOLERANCE / 5, worst
    assert all(g.verification.method.startswith("compiled RK6 step doubling") for g in fast.values())
    assert all(g.verification.method.startswith("CVODES Adams 1e-12") for g in cvodes.values())
    # the peak force of the two backends' dense checks agree
    assert max(abs(fast[k].peak_vertical_force / cvodes[k].peak_vertical_force - 1) for k in cvodes) < 1e-6


def test_every_fast_gait_is_verified_and_complete(table):
    cases, cvodes, fast = table
    for case in cases:
        g, ref = fast[case.key], cvodes[case.key]
        assert g.solver == "compiled"
        assert g.status == "converged"
        assert isinstance(g.iterations, int) and g.iterations >= 1
        assert g.residual <= 1e-9
        assert max(abs(v) for v in g.residual_vector) == pytest.approx(g.residual, rel=0, abs=0)
        assert g.continuation_steps == ref.continuation_steps  # same warm starts, same continuation
        assert g.parameters == case.params and g.speed == case.speed
        d = g.to_dict()
        assert json.loads(json.dumps(d))["solver"] == "compiled"
        assert all(v is not None for v in d.values())


def test_gait_quantities_agree_with_cvodes(table):
    _, cvodes, fast = table
    for key, ref in cvodes.items():
        g = fast[key]
        for name in ("stance_time", "flight_time", "stride_time", "step_length", "touchdown_speed",
                     "positive_work", "net_work", "damper_dissipation", "spring_energy_at_liftoff",
                     "liftoff_leg_length", "liftoff_leg_angle"):
            assert getattr(g, name) == pytest.approx(getattr(ref, name), rel=RTOL), (key, name)
        np.testing.assert_allclose(g.touchdown_velocity, ref.touchdown_velocity, rtol=RTOL)
        np.testing.assert_allclose(g.liftoff_state, ref.liftoff_state, rtol=RTOL, atol=1e-8)  # m, m/s
        np.testing.assert_allclose(g.floquet_multipliers, ref.floquet_multipliers, atol=MULTIPLIER_ATOL)
        np.testing.assert_allclose(g.regulated_multipliers, ref.regulated_multipliers, atol=MULTIPLIER_ATOL)
        assert (g.stable, g.regulated_stable) == (ref.stable, ref.regulated_stable)
        assert g.peak_vertical_force == pytest.approx(ref.peak_vertical_force, rel=PEAK_RTOL)
        # a sample cannot exceed the true peak; the interpolation error of 40 nodes is ~1e-6
        assert g.peak_vertical_force >= ref.peak_vertical_force * (1 - 1e-5)


def test_default_start_and_cvodes_neighbour(options):
    params = Parameters(stiffness=12_000.0, gravity=8.0)
    ref = solve_gait(params)
    g = solve_gait_fast(params, options=options)  # continued from the reference gait
    assert g.torque == pytest.approx(ref.torque, rel=TORQUE_RTOL)
    near = params.replace(damping=19_000.0)
    g2 = solve_gait_fast(near, initial_guess=ref, options=options)  # a CVODES GaitResult as neighbour
    assert g2.torque == pytest.approx(solve_gait(near, initial_guess=ref).torque, rel=TORQUE_RTOL)
    g3 = solve_gait_fast(params, initial_guess=ref.guess(), options=options)
    assert g3.continuation_steps == 1 and g3.torque == pytest.approx(g.torque, rel=1e-10)


def test_linear_damping_model_agrees_with_cvodes(options):
    params, model = Parameters(damping=1500.0), HipSlip(damping_model="linear")
    ref = solve_gait(params, model=model)
    g = solve_gait_fast(params, options=options, model=model)
    assert g.torque == pytest.approx(ref.torque, rel=TORQUE_RTOL)
    np.testing.assert_allclose(g.floquet_multipliers, ref.floquet_multipliers, atol=MULTIPLIER_ATOL)


def test_generated_code_loops_over_the_steps():
    """mapaccum: the C source does not grow with the number of steps (no unrolled copies)."""
    short, *_ = generate_source(GaitEquations(), 8)
    long, *_ = generate_source(GaitEquations(), 400)
    assert len(long) < 1.1 * len(short)  # only constants and work sizes differ
    assert "for (i=0;i<400;++i)" in long


def test_disk_cache_is_reused_by_a_fresh_process(cache, funcs, options):
    assert funcs.built  # this module's cache folder started empty
    lib = funcs.library_path
    assert lib.parent == cache and lib.exists()
    # the solve below verifies by step doubling: the library of twice the steps too (whatever ran before this test)
    compiled_gait_functions(dataclasses.replace(options, steps=2 * options.steps))
    before = {p.name: p.stat().st_mtime_ns for p in cache.iterdir()}
    assert not [n for n in before if ".tmp" in n]  # built atomically: no temporary left behind
    code = (
        "import json, sys\n"
        "from hipslip_casadi.backends.compiled import FastOptions, compiled_gait_functions, solve_gait_fast\n"
        "f = compiled_gait_functions(FastOptions(cache_dir=sys.argv[1]))\n"
        "g = solve_gait_fast(options=FastOptions(cache_dir=sys.argv[1]))\n"
        "print(json.dumps({'built': f.built, 'path': str(f.library_path), 'torque': g.torque}))\n"
    )
    env = dict(os.environ, HIPSLIP_CACHE_DIR=str(cache / "not-this-one"))  # the explicit option wins
    out = subprocess.run([sys.executable, "-c", code, str(cache)], capture_output=True, text=True, env=env,
                         check=True, timeout=120)
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["built"] is False
    assert info["path"] == str(lib)
    assert {p.name: p.stat().st_mtime_ns for p in cache.iterdir()} == before  # compiler not invoked
    assert not (cache / "not-this-one").exists()
    assert compiled_gait_functions(FastOptions(cache_dir=str(cache))) is funcs  # in-process cache


def test_concurrent_first_builds_are_atomic(tmp_path, c_compiler):
    """Two processes building into the same empty cache both load a complete library."""
    folder = tmp_path / "shared"
    code = (
        "import sys\n"
        "from hipslip_casadi.backends.compiled import FastOptions, compiled_gait_functions, solve_gait_fast\n"
        "opts = FastOptions(cache_dir=sys.argv[1])\n"
        "print(compiled_gait_functions(opts).built, repr(solve_gait_fast(options=opts).torque))\n"
    )
    procs = [subprocess.Popen([sys.executable, "-c", code, str(folder)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-500:] for o in outs]
    built, torques = zip(*(o[0].strip().splitlines()[-1].split() for o in outs))
    assert len(set(torques)) == 1
    # the folder lock: one compiled, the other waited and loaded its library (no note: nothing was damaged)
    assert sorted(built) == ["False", "True"] and not any(o[1].strip() for o in outs)
    names = sorted(p.name for p in folder.iterdir())
    # one library (source, manifest, library) per step count: the solve's 40 steps and the check's 80
    assert [n.rsplit(".", 1)[1] for n in names] == ["c", "json", "so"] * 2, names
    assert {n.split("_")[4] for n in names} == {"40", "80"}, names  # hipslip_fast_<model>_<damping>_<steps>_<hash>


def test_cache_dir_from_environment(tmp_path, monkeypatch, funcs):
    monkeypatch.setenv("HIPSLIP_CACHE_DIR", str(tmp_path / "env-cache"))
    from hipslip_casadi.backends.compiled import cache_dir

    assert cache_dir(FastOptions()) == (tmp_path / "env-cache").resolve()
    assert cache_dir(FastOptions(cache_dir=str(funcs.library_path.parent))) == funcs.library_path.parent


def test_missing_compiler_raises_compilation_error(tmp_path):
    opts = FastOptions(cache_dir=str(tmp_path / "c"), compiler="hipslip-no-such-compiler")
    with pytest.raises(CompilationError, match="'hipslip-no-such-compiler' not found on PATH.*CVODES path"):
        solve_gait_fast(options=opts)
    assert issubclass(CompilationError, HipSlipError)
    assert not (tmp_path / "c").exists() or not list((tmp_path / "c").iterdir())


def test_failing_compiler_raises_compilation_error(tmp_path):
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\necho 'fakecc: error: boom' >&2\nexit 3\n")
    fake.chmod(0o755)
    opts = FastOptions(cache_dir=str(tmp_path / "c"), compiler=str(fake))
    with pytest.raises(CompilationError, match=r"compiling the fast-path C code failed .*exit 3.*boom"):
        compiled_gait_functions(opts)
    assert not list((tmp_path / "c").iterdir())  # nothing half-written left in the cache


def test_unwritable_cache_raises_compilation_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(CompilationError, match="cannot create the fast-path cache folder"):
        compiled_gait_functions(FastOptions(cache_dir=str(blocker / "sub")))


def test_nan_residual_raises(options):
    # a stance of 0.5 s: the body never comes back up to touchdown height
    with pytest.raises(ResidualNaNError, match="residual is NaN at the starting point"):
        solve_gait_fast(initial_guess=GaitGuess(210.0, 3.15, -0.73, 0.5), options=options)


def test_non_convergence_raises(options):
    opts = FastOptions(cache_dir=options.cache_dir, max_iter=1)
    with pytest.raises(NonConvergenceError, match="did not converge in 1 iterations") as err:
        solve_gait_fast(initial_guess=GaitGuess(250.0, 3.3, -0.6, 0.21), options=opts)
    assert err.value.best_residual > 1e-9


def test_continuation_failure_names_where_it_stalled(options):
    # the family of the reference gait ends near 2 m/s (the CVODES path stops there too)
    with pytest.raises(NonConvergenceError, match=r"could not be followed past speed=2\.\d+ .*initial_guess"):
        solve_gait_fast(Parameters(), speed=0.3, options=options)
    with pytest.raises(GaitNotFoundError, match="could not be followed past speed="):
        solve_gait(Parameters(), speed=0.3)


def test_spurious_root_is_rejected_by_verification(options):
    """From a long stance guess Newton finds a root whose liftoff is a later zero of eq (11)."""
    with pytest.raises(InvalidGaitError, match=r"the first zero of the vertical force \(eq 11\), before the imposed"):
        solve_gait_fast(initial_guess=GaitGuess(210.0, 3.15, -0.73, 0.3), options=options)


def test_verification_rejects_perturbed_points(table, options):
    _, _, fast = table
    g = fast[("100/100", "k=10kN/m")]
    params, w = g.parameters, g.unknowns()
    assert verify_gait_fast(params, 3.0, w, options=options).torque == g.torque
    with pytest.raises(ResidualToleranceError, match="exceeds residual_tolerance"):
        verify_gait_fast(params, 3.0, w + [1e-4, 0, 0, 0], options=options)
    with pytest.raises(ResidualToleranceError, match="worst equation: vertical force at liftoff"):
        verify_gait_fast(params, 3.0, w * [1, 1, 1, 1 + 1e-6], options=options)
    loose = FastOptions(cache_dir=options.cache_dir, residual_tolerance=1.0)
    with pytest.raises(InvalidGaitError, match=r"first zero of the vertical force \(eq 11\), before the imposed"):
        verify_gait_fast(params, 3.0, w * [1, 1, 1, 1.1], options=loose)
    with pytest.raises(InvalidGaitError, match="stance time must be positive"):
        verify_gait_fast(params, 3.0, w * [1, 1, 1, -1], options=options)
    with pytest.raises(ResidualNaNError, match="non-finite unknowns"):
        verify_gait_fast(params, 3.0, [math.nan, *w[1:]], options=options)
    with pytest.raises(ParameterError, match="unknowns must have 4 entries"):
        verify_gait_fast(params, 3.0, w[:3], options=options)


def test_input_validation(table, options):
    _, _, fast = table
    with pytest.raises(ParameterError, match="params must be a hipslip_casadi.Parameters"):
        solve_gait_fast({"mass": 60}, options=options)
    with pytest.raises(ParameterError, match=r"speed must be in \(0, 100\) m/s"):
        solve_gait_fast(Parameters(), speed=-1.0, options=options)
    with pytest.raises(ParameterError, match="options must be a FastOptions"):
        solve_gait_fast(Parameters(), options={"steps": 40})
    with pytest.raises(ParameterError, match="initial_guess must be None, a GaitResult or a GaitGuess"):
        solve_gait_fast(Parameters(), initial_guess=[210, 3.1, -0.7, 0.2], options=options)
    with pytest.raises(ParameterError, match="initial_guess is a gait of .*pass a GaitGuess"):
        solve_gait_fast(Parameters(damping=1000.0), model=HipSlip(damping_model="linear"),
                        initial_guess=fast[("100/100", "k=10kN/m")], options=options)


@pytest.mark.parametrize("kwargs, match", [
    ({"steps": 3}, r"steps must be an integer in \[4, 1000\]"),
    ({"steps": 1001}, r"steps must be an integer in \[4, 1000\]"),
    ({"steps": 40.0}, "steps must be an integer"),
    ({"max_iter": 0}, r"max_iter must be an integer in \[1, 1000\]"),
    ({"residual_tolerance": -1e-9}, "residual_tolerance must be a positive finite number"),
    ({"newton_tolerance": 1e-6}, "newton_tolerance .* must not exceed residual_tolerance"),
    ({"optimization": "-O9"}, "optimization must be one of -O1, -O2, -O3"),
    ({"compiler": ""}, "compiler must be a non-empty command name"),
    ({"cache_dir": 5}, "cache_dir must be a path or None"),
])
def test_fast_options_validation(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        FastOptions(**kwargs)


def test_compiled_dense_summary_is_the_dense_force_check(table, options):
    """The step-doubling check's dense check in compiled code (backends/compiled/dense.py) is
    gait.dense_force_check, bit for bit: on the 2N-step nodes of the Table 2 gaits and on random node data
    (a rising or a falling touchdown, dips below zero, value errors)."""
    from hipslip_casadi.backends.compiled import compiled_backend
    from hipslip_casadi.gait import dense_force_check

    cases, _, fast = table
    fine = compiled_backend(options=options).fine
    nodes = []
    for case in cases[::4]:
        g = fast[case.key]
        out = fine.evaluate(g.unknowns(), g.parameters.vector(), case.speed)
        bw = g.parameters.mass * g.parameters.gravity
        nodes.append(tuple(out[k] / bw for k in ("node_liftoff_force", "node_liftoff_force_rate",
                                                  "node_vertical_force", "node_vertical_force_rate")))
    rng = np.random.default_rng(12)
    f0, d0, Fy0, dFy0 = nodes[0]
    for k in range(300):
        f = f0 + rng.normal(0.0, 0.05 * (k % 4), f0.size)
        d = d0 + rng.normal(0.0, 0.5 * (k % 3), d0.size)
        if k % 5 == 0:
            f[0], d[0] = 0.0, abs(d[0])  # touchdown at zero force, rising: judged away from u = 0
        nodes.append((f, d, Fy0 + rng.normal(0.0, 0.01, f0.size), dFy0))
    suspects = 0
    for i, (f, d, Fy, dFy) in enumerate(nodes):
        value_error = 1e-7 * (i % 3)
        got = fine.dense_summary(f, d, Fy, dFy, value_error)
        ref = dense_force_check(f, d, value_error=value_error)
        assert got == (bool(ref.suspects.size), ref.min_interior, ref.error_bound, ref.peak,
                       dense_force_check(Fy, dFy).peak)
        suspects += got.suspect
    assert 0 < suspects < len(nodes)  # both outcomes were compared


def test_compiled_step_doubling_is_its_numpy_statement(table, options):
    """The step-doubling check in compiled code (backends/compiled/check.py) is the NumPy statement of its
    formulas, bit for bit: on the Table 2 gaits and on perturbed candidates (residuals far from zero, a liftoff
    force that does not vanish at the stance time), and non-finite input gives ``finite`` False."""
    from hipslip_casadi.backends.compiled import STEP_DOUBLING_SAFETY, compiled_backend
    from hipslip_casadi.gait import dense_force_check

    cases, _, fast = table
    fb = compiled_backend(options=options)
    rng = np.random.default_rng(3)
    compared = 0
    for case in cases[::3]:
        g = fast[case.key]
        p = g.parameters.vector()
        bw = g.parameters.mass * g.parameters.gravity
        for scale in (0.0, 1e-6, 1e-3):
            w = g.unknowns() * (1.0 + scale * rng.normal(size=4))
            coarse = fb.funcs.evaluate(w, p, case.speed)
            fine = fb.fine.evaluate(w, p, case.speed)
            got = fb.fine.step_doubling(w, p, case.speed, coarse["residual"], coarse["node_liftoff_force"], bw)
            r1, r2 = coarse["residual"][:3], fine["residual"][:3]
            est = np.abs(r2) + STEP_DOUBLING_SAFETY * np.abs(r2 - r1) / 63.0
            f2, d2 = fine["node_liftoff_force"] / bw, fine["node_liftoff_force_rate"] / bw
            value_error = STEP_DOUBLING_SAFETY * float(np.abs(f2[::2] - coarse["node_liftoff_force"] / bw).max()) / 63.0
            dense = dense_force_check(f2, d2, value_error=value_error)
            peak_vertical = dense_force_check(fine["node_vertical_force"] / bw, fine["node_vertical_force_rate"] / bw).peak
            assert got.finite
            assert (got.first_force, got.last_rate, got.model_residual, got.liftoff_shift) == (
                f2[0], d2[-1], est.max(), -f2[-1] / d2[-1] * w[3])
            assert (got.suspect, got.min_interior, got.error_bound, got.peak, got.peak_vertical) == (
                bool(dense.suspects.size), dense.min_interior, dense.error_bound, dense.peak, peak_vertical)
            assert got.positive_work == fine["positive_work"] and got.residual == tuple(r2)
            compared += 1
    assert compared >= 9
    g = fast[cases[0].key]
    w, p, v = g.unknowns(), g.parameters.vector(), cases[0].speed
    coarse = fb.funcs.evaluate(w, p, v)
    assert fb.fine.step_doubling(w, p, v, coarse["residual"], coarse["node_liftoff_force"], 1.0).finite
    for r1, f1 in ((np.array([np.nan, 0.0, 0.0]), coarse["node_liftoff_force"]),
                   (coarse["residual"], np.where(np.arange(fb.funcs.steps + 1) == 3, np.nan, coarse["node_liftoff_force"])),
                   (coarse["residual"], np.full(fb.funcs.steps + 1, np.inf))):
        assert not fb.fine.step_doubling(w, p, v, r1, f1, 1.0).finite  # a NaN anywhere it reads: not conclusive


def test_residual_alone_is_the_newton_functions_residual(table, options):
    """The residual from the stance without sensitivities is the Newton function's, bit for bit (the tangent's
    rate is computed from it), at the Table 2 gaits and at perturbed candidates."""
    from hipslip_casadi.backends.compiled import compiled_backend

    cases, _, fast = table
    funcs = compiled_backend(options=options).funcs
    rng = np.random.default_rng(5)
    for case in cases[::5]:
        g = fast[case.key]
        p = g.parameters.vector()
        for scale in (0.0, 1e-4, 1e-2):
            w = g.unknowns() * (1.0 + scale * rng.normal(size=4))
            r, _ = funcs.residual_jacobian(w, p, case.speed)
            assert np.array_equal(funcs.residual(w, p, case.speed), r)
            assert np.array_equal(funcs.evaluate(w, p, case.speed)["residual"], r)


def test_compiled_newton_takes_a_jacobian_only_where_it_steps(table, options):
    """The compiled Newton evaluates a trial by the residual alone and takes the Jacobian only where it steps on:
    ``iterations`` Newton calls for a converged solve that started unconverged (none at the converged iterate or
    at a rejected trial), and the iterates of Newton's method with the Jacobian at every trial (the same
    residual bit for bit, so the same accept/reject decisions and steps): the solution equals the one of that
    loop, stated here with ``residual_jacobian`` and ``numpy.linalg.solve`` in place of the compiled step."""
    from hipslip_casadi.backends.compiled import compiled_backend
    from hipslip_casadi.backends.compiled.newton import newton

    cases, _, fast = table
    fb = compiled_backend(options=options)
    funcs = fb.funcs

    class Counting:
        def __init__(self):
            self.steps = 0

        def newton_step(self, w, p, speed):
            self.steps += 1
            return funcs.newton_step(w, p, speed)

        def residual(self, w, p, speed):
            return funcs.residual(w, p, speed)

    def full_newton(w, p, speed):  # the line search of newton.newton, every trial with its Jacobian
        w = np.array(w, float)
        r, J = funcs.residual_jacobian(w, p, speed)
        ss = float(r @ r)
        while np.abs(r).max() > options.newton_tolerance:
            dw = np.linalg.solve(J, -r)
            lam = 1.0
            while True:
                wt = w + lam * dw
                if wt[3] > 0:
                    rt, Jt = funcs.residual_jacobian(wt, p, speed)
                    if float(rt @ rt) <= (1.0 - 1e-4 * lam) ** 2 * ss:
                        break
                lam *= 0.5
                assert lam >= 1e-3
            w, r, J, ss = wt, rt, Jt, float(rt @ rt)
        return w

    rng = np.random.default_rng(11)
    solved = 0
    for case in cases[::4]:
        g = fast[case.key]
        p = g.parameters.vector()
        for scale in (1e-4, 1e-3, 2e-2):
            w0 = g.unknowns() * (1.0 + scale * rng.normal(size=4))
            counting = Counting()
            w, r, status, it = newton(counting, w0, p, case.speed, options)
            assert status == "converged" and it >= 1
            assert counting.steps == it  # the start and each iterate stepped from; not the converged one
            assert np.array_equal(r, funcs.residual(w, p, case.speed))
            assert np.abs(w - full_newton(w0, p, case.speed)).max() <= 1e-10 * np.abs(w).max()
            solved += 1
    assert solved >= 6


def test_memoised_compiled_evaluation_is_shared_read_only(options):
    """The compiled backend's memoised stride quantities are handed out read-only (shared by every later hit, so
    a caller cannot change what the next warm start reads) and equal a fresh evaluation."""
    from hipslip_casadi.backends.compiled import compiled_backend, solve_gait_fast

    fb = compiled_backend(options=options)
    g = solve_gait_fast(Parameters(), options=options)
    w, p = g.unknowns(), Parameters().vector()
    first = fb.evaluate(w, p, 3.0, jacobian=True)
    again = fb.evaluate(w, p, 3.0, jacobian=True)
    fresh = fb.funcs.evaluate(w, p, 3.0)
    for name, value in fresh.items():
        if isinstance(value, np.ndarray):
            assert not first[name].flags.writeable and again[name] is first[name]
            assert np.array_equal(first[name], value)
        else:
            assert first[name] == value
    with pytest.raises(ValueError):
        first["jacobian"][0, 0] = 0.0


def test_step_doubling_sees_a_sign_change_of_the_hip_power(table, options):
    """Issue 18: the step-doubling check reads the 2N-step works (those of the fine stance, bit for bit) and
    flags a hip power whose node interpolant takes both signs -- none of the Table 2 gaits, the issue's set --
    which the compiled backend then hands to the CVODES check (it splits the positive work there)."""
    from hipslip_casadi.backends.compiled import compiled_backend

    cases, _, fast = table
    fb = compiled_backend(options=options)
    for case in cases[::5]:
        g = fast[case.key]
        w, p = g.unknowns(), g.parameters.vector()
        coarse = fb.funcs.evaluate(w, p, case.speed)
        fine = fb.fine.evaluate(w, p, case.speed)
        bw = g.parameters.mass * g.parameters.gravity
        got = fb.fine.step_doubling(w, p, case.speed, coarse["residual"], coarse["node_liftoff_force"], bw)
        assert (got.net_work, got.damper_dissipation) == (fine["net_work"], fine["damper_dissipation"])
        assert not got.power_may_change_sign
        assert g.positive_work == coarse["positive_work"]  # checked against the 2N steps, published as solved
    params = Parameters(mass=95.36, gravity=12.73, stiffness=28649.0, damping=1199.0,
                        landing_angle=math.radians(56.25))
    g = solve_gait_fast(params, 2.159, options=options)
    w, p = g.unknowns(), params.vector()
    coarse = fb.funcs.evaluate(w, p, 2.159)
    got = fb.fine.step_doubling(w, p, 2.159, coarse["residual"], coarse["node_liftoff_force"],
                                params.mass * params.gravity)
    assert got.power_may_change_sign
    assert "split at 1 sign change of the hip power" in g.verification.method
    assert g.positive_work == g.verification.positive_work != coarse["positive_work"]


def test_compiled_work_that_disagrees_is_handed_over_and_then_a_failure(options):
    """Issue 18: a compiled work quadrature beyond WORK_TOLERANCE of the 2N-step one is not decided by step
    doubling: the CVODES check compares it with its own and refuses the gait (never a published number)."""
    from hipslip_casadi.backends.compiled import compiled_backend
    from hipslip_casadi.gait import WORK_TOLERANCE

    fb = compiled_backend(options=options)
    params = Parameters()
    g = solve_gait_fast(params, 3.0, options=options)
    w, p = g.unknowns(), params.vector()
    out = dict(fb.evaluate(w, p, 3.0, jacobian=True))
    assert fb.model_check(params, 3.0, w, out).method.startswith("compiled RK6 step doubling")
    scale = params.mass * params.gravity * params.leg_length
    out["damper_dissipation"] += 3 * WORK_TOLERANCE * max(out["damper_dissipation"], scale)
    with pytest.raises(ResidualToleranceError, match="damper dissipation .* compiled stance is too coarse"):
        fb.model_check(params, 3.0, w, out)


def test_a_thin_step_doubling_margin_is_decided_by_a_third_level(options, monkeypatch):
    """A gait of the benchmark grid (Krel 15, 1.23 g0, 0.8 m0) whose step-doubling estimate is above
    STEP_DOUBLING_MARGIN is decided by 4N steps, the three levels converging at 6th order; the CVODES
    re-simulation (at its located liftoff) finds what the third level estimates; a comparison whose observed
    order is not asymptotic is handed on to CVODES, and a thin margin with a hip-power sign change never reaches
    the third level."""
    from hipslip_casadi.backends.compiled import backend
    from hipslip_casadi.backends.compiled import compiled_backend
    from hipslip_casadi.gait import check_model_rules

    fb = compiled_backend(options=options)
    params = Parameters(mass=50.64, gravity=12.030157894736844, stiffness=9138.107936842107, damping=20000.0,
                        landing_angle=math.radians(65))
    # the sweep reaches it along its chain; one direct solve from near its gait here
    g = solve_gait_fast(params, 3.0, options=options, initial_guess=GaitGuess(153.05, 3.266, -0.776, 0.2438))
    w, p = g.unknowns(), params.vector()
    out = dict(fb.evaluate(w, p, 3.0, jacobian=True))
    c = fb.fine.step_doubling(w, p, 3.0, out["residual"], out["node_liftoff_force"], params.mass * params.gravity)
    tol = fb.options.model_tolerance
    assert backend.STEP_DOUBLING_MARGIN * tol < c.model_residual < backend.THREE_LEVEL_MARGIN * tol
    assert fb._step_doubling_check(params, w, out, c) is None  # a thin margin for two levels
    assert g.verification.method == "compiled RK6 step doubling (40, 80 and 160 steps), dense Hermite check"
    third = g.verification
    c4 = fb.finer.step_doubling(w, p, 3.0, np.asarray(c.residual), fb.fine.evaluate(w, p, 3.0)["node_liftoff_force"],
                                params.mass * params.gravity)
    d1 = max(abs(a - b) for a, b in zip(c.residual, out["residual"][:3]))
    d2 = max(abs(a - b) for a, b in zip(c4.residual, c.residual))
    assert 5.5 < math.log2(d1 / d2) < 6.5  # 6th order, measured
    ref = check_model_rules(params, 3.0, w, equations=fb.equations, verify_points=fb.options.verify_points,
                            model_tolerance=tol, liftoff_tolerance=fb.options.liftoff_tolerance, stride=out)
    assert ref.method.startswith("CVODES")
    assert 0.9 < ref.model_residual / third.model_residual < 1.1
    assert abs(ref.liftoff_shift - third.liftoff_shift) < 1e-10
    assert abs(ref.peak_vertical_force / third.peak_vertical_force - 1) < 1e-6
    # an order outside the asymptotic range: CVODES decides (and accepts this gait)
    monkeypatch.setattr(backend, "THREE_LEVEL_ORDERS", (6.5, 7.0))
    assert fb._three_level_check(params, 3.0, w, out, c) is None
    assert fb.model_check(params, 3.0, w, out).method.startswith("CVODES")
    monkeypatch.undo()
    assert fb._three_level_check(params, 3.0, w, out, c) is not None
    assert fb._three_level_check(params, 3.0, w, out, c._replace(power_may_change_sign=True)) is None


def test_the_checks_finer_steps_may_exceed_the_range_a_user_chooses_from(monkeypatch):
    """FastOptions.steps is at most 1000, but the step doubling of 600 steps needs 1200 and its third level 2400:
    the check's own options are not validated against the user's range (replace() refused them before)."""
    from hipslip_casadi.backends.compiled import backend

    built = []
    monkeypatch.setattr(backend, "compiled_gait_functions",
                        lambda options, equations=None: built.append(options) or options.steps)
    b = object.__new__(backend.CompiledBackend)
    b.options, b.equations, b._levels = FastOptions(steps=600), None, {}
    assert (b.fine, b.finer) == (1200, 2400)
    assert all(dataclasses.replace(o, steps=600) == b.options for o in built)  # nothing else changed
    with pytest.raises(ParameterError, match=r"steps must be an integer in \[4, 1000\], got 1200"):
        FastOptions(steps=1200)
