"""Spring-mass walking through the continuation (issue 23 item 2): Geyer's family followed in the angle of attack.

At Geyer et al.'s set-up (m 80 kg, l0 1 m, k 14 kN/m, 816 J) the symmetric walking gait is self-stable at 69 deg
(|lambda| = 0.978). Followed up to 72 deg and down to 67 deg with :func:`continue_gait`, every point a verified
:class:`WalkingGait`, the stability window's two ends are located where the largest eigenvalue modulus of the 2-D
return map crosses 1: below, a complex pair leaves the unit circle (Neimark-Sacker, ~68.46 deg); above, a real
eigenvalue passes +1 with the family not turning: another family, of asymmetric gaits (apex offset not 0), crosses
the symmetric one there, its offset changing sign through the point and its stability the opposite (a transcritical
branch point, ~70.56 deg). Both located gaits are checked against the independent walking reference of
``tests/springmass_reference.py``.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import hipslip_casadi as h
from hipslip_casadi import schema
from hipslip_casadi.cli import main
from hipslip_casadi.continuation import WALKING_COLUMNS, continue_gait
from hipslip_casadi.exceptions import ParameterError
from hipslip_casadi.gait import WalkingGait
from hipslip_casadi.model import GEYER_2006, SpringMassWalking
from springmass_reference import Walker, walking_jacobian, walking_symmetric_fixed_point

MODEL = SpringMassWalking()
PARAMS, ENERGY = GEYER_2006
#: |lambda| - 1 at a located boundary (the issue's bound; located to ~1e-10 here).
BOUNDARY_TOLERANCE = 1e-6


@pytest.fixture(scope="module")
def start():
    return h.solve_gait(PARAMS, energy=ENERGY, model=MODEL)


@pytest.fixture(scope="module")
def up(start):
    return continue_gait(start, "landing_angle_deg", 72.0)


@pytest.fixture(scope="module")
def down(start):
    return continue_gait(start, "landing_angle_deg", 67.0)


def _at(params_deg):
    return PARAMS.replace(landing_angle=math.radians(params_deg))


def _reference_modulus(gait):
    """The largest |eigenvalue| of the independent reference's symmetric fixed point at the gait's parameters (its
    Jacobian by central differences on the apex section) and the difference's error estimate."""
    p = gait.parameters
    walker = Walker(mass=p.mass, leg_length=p.leg_length, stiffness=p.stiffness, gravity=p.gravity,
                    angle_of_attack=p.landing_angle, energy=gait.energy)
    y = walking_symmetric_fixed_point(walker, gait.apex_height - 1e-4, gait.apex_height + 1e-4)
    J, err = walking_jacobian(walker, [0.0, y], h=1e-5)
    return float(np.abs(np.linalg.eigvals(J)).max()), err


def _reference_gait(deg, near):
    """A stand-in of ``near`` at ``deg`` for :func:`_reference_modulus` (its parameters, energy and apex height)."""
    return type("At", (), {"parameters": _at(deg), "energy": near.energy, "apex_height": near.apex_height})()


def _assert_family_verified(result):
    for point in result.points:
        g = point.gait
        assert isinstance(g, WalkingGait)
        assert g.residual <= 1e-9 and g.verification.model_residual <= 1e-8
        assert max(map(abs, g.verification.event_shifts)) < 1e-8 and g.verification.min_positive > 0
        assert g.energy == ENERGY and g.parameters.landing_angle == point.parameter_value
    # every point re-verified from its unknowns alone, under the model's rules
    for point in result.points[::3]:
        again = h.verify_gait(point.gait.parameters, ENERGY, point.gait.unknowns(), model=MODEL)
        assert again.max_eigenvalue_modulus == pytest.approx(point.gait.max_eigenvalue_modulus, abs=1e-9)


