"""Optimal hip-torque gaits: feasibility of the constant torque, re-simulation checks, CLI."""

import json
import math
import re

import numpy as np
import pytest

from hipslip_casadi import GaitNotFoundError, HipSlip, Parameters, ParameterError, solve_gait
from hipslip_casadi.cli import main
from hipslip_casadi.optimal_control import (
    NO_FLIGHT_TIME,
    OptimalGaitProblem,
    VERTICAL_FORCE_MARGIN_RANGE,
    OptimizationInfeasibleError,
    OptimizerOptions,
    OptimumLiftoffError,
    OptimumVerificationError,
    TorqueProfile,
    get_transcription,
    nlp_parameters,
    constant_torque_start,
    simulate_stride,
    solve_optimal_gait,
)
from hipslip_casadi.optimal_control.multiple_shooting import solve_multiple_shooting, warm_start_point
from hipslip_casadi.optimal_control.verification import ZERO_FORCE, verify_optimum
from hipslip_studies.teunissen2007_optimal import richardson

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
        tr = get_transcription(HipSlip(), N, profile, "positive-work", options)
        _, start = constant_torque_start(problem, nominal_const, options)
        P = nlp_parameters(problem)
        V = tr.pack(start["vx"], start["vy"], start["Ts"], start["tf"], start["torque"], start["Z"], P)
        lbx, ubx = tr.bounds(problem)
        assert np.all(V >= lbx) and np.all(V <= ubx)
        lbg, ubg = tr.constraint_bounds(problem)
        fy = lbg[tr.slices["vertical force"]]  # the margin: 0 at touchdown, 1e-3 inside, a ramp at the end
        assert fy[0] == 0.0 and fy.max() == problem.vertical_force_margin == 1e-3 and np.all(fy[1:] > 0)
        g, f = tr.constraints(V, P)
        g = np.array(g, float).ravel()
        viol = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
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
    assert len(prof["node_times"]) == N + 1 and len(prof["node_torques"]) == N
    assert prof["node_times"][0] == 0.0 and prof["node_times"][-1] == pytest.approx(d["stance_time"], rel=1e-12)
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
                             r"optimum of IPOPT failed its independent re-simulation: .*"
                             r"(is not periodic|before the optimum's liftoff)") as ei:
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
    out, err = capsys.readouterr()
    d = json.loads(out)
    for key in ("positive_work", "stance_time", "flight_time", "touchdown_vx", "touchdown_vy", "torque_profile",
                "status", "solver_status", "iterations", "ipopt_wall_time", "wall_time", "periodicity_error", "provenance"):
        assert key in d
    assert d["kind"] == "optimum"
    assert set(d["torque_profile"]) == {"node_times", "node_torques", "interpolation"}
    assert len(d["torque_profile"]["node_torques"]) == 8 and len(d["torque_profile"]["node_times"]) == 9
    assert d["periodicity_error"] <= 1e-7
    # the default problem's optimum has no flight phase: the result and stderr say so
    assert d["flight_time"] < NO_FLIGHT_TIME and d["flight_phase"] is False
    assert "hipslip: warning: the optimum has no flight phase" in err
    assert main(["optimize", "--intervals", "8"]) == 0
    out, err = capsys.readouterr()
    assert "(no flight phase: a grounded gait)" in out
    assert re.search(r"^hipslip: warning: the optimum has no flight phase \(flight time [0-9.e-]+ s < 1e-06 s\): "
                     r"a grounded gait, allowed by min_flight_time = 0 s; ask for one with --min-flight-time$", err, re.M)


def test_an_optimum_with_a_flight_phase_says_nothing_of_it(capsys):
    assert main(["optimize", "--intervals", "8", "--min-flight-time", "0.02", "--json"]) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["flight_time"] >= 0.02 - 1e-9 and d["flight_phase"] is True
    assert "flight phase" not in err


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


# --------------------------------------------------------------------------------------------------
# liftoff at the first zero of eq (11): an independent RK4 that shares no code with the package
# --------------------------------------------------------------------------------------------------


