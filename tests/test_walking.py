"""Spring-mass walking through the one door (issues 19 and 23): a model with its own mode sequence.

The package's walking gaits (``solve_gait(params, energy=..., model=SpringMassWalking())``: the phases chained by
the CVODES backend, Newton on the five walking equations, the phase-by-phase check) against the independent
walking reference of ``tests/springmass_reference.py`` (NumPy Dormand-Prince with located events, started from
the single-support apex, which shares no code with the package), to 1e-7 in the states and times; the failure
paths of the door for a phased model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hipslip_casadi as h
from hipslip_casadi.exceptions import InvalidGaitError, ParameterError, ResidualToleranceError
from hipslip_casadi.gait import WalkingEquations, check_walking_rules
from hipslip_casadi.model import GEYER_2006, SpringMassWalking
from springmass_reference import Walker, walking_jacobian, walking_map, walking_step, walking_symmetric_fixed_point

MODEL = SpringMassWalking()
PARAMS, ENERGY = GEYER_2006
#: States and times against the independent reference (the issue's 1e-7; both sides agree to ~1e-9).
STATE_TOLERANCE = 1e-7


def _reference(params, energy, y_a, y_b):
    """The independent symmetric fixed point: its apex height and the step from there."""
    walker = Walker(mass=params.mass, leg_length=params.leg_length, stiffness=params.stiffness,
                    gravity=params.gravity, angle_of_attack=params.landing_angle, energy=energy)
    y = walking_symmetric_fixed_point(walker, y_a, y_b)
    return walker, y, walking_step(walker, 0.0, y)


@pytest.fixture(scope="module")
def geyer():
    return h.solve_gait(PARAMS, energy=ENERGY, model=MODEL)


def _assert_is_reference(gait, walker, y, step):
    td = step.touchdown_state
    assert gait.touchdown_velocity == pytest.approx((td[2], td[3]), abs=STATE_TOLERANCE)
    assert gait.foot_spacing == pytest.approx(step.next_foot, abs=STATE_TOLERANCE)
    assert gait.double_support_time == pytest.approx(step.double_support_time, abs=STATE_TOLERANCE)
    assert gait.step_time == pytest.approx(step.step_time, abs=STATE_TOLERANCE)
    assert gait.apex_height == pytest.approx(y, abs=STATE_TOLERANCE)
    assert gait.speed == pytest.approx(step.mean_speed, abs=STATE_TOLERANCE)
    assert gait.apex_offset == pytest.approx(0.0, abs=STATE_TOLERANCE)  # the symmetric gait: apex over the foot
    # the 2-D map's eigenvalues (the package's from its exact Jacobian on the touchdown section, the reference's
    # by central differences on the apex section: the same at any section of the orbit)
    J, err = walking_jacobian(walker, [0.0, y], h=1e-5)
    ref = sorted(np.linalg.eigvals(J), key=lambda v: (-abs(v), -v.imag))
    for (re, im), v in zip(gait.eigenvalues, ref):
        assert complex(re, im) == pytest.approx(v, abs=max(1e-6, 10 * err))
    assert gait.stable == bool(np.abs(ref).max() < 1)


def test_geyer_gait_is_the_independent_reference(geyer):
    walker, y, step = _reference(PARAMS, ENERGY, 0.9695, 0.972)
    _assert_is_reference(geyer, walker, y, step)
    assert geyer.stable and geyer.max_eigenvalue_modulus == pytest.approx(0.978001, abs=1e-5)
    assert geyer.energy == ENERGY and geyer.residual <= 1e-9
    # the check under the model's rules: both events located where the candidate put them, the energy conserved
    check = geyer.verification
    assert max(map(abs, check.event_shifts)) < 1e-9
    assert abs(check.model_residual_vector[4]) < 1e-10  # the energy's drift over the step, in m g l0
    assert check.min_positive > 0


def test_a_continued_unstable_gait_is_the_independent_reference(geyer):
    """Away from the start (k = 16 kN/m, alpha0 = 70 deg): reached by continuation, unstable, still the reference."""
    params = PARAMS.replace(stiffness=16000.0, landing_angle=math.radians(70.0))
    gait = h.solve_gait(params, energy=ENERGY, model=MODEL, initial_guess=geyer)
    walker, y, step = _reference(params, ENERGY, gait.apex_height - 2e-3, gait.apex_height + 2e-3)
    _assert_is_reference(gait, walker, y, step)
    assert not gait.stable


def test_the_check_rejects_what_is_not_the_first_event_and_verify_rejects_what_is_not_a_gait(geyer):
    eq = WalkingEquations(MODEL)
    w = geyer.unknowns()
    for i, dt, words in ((3, 0.01, "double support ends earlier"), (4, 0.01, "single support ends earlier"),
                         (3, -0.01, "double support's located end"), (4, -0.01, "single support's located end")):
        bad = w.copy()
        bad[i] += dt
        with pytest.raises(InvalidGaitError, match=words):
            check_walking_rules(PARAMS, ENERGY, bad, equations=eq)
    bad = w.copy()
    bad[0] += 1e-3
    with pytest.raises(ResidualToleranceError, match="worst equation"):
        h.verify_gait(PARAMS, ENERGY, bad, model=MODEL)
    assert h.verify_gait(PARAMS, ENERGY, w, model=MODEL).residual <= 1e-9


def test_the_door_refuses_what_a_walking_model_does_not_have():
    with pytest.raises(ParameterError, match="energy given"):
        h.solve_gait(PARAMS, 1.2, model=MODEL)
    with pytest.raises(ParameterError, match="damping must be 0"):
        h.solve_gait(PARAMS.replace(damping=10.0), energy=ENERGY, model=MODEL)
    with pytest.raises(ParameterError, match="use backend 'cvodes' or 'compiled'"):
        h.solve_gait(PARAMS, energy=ENERGY, model=MODEL, backend="batched")
    with pytest.raises(ParameterError, match="stance-flight"):
        h.solve_gait(PARAMS, energy=ENERGY, model=MODEL, options=h.SolverOptions(method="ipopt"))
    with pytest.raises(ParameterError, match="5 entries"):
        h.verify_gait(PARAMS, ENERGY, [1.0, -0.4, 0.5, 0.2], model=MODEL)
    with pytest.raises(ParameterError, match="walking model"):
        WalkingEquations(h.model.HipSlip())


def test_kinsol_finds_the_same_gait(geyer):
    gait = h.solve_gait(PARAMS, energy=ENERGY, model=MODEL, options=h.SolverOptions(method="kinsol"))
    np.testing.assert_allclose(gait.unknowns(), geyer.unknowns(), rtol=0, atol=1e-8)


def test_the_compiled_path_walks_as_the_reference_and_is_checked_by_it(geyer, c_compiler, tmp_path):
    """The compiled backend (each phase by fixed RK6 steps in generated C, Newton on it) finds the walking gait
    CVODES finds; its verification is the phase-by-phase CVODES check; ``hipslip check`` takes its JSON either way
    and fails on an edited quantity."""
    import json

    from hipslip_casadi.cli import main

    gait = h.solve_gait(PARAMS, energy=ENERGY, model=MODEL, backend="compiled")
    assert gait.solver == "compiled"
    np.testing.assert_allclose(gait.unknowns(), geyer.unknowns(), rtol=0, atol=1e-7)
    for a, b in zip(gait.eigenvalues, geyer.eigenvalues):
        assert a == pytest.approx(b, abs=1e-7)
    assert gait.verification.model_residual < 1e-8
    path = tmp_path / "walk.json"
    path.write_text(json.dumps({"kind": "walking_gait", **gait.to_dict()}))
    for backend in ("compiled", "cvodes"):
        assert main(["check", str(path), "--backend", backend]) == 0
    edited = json.loads(path.read_text())
    edited["double_support_time"] += 1e-6
    path.write_text(json.dumps(edited))
    assert main(["check", str(path)]) == 1


def test_the_command_line_solves_and_checks_a_walking_gait(tmp_path, capsys):
    from hipslip_casadi.cli import main

    args = ["solve", "--model", "spring-mass-walking", "--energy", "816", "--mass", "80", "--gravity", "9.81",
            "--stiffness", "14000", "--damping", "0", "--landing-angle-deg", "69"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "double support 0.1666 s" in text and "self-stable" in text
    assert main([*args, "--json"]) == 0
    out = capsys.readouterr().out
    from hipslip_casadi import schema
    import json

    d = json.loads(out)
    assert d["kind"] == "walking_gait" and schema.problems("walking_gait", d) == []
    (tmp_path / "g.json").write_text(out)
    assert main(["check", str(tmp_path / "g.json")]) == 0


def test_the_command_line_takes_an_undamped_models_own_defaults(capsys):
    """Options not given take the model's reference gait's values (the package's defaults are the damped
    runner's, which the walker and the passive SLIP refuse), and the target its energy; a given option holds."""
    import json

    from hipslip_casadi.cli import main
    from hipslip_casadi.model import PassiveSlip

    def solved(*argv):
        assert main(["solve", *argv, "--json"]) == 0
        return json.loads(capsys.readouterr().out)

    geyer = solved("--model", "spring-mass-walking")
    assert geyer["parameters"]["mass"] == PARAMS.mass and geyer["parameters"]["damping"] == 0.0
    assert geyer["parameters"]["landing_angle_rad"] == pytest.approx(PARAMS.landing_angle, rel=1e-12)
    assert geyer["energy"] == ENERGY and geyer["speed"] == pytest.approx(1.1568, abs=5e-5)
    stiffer = solved("--model", "spring-mass-walking", "--stiffness", "15000", "--landing-angle-deg", "69.5")
    assert stiffer["parameters"]["stiffness"] == 15000.0
    assert stiffer["parameters"]["landing_angle_rad"] == pytest.approx(math.radians(69.5), rel=1e-12)
    assert stiffer["parameters"]["mass"] == PARAMS.mass and stiffer["energy"] == ENERGY
    passive, energy, _ = PassiveSlip().reference_start("energy")
    seyfarth = solved("--model", "passive-slip")
    assert seyfarth["given"] == "energy" and seyfarth["energy"] == pytest.approx(energy, rel=1e-12)
    assert seyfarth["parameters"]["stiffness"] == passive.stiffness and seyfarth["parameters"]["damping"] == 0.0
    assert solved("--model", "passive-slip", "--speed", "5").get("given", "speed") == "speed"  # (written for energy)
    # the paper's model keeps the package's defaults
    assert solved()["parameters"]["mass"] == h.Parameters().mass


def test_an_asymmetric_fixed_point_is_a_fixed_point_of_the_independent_map(geyer):
    """Continued from Geyer's gait to k = 16 kN/m, alpha0 = 72.5 deg the solve lands on an asymmetric fixed point
    (the apex 3 cm ahead of the stance foot): the independent walking map takes its apex state back to itself,
    and its eigenvalues are the map's (central differences on the apex section)."""
    params = PARAMS.replace(stiffness=16000.0, landing_angle=math.radians(72.5))
    gait = h.solve_gait(params, energy=ENERGY, model=MODEL, initial_guess=geyer)
    assert abs(gait.apex_offset) > 0.01
    walker = Walker(stiffness=16000.0, angle_of_attack=math.radians(72.5))
    apex = np.array([gait.apex_offset, gait.apex_height])
    np.testing.assert_allclose(walking_map(walker, apex), apex, rtol=0, atol=STATE_TOLERANCE)
    J, err = walking_jacobian(walker, apex, h=1e-5)
    ref = sorted(np.linalg.eigvals(J), key=lambda v: (-abs(v), -v.imag))
    for (re, im), v in zip(gait.eigenvalues, ref):
        assert complex(re, im) == pytest.approx(v, abs=max(1e-6, 10 * err))


def test_every_returned_walking_gait_is_a_fixed_point_of_the_independent_map(geyer):
    """Over random walkers (fixed seed: k 10-20 kN/m, alpha0 66-72 deg, energy 790-840 J, mass 60-90 kg), every
    gait the package returns (continued from Geyer's) is a fixed point of the independent walking map from its
    apex state, at its own energy, with the reference step's double-support and step times; or the solve raises
    GaitNotFoundError. A guard: most sets have a gait (the test cannot pass by always failing)."""
    from hipslip_casadi.exceptions import GaitNotFoundError

    rng = np.random.default_rng(20261222)
    found = 0
    n = 10
    for _ in range(n):
        k, a, e, m = rng.uniform(10e3, 20e3), rng.uniform(66.0, 72.0), rng.uniform(790.0, 840.0), rng.uniform(60, 90)
        params = PARAMS.replace(stiffness=k, landing_angle=math.radians(a), mass=m)
        energy = e * m / 80.0  # the same energy per kilogram range
        try:
            gait = h.solve_gait(params, energy=energy, model=MODEL, initial_guess=geyer)
        except GaitNotFoundError:
            continue
        found += 1
        walker = Walker(mass=m, stiffness=k, angle_of_attack=math.radians(a), energy=energy)
        apex = np.array([gait.apex_offset, gait.apex_height])
        step = walking_step(walker, *apex)
        np.testing.assert_allclose(step.end[:2], apex, rtol=0, atol=STATE_TOLERANCE)
        assert step.double_support_time == pytest.approx(gait.double_support_time, abs=STATE_TOLERANCE)
        assert step.step_time == pytest.approx(gait.step_time, abs=STATE_TOLERANCE)
        assert step.mean_speed == pytest.approx(gait.speed, abs=STATE_TOLERANCE)
    assert found >= 0.7 * n


def test_walking_steps_from_a_perturbed_gait_are_the_independent_map_s_and_return(geyer):
    """simulate_walking: free steps, every event located (no duration imposed). Each step's apex is the
    independent walking map of the step before's; the perturbation decays on the stable gait (|lambda| 0.978 a
    step) and grows on an unstable one; the unperturbed gait stays; a walker pushed too far stops naming the step."""
    from hipslip_casadi.simulation import simulate_walking

    sim = simulate_walking(geyer, 30, perturb_deg=1.0)
    rows = sim.rows()
    walker = Walker()
    for before, after in zip(rows[:6], rows[1:7]):
        apex = np.array([before["apex_offset"], before["apex_height"]])
        np.testing.assert_allclose(walking_map(walker, apex), [after["apex_offset"], after["apex_height"]],
                                   rtol=0, atol=STATE_TOLERANCE)
    d = [r["distance"] for r in rows]
    assert 0.015 < d[0] < 0.03 and max(d[20:]) < 0.8 * max(d[:10])  # |lambda|^20 = 0.64, the pair oscillates
    assert max(abs(r["energy_drift"]) for r in rows) < 1e-6
    still = simulate_walking(geyer, 4, perturb_deg=0.0).rows()
    assert max(r["distance"] for r in still) < 1e-7
    unstable = h.solve_gait(PARAMS.replace(stiffness=16000.0), energy=ENERGY, model=MODEL, initial_guess=geyer)
    grows = [r["distance"] for r in simulate_walking(unstable, 40, perturb_deg=0.5).rows()]  # |lambda| 1.07
    assert grows[-1] > 5 * grows[0]
    with pytest.raises(InvalidGaitError, match="^step 0: "):
        simulate_walking(geyer, 3, perturb_deg=30.0)
    with pytest.raises(ParameterError, match="perturb_deg"):
        simulate_walking(geyer, 3, perturb_deg=45.0)
    with pytest.raises(ParameterError, match="WalkingGait"):
        simulate_walking(h.solve_gait(), 3)