def test_the_family_up_to_72_deg_meets_the_asymmetric_gaits_at_its_stability_boundary(up):
    assert up.reached_target and up.parameter == "landing_angle"
    assert math.degrees(up.points[-1].parameter_value) == pytest.approx(72.0, abs=1e-12)
    _assert_family_verified(up)
    angles = up.parameter_values
    assert np.all(np.diff(angles) > 0)  # the family does not turn
    assert [s.type for s in up.special_points] == ["branch_point"]
    bp = up.special_points[0]
    deg = math.degrees(bp.parameter_value)
    # bracketed by solve_gait: 70.5 deg |lambda| = 0.953 (stable), 70.62 deg 1.029
    assert 70.5 < deg < 70.62 and bp.located and bp.torque is None
    (re, im), _ = bp.gait.eigenvalues
    assert abs(bp.gait.max_eigenvalue_modulus - 1.0) <= BOUNDARY_TOLERANCE
    assert im == 0.0 and re == pytest.approx(1.0, abs=BOUNDARY_TOLERANCE)  # a real eigenvalue +1
    assert bp.gait.residual <= 1e-9
    assert "self-stable -> unstable" in bp.description and "crosses" in bp.description
    before = [p.gait for p in up.points if p.parameter_value < bp.parameter_value]
    after = [p.gait for p in up.points if p.parameter_value > bp.parameter_value]
    assert all(g.stable for g in before) and not any(g.stable for g in after)
    # the symmetric family (apex over the foot) away from the branch point
    assert all(abs(p.gait.apex_offset) < 1e-6 for p in up.points
               if abs(p.parameter_value - bp.parameter_value) > math.radians(0.05))
    # the independent reference's symmetric gait (symmetry imposed) crosses |lambda| = 1 within 1e-3 deg of the
    # located angle. Not much closer: at a branch point the package's gaits are determined only to the integrator's
    # noise along the crossing family (apex offsets of ~1e-6 m there), in which |lambda| changes at first order: at
    # the located angle the reference's symmetric gait has |lambda| = 1 - 5e-5 (measured; 3e-9 apart at 70 deg), its
    # own crossing ~1.5e-4 deg away
    lo, hi = (_reference_modulus(_reference_gait(deg + d, bp.gait))[0] - 1.0 for d in (-1e-3, 1e-3))
    assert -2e-3 < lo < 0.0 < hi < 2e-3


def test_the_branch_point_is_where_an_asymmetric_family_crosses_the_symmetric_one(up):
    """What makes it a branch point and not a fold: on both sides another verified gait, asymmetric, its apex offset
    of opposite signs on the two sides (so through 0 at the point: transcritical, no mirror pair), its stability the
    opposite of the symmetric gait's."""
    bp = math.degrees(up.special_points[0].parameter_value)
    backend = h.backend_for("cvodes", model=MODEL)
    offsets = []
    for deg in (bp - 0.06, bp + 0.06):
        params = _at(deg)
        sym = h.solve_gait(params, energy=ENERGY, model=MODEL, initial_guess=up.points[0].gait)
        assert abs(sym.apex_offset) < 1e-6
        out = backend.evaluate(sym.unknowns(), MODEL.vector(params), ENERGY, jacobian=True)
        null = np.linalg.svd(out["jacobian"])[2][-1]  # the near-singular direction of dR/dw
        found = []
        for eps in (0.01, -0.01):
            w, *_ = backend.solve(sym.unknowns() + eps * null, MODEL.vector(params), ENERGY)
            g = h.verify_gait(params, ENERGY, w, model=MODEL)
            if abs(g.apex_offset) > 1e-4:
                found.append(g)
        assert found, f"no asymmetric gait near {deg:.4f} deg"
        asym = found[0]
        assert asym.stable != sym.stable
        assert (asym.max_eigenvalue_modulus - 1.0) * (sym.max_eigenvalue_modulus - 1.0) < 0
        offsets.append(asym.apex_offset)
    assert offsets[0] * offsets[1] < 0


