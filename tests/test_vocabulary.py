"""One vocabulary (issue 19, item 4): a quantity's name, unit, range and aliases are stated once
(:mod:`hipslip_casadi.vocabulary`), every entry point reads a name through the one resolver, and an alias is
accepted everywhere or nowhere.

The entry points run from their parsed command lines; where the work would start (the solve, the fit) a stand-in
records what reached it, so that each spelling costs microseconds."""

import argparse
import csv
import json
import math
import re
from pathlib import Path

import pytest

import hipslip_casadi.backends
from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.calibration import FREE_PARAMETERS
from hipslip_casadi.cli import main
from hipslip_casadi.commands import calibrate as calibrate_command
from hipslip_casadi.commands import continue_ as continue_command
from hipslip_casadi.commands import solve as solve_command
from hipslip_casadi.commands import sweep as sweep_command
from hipslip_casadi.commands.arguments import params_from_args
from hipslip_casadi.continuation import continuation_parameters, parameter_value
from hipslip_casadi.exceptions import ParameterError
from hipslip_casadi.loaders import load_family
from hipslip_casadi.model import ParameterSpec, SwingLegRetraction, default_model
from hipslip_casadi.parameters import PARAMETER_RANGES
from hipslip_casadi.sweep import AXES
from hipslip_casadi.vocabulary import CORE_PARAMETERS, option_of, resolve_parameter, vocabulary

ROOT = Path(__file__).resolve().parent.parent


class _Aliased(SwingLegRetraction):
    """Swing-leg retraction with an alias for its own parameter (a model's own parameters have aliases too)."""

    name = "aliased-retraction"
    extra_parameters = (ParameterSpec("retraction_rate", "rad/s", -20.0, 20.0, low_open=False, default=0.0,
                                      step_scale=1.0, aliases=("omega",)),)


MODELS = (default_model(), SwingLegRetraction(), _Aliased())
#: A value of each quantity other than the default gait's (the continuation's target must differ from its start).
VALUES = {"mass": "70", "gravity": "9", "stiffness": "12000", "relative_stiffness": "20", "damping": "15000",
          "leg_length": "1.1", "landing_angle": "1.1", "landing_angle_deg": "66", "speed": "3.5", "energy": "900",
          "retraction_rate": "0.3"}


def _spellings(spec):
    """Every way the vocabulary says ``spec`` may be written: its name, the command line's, aliases, other cases."""
    names = [spec.name, spec.cli_name, spec.name.upper(), *spec.aliases, *(a.upper() for a in spec.aliases)]
    return list(dict.fromkeys(names))


class _Reached(Exception):
    """What reached the work a command would start (raised by the stand-ins)."""


def _args(command, argv, model):
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    ns = parser.parse_args(argv)
    ns._model = model  # the model of --model, without registering the test's model
    ns.argv = ["hipslip", *argv]
    return ns


def _sweep(text, model, value):
    try:
        spec, _, _ = sweep_command.build_spec(_args(sweep_command, ["--grid", f"{text}={value}"], model))
    except ParameterError:
        return None
    return spec.axes[0].name


def _continue(text, model, value, tmp_path):
    try:
        continue_command.run(_args(continue_command, ["--parameter", text, "--to", value, "--out",
                                                      str(tmp_path / "fam")], model))
    except ParameterError:
        return None
    except _Reached as reached:
        return reached.args
    raise AssertionError("the continuation was not reached")


def _calibrate(text, model):
    try:
        calibrate_command.run(_args(calibrate_command, ["--to", "teunissen2007", "--free", text], model))
    except ParameterError:
        return None
    except _Reached as reached:
        return reached.args[0]
    raise AssertionError("the fit was not reached")


def _set(text, model, value):
    try:
        return dict(params_from_args(_args(solve_command, ["--set", f"{text}={value}"], model)).extra)
    except ParameterError as err:
        return str(err)


