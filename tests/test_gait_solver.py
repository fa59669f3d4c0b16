import json
import math

import numpy as np
import pytest

from hipslip_casadi.model import HipSlip
from hipslip_casadi import (
    GaitGuess,
    IntegratorSettings,
    GaitNotFoundError,
    GaitResult,
    InvalidGaitError,
    NonConvergenceError,
    ParameterError,
    Parameters,
    ResidualNaNError,
    ResidualToleranceError,
    SolverOptions,
    get_stride_map,
    solve_gait,
    verify_gait,
)


def test_nominal_gait_residual_and_energy_balance(nominal_gait):
    g = nominal_gait
    assert g.residual <= 1e-9
    assert max(abs(r) for r in g.residual_vector) == g.residual
    # net torque work = damper dissipation + spring energy left at liftoff (periodic gait)
    balance = g.net_work - g.damper_dissipation - g.spring_energy_at_liftoff
    assert abs(balance) <= 1e-6 * g.net_work
    # the paper's nominal torque for k = 10 kN/m is 215 N m (Table 2): within 5%
    assert g.torque == pytest.approx(215.0, rel=0.05)


def test_result_is_consistent(nominal_gait):
    g = nominal_gait
    vx, vy = g.touchdown_velocity
    assert g.touchdown_speed == pytest.approx(math.hypot(vx, vy))
    assert g.touchdown_angle == pytest.approx(math.atan2(vy, vx))
    assert vy < 0 < vx
    assert g.stride_time == pytest.approx(g.stance_time + g.flight_time, rel=1e-12)
    assert g.step_length / g.stride_time == pytest.approx(3.0, abs=1e-9)
    assert g.positive_work_per_second == pytest.approx(g.positive_work / g.stride_time)
    assert g.positive_work_per_metre == pytest.approx(g.positive_work / g.step_length)
    assert g.liftoff_leg_length < g.parameters.leg_length
    assert g.liftoff_leg_angle > math.pi / 2  # past mid-stance
    assert g.liftoff_state[1] > g.parameters.touchdown_height  # flight clears the ground
    # the peak vertical force of a human at 3 m/s is 2-3 body weights
    bw = g.parameters.mass * g.parameters.gravity
    assert 1.5 * bw < g.peak_vertical_force < 4 * bw


def test_to_dict_is_json(nominal_gait):
    d = json.loads(json.dumps(nominal_gait.to_dict()))
    assert d["torque"] == nominal_gait.torque
    assert (d["touchdown_vx"], d["touchdown_vy"]) == nominal_gait.touchdown_velocity
    assert d["parameters"]["mass"] == 63.3


def test_result_is_frozen(nominal_gait):
    with pytest.raises(AttributeError):
        nominal_gait.torque = 0.0


def test_warm_start_from_neighbour_matches_default_start(nominal_gait):
    p = Parameters(damping=19_000.0)
    warm = solve_gait(p, initial_guess=nominal_gait)
    cold = solve_gait(p)
    assert warm.continuation_steps == 1
    assert warm.torque == pytest.approx(cold.torque, rel=1e-9)


def test_direct_guess_and_newton(nominal_gait):
    g = solve_gait(Parameters(), initial_guess=nominal_gait.guess(), options=SolverOptions(method="newton"))
    assert g.torque == pytest.approx(nominal_gait.torque, rel=1e-9)
    assert isinstance(g.iterations, int) and g.iterations >= 0
    assert g.solver == "newton"


def test_verify_rejects_perturbed_point(nominal_gait):
    w = nominal_gait.unknowns()
    w[0] *= 1.001
    with pytest.raises(ResidualToleranceError, match="exceeds residual_tolerance"):
        verify_gait(Parameters(), 3.0, w)
    # and accepts the gait itself
    assert verify_gait(Parameters(), 3.0, nominal_gait.unknowns()).torque == nominal_gait.torque


def test_verify_rejects_nan_and_bad_stance():
    with pytest.raises(ResidualNaNError, match="non-finite"):
        verify_gait(Parameters(), 3.0, [np.nan, 3.0, -0.7, 0.2])
    with pytest.raises(InvalidGaitError, match="stance time must be positive"):
        verify_gait(Parameters(), 3.0, [210.0, 3.0, -0.7, -0.2])
    # a steep landing that never gets back to touchdown height: the flight time is NaN
    with pytest.raises(ResidualNaNError, match="NaN"):
        verify_gait(Parameters(), 3.0, [210.0, 3.15, -3.0, 0.198])