def test_the_family_down_to_67_deg_loses_stability_by_a_neimark_sacker(down):
    assert down.reached_target
    _assert_family_verified(down)
    assert np.all(np.diff(down.parameter_values) < 0)
    assert [s.type for s in down.special_points] == ["neimark_sacker"]
    ns = down.special_points[0]
    deg = math.degrees(ns.parameter_value)
    assert 68.0 < deg < 68.5 and ns.located  # solve_gait: 68.5 deg |lambda| = 0.9984, 68 deg 1.0173
    (re, im), (re2, im2) = ns.gait.eigenvalues
    assert abs(math.hypot(re, im) - 1.0) <= BOUNDARY_TOLERANCE
    assert abs(im) > 0.5 and im2 == -im and re2 == re  # a complex pair on the unit circle
    assert abs(ns.gait.apex_offset) < 1e-6
    assert "Neimark-Sacker" in ns.description and "self-stable -> unstable" in ns.description
    assert all(p.gait.stable == (p.parameter_value > ns.parameter_value) for p in down.points)
    # a fresh solve at the located angle: the same gait, on the unit circle
    again = h.solve_gait(ns.gait.parameters, energy=ENERGY, model=MODEL, initial_guess=down.points[0].gait)
    assert np.allclose(again.unknowns(), ns.gait.unknowns(), atol=1e-8)
    assert abs(again.max_eigenvalue_modulus - 1.0) <= BOUNDARY_TOLERANCE
    modulus, err = _reference_modulus(ns.gait)
    assert modulus == pytest.approx(1.0, abs=max(1e-5, 10 * err))


def test_a_walking_family_as_rows_and_a_data_frame(down):
    rows = down.rows(value_factor=180.0 / math.pi)
    assert len(rows) == len(down.points) + 1
    assert all(set(r) == {"value", *WALKING_COLUMNS} for r in rows)
    special = [r for r in rows if r["special_point"]]
    assert [r["special_point"] for r in special] == ["neimark_sacker"]
    assert special[0]["max_eigenvalue_modulus"] == pytest.approx(1.0, abs=BOUNDARY_TOLERANCE)
    assert rows[0]["value"] == pytest.approx(69.0) and rows[0]["apex_offset"] == down.points[0].gait.apex_offset
    pytest.importorskip("pandas")
    frame = down.to_pandas()
    assert list(frame.columns) == ["landing_angle", *WALKING_COLUMNS]
    assert frame.attrs["units"]["landing_angle"] == "rad" and frame.attrs["units"]["step_time"] == "s"
    assert str(frame["stable"].dtype) == "bool"


def test_a_walking_family_in_the_energy(start):
    result = continue_gait(start, "energy", 820.0, max_points=40)
    assert result.reached_target and result.unit == "J"
    energies = [p.gait.energy for p in result.points]
    assert energies[-1] == 820.0 and np.all(np.diff(energies) > 0)
    assert all(p.gait.energy == p.parameter_value and p.gait.residual <= 1e-9 for p in result.points)
    assert all(abs(p.gait.apex_offset) < 1e-6 for p in result.points)


def test_what_a_walking_family_cannot_be_followed_in(start):
    with pytest.raises(ParameterError, match="no leg damping"):
        continue_gait(start, "damping", 10.0)
    with pytest.raises(ParameterError, match="energy"):
        continue_gait(start, "speed", 1.0)


def test_the_command_line_follows_a_walking_family(tmp_path, capsys):
    out = tmp_path / "walk"
    code = main(["continue", "--model", "spring-mass-walking", "--energy", "816", "--mass", "80", "--gravity", "9.81",
                 "--stiffness", "14000", "--damping", "0", "--landing-angle-deg", "69", "--parameter",
                 "landing-angle-deg", "--to", "68.3", "--out", str(out), "--json"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["kind"] == "walking_family" and printed["reached_target"] and printed["all_points_verified"]
    schema.check("walking_family", printed)
    for row in printed["rows"]:
        schema.check("walking_family_point", row, dynamic=("landing_angle_deg",))
    (ns,) = printed["special_points"]
    assert ns["type"] == "neimark_sacker" and 68.3 < ns["parameter_value"] < 68.5
    assert abs(ns["max_eigenvalue_modulus"] - 1.0) <= BOUNDARY_TOLERANCE
    with open(out / "continuation.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == ["landing_angle_deg", *WALKING_COLUMNS]
    assert len(table) == len(printed["rows"]) and float(table[0]["landing_angle_deg"]) == 69.0
    assert sorted(p.name for p in out.iterdir()) == ["continuation.csv", "summary.json"]  # no figure yet
