"""What the faster reference path relies on (issue 12): each shortcut gives the same numbers, every gait verified.

No timing is asserted here (the speed figures are printed by benchmarks/bench_scipy_vs_casadi.py).
"""

import numpy as np
import pytest

import hipslip_casadi.gait.homotopy as homotopy
from hipslip_casadi import GaitGuess, Parameters, SolverOptions, solve_gait
from hipslip_casadi.backends.cvodes import cvodes_backend, get_stride_map
from hipslip_casadi.backends.quasi_newton import broyden_newton
from hipslip_casadi.exceptions import NonConvergenceError, ResidualNaNError
from hipslip_casadi.gait import ModelCheck


def test_lean_stride_is_the_full_stride_bit_for_bit(nominal_gait):
    """The Newton evaluations integrate without the work quadratures: same residual and Jacobian, bit for bit."""
    sm = get_stride_map()
    p = Parameters().vector()
    rng = np.random.default_rng(1)
    for _ in range(3):
        w = nominal_gait.unknowns() * (1.0 + 1e-3 * rng.standard_normal(4))
        full = sm.evaluate(w, p, 3.0, jacobian=True)
        lean = sm.newton_evaluate(w, p, 3.0, jacobian=True)
        assert np.array_equal(full["residual"], lean["residual"])
        assert np.array_equal(full["jacobian"], lean["jacobian"])
        assert full["flight_time"] == lean["flight_time"] and full["clearance"] == lean["clearance"]
        r, J = sm.jacobian(w, p, 3.0)
        assert np.array_equal(np.array(J, float), full["jacobian"])


def test_memoised_evaluation_is_the_evaluation(nominal_gait):
    b = cvodes_backend()
    w, p = nominal_gait.unknowns(), Parameters().vector()
    b.clear_cache()
    first = b.evaluate(w, p, 3.0, jacobian=True)
    again = b.evaluate(w, p, 3.0, jacobian=True)
    b.clear_cache()
    fresh = b.evaluate(w, p, 3.0, jacobian=True)
    for k in first:
        assert np.array_equal(first[k], again[k]) and np.array_equal(first[k], fresh[k])
    with pytest.raises(ValueError):  # a caller cannot change what the memo hands the next one
        again["residual"][0] = 1.0
    assert b.evaluate(w, p, 3.0, jacobian=True)["residual"][0] == first["residual"][0]


@pytest.mark.parametrize("start, params", [(None, Parameters(mass=1.1 * 63.3, gravity=1.1 * 9.81)),  # one step
                                           (0.75, Parameters(gravity=0.5 * 9.81))])  # a walk of 5 steps
def test_tangent_predictor_gives_the_gait_of_before(monkeypatch, nominal_gait, start, params):
    """From a neighbour, the tangent-predicted step (and walk) gives the gait the walk of before gives (to the
    solver's noise), with the walk's intermediate points solved to INTERMEDIATE_TOLERANCE only."""
    start = nominal_gait if start is None else solve_gait(Parameters(gravity=start * 9.81))
    new = solve_gait(params, initial_guess=start)
    monkeypatch.setattr(homotopy, "TANGENT_PREDICTOR", False)  # the first step from the start itself
    monkeypatch.setattr(homotopy, "INTERMEDIATE_TOLERANCE", 1e-11)  # and every point solved to the end
    before = solve_gait(params, initial_guess=start)
    assert new.continuation_steps == before.continuation_steps
    assert isinstance(new.verification, ModelCheck) and new.residual <= 1e-9
    assert new.torque == pytest.approx(before.torque, rel=1e-9)
    assert new.stance_time == pytest.approx(before.stance_time, abs=1e-11)
    assert np.ravel(new.floquet_multipliers) == pytest.approx(np.ravel(before.floquet_multipliers), abs=1e-7)


def test_direct_solve_rejected_outside_the_jump_radius(nominal_gait):
    """100/75 from 100/100: the tangent prediction is 1.35 jump radii off, so the walk decides (3 steps)."""
    g = solve_gait(Parameters(gravity=0.75 * 9.81), initial_guess=nominal_gait)
    assert g.continuation_steps == 3
    assert g.torque == pytest.approx(260.7528, rel=1e-6)  # tests/data/reference_gaits.json family value


def test_newton_failures_are_clear():
    with pytest.raises(ResidualNaNError, match="NaN at the starting point|stance integration failed"):
        solve_gait(Parameters(), initial_guess=GaitGuess(210.0, 3.15, -0.73, 0.6))
    # stagnation on the integrator's noise above residual_tolerance is a failure, with the best residual
    tight = SolverOptions(rootfinder_tolerance=1e-14, residual_tolerance=1e-14)
    with pytest.raises(NonConvergenceError, match="line search failed|did not converge") as info:
        solve_gait(Parameters(), initial_guess=GaitGuess(100.0, 3.0, -0.5, 0.15), options=tight)
    assert 1e-14 < info.value.best_residual < 1e-9


