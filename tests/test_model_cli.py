"""A model reaches the command line (issue 19): ``--model NAME|FILE.py:Class`` and ``--set NAME=VALUE`` on the
commands, a saved gait records its model and ``hipslip check`` re-solves it with that model.

Every command runs in-process through :func:`hipslip_casadi.cli.main`, from the test's own folder (conftest), with
the example model copied there as ``examples/progressive_spring.py`` -- the layout of a fresh clone."""

import json
import math
import os
import shutil

import pytest

from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.cli import main
from hipslip_casadi.exceptions import ParameterError
from hipslip_casadi.model import SwingLegRetraction, default_model, model_for, model_from_dict

EXAMPLE = os.path.join(os.path.dirname(__file__), os.pardir, "examples", "progressive_spring.py")
FILE_MODEL = "examples/progressive_spring.py:ProgressiveSpring"


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def clone(tmp_path):
    """The test folder (the current one) with the example model at its place in a clone."""
    (tmp_path / "examples").mkdir()
    shutil.copy(EXAMPLE, tmp_path / "examples" / "progressive_spring.py")
    return tmp_path


def _solve_file_model(capsys, clone, d=0.2):
    code, out, err = run(capsys, "solve", "--model", FILE_MODEL, "--set", f"hardening_length={d}", "--json")
    assert code == 0, err
    (clone / "g.json").write_text(out)
    return json.loads(out)


def test_solve_file_model_records_it_and_check_resolves_it(capsys, clone, monkeypatch):
    g = _solve_file_model(capsys, clone)
    assert g["model"] == {"name": "progressive-spring", "source": FILE_MODEL}
    assert g["parameters"]["extra"] == {"hardening_length": 0.2}
    # the model reached the solve: the hardening spring needs another torque than the paper's linear one, and a
    # stiffer spring (shorter hardening length) another again
    paper = solve_gait(Parameters(), 3.0)
    assert abs(g["torque"] - paper.torque) > 1.0
    harder = _solve_file_model(capsys, clone, d=0.1)
    assert abs(harder["torque"] - g["torque"]) > 1.0
    (clone / "g.json").write_text(json.dumps(g))  # the d = 0.2 gait again

    code, out, err = run(capsys, "check", "g.json")
    assert code == 0, err
    assert out.startswith("ok ")

    moved = dict(g, torque=g["torque"] * 1.01)  # an edited torque
    (clone / "moved.json").write_text(json.dumps(moved))
    code, out, err = run(capsys, "check", "moved.json")
    assert code == 1
    assert "torque moved" in err and len(err.strip().splitlines()) == 1

    # from another folder the relative source is found next to the JSON file (the current folder has none)
    (clone / "elsewhere").mkdir()
    monkeypatch.chdir(clone / "elsewhere")
    code, out, err = run(capsys, "check", os.path.join(os.pardir, "g.json"))
    assert code == 0, err


@pytest.mark.parametrize("source, why", [
    ("examples/missing.py:ProgressiveSpring", "no file 'examples/missing.py'"),
    ("examples/progressive_spring.py:ProgresiveSpring", "did you mean 'ProgressiveSpring'"),
    ("examples/progressive_spring.py:Parameters", "is not a hipslip_casadi.model.GaitModel subclass"),
])
def test_check_names_a_model_that_cannot_be_loaded(capsys, clone, source, why):
    g = _solve_file_model(capsys, clone)
    (clone / "bad.json").write_text(json.dumps(dict(g, model={"name": "progressive-spring", "source": source})))
    code, out, err = run(capsys, "check", "bad.json")
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "bad.json" in err and source in err and why in err


def test_sweep_over_a_model_parameter(capsys, clone):
    code, out, err = run(capsys, "sweep", "--model", FILE_MODEL, "--grid", "hardening_length=0.1:0.4:4",
                         "--out", "sw", "--workers", "1", "-q")
    assert code == 0, err
    summary = json.loads((clone / "sw" / "summary.json").read_text())
    assert summary["spec"]["model"]["name"] == "progressive-spring"
    import csv

    rows = list(csv.DictReader((clone / "sw" / "sweep.csv").read_text().splitlines()))
    assert [float(r["hardening_length"]) for r in rows] == pytest.approx([0.1, 0.2, 0.3, 0.4])
    assert all(r["status"] == "verified" for r in rows)
    torques = [float(r["torque"]) for r in rows]
    assert torques == sorted(torques, reverse=True)  # a softer spring (longer d) needs less torque here
    # the grid point d = 0.2 is the gait hipslip solve finds for it
    g = _solve_file_model(capsys, clone)
    assert torques[1] == pytest.approx(g["torque"], rel=1e-6)


