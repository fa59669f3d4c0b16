"""Optimal hip-torque gaits: feasibility of the constant torque, re-simulation checks, CLI."""

import json
import re

import numpy as np
import pytest

from hipslip_casadi import GaitNotFoundError, Parameters, ParameterError, solve_gait
from hipslip_casadi.cli import main
from hipslip_casadi.optimal_control import (
    OptimalGaitProblem,
    OptimizationInfeasibleError,
    OptimizerOptions,
    OptimumVerificationError,
    TorqueProfile,
    _get_transcription,
    _nlp_parameters,
    constant_torque_start,
    simulate_stride,
    solve_optimal_gait,
)
from hipslip_casadi.optimal_control.verification import verify_optimum

N = 12  # small meshes keep the tests fast


@pytest.fixture(scope="module")
def nominal_const():
    return solve_gait(Parameters(), 3.0)


@pytest.fixture(scope="module")
def nominal_opt(nominal_const):
    return solve_optimal_gait(OptimalGaitProblem(intervals=N), warm_start=nominal_const)


@pytest.fixture(scope="module")
def krel_cases():
    """Two conditions of the Teunissen study (Krel = 20): reduced gravity and added mass."""
    out = []
    for mass, gravity in ((63.3, 0.5 * 9.81), (1.2 * 63.3, 9.81)):
        p = Parameters.from_relative_stiffness(20, mass=mass, gravity=gravity)
        g = solve_gait(p, 3.0)
        out.append((g, solve_optimal_gait(OptimalGaitProblem(params=p, intervals=N), warm_start=g)))
    return out


def test_constant_torque_gait_is_feasible_for_the_nlp(nominal_const):
    """The constant-torque gait satisfies every NLP constraint, so the optimum can only do less work."""
    for profile in ("piecewise-constant", "piecewise-linear"):
        problem = OptimalGaitProblem(intervals=N, profile=profile)
        options = OptimizerOptions()
        tr = _get_transcription("bilinear", N, profile, "positive-work", options)
        _, start = constant_torque_start(problem, nominal_const, options)
        P = _nlp_parameters(problem)
        V = tr.pack(start["vx"], start["vy"], start["Ts"], start["tf"], start["torque"], start["Z"], P)
        lbx, ubx = tr.bounds(problem)
        assert np.all(V >= lbx) and np.all(V <= ubx)
        g, f = tr.constraints(V, P)
        g = np.array(g, float).ravel()
        viol = np.maximum(np.maximum(tr.lbg - g, g - tr.ubg), 0.0)
        assert viol.max() < 1e-7, {k: viol[s].max() for k, s in tr.slices.items()}
        # and its objective is the constant-torque gait's positive work
        W = float(f) * Parameters().mass * Parameters().gravity
        assert W == pytest.approx(nominal_const.positive_work, rel=1e-8)


def test_resimulation_of_constant_profile_matches_gait_solver(nominal_const):
    """simulate_stride with a constant profile reproduces the verified constant-torque gait."""
    g = nominal_const
    prof = TorqueProfile(tuple(np.linspace(0, g.stance_time, 6)), (g.torque,) * 5, "piecewise-constant")
    sim = simulate_stride(Parameters(), prof, g.touchdown_velocity)
    assert np.abs(sim["next_velocity"] - np.array(g.touchdown_velocity)).max() < 1e-8
    assert sim["positive_work"] == pytest.approx(g.positive_work, rel=1e-8)
    assert sim["flight_time"] == pytest.approx(g.flight_time, rel=1e-7)
    assert sim["F_y"][-1] / (Parameters().mass * 9.81) == pytest.approx(0.0, abs=1e-8)


def test_optimum_is_verified_and_below_constant_torque(nominal_opt, nominal_const):
    o = nominal_opt
    assert o.status == "Solve_Succeeded" and o.iterations > 0
    assert o.periodicity_error <= 1e-7 and o.speed_error <= 1e-7 and o.liftoff_force_error <= 1e-7
    assert o.positive_work < nominal_const.positive_work - 1.0  # a real saving, not noise
    assert o.constant_torque_positive_work == pytest.approx(nominal_const.positive_work)
    assert o.nlp_positive_work == pytest.approx(o.positive_work, rel=1e-7)
    assert max(abs(t) for t in o.torque_profile.torque) <= o.problem.torque_bound * (1 + 1e-7)
    # independent re-check from the public re-simulation on a different grid
    sim = simulate_stride(Parameters(), o.torque_profile, o.touchdown_velocity, points=1000)
    assert np.abs(sim["next_velocity"] - np.array(o.touchdown_velocity)).max() < 1e-7
    assert abs(sim["step_length"] / sim["stride_time"] - 3.0) < 1e-7
    assert sim["F_y"][1:-1].min() > -1e-7 * Parameters().mass * 9.81
    assert sim["positive_work"] == pytest.approx(o.positive_work, rel=1e-9)
    # energy balance of the re-simulated stride: net torque work = damper + spring energy lost at liftoff
    assert o.net_work == pytest.approx(o.damper_dissipation + o.spring_energy_at_liftoff, abs=1e-5)