def test_broyden_newton_on_a_known_root():
    """Broyden from an exact first Jacobian on a smooth 4 x 4 system: converged, and counts its exact Jacobians."""
    calls = {"jac": 0}
    A = np.array([[3.0, 1, 0, 0], [1, 4, 1, 0], [0, 1, 5, 1], [0, 0, 1, 6]])

    def evaluate(w, jacobian):
        r = A @ w + 0.1 * w**3 - np.array([1.0, 2.0, 3.0, 4.0])
        out = {"residual": r}
        if jacobian:
            calls["jac"] += 1
            out["jacobian"] = A + np.diag(0.3 * w**2)
        return out

    w, out, status, it = broyden_newton(evaluate, np.ones(4), tolerance=1e-13, residual_tolerance=1e-9, max_iter=50)
    assert status == "converged" and np.abs(out["residual"]).max() <= 1e-13 and calls["jac"] <= 2


@pytest.mark.parametrize("floor, returned", [(3e-9, True), (3e-8, False)])
def test_broyden_newton_at_a_noise_floor(floor, returned):
    """A residual that cannot fall below ``floor`` (as CVODES's integration noise bounds the gait equations):
    within NOISE_FACTOR x residual_tolerance the best iterate is returned with a status that says so (the
    caller's verification then polishes or rejects it); above it, a clear NonConvergenceError."""
    from hipslip_casadi.backends.quasi_newton import NOISE_FACTOR
    from hipslip_casadi.exceptions import NonConvergenceError

    assert 2 * 3e-9 <= NOISE_FACTOR * 1e-9 < 3e-8

    def evaluate(w, jacobian):
        d = w - 1.0
        out = {"residual": 2.0 * d + floor * np.where(d >= 0, 1.0, -1.0)}  # |r| >= floor everywhere: no root
        if jacobian:
            out["jacobian"] = 2.0 * np.eye(4)
        return out

    kw = dict(tolerance=1e-11, residual_tolerance=1e-9, max_iter=50)
    start = np.array([3.0, 2.0, -1.0, 4.0])
    if returned:
        w, out, status, it = broyden_newton(evaluate, start, **kw)
        assert status == "stagnated at the integrator's noise"
        assert floor <= np.abs(out["residual"]).max() <= 2 * floor and np.abs(w - 1.0).max() < floor
    else:
        with pytest.raises(NonConvergenceError, match="line search failed|did not converge"):
            broyden_newton(evaluate, start, **kw)


def test_ipopt_method_solves_and_verifies_the_same_gait(nominal_gait):
    g = solve_gait(Parameters(), options=SolverOptions(method="ipopt"))
    assert g.solver == "ipopt" and isinstance(g.verification, ModelCheck)
    assert g.torque == pytest.approx(nominal_gait.torque, rel=1e-9)


def test_ipopt_bounds_keep_a_far_start_on_the_physical_side():
    """From (400 N m, 3, -1, 0.25 s) Newton reaches a solution of the equations that is no gait (the verification
    rejects it) and KINSOL stops; IPOPT's interior point reaches the nominal gait."""
    from hipslip_casadi.exceptions import GaitNotFoundError

    guess = GaitGuess(400.0, 3.0, -1.0, 0.25)
    with pytest.raises(GaitNotFoundError):
        solve_gait(Parameters(), initial_guess=guess)
    with pytest.raises(NonConvergenceError):
        solve_gait(Parameters(), initial_guess=guess, options=SolverOptions(method="kinsol"))
    g = solve_gait(Parameters(), initial_guess=guess, options=SolverOptions(method="ipopt"))
    assert g.torque == pytest.approx(210.2410, rel=1e-6) and g.residual <= 1e-9


