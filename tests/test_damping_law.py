"""The leg damping law is a structural option of the model (HipSlip(damping_model=...)), not a parameter.

The torques below were measured with the code before the law moved (Parameters(damping_model="linear")):
the same gaits must come out of the model option, on both backends, and the files written then must load
into the model of the right law and check.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

from hipslip_casadi import Parameters, ParameterError, solve_gait
from hipslip_casadi.loaders import load_gait
from hipslip_casadi.model import HipSlip, SwingLegRetraction, default_model, model_from_dict
from hipslip_casadi.testing import check_files

DATA = Path(__file__).parent / "data"
#: Gaits written by `hipslip solve --damping-model linear --damping 1000 --json` before the law became a model
#: option (their parameters record damping_model "linear"; the second also records its model without it).
OLD_HIPSLIP = DATA / "old_format_linear_gait.json"
OLD_RETRACTION = DATA / "old_format_retraction_linear_gait.json"
#: Torques (N m) of Parameters(damping_model="linear", damping=1500) at 3 m/s before the change, per backend.
BEFORE_C1500 = {"cvodes": 314.5101429014858, "compiled": 314.5101429530953}


def test_option_is_validated_and_named():
    assert default_model() == HipSlip() and default_model().damping_model == "bilinear"
    with pytest.raises(ParameterError, match="damping_model must be one of bilinear, linear"):
        HipSlip(damping_model="quadratic")
    with pytest.raises(ParameterError, match="damping_model must be one of bilinear, linear"):
        SwingLegRetraction(damping_model="quad")


def test_option_is_part_of_key_equality_and_dict():
    lin = HipSlip(damping_model="linear")
    assert lin != HipSlip() and hash(lin) != hash(HipSlip()) and lin == HipSlip(damping_model="linear")
    assert lin.options() == {"damping_model": "linear"} and "linear" in repr(lin)
    assert lin.to_dict() == {"name": "hipslip", "damping_model": "linear"}
    for model in (lin, SwingLegRetraction(damping_model="linear"), HipSlip()):
        assert model_from_dict(model.to_dict()) == model
        assert pickle.loads(pickle.dumps(model)) == model
    assert SwingLegRetraction(damping_model="linear") != SwingLegRetraction()


def test_parameters_refuse_the_law_and_say_where_it_went():
    with pytest.raises(ParameterError, match=r"model option: HipSlip\(damping_model='linear'\) or --damping-model"):
        Parameters(damping_model="linear")
    with pytest.raises(ParameterError, match="model option"):
        Parameters().replace(damping_model="linear")
    assert "damping_model" not in Parameters().to_dict()


@pytest.mark.parametrize("backend", ["cvodes", "compiled"])
def test_linear_gait_as_before(backend, request):
    if backend == "compiled":
        request.getfixturevalue("c_compiler")  # skips, with the reason, where no C compiler works
    g = solve_gait(Parameters(damping=1500.0), model=HipSlip(damping_model="linear"), backend=backend)
    assert g.torque == pytest.approx(BEFORE_C1500[backend], rel=1e-12)
    assert g.to_dict()["parameters"]["damping_model"] == "linear"
    assert "model" not in g.to_dict()  # the paper's model of either law: the layout files have always had


def test_stored_law_disagreeing_with_model_record_is_an_error():
    with pytest.raises(ParameterError, match="damping_model 'bilinear' but its parameters record 'linear'"):
        model_from_dict({"name": "hipslip", "damping_model": "bilinear"}, damping_model="linear")


@pytest.mark.parametrize("path, cls", [(OLD_HIPSLIP, HipSlip), (OLD_RETRACTION, SwingLegRetraction)])
def test_old_gait_files_load_into_the_linear_model_and_check(path, cls):
    old = json.loads(path.read_text())
    assert old["parameters"]["damping_model"] == "linear"
    g = load_gait(path)
    assert type(g.model) is cls and g.model.damping_model == "linear"
    assert g.torque == old["torque"]
    again = g.to_dict()
    assert again["parameters"] == old["parameters"]
    assert again.get("model", {}).get("damping_model", "linear") == "linear"
    (result,) = check_files([path])
    assert result.ok, result.lines()