def test_optimum_below_constant_torque_on_study_cases(krel_cases):
    for g, o in krel_cases:
        assert o.positive_work <= g.positive_work
        assert o.periodicity_error <= 1e-7 and o.speed_error <= 1e-7


def test_torque_profile_shape_and_json(nominal_opt):
    d = nominal_opt.to_dict()
    json.dumps(d)
    prof = d["torque_profile"]
    assert len(prof["time"]) == N + 1 and len(prof["torque"]) == N
    assert prof["time"][0] == 0.0 and prof["time"][-1] == pytest.approx(d["stance_time"], rel=1e-12)
    assert prof["interpolation"] == "piecewise-constant"


def test_piecewise_linear_and_other_objectives(nominal_const):
    lin = solve_optimal_gait(OptimalGaitProblem(intervals=8, profile="piecewise-linear"), warm_start=nominal_const)
    assert len(lin.torque_profile.torque) == 9
    assert lin.positive_work <= lin.nlp_positive_work * (1 + 1e-6)  # slack objective is an upper bound
    assert lin.positive_work < nominal_const.positive_work
    sq = solve_optimal_gait(OptimalGaitProblem(intervals=8, objective="torque-squared"), warm_start=nominal_const)
    const_sq = nominal_const.torque**2 * nominal_const.stance_time
    assert sq.torque_squared < const_sq
    assert sq.objective_value == pytest.approx(sq.torque_squared, rel=1e-6)
    ab = solve_optimal_gait(OptimalGaitProblem(intervals=8, objective="absolute-work"), warm_start=nominal_const)
    assert ab.absolute_work <= nominal_const.positive_work + 1e-6  # constant torque has |P| = P


def test_mesh_refinement_lowers_work(nominal_const, nominal_opt):
    coarse = solve_optimal_gait(OptimalGaitProblem(intervals=6), warm_start=nominal_const)
    fine = solve_optimal_gait(OptimalGaitProblem(intervals=24), warm_start=nominal_const)
    assert fine.positive_work < nominal_opt.positive_work < coarse.positive_work
    assert coarse.positive_work - fine.positive_work < 0.05 * fine.positive_work


def test_infeasible_bound_quotes_a_verified_bound(nominal_const):
    """The quoted bound is re-simulated: a bound just above it gives a verified optimum within it."""
    with pytest.raises(OptimizationInfeasibleError,
                       match=r"the smallest bound found \(a local optimum, re-simulated\) is (\d+\.?\d*) N m") as ei:
        solve_optimal_gait(OptimalGaitProblem(intervals=N, torque_bound=10.0), warm_start=nominal_const)
    assert issubclass(OptimizationInfeasibleError, GaitNotFoundError)
    assert ei.value.status == "Infeasible_Problem_Detected"
    quoted = float(re.search(r"re-simulated\) is (\S+) N m", str(ei.value)).group(1))
    assert 10.0 < quoted <= nominal_const.torque * (1 + 1e-3)  # the constant torque is a feasible bound
    bound = quoted * 1.002  # above the 4-digit rounding
    o = solve_optimal_gait(OptimalGaitProblem(intervals=N, torque_bound=bound), warm_start=nominal_const)
    assert max(abs(t) for t in o.torque_profile.torque) <= bound * (1 + 1e-7)
    assert o.periodicity_error <= 1e-7 and o.speed_error <= 1e-7


def test_infeasible_bound_without_verified_peak_quotes_no_number(nominal_const):
    """If the minimum-peak-torque gait fails the re-simulation (here: an unreachable tolerance), no bound is quoted."""
    options = OptimizerOptions(verify_tolerance=1e-16)
    with pytest.raises(OptimizationInfeasibleError,
                       match=r"^no periodic gait within \|tau\| <= 10 N m at 3 m/s \(12 piecewise-constant "
                             r"intervals\): no feasible gait was found within the bound \(the minimum-peak-torque "
                             r"optimum of IPOPT failed its independent re-simulation: .*is not periodic") as ei:
        solve_optimal_gait(OptimalGaitProblem(intervals=N, torque_bound=10.0), warm_start=nominal_const,
                           options=options)
    assert "smallest bound" not in str(ei.value) and " N m (IPOPT" not in str(ei.value)
    assert ei.value.status == "verification"