@pytest.fixture
def stand_ins(monkeypatch):
    def continued(start, name, to, **kwargs):
        raise _Reached(name, to)

    def fitted(target, free, **kwargs):
        raise _Reached(free)

    monkeypatch.setattr(hipslip_casadi.backends, "solve_gait", lambda *a, **k: None)
    monkeypatch.setattr(continue_command, "continue_gait", continued)
    monkeypatch.setattr(calibrate_command, "calibrate", fitted)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_every_name_and_alias_is_read_by_every_entry_point(model, stand_ins, tmp_path):
    """Each spelling of each quantity of a model's vocabulary reaches the sweep's grid, ``continue --parameter``
    (the continuation in the quantity's own unit: it names it so in its messages), ``calibrate --free`` (the quantities it fits) and ``--set`` (a model's own
    parameters; the others name their option) as its canonical name; and the Python continuation likewise."""
    for name, spec in vocabulary(model).items():
        value = VALUES[name]
        if name == "energy":  # the target of gaits of given energy: continued from such a gait only
            for text in _spellings(spec):
                assert _sweep(text, model, value) == name, text
                # from a gait of given speed (the command's start without --energy) it is refused, naming why
                # (tests/test_passive_slip.py follows it from a gait of given energy)
                assert _continue(text, model, value, tmp_path) is None, text
                assert _calibrate(text, model) is None, text
                assert f"--set {text}: energy has its own option (--energy)" in _set(text, model, value)
            continue
        for text in _spellings(spec):
            assert _sweep(text, model, value) == name, text
            assert _continue(text, model, value, tmp_path) == (name, float(value)), text  # in its own unit
            assert _calibrate(text, model) == ((spec.si_name,) if spec.si_name in FREE_PARAMETERS else None), text
            own = name in {s.name for s in model.extra_parameters}
            if own:
                assert _set(text, model, value) == {name: float(value)}, text
            else:
                assert f"--set {text}: {name} has its own option ({option_of(name)})" in _set(text, model, value)
            if spec.si_name == name:
                assert parameter_value(Parameters(), 3.0, text, model) == parameter_value(Parameters(), 3.0, name,
                                                                                          model)
            else:  # a view in another unit: the Python API works in SI units
                with pytest.raises(ParameterError, match="parameter must be one of"):
                    parameter_value(Parameters(), 3.0, text, model)


@pytest.mark.parametrize("text", ["krell", "beta-degrees", "Omega", "stiff", "relative stiffness", "mass_"])
def test_a_name_outside_the_vocabulary_is_refused_everywhere(text, stand_ins, tmp_path):
    model = SwingLegRetraction()
    assert _sweep(text, model, "1") is None
    assert _continue(text, model, "1", tmp_path) is None
    assert _calibrate(text, model) is None
    assert "has no parameter" in _set(text, model, "1")
    with pytest.raises(ParameterError, match="parameter must be one of"):
        parameter_value(Parameters(), 3.0, text, model)


def test_the_vocabulary_is_unambiguous_and_the_old_tables_are_its_views():
    """No spelling names two quantities; the tables that predate the vocabulary are read from it."""
    for model in MODELS:
        vocab = vocabulary(model)
        seen = {}
        for spec in vocab.values():
            for text in {s.lower().replace("-", "_") for s in _spellings(spec)}:
                assert seen.setdefault(text, spec.name) == spec.name, text
        assert {n: s.range for n, s in vocab.items() if n != "landing_angle_deg"} == continuation_parameters(model)
    assert PARAMETER_RANGES == {n: s.range for n, s in vocabulary().items() if n != "landing_angle_deg"}
    assert AXES == {n: s.range for n, s in vocabulary().items()}
    assert tuple(CORE_PARAMETERS) == default_model().parameter_specs
    deg = vocabulary()["landing_angle_deg"]
    assert (deg.low, deg.high) == (0.0, 90.0) and math.radians(66.0) == 66.0 * deg.factor
    with pytest.raises(ParameterError, match=r"parameter must be one of mass, gravity, stiffness, relative_stiffness, "
                                             r"damping, leg_length, landing_angle, landing_angle_deg, speed, energy, "
                                             r"retraction_rate; got 'retraction' \(did you mean 'retraction_rate'\?\)"):
        resolve_parameter("retraction", SwingLegRetraction())


def test_the_calibrations_search_boxes_are_the_vocabularys():
    """Calibration's FREE_PARAMETERS hold the vocabulary's fit_range, fit_log and unit (until it reads them, the
    same numbers written twice)."""
    from hipslip_casadi.vocabulary import free_parameter_specs

    assert {n: (p.unit, p.log, p.low, p.high) for n, p in FREE_PARAMETERS.items()} == {
        s.name: (s.unit, s.fit_log, *s.fit_range) for s in free_parameter_specs()}


#: Where a range of a quantity of the vocabulary would be written again: a table entry ``"mass": (... 1e5 ...)`` or
#: ``"mass": Spec(..., 2.0, ...)``, a ``ParameterSpec("mass", ...)``, a ``check_real("mass", ..., low=...)``.
_NAMES = "|".join(vocabulary())
_ENTRY = re.compile(rf"""["']({_NAMES})["']\s*:\s*\w*\(""")
_STATEMENTS = (re.compile(rf"""ParameterSpec\(\s*["']({_NAMES})["']"""),
               re.compile(rf"""check_real\(\s*["']({_NAMES})["'][^)]*\b(low|high)\s*="""))