def _rk4_stance(params, profile, v_td, steps=1000, t_stop=None, damping_model="bilinear"):
    """Plain-float RK4 of the stance (eqs 1-9, written out here) under a torque profile.

    ``steps`` RK4 steps per interval (nodes on step boundaries). Returns (first time F_y <= 0, found by
    the sign change at step ends and at the value after each torque jump, refined by bisection on the
    step length; None if F_y stays positive) and F_y at ``t_stop`` (s, a step boundary is not needed).
    """
    m, g, k, c, l0, beta = (params.mass, params.gravity, params.stiffness, params.damping, params.leg_length,
                            params.landing_angle)
    bilinear = damping_model == "bilinear"

    def forces(z, tau):
        X, y, vx, vy = z
        l = math.hypot(X, y)
        ldot = (X * vx + y * vy) / l
        FL = k * (l0 - l) - (c * ldot * (l0 - l) if bilinear else c * ldot)
        cos_t, sin_t = -X / l, y / l
        return (tau / l) * sin_t - FL * cos_t, FL * sin_t + (tau / l) * cos_t

    def step(z, t, h, tau_of):
        def f(zz, tt):
            Fx, Fy = forces(zz, tau_of(tt))
            return np.array([zz[2], zz[3], Fx / m, Fy / m - g])
        k1 = f(z, t)
        k2 = f(z + h / 2 * k1, t + h / 2)
        k3 = f(z + h / 2 * k2, t + h / 2)
        k4 = f(z + h * k3, t + h)
        return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    z = np.array([-l0 * math.cos(beta), l0 * math.sin(beta), *v_td])
    times = list(profile.time)
    tau = list(profile.torque)
    linear = profile.interpolation == "piecewise-linear"
    first, f_stop = None, None
    for i in range(len(times) - 1):
        t0, t1 = times[i], times[i + 1]
        a, b = tau[i], tau[i + 1] if linear else tau[i]

        def tau_of(t, a=a, b=b, t0=t0, t1=t1):
            return a + (b - a) * (t - t0) / (t1 - t0)

        if first is None and forces(z, a)[1] <= 0:
            first = t0
        h = (t1 - t0) / steps
        for j in range(steps):
            t = t0 + j * h
            if t_stop is not None and t <= t_stop <= t + h:
                f_stop = forces(step(z, t, t_stop - t, tau_of), tau_of(t_stop))[1]
            zn = step(z, t, h, tau_of)
            if first is None and forces(zn, tau_of(t + h))[1] <= 0:
                lo, hi = 0.0, h
                while hi - lo > 1e-13:
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if forces(step(z, t, mid, tau_of), tau_of(t + mid))[1] > 0 else (lo, mid)
                first = t + hi
            if first is not None and (t_stop is None or f_stop is not None):
                return first, f_stop
            z = zn
    return first, f_stop


@pytest.mark.parametrize("kind", ["crossing in a cell", "dip inside a cell", "torque jump at a node", "touchdown"])
def test_liftoff_is_the_first_zero_located_by_an_independent_rk4(nominal_const, kind):
    """Early liftoffs of deliberately made profiles on the nominal gait: the re-simulation's located
    first zero of F_y agrees with an independent RK4's to 1e-8 s, and the stride is evaluated there."""
    g = nominal_const
    tau = g.torque
    points = 400
    if kind == "crossing in a cell":  # a push late in stance (cos theta < 0) pulls F_y through zero
        prof = TorqueProfile(tuple(np.linspace(0, g.stance_time, 5)), (tau, tau, tau, 1000.0), "piecewise-constant")
    elif kind == "dip inside a cell":  # F_y falls to a minimum below zero and would rise again
        prof = TorqueProfile(tuple(np.linspace(0, g.stance_time, 9)), (tau,) * 6 + (2900.0, -3000.0, -3000.0),
                             "piecewise-linear")
        points = 40  # 5 cells per interval: no grid point sees F_y <= 0, only the located minimum does
    elif kind == "torque jump at a node":
        prof = TorqueProfile(tuple(np.linspace(0, g.stance_time, 5)), (tau, tau, tau, 50000.0), "piecewise-constant")
    else:  # a pulling torque at touchdown (cos theta > 0): the stance never starts
        prof = TorqueProfile(tuple(np.linspace(0, g.stance_time, 5)), (-300.0, tau, tau, tau), "piecewise-constant")
    sim = simulate_stride(Parameters(), prof, g.touchdown_velocity, points=points)
    t_rk4, _ = _rk4_stance(Parameters(), prof, g.touchdown_velocity)
    assert t_rk4 is not None and t_rk4 < 0.9 * g.stance_time
    assert sim["liftoff_located"] and sim["liftoff_time"] == pytest.approx(t_rk4, abs=1e-8)
    assert sim["t"][-1] == sim["liftoff_time"] and np.all(sim["t"][:-1] < sim["liftoff_time"])
    mg = Parameters().mass * Parameters().gravity
    if kind == "dip inside a cell":
        assert sim["F_y"][:-1].min() > 10.0  # the grid alone would have missed this liftoff
    if kind == "torque jump at a node":
        assert sim["liftoff_time"] == prof.time[3]
    elif kind == "touchdown":
        assert sim["liftoff_time"] == 0.0 and sim["positive_work"] == 0.0
    else:
        assert abs(sim["F_y"][-1]) <= 2 * ZERO_FORCE * mg
    # the stride quantities are the event-located stride's, not the profile's
    assert sim["stride_time"] == pytest.approx(sim["liftoff_time"] + sim["flight_time"], rel=1e-14)
    assert sim["positive_work"] <= sim["profile_end"]["positive_work"]