def test_verify_rejects_liftoff_that_is_not_the_first_zero(nominal_gait):
    """A stance imposed past the first zero of eq (11): the solver's check must catch it.

    Find T_s' > T_s with F_y(T_s') = 0 again is not needed: we check the verifier
    directly on a point whose residual is forced small by a loose tolerance.
    """
    w = nominal_gait.unknowns()
    traj = get_stride_map().stance_trajectory(w, Parameters().vector(), 50)
    assert np.all(traj["F_y"][1:-1] > 0)
    longer = w.copy()
    longer[3] *= 1.05  # integrate 5% past liftoff: F_y < 0 before the end
    opts = SolverOptions(residual_tolerance=10.0)
    with pytest.raises(InvalidGaitError, match="first zero"):
        verify_gait(Parameters(), 3.0, longer, options=opts)


def test_newton_nan_success_is_not_trusted():
    """CasADi's newton reports success on NaN here; the solver must raise instead."""
    opts = SolverOptions(method="newton")
    with pytest.raises(ResidualNaNError, match="NaN"):
        solve_gait(Parameters(), initial_guess=GaitGuess(210.0, 3.15, -3.0, 0.198), options=opts)


def test_kinsol_failure_is_non_convergence():
    with pytest.raises(NonConvergenceError, match="kinsol rootfinder failed"):
        solve_gait(Parameters(), initial_guess=GaitGuess(210.0, 3.15, -0.73, 0.6), options=SolverOptions(method="kinsol"))