_STRING = re.compile(r"""(["'])(?:\\.|(?!\1).)*\1""")
_NUMBER = re.compile(r"(?<![\w.])\d")


def _states_a_range(line):
    """Whether ``line`` states a range of a quantity of the vocabulary (a number in its table entry, outside text)."""
    entry = _ENTRY.search(line)
    if entry and _NUMBER.search(_STRING.sub("", line[entry.end():])):
        return True
    return any(p.search(line) for p in _STATEMENTS)


#: calibration/free.py's FREE_PARAMETERS restates the search boxes of the vocabulary's fit_range until it reads them
#: (to be wired after this branch): a known exception, not a precedent.
_PENDING = ()


def test_no_module_outside_the_vocabulary_states_a_range_of_its_quantities():
    found = []
    for path in sorted((ROOT / "hipslip_casadi").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel == "hipslip_casadi/vocabulary.py" or rel.startswith(_PENDING):
            continue
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if _states_a_range(line):
                found.append(f"{rel}:{i}: {line.strip()}")
    assert found == []


def test_the_range_literal_search_finds_one():
    """The search above sees the forms it looks for (so that its empty answer means something), not a label."""
    lines = ['PARAMETER_RANGES = {"mass": ("kg", 0.0, 1e5, True),', '"landing_angle_deg": ("deg", 0.0, 90.0, True),',
             'x = check_real("landing_angle_deg", a, "deg", low=0.0, high=90.0, text=True)',
             '"relative_stiffness": FreeParameter("relative_stiffness", "(dimensionless)", True, 2.0, 200.0),',
             'ParameterSpec("speed", "m/s", 0, 1)']
    assert all(_states_a_range(line) for line in lines)
    assert not any(_states_a_range(line) for line in [
        'check_real("torque", torque, "N m", low=0.0, high=1e5)', '"leg_length": ("leg length $l_0$", "m"),',
        '_SUFFIXES = {"gravity": (("g0", NOMINAL_GRAVITY), ("g", NOMINAL_GRAVITY)), "mass": (("m0", NOMINAL_MASS),)}'])


# ----------------------------------------------------------------------------- the command line's answers

@pytest.mark.parametrize("argv, names", [
    (["continue", "--parameter", "sped", "--to", "2"], "parameter must be one of mass, gravity"),
    (["continue", "--model", "swing-leg-retraction", "--parameter", "retraction", "--to", "2"],
     "speed, energy, retraction_rate; got 'retraction' (did you mean 'retraction_rate'?)"),
    (["sweep", "--grid", "krell=1,2"], "parameter must be one of mass, gravity"),
    (["calibrate", "--to", "teunissen2007", "--free", "mass"],
     "free parameter must be one of stiffness, relative_stiffness, damping, landing_angle, landing_angle_deg; "
     "got 'mass'"),
    (["calibrate", "--to", "teunissen2007", "--start", "mas=70"], "start parameter must be one of"),
    (["solve", "--model", "swing-leg-retraction", "--set", "omega=1"],
     "swing-leg-retraction has no parameter 'omega'; its own parameters: retraction_rate"),
    (["solve", "--set", "beta=1"], "landing_angle has its own option (--landing-angle-deg)"),
])
def test_an_unknown_name_exits_2_with_one_line_naming_the_valid_ones(capsys, argv, names):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and names in err, err


def test_continue_over_a_models_own_parameter(capsys, tmp_path):
    """``hipslip continue --parameter`` follows a family in a model's own parameter (swing-leg retraction's rate):
    its end is the gait solved there directly, and the files spell the parameter canonically."""
    code = main(["continue", "--model", "swing-leg-retraction", "--set", "retraction_rate=0.2", "--parameter",
                 "retraction_rate", "--to", "0.5", "--step", "0.3", "--max-step", "0.3", "--out", "fam"])
    out, err = capsys.readouterr()
    assert code == 0, err
    summary = json.loads((tmp_path / "fam" / "summary.json").read_text())
    assert summary["parameter"] == "retraction_rate" and summary["unit"] == "rad/s" and summary["reached_target"]
    assert summary["start_value"] == pytest.approx(0.2, abs=1e-15)
    with open(tmp_path / "fam" / "continuation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[-1]["retraction_rate"]) == 0.5 and all(float(r["residual"]) <= 1e-9 for r in rows)
    ref = solve_gait(Parameters(extra={"retraction_rate": 0.5}), 3.0, model=SwingLegRetraction())
    assert float(rows[-1]["torque"]) == pytest.approx(ref.torque, rel=1e-7)


def test_continue_over_a_file_models_own_parameter(capsys, tmp_path):
    """And in the hardening length of the example's progressive spring, a model loaded from a file (its default
    0.2 m the start)."""
    import shutil

    (tmp_path / "examples").mkdir()
    shutil.copy(ROOT / "examples" / "progressive_spring.py", tmp_path / "examples" / "progressive_spring.py")
    model = "examples/progressive_spring.py:ProgressiveSpring"
    code = main(["continue", "--model", model, "--parameter", "hardening-length", "--to", "0.25", "--step", "0.15",
                 "--max-step", "0.15", "--out", "fam", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    d = json.loads(out)
    assert d["parameter"] == "hardening_length" and d["start_value"] == pytest.approx(0.2, abs=1e-15)
    from hipslip_casadi.model import model_for

    ref = solve_gait(Parameters(extra={"hardening_length": 0.25}), 3.0, model=model_for(model))
    assert d["rows"][-1]["hardening_length"] == 0.25
    assert d["rows"][-1]["torque"] == pytest.approx(ref.torque, rel=1e-7)


def test_continue_writes_the_canonical_name_and_old_files_stay_readable(capsys, tmp_path):
    """``continue --parameter relative-stiffness`` (the flag's spelling) writes ``relative_stiffness`` in the
    summary, the CSV and its messages; a family written with the hyphenated name (before the vocabulary) loads."""
    code = main(["continue", "--parameter", "relative-stiffness", "--to", "17", "--points", "2", "--out", "fam"])
    _, err = capsys.readouterr()
    assert code == 1 and "the target relative_stiffness = 17 (dimensionless) was not reached" in err, err
    folder = tmp_path / "fam"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["parameter"] == "relative_stiffness"
    assert "relative-stiffness" not in json.dumps({k: v for k, v in summary.items() if k != "provenance"})
    assert (folder / "continuation.csv").read_text().startswith("relative_stiffness,")
    new = load_family(folder)
    summary["parameter"] = "relative-stiffness"
    (folder / "summary.json").write_text(json.dumps(summary))
    old = load_family(folder)
    assert list(old.parameter_values) == list(new.parameter_values) and len(new.parameter_values) == 2
    assert new.parameter_values[0] == pytest.approx(Parameters().relative_stiffness, rel=1e-15)


# --------------------------------------------------------------------------- messages in the unit the user typed


def test_a_landing_angle_in_degrees_given_to_the_api_is_told_how_to_give_it_in_rad():
    """The API takes rad, the command line degrees: the error of Parameters(landing_angle=65) bridges them."""
    with pytest.raises(ParameterError) as err:
        Parameters(landing_angle=65)
    text = str(err.value)
    assert text.startswith("landing_angle must be in (0, 1.5708) rad, got 65")
    assert "the API takes rad" in text and "landing_angle=math.radians(65) (= 1.13446)" in text
    assert "--landing-angle-deg" in text
    with pytest.raises(ParameterError) as err:  # not an angle in degrees either: the range alone
        Parameters(landing_angle=-0.1)
    assert "math.radians" not in str(err.value)
    from hipslip_casadi.calibration import calibrate
    from hipslip_casadi.calibration import metabolic_target

    with pytest.raises(ParameterError, match=r"got 65.0; the API takes rad: for 65 deg"):  # the fit's box too
        calibrate(metabolic_target(), ("relative_stiffness",), start={"landing_angle": 65.0})


def test_calibrate_checks_a_landing_angle_in_the_unit_typed(capsys):
    """--start landing_angle_deg=45 is outside the fit's box (50-80 deg): said in degrees, not in rad."""
    assert main(["calibrate", "--to", "teunissen2007", "--start", "landing_angle_deg=45"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "hipslip: invalid input: landing_angle_deg must be in [50, 80] deg, got '45'"
    assert main(["calibrate", "--to", "teunissen2007", "--start", "landing_angle=2"]) == 2
    assert "landing_angle must be in [0.872665, 1.39626] rad, got '2'" in capsys.readouterr().err


def test_a_calibration_error_states_every_landing_angle_in_degrees():
    from hipslip_casadi.exceptions import TargetOutOfReachError

    err = TargetOutOfReachError("the best fit sits on the lower edge of the search box, landing_angle = 50 deg",
                                tried="free landing_angle from landing_angle = 65 deg", best_chi_square=6.652,
                                best_values={"relative_stiffness": 12.0316, "landing_angle": math.radians(50.0)})
    assert str(err).endswith("best chi-square 6.652 at relative_stiffness = 12.0316, landing_angle = 50 deg")
    assert " rad" not in str(err)