def test_liftoff_force_resolution(nominal_opt):
    """ZERO_FORCE bounds the re-simulation's force error: reltol 1e-12 against 1e-13 differs by far less."""
    prof, v = nominal_opt.torque_profile, nominal_opt.touchdown_velocity
    a = simulate_stride(Parameters(), prof, v, reltol=1e-12)
    b = simulate_stride(Parameters(), prof, v, reltol=1e-13)
    n = min(a["F_y"].size, b["F_y"].size) - 1  # the grids agree up to the located liftoff
    assert np.array_equal(a["t"][:n], b["t"][:n])
    err = np.abs(a["F_y"][:n] - b["F_y"][:n]).max() / (Parameters().mass * Parameters().gravity)
    assert err < 0.1 * ZERO_FORCE, err


@pytest.fixture(scope="module")
def quarter_gravity():
    """Condition 100/25 of the Teunissen study with k = 15 kN/m, whose margin-free optima graze F_y = 0."""
    p = Parameters(gravity=0.25 * 9.81, stiffness=15000.0)
    return p, solve_gait(p, 3.0)


def test_grazing_optimum_is_rejected_and_the_margin_avoids_it(quarter_gravity):
    """Without the margin the NLP's optimum lets F_y touch zero inside stance (at a node, where the torque
    then jumps): under eq (11) that is the liftoff, 5% early, and the optimum is rejected. An independent
    RK4 confirms the force is zero there. With the default margin the optimum is verified."""
    p, g = quarter_gravity
    n = 20
    # the CVODES NLP (1e-10): its node force re-simulates within ZERO_FORCE of zero. The RK6 NLP's more accurate
    # optimum (the same profile) re-simulates to 1.6e-9 body weights there, a positive force: verified
    options = OptimizerOptions(stance="cvodes")
    problem = OptimalGaitProblem(params=p, intervals=n, vertical_force_margin=0.0)
    _, start = warm_start_point(problem, g, options)
    sol = solve_multiple_shooting(problem, start, options)
    x = sol["x"]
    prof = TorqueProfile(tuple(np.linspace(0.0, x["Ts"], n + 1)), tuple(x["torque"]), "piecewise-constant")
    with pytest.raises(OptimumLiftoffError, match=r"under eq \(11\) the re-simulated stance ends at the first zero "
                       r"of the vertical force, t = [\d.]+ s, [\d.e-]+ s \(\d\.?\d*%\) before the optimum's liftoff"
                       ) as ei:
        verify_optimum(problem, prof, (x["vx"], x["vy"]), sol["nlp_positive_work"], options, sol["status"],
                       sol["iterations"])
    err = ei.value
    assert isinstance(err, GaitNotFoundError) and isinstance(err, OptimumVerificationError)
    assert "liftoff located at the first zero of eq (11)" in err.tried and "F_y >= 0 body weights" in err.tried
    assert err.stance_time == x["Ts"] and 0.9 * x["Ts"] < err.liftoff_time < 0.99 * x["Ts"]
    assert err.best_residual > 1e-3  # the event-located stride is far from periodic (m/s)
    mg = p.mass * p.gravity
    _, f_at = _rk4_stance(p, prof, (x["vx"], x["vy"]), steps=400, t_stop=err.liftoff_time)
    assert abs(f_at) < 1e-7 * mg  # the force is zero there, independently of the package
    # the same problem with the default margin: verified, the force stays off zero, the work barely moves
    o = solve_optimal_gait(problem.replace(vertical_force_margin=1e-3), warm_start=g, options=options)
    assert o.liftoff_time_error <= options.verify_tolerance and o.periodicity_error <= 1e-7
    assert o.min_vertical_force >= 0.9e-3 * mg
    assert o.positive_work == pytest.approx(sol["nlp_positive_work"], rel=1e-4)