def test_calibrate_takes_the_model_and_its_parameters(capsys, monkeypatch):
    import hipslip_casadi.calibration as calibration
    import hipslip_casadi.commands.calibrate as command

    seen = {}

    def spy(*a, **kw):  # the real fit, with few iterations (the test is of the plumbing, not of the fit)
        seen.update(kw)
        return calibration.calibrate(*a, **kw, max_iterations=2)

    monkeypatch.setattr(command, "calibrate", spy)
    code, out, err = run(capsys, "calibrate", "--to", "teunissen2007", "--model", "swing-leg-retraction",
                         "--set", "retraction_rate=0.5", "--free", "relative_stiffness", "--json")
    assert seen["model"] == SwingLegRetraction()
    assert seen["base"].extra_value("retraction_rate") == 0.5
    if code == 0:  # a fit: it records its model
        d = json.loads(out)
        assert d["model"]["name"] == "swing-leg-retraction" and d["model_parameters"] == {"retraction_rate": 0.5}
    else:  # no fit (within 2 iterations, or within the data's uncertainty): one line, exit 1, never a traceback
        assert code == 1 and len(err.strip().splitlines()) == 1 and "relative_stiffness" in err


def test_optimize_and_simulate_with_a_registered_model(capsys):
    code, out, err = run(capsys, "optimize", "--model", "swing-leg-retraction", "--set", "retraction_rate=0.5",
                         "--intervals", "6", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["problem"]["model"] == {"name": "swing-leg-retraction"}  # its name finds it again: no source
    assert d["problem"]["parameters"]["extra"] == {"retraction_rate": 0.5}

    code, out, err = run(capsys, "simulate", "--model", "swing-leg-retraction", "--set", "retraction_rate=0.5",
                         "--strides", "2", "--json")
    assert code == 0, err
    fixed = json.loads(out)["fixed_point"]
    own = solve_gait(Parameters(extra={"retraction_rate": 0.5}), 3.0, model=SwingLegRetraction())
    assert fixed["torque"] == pytest.approx(own.torque, rel=1e-9)
    assert abs(own.torque - solve_gait(Parameters(), 3.0).torque) > 1.0  # retraction changes the gait


@pytest.mark.parametrize("args, message", [
    (("--model", "swing-leg-retractoin"), "unknown model 'swing-leg-retractoin' (did you mean 'swing-leg-retraction'?)"),
    (("--model", "nowhere.py:Leg"), "no file 'nowhere.py'"),
    (("--model", "swing-leg-retraction", "--set", "retraction=0.5"),
     "swing-leg-retraction has no parameter 'retraction' (did you mean 'retraction_rate'?)"),
    (("--model", "swing-leg-retraction", "--set", "retraction_rate=fast"), "retraction_rate"),
    (("--model", "swing-leg-retraction", "--set", "retraction_rate=50"), "retraction_rate must be in [-20, 20) rad/s"),
    (("--model", "swing-leg-retraction", "--set", "retraction_rate"), "--set takes NAME=VALUE"),
    (("--set", "mass=70"), "mass has its own option (--mass)"),
    (("--set", "hardening_length=0.2"), "hipslip has no parameter 'hardening_length'"),
])
def test_bad_model_or_set_exits_2_with_one_line(capsys, args, message):
    code, out, err = run(capsys, "solve", *args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err
    assert out == ""


def test_model_for_names_and_instances(clone):
    assert model_for("hip-slip") == default_model() == model_for("hipslip")
    m = model_for(SwingLegRetraction())
    assert m == SwingLegRetraction() and m.source is None
    a, b = model_for(FILE_MODEL), model_for(FILE_MODEL)
    assert a == b and a.source == FILE_MODEL  # a file is loaded once: the same class
    assert model_from_dict(a.to_dict()) == a
    with pytest.raises(ParameterError, match="not the stored 'other'"):
        model_from_dict({"name": "other", "source": FILE_MODEL})
    assert math.isfinite(a.value(Parameters(), "hardening_length"))


def test_a_file_model_pickles_into_a_fresh_process(clone):
    """A sweep's worker processes receive the model pickled: one loaded from a file is rebuilt there from the
    file (its module exists only in the process that loaded it)."""
    import pickle
    import subprocess
    import sys

    model = model_for(FILE_MODEL)
    code = ("import pickle, sys; m = pickle.loads(sys.stdin.buffer.read()); "
            "print(type(m).__name__, m.source, m.value(__import__('hipslip_casadi').Parameters(), 'hardening_length'))")
    done = subprocess.run([sys.executable, "-c", code], input=pickle.dumps(model), capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()
    assert done.stdout.decode().split() == ["ProgressiveSpring", FILE_MODEL, "0.2"]