def _verify(o, **changes):
    return verify_optimum(o.problem.replace(**changes), o.torque_profile, o.touchdown_velocity,
                          o.nlp_positive_work, OptimizerOptions(), o.status, o.iterations)


def test_verification_checks_torque_bound(nominal_opt):
    o = nominal_opt
    peak = max(abs(t) for t in o.torque_profile.torque)
    sim = _verify(o, torque_bound=peak)  # exactly at the bound: accepted
    assert sim["positive_work"] == pytest.approx(o.positive_work, rel=1e-12)
    with pytest.raises(OptimumVerificationError,
                       match=r"torque profile exceeds the bound: max \|tau\| = [\d.]+ N m > "):
        _verify(o, torque_bound=peak * (1 - 1e-5))
    # a tampered profile: one interval's torque beyond the problem's bound
    tau = list(o.torque_profile.torque)
    tau[N // 2] = -1.01 * o.problem.torque_bound
    bad = TorqueProfile(o.torque_profile.time, tuple(tau), o.torque_profile.interpolation)
    with pytest.raises(OptimumVerificationError, match=r"max \|tau\| = 1010 N m > 1000 N m") as ei:
        verify_optimum(o.problem, bad, o.touchdown_velocity, None, OptimizerOptions(), o.status, o.iterations)
    assert ei.value.status == "verification"


def test_verification_checks_min_flight_time(nominal_opt):
    o = nominal_opt
    assert o.flight_time >= 0.0
    _verify(o, min_flight_time=o.flight_time)  # exactly at the least flight time: accepted
    with pytest.raises(OptimumVerificationError,
                       match=r"flight time of [-\d.e]+ s < the least flight time 0\.01\d* s"):
        _verify(o, min_flight_time=o.flight_time + 0.01)
    with pytest.raises(OptimumVerificationError, match="least flight time"):
        _verify(o, min_flight_time=o.flight_time + 1e-6)  # beyond the 1e-7 s tolerance


def test_invalid_problem():
    with pytest.raises(ParameterError, match=r"intervals must be an integer in \[2, 400\]"):
        OptimalGaitProblem(intervals=1)
    with pytest.raises(ParameterError, match="profile must be one of"):
        OptimalGaitProblem(profile="cubic")
    with pytest.raises(ParameterError, match=r"torque_bound must be in \(0, 100000\) N m"):
        OptimalGaitProblem(torque_bound=-1)
    with pytest.raises(ParameterError, match="transcription must be one of"):
        solve_optimal_gait(OptimalGaitProblem(intervals=N), transcription="collocation")
    with pytest.raises(ParameterError, match="needs 4 torque values"):
        TorqueProfile((0.0, 0.1, 0.2, 0.3), (1.0, 2.0, 3.0), "piecewise-linear")


def test_cli_json(capsys):
    assert main(["optimize", "--intervals", "8", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("positive_work", "stance_time", "flight_time", "touchdown_velocity", "torque_profile",
                "status", "iterations", "ipopt_time", "verification"):
        assert key in d
    assert set(d["torque_profile"]) == {"time", "torque", "interpolation"}
    assert len(d["torque_profile"]["torque"]) == 8 and len(d["torque_profile"]["time"]) == 9
    assert d["verification"]["periodicity_error"] <= 1e-7


@pytest.mark.parametrize("argv, code, pattern", [
    (["optimize", "--intervals", "8", "--torque-bound", "10"], 1,
     r"^hipslip: no gait found: no periodic gait within \|tau\| <= 10 N m at 3 m/s \(8 piecewise-constant "
     r"intervals\): the smallest bound found \(a local optimum, re-simulated\) is \d+\.?\d* N m \(IPOPT "),
    (["optimize", "--intervals", "8.5"], 2, "intervals must be an integer"),
    (["optimize", "--objective", "speed"], 2, "objective must be one of"),
    (["optimize", "--torque-bound", "abc"], 2, "torque_bound must be a real number"),
])
def test_cli_failures_one_line(capsys, argv, code, pattern):
    assert main(argv) == code
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert re.search(pattern, err)


@pytest.mark.parametrize("value", ["1", "401", "8.5", "abc", "nan", "inf", ""])
def test_cli_intervals_message_exact(capsys, value):
    assert main(["optimize", "--intervals", value]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == f"hipslip: invalid input: intervals must be an integer in [2, 400], got {value!r}\n"