def test_cli_solve_method(capsys):
    import json

    from hipslip_casadi.cli import main

    assert main(["solve", "--method", "ipopt", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["solver"] == "ipopt" and d["torque"] == pytest.approx(210.2410, rel=1e-6)
    for argv, pattern in ((["solve", "--method", "bfgs"], "--method must be one of newton, kinsol, ipopt"),
                          (["solve", "--backend", "compiled", "--method", "kinsol"], "--method applies to the cvodes")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert pattern in err and err.count("\n") == 1


def test_rk6_nlp_optimum_is_the_cvodes_nlp_optimum(nominal_gait):
    """The optimal control's fixed-step RK6 stance: the verified optimum agrees with the CVODES NLP at 1e-12.

    (With the CVODES default of 1e-10 the NLP's own integration error moves the work by ~1e-8 relative:
    the RK6 NLP is the more accurate of the two; benchmarks/bench_optimal.py prints both.)
    """
    from hipslip_casadi import IntegratorSettings
    from hipslip_casadi.optimal_control import OptimalGaitProblem, OptimizerOptions, solve_optimal_gait

    problem = OptimalGaitProblem(Parameters(), 3.0, intervals=12)
    rk6 = solve_optimal_gait(problem, warm_start=nominal_gait)
    ref = solve_optimal_gait(problem, warm_start=nominal_gait, options=OptimizerOptions(
        stance="cvodes", integrator=IntegratorSettings(reltol=1e-12, abstol=1e-12)))
    assert rk6.positive_work == pytest.approx(ref.positive_work, rel=1e-9)
    assert rk6.stance_time == pytest.approx(ref.stance_time, abs=1e-10)
    assert np.asarray(rk6.torque_profile.torque) == pytest.approx(np.asarray(ref.torque_profile.torque), abs=1e-5)
    assert rk6.periodicity_error <= 1e-8


def test_optimizer_stance_option_validated():
    from hipslip_casadi.exceptions import ParameterError
    from hipslip_casadi.optimal_control import OptimizerOptions

    with pytest.raises(ParameterError, match="stance must be one of rk6, cvodes"):
        OptimizerOptions(stance="euler")
    with pytest.raises(ParameterError, match=r"stance_steps must be an integer in \[20, 10000\]"):
        OptimizerOptions(stance_steps=5)


def test_family_followed_on_the_compiled_backend_is_the_cvodes_family(c_compiler):
    """continue_gait on the compiled backend (dR/dlambda by a central difference of the discrete map): the same
    family as on CVODES, every point verified by the compiled check, tangents equal to the CVODES ones."""
    from hipslip_casadi.backends.compiled import FastOptions, solve_gait_fast
    from hipslip_casadi.continuation import ContinuationOptions, continue_gait

    p = Parameters(stiffness=15_000.0)
    ref = continue_gait(solve_gait(p, 3.0), "speed", 2.9, max_points=30)
    fast = continue_gait(solve_gait_fast(p, 3.0), "speed", 2.9, max_points=30,
                         options=ContinuationOptions(solver=FastOptions()))
    assert ref.reached_target and fast.reached_target
    assert all(pt.gait.solver == "compiled" and isinstance(pt.gait.verification, ModelCheck) for pt in fast.points)
    assert fast.points[-1].torque == pytest.approx(ref.points[-1].torque, rel=1e-7)
    assert np.asarray(fast.points[0].tangent) == pytest.approx(np.asarray(ref.points[0].tangent), abs=1e-6)
    with pytest.raises(Exception, match="solver must be a SolverOptions or FastOptions"):
        ContinuationOptions(solver="compiled")


def test_check_integrator_is_as_accurate_as_bdf(nominal_gait):
    """The check's Adams 1e-12 re-simulation against a BDF one at 1e-14: as close as BDF at 1e-12 (the check's
    former integrator), on a solved gait and on one of a deliberately coarse solver (which both checks see alike)."""
    import hipslip_casadi.gait.verification as V
    from hipslip_casadi import IntegratorSettings
    from hipslip_casadi.backends.cvodes import cvodes_backend

    coarse = cvodes_backend(options=SolverOptions(integrator=IntegratorSettings(reltol=1e-7, abstol=1e-7),
                                                  residual_tolerance=1e-6, rootfinder_tolerance=1e-9))
    w_coarse = coarse.solve(nominal_gait.unknowns(), Parameters().vector(), 3.0, check=False)[0]
    adams = dict(V.CHECK_INTEGRATOR)
    bdf = {**adams, "linear_multistep_method": "bdf"}
    bdf.pop("nonlinear_solver_iteration")
    ref = {**bdf, "reltol": 1e-14, "abstol": 1e-14, "max_num_steps": 2_000_000}
    out = {}
    try:
        for name, o in (("adams", adams), ("bdf", bdf), ("ref", ref)):
            V.CHECK_INTEGRATOR = o
            V._check_functions.cache_clear()
            out[name] = [V.check_model_rules(Parameters(), 3.0, w, model_tolerance=0.5)
                         for w in (nominal_gait.unknowns(), w_coarse)]
    finally:
        V.CHECK_INTEGRATOR = adams
        V._check_functions.cache_clear()
    for i in range(2):
        ref_r = np.asarray(out["ref"][i].model_residual_vector)
        for name in ("adams", "bdf"):
            assert np.abs(np.asarray(out[name][i].model_residual_vector) - ref_r).max() < 3e-10, name
            assert abs(out[name][i].liftoff_time - out["ref"][i].liftoff_time) < 1e-10
    assert out["ref"][1].model_residual > 1e-7  # the coarse solver's error, seen by the check


def _touchdown_vx(stride, P):
    return stride["touchdown_velocity"][0]


def test_buffered_evaluations_of_a_sparse_jacobian():
    """A speed measure of the touchdown velocity alone: dR/dw has structural zeros, the buffered (dense) lean
    evaluation still returns the whole Jacobian, equal to the CasADi function's."""
    from hipslip_casadi import GaitEquations, SpeedMeasure

    eq = GaitEquations(speed_measure=SpeedMeasure("touchdown_vx", "touchdown vx (m/s)", _touchdown_vx))
    sm = get_stride_map(equations=eq)
    w, p = np.array([210.0, 3.15, -0.73, 0.198]), Parameters().vector()
    lean = sm.newton_evaluate(w, p, 3.15, jacobian=True)
    J = np.array(sm.jacobian(w, p, 3.15)[1], float)
    assert J[2, 0] == 0.0 and np.array_equal(lean["jacobian"], J)
    assert np.array_equal(sm.evaluate(w, p, 3.15, jacobian=True)["jacobian"], J)