def test_vertical_force_margin_is_validated():
    lo, hi = VERTICAL_FORCE_MARGIN_RANGE
    assert OptimalGaitProblem().vertical_force_margin == 1e-3 and lo == 0.0 and hi == 0.1
    assert OptimalGaitProblem(vertical_force_margin=0).to_dict()["vertical_force_margin"] == 0.0
    for bad in (-1e-9, 0.2, math.nan, "x", True):
        with pytest.raises(ParameterError, match=r"vertical_force_margin must be (a real number )?in "
                                                 r"\[0, 0\.1\] body weights"):
            OptimalGaitProblem(vertical_force_margin=bad)


def test_richardson_extrapolation():
    """Exact for e(N) = C N^-p; no extrapolation when the differences do not shrink."""
    for order in (1.0, 2.0, 0.7):
        w = [114.2 + 30.0 * n ** -order for n in (40, 80, 160)]
        p, limit = richardson(*w)
        assert p == pytest.approx(order, rel=1e-9) and limit == pytest.approx(114.2, rel=1e-12)
    assert all(math.isnan(v) for v in richardson(1.0, 2.0, 4.0))  # differences growing
    assert all(math.isnan(v) for v in richardson(1.0, 0.5, 0.6))  # oscillating


def _flight_of(model, params, z_lo):
    """The flight of ``model`` from a liftoff state, evaluated numerically (flight time, next vx, vy)."""
    import casadi as ca

    fl = model.flight(ca.DM(z_lo), model.symbols(ca.DM(model.vector(params))))
    return float(fl["flight_time"]), float(fl["vx"]), float(fl["vy"])


class HeadwindDrag(HipSlip):
    """The paper's model with air drag in flight, linearised (a headwind): dvx/dt = -c vx, the vertical motion
    ballistic, so the flight time is the paper's and the velocity and distance at touchdown are not."""

    name = "hip-slip-headwind-drag"
    DRAG_RATE = 0.1  # c (1/s): 0.3 m/s^2 at 3 m/s, 24 N on the 80 kg body

    def flight(self, z_lo, P):
        import casadi as ca

        fl = super().flight(z_lo, P)
        decay = ca.exp(-self.DRAG_RATE * fl["flight_time"])
        return {**fl, "vx": z_lo[2] * decay, "dx": z_lo[2] * (1 - decay) / self.DRAG_RATE}


def test_optimum_of_another_model_uses_its_own_flight(nominal_const):
    """A model whose flight is not the paper's (drag slows the body in flight): the NLP's constraints and the
    re-simulation use the model's flight.

    With a least flight time of 0.05 s (the paper's optimum of this mesh has next to no flight, where any
    flight law is the same), the optimum is periodic under the drag flight from its event-located liftoff,
    does more work than the paper model's optimum of the same problem, and is not periodic under the
    ballistic flight. (An NLP written with the ballistic flight finds a stride the re-simulation puts
    0.015 m/s from periodic: this test fails on it.)
    """
    model = HeadwindDrag()
    params = Parameters()
    problem = OptimalGaitProblem(params=params, intervals=N, model=model, min_flight_time=0.05)
    opt = solve_optimal_gait(problem, warm_start=solve_gait(params, 3.0, model=model))
    assert opt.problem.model == model
    assert opt.periodicity_error <= 1e-7 and opt.liftoff_time_error <= OptimizerOptions().verify_tolerance
    tf, vx, vy = _flight_of(model, params, opt.liftoff_state)
    assert opt.flight_time == pytest.approx(tf, abs=1e-12) and tf >= 0.05 - 1e-7
    np.testing.assert_allclose((vx, vy), opt.touchdown_velocity, rtol=0, atol=1e-7)  # periodic under its flight
    # the same profile re-simulated with the paper's (ballistic) flight: far from periodic
    ballistic = simulate_stride(params, opt.torque_profile, opt.touchdown_velocity)
    np.testing.assert_allclose(ballistic["liftoff_state"], opt.liftoff_state, rtol=0, atol=1e-12)  # same stance
    assert ballistic["next_velocity"][0] - opt.touchdown_velocity[0] > 1e-2
    # the paper model's optimum of the same problem is another gait, with less work
    paper = solve_optimal_gait(problem.replace(model=HipSlip()), warm_start=nominal_const)
    assert opt.positive_work > paper.positive_work + 1.0
    assert abs(opt.touchdown_velocity[0] - paper.touchdown_velocity[0]) > 5e-3
    # the NLP's own stride: its flight-time variable is the model's flight time from its last node
    start = dict(opt.nlp_start)
    assert start["tf"] == pytest.approx(_flight_of(model, params, start["Z"][:, -1])[0], abs=1e-9)