def test_unreachable_speed_names_where_family_ends():
    # the k = 10 kN/m family ends near 2.63 m/s, where the flight phase vanishes
    with pytest.raises(GaitNotFoundError, match=r"could not be followed past speed=2\.6[34]\d*.*flight time") as info:
        solve_gait(Parameters(), speed=1.0)
    assert "tried" in str(info.value)
    assert isinstance(info.value, RuntimeError)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(speed=-1.0), r"speed must be in \(0, 100\) m/s"),
        (dict(speed="fast"), r"speed must be a real number"),
        (dict(params="nominal"), r"params must be a hipslip_casadi.Parameters"),
        (dict(initial_guess=[1, 2, 3, 4]), r"initial_guess must be None, a GaitResult or a GaitGuess"),
        (dict(options={"method": "kinsol"}), r"options must be a SolverOptions"),
    ],
)
def test_bad_input(kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        solve_gait(**kwargs)


def test_bad_options():
    with pytest.raises(ParameterError, match="method must be one of newton, kinsol, ipopt"):
        SolverOptions(method="bfgs")
    with pytest.raises(ParameterError, match="residual_tolerance must be a positive"):
        SolverOptions(residual_tolerance=0.0)
    with pytest.raises(ParameterError, match="max_iter must be an integer"):
        SolverOptions(max_iter=2)


def test_initial_guess_across_damping_models(nominal_gait):
    with pytest.raises(ParameterError, match="pass a GaitGuess to start across models"):
        solve_gait(Parameters(damping=1000.0), initial_guess=nominal_gait, model=HipSlip(damping_model="linear"))


def test_linear_damping_gait():
    g = solve_gait(Parameters(damping=1000.0), model=HipSlip(damping_model="linear"))
    assert isinstance(g, GaitResult) and g.residual <= 1e-9
    assert abs(g.net_work - g.damper_dissipation - g.spring_energy_at_liftoff) <= 1e-6 * g.net_work


def test_continuation_follows_gravity_branch():
    """Solving 100/25 straight from the nominal guess lands on another branch; continuation does not."""
    p = Parameters(gravity=0.25 * 9.81)
    g = solve_gait(p)
    assert g.continuation_steps > 1
    assert g.torque == pytest.approx(309.0, rel=0.05)  # paper, Table 2


def test_noise_limited_residual_is_polished_with_a_tighter_integrator(monkeypatch):
    """Where KINSOL stagnates on CVODES noise above the tolerance, the solve is polished, then verified."""
    import hipslip_casadi.gait.backend as shared  # the shared solve verifies and polishes
    import hipslip_casadi.backends.cvodes as gs

    real = shared.verify
    calls = []

    def noisy_first(backend, params, speed, w, **kw):
        calls.append(backend.options.integrator.reltol)
        if len(calls) == 1:
            raise ResidualToleranceError("residual 3e-09 exceeds residual_tolerance 1e-09", best_residual=3e-9)
        return real(backend, params, speed, w, **kw)

    monkeypatch.setattr(shared, "verify", noisy_first)
    g = gs.solve_gait(Parameters(damping=19_000.0))
    assert calls == [1e-10, 1e-12]
    assert "polished" in g.status and g.residual <= 1e-9
    assert g.torque == pytest.approx(solve_gait(Parameters(damping=19_000.0)).torque, rel=1e-7)


def test_polish_that_still_fails_raises(monkeypatch):
    import hipslip_casadi.gait.backend as shared
    import hipslip_casadi.backends.cvodes as gs

    def always(*a, **k):
        raise ResidualToleranceError("residual 3e-09 exceeds residual_tolerance 1e-09", best_residual=3e-9)

    monkeypatch.setattr(shared, "verify", always)
    with pytest.raises(ResidualToleranceError, match="exceeds residual_tolerance"):
        gs.solve_gait(Parameters(damping=19_000.0))


@pytest.mark.parametrize(
    "make, pattern",
    [
        (lambda: IntegratorSettings(reltol=-1.0), r"reltol must be in \(0, 0.01\)"),
        (lambda: IntegratorSettings(abstol=float("nan")), r"abstol must be in"),
        (lambda: IntegratorSettings(max_num_steps=5), r"max_num_steps must be an integer in \[100"),
        (lambda: SolverOptions(integrator="tight"), r"integrator must be an IntegratorSettings"),
        (lambda: SolverOptions(residual_tolerance=True), r"residual_tolerance must be a positive finite number"),
        (lambda: SolverOptions(rootfinder_tolerance=1e-6), r"rootfinder_tolerance .* must not exceed"),
        (lambda: GaitGuess("a", 3.0, -0.7, 0.2), r"torque must be a real number"),
        (lambda: GaitGuess(200.0, 3.0, -0.7, 0.0), r"stance_time must be in \(0, 100\) s"),
        (lambda: GaitGuess(200.0, float("nan"), -0.7, 0.2), r"vx must be in"),
    ],
)
def test_options_and_guess_validated_on_construction(make, pattern):
    with pytest.raises(ParameterError, match=pattern):
        make()


@pytest.mark.parametrize(
    "args, kwargs, pattern",
    [
        ((None, 3.0, [210.0, 3.15, -0.73, 0.2]), {}, r"params must be a hipslip_casadi.Parameters"),
        ((Parameters(), "x", [210.0, 3.15, -0.73, 0.2]), {}, r"speed must be a real number"),
        ((Parameters(), -3.0, [210.0, 3.15, -0.73, 0.2]), {}, r"speed must be in \(0, 100\) m/s"),
        ((Parameters(), 3.0, [210.0, 3.15, -0.73, 0.2]), {"options": {}}, r"options must be a SolverOptions"),
        ((Parameters(), 3.0, ["a", 1, 2, 3]), {}, r"unknowns must be 4 real numbers"),
        ((Parameters(), 3.0, [1.0, 2.0]), {}, r"unknowns must have 4 entries"),
    ],
)
def test_verify_gait_checks_its_inputs(args, kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        verify_gait(*args, **kwargs)


def test_recorded_study_failure_keeps_what_was_tried():
    from hipslip_casadi.study import Case, solve_cases

    res = solve_cases([Case("slow", Parameters(), speed=1.0)], failures="record")
    err = res["slow"]
    assert isinstance(err, NonConvergenceError) and str(err).startswith("case 'slow': ")
    assert "continuation steps" in err.tried and err.best_residual < 1e-9


def test_iterations_describe_the_path_not_the_history_of_the_process():
    """A solve from the model's reference gait counts the reference's iterations whether or not the reference was
    cached by an earlier solve: the same call reports the same count (a sweep's rows are the same serial or in
    parallel, whatever each worker solved before)."""
    from hipslip_casadi.gait.homotopy import forget_reference_gaits

    params = Parameters(stiffness=12_000.0)
    forget_reference_gaits()
    first = solve_gait(params)
    again = solve_gait(params)
    assert again.torque == first.torque and again.iterations == first.iterations
