"""CI checks of the fixed points: stored reference gaits must not move.

The references live in tests/data/reference_gaits.json with their tolerances;
regenerate them (tests/data/make_reference_gaits.py) only for an intended change.
"""

import json
import math
from pathlib import Path

import pytest

from hipslip_casadi import Parameters, solve_gait

DATA = json.loads((Path(__file__).parent / "data" / "reference_gaits.json").read_text())


def _params(spec):
    if "krel" in spec:
        return Parameters.from_relative_stiffness(spec["krel"], **spec["params"])
    return Parameters(**spec["params"])


def _value(gait, name):
    if name == "touchdown_vx":
        return gait.touchdown_velocity[0]
    if name == "touchdown_vy":
        return gait.touchdown_velocity[1]
    return getattr(gait, name)


@pytest.mark.parametrize("name", sorted(DATA["cases"]))
def test_reference_gait_unchanged(name):
    case = DATA["cases"][name]
    gait = solve_gait(_params(case["spec"]), case["spec"]["speed"])
    assert gait.residual <= 1e-9
    for quantity, ref in case["values"].items():
        tol = DATA["tolerances"][quantity]
        got = _value(gait, quantity)
        assert math.isclose(got, ref, rel_tol=tol.get("rel", 0.0), abs_tol=tol.get("abs", 0.0)), (
            f"{name}: {quantity} moved from {ref!r} to {got!r} (tolerance {tol})"
        )


def test_references_cover_both_damping_models_and_settings():
    models = {c["spec"]["params"].get("damping_model", "bilinear") for c in DATA["cases"].values()}
    assert models == {"bilinear", "linear"}
    assert any("krel" in c["spec"] for c in DATA["cases"].values())
    assert len(DATA["cases"]) >= 5
