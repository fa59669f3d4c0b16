"""``hipslip check`` and hipslip_casadi.testing.check_gaits: stored gaits re-solved, every moved quantity named."""

import contextlib
import copy
import io
import json
import os
import re
from pathlib import Path

import pytest

from hipslip_casadi import ParameterError, ReferenceFileError, ReferenceMismatchError
from hipslip_casadi.cli import main
from hipslip_casadi.testing import DEFAULT_TOLERANCES, check_files, check_gaits

REFERENCE = Path(__file__).parent / "data" / "reference_gaits.json"


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def saved():
    """The text of ``hipslip solve --json`` for Krel = 20 at half body weight (solved once for the module)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["solve", "--relative-stiffness", "20", "--gravity", "4.905", "--json"])
    assert code == 0
    return out.getvalue()


@pytest.fixture
def stored(saved, tmp_path):
    """A gait saved by ``hipslip solve --json`` (Krel = 20 at half body weight), in a file of its own."""
    path = tmp_path / "gait.json"
    path.write_text(saved)
    return path


def _edit(path, **factors):
    d = json.loads(path.read_text())
    for key, f in factors.items():
        d[key] *= f
    path.write_text(json.dumps(d))
    return d


def test_a_stored_gait_passes(capsys, stored):
    code, out, err = _run(capsys, "check", str(stored))
    assert code == 0 and err == ""
    assert out.startswith("ok ") and f"({len(DEFAULT_TOLERANCES)} quantities)" in out
    assert check_gaits(stored)[0].ok


def test_a_torque_edited_by_1e_4_exits_1_naming_the_quantity(capsys, stored):
    before = stored.read_text()
    _edit(stored, torque=1 + 1e-4)
    edited = stored.read_text()
    code, out, err = _run(capsys, "check", str(stored))
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hipslip: check failed: 1 of 1 stored gait moved: ")
    assert "'gait': torque moved from" in lines[0] and "relative 0.0001" in lines[0] and "rel 1e-07" in lines[0]
    assert "MOVED" in out and "positive_work" not in err  # only the edited quantity moved
    assert stored.read_text() == edited  # a check never writes without --update
    assert before != edited


def test_every_moved_quantity_is_named_and_the_helper_is_an_assertion(stored):
    _edit(stored, torque=1 + 1e-4, stance_time=1 + 1e-6, peak_vertical_force=1 + 1e-6)
    with pytest.raises(AssertionError) as info:
        check_gaits(stored)
    err = info.value
    assert isinstance(err, ReferenceMismatchError)
    assert {m["quantity"] for m in err.moved} == {"torque", "stance_time"}  # 1e-6 of the force is within 1e-5
    assert "torque moved" in str(err) and "stance_time moved" in str(err)


def test_update_rewrites_atomically_and_then_passes(capsys, stored):
    d = _edit(stored, torque=1 + 1e-4)
    code, out, err = _run(capsys, "check", str(stored), "--update")
    assert code == 0 and err == "" and "updated" in out
    new = json.loads(stored.read_text())
    assert new["kind"] == "gait" and new["torque"] == pytest.approx(d["torque"] / (1 + 1e-4), rel=1e-9)
    assert new["provenance"]["command"].startswith("hipslip check ")
    assert sorted(os.listdir(stored.parent)) == ["gait.json"]  # no temporary file left
    assert _run(capsys, "check", str(stored))[0] == 0


def test_a_reference_file_with_cases_and_tolerances(tmp_path):
    ref = {"tolerances": {"torque": {"rel": 1e-7}, "touchdown_vy": {"abs": 1e-7}},
           "cases": {"nominal": {"spec": {"params": {}, "speed": 3.0},
                                 "values": {"torque": 210.24103445397856, "touchdown_vy": -0.7278289205002705}},
                     "krel": {"spec": {"krel": 25.0, "params": {"gravity": 9.81 * 0.25}, "speed": 3.0},
                              "values": {"torque": 1.0, "touchdown_vy": -0.7}}}}
    path = tmp_path / "ref.json"
    path.write_text(json.dumps(ref))
    assert check_gaits(path, names=["nominal"])[0].checked == ["torque", "touchdown_vy"]
    with pytest.raises(ReferenceMismatchError, match=r"'krel': torque moved from 1\.0 to"):
        check_gaits(path)
    results = check_files([path], update=True)
    assert [r.ok for r in results] == [True, False]
    back = json.loads(path.read_text())
    assert back["tolerances"] == ref["tolerances"]
    nominal = back["cases"]["nominal"]
    assert nominal["spec"] == ref["cases"]["nominal"]["spec"]  # the values computed now, within the tolerances:
    assert nominal["values"]["torque"] == pytest.approx(ref["cases"]["nominal"]["values"]["torque"], rel=1e-7)
    assert nominal["values"]["touchdown_vy"] == pytest.approx(ref["cases"]["nominal"]["values"]["touchdown_vy"],
                                                              rel=0, abs=1e-7)
    assert back["cases"]["krel"]["values"]["torque"] != 1.0
    assert check_gaits(path)  # the rewritten values pass


def test_a_gait_without_a_solution_now_exits_1(capsys, stored):
    d = json.loads(stored.read_text())
    d["speed"] = 1.0  # no running gait at 1 m/s from this start
    stored.write_text(json.dumps(d))
    code, out, err = _run(capsys, "check", str(stored), "--update")
    assert code == 1 and "no gait found now" in err and err.count("\n") == 1
    assert json.loads(stored.read_text())["speed"] == 1.0  # not rewritten


@pytest.mark.parametrize("content, pattern", [
    ("not json", "is not JSON"),
    ('{"tolerances": {"torque": {"rel": -1}}, "cases": {}}', "tolerances.torque: expected"),
    ('{"mass": 1}', "not a gait saved by hipslip solve --json"),
    ('[]', "holds no gait"),
])
def test_an_unreadable_file_is_exit_2(capsys, tmp_path, content, pattern):
    path = tmp_path / "bad.json"
    path.write_text(content)
    code, out, err = _run(capsys, "check", str(path))
    assert code == 2 and pattern in err and err.count("\n") == 1 and out == ""


def test_missing_file_and_unknown_name_are_exit_2(capsys, stored, tmp_path):
    code, _, err = _run(capsys, "check", str(tmp_path / "nope.json"))
    assert code == 2 and "cannot read" in err
    code, _, err = _run(capsys, "check", str(stored), "--name", "other")
    assert code == 2 and "no gait named 'other'" in err


def _gait_edit(**changes):
    """An edit of a saved gait: each key set to a value, or deleted for ``...``."""
    def edit(g):
        for key, value in changes.items():
            if value is ...:
                del g[key]
            else:
                g[key] = value
    return edit


def _all_but_torque_null(g):
    for q in DEFAULT_TOLERANCES:
        if q != "torque":
            g[q] = None


def _parameter_deleted(g):
    del g["parameters"]["mass"]


def _case_edit(where, key, value):
    def edit(d):
        case = next(iter(d["cases"].values()))
        (case if where is None else case[where])[key] = value
    return edit


#: The damaged files of issue 18 (each passed with exit 0 or gave a traceback): the edit, what the one line names.
DAMAGED = {
    "torque deleted": (_gait_edit(torque=...), "torque: expected a finite number, found nothing (the key is missing)"),
    "torque null": (_gait_edit(torque=None), "torque: expected a finite number, found null"),
    "torque text": (_gait_edit(torque="abc"), "torque: expected a finite number, found the text 'abc'"),
    "torque a list": (_gait_edit(torque=[1.0]), "torque: expected a finite number, found a list of 1 item"),
    "all but torque null": (_all_but_torque_null, "touchdown_vx: expected a finite number, found null"),
    "speed as text": (_gait_edit(speed="3"), "speed: expected a finite number (m/s), found the text '3'"),
    "speed abc": (_gait_edit(speed="abc"), "speed: expected a finite number (m/s), found the text 'abc'"),
    "speed a list": (_gait_edit(speed=[3]), "speed: expected a finite number (m/s), found a list of 1 item"),
    "unknown speed measure": (_gait_edit(speed_measure="x"), "speed_measure: expected 'stride'"),
    "a parameter missing": (_parameter_deleted, "parameters: mass is missing (expected every parameter"),
    "a model option unknown": (_gait_edit(model={"name": "hipslip", "bogus": 1}),
                               "model: 'hipslip' does not take the options 'bogus'"),
    "spec speed abc": (_case_edit("spec", "speed", "abc"),
                       "spec.speed: expected a finite number (m/s), found the text 'abc'"),
    "a value as text": (_case_edit("values", "torque", "210"),
                        "values.torque: expected a finite number, found the text '210'"),
    "values a list": (_case_edit(None, "values", [1]), "values: expected an object {quantity: number}, found a list"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGED))
def test_a_damaged_file_is_exit_2_with_one_line_naming_the_key(capsys, saved, tmp_path, damage):
    edit, named = DAMAGED[damage]
    reference = damage.startswith(("spec", "a value", "values"))
    data = json.loads(REFERENCE.read_text() if reference else saved)
    edit(data)
    path = tmp_path / "damaged.json"
    path.write_text(json.dumps(data))
    code, out, err = _run(capsys, "check", str(path))
    where = f"case {next(iter(data['cases']))!r}" if reference else "gait 'gait'"
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith(f"hipslip: invalid input: {path}, {where}: ") and named in err
    with pytest.raises(ReferenceFileError) as info:  # the same error in a pytest suite: a ValueError
        check_gaits(path)
    assert isinstance(info.value, (ParameterError, ValueError)) and named in str(info.value)
    assert info.value.file == str(path) and info.value.key.split(".")[0] == named.split(":")[0].split(".")[0]


def test_json_nested_100000_deep_is_exit_2(capsys, tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    code, out, err = _run(capsys, "check", str(path))
    assert code == 2 and err.count("\n") == 1 and "nests its arrays or objects too deeply" in err


def test_the_good_forms_pass(capsys, saved, tmp_path):
    """A solve --json gait, a list of them and {"gaits": ...} (with tolerances); the package's reference file
    is checked by tests/test_reference_gaits.py."""
    g = json.loads(saved)
    del g["parameters"]["relative_stiffness"], g["parameters"]["landing_angle_rad"]  # derived / one form kept
    forms = {"list.json": [json.loads(saved), g],
             "gaits.json": {"gaits": {"a": g}, "tolerances": {"torque": {"rel": 1e-7}}}}
    for name, data in forms.items():
        (tmp_path / name).write_text(json.dumps(data))
    code, out, err = _run(capsys, "check", *(str(tmp_path / n) for n in forms))
    assert code == 0 and err == "" and out.count("ok ") == 3


@pytest.mark.parametrize("edit, named", [
    (lambda g: g["parameters"].update(relative_stiffness=25.0), "relative_stiffness (25.0) disagrees"),
    (lambda g: g["parameters"].update(mass="63.3"), "parameters.mass: expected a finite number (kg), found the text"),
    (lambda g: g["parameters"].update(masss=63.3), "parameters: unknown key 'masss'"),
    (lambda g: g.update(kind="simulation"), "kind: expected 'gait'"),
    (lambda g: g.update(torque=10 ** 400), "torque: expected a finite number, found an integer beyond the float"),
])
def test_a_damaged_gait_object_is_refused_before_any_solve(capsys, saved, tmp_path, edit, named):
    g = json.loads(saved)
    edit(g)
    path = tmp_path / "gait.json"
    path.write_text(json.dumps(g))
    code, out, err = _run(capsys, "check", str(path))
    assert code == 2 and err.count("\n") == 1 and named in err, err


def test_a_reference_file_is_strict_but_its_params_default_as_documented(tmp_path):
    ref = json.loads(REFERENCE.read_text())
    name = next(iter(ref["cases"]))
    assert ref["cases"][name]["spec"]["params"] == {}  # Table 1 (Parameters' documented defaults)
    for edit, named in [
        (lambda d: d.update(tolerance=d.pop("tolerances")), "unknown top-level key 'tolerance'"),
        (lambda d: d["tolerances"].update(torqe={"rel": 1e-7}), "tolerances: unknown key 'torqe'"),
        (lambda d: d["cases"][name]["values"].pop("torque"), "values.torque: expected a finite number, found no"),
        (lambda d: d["cases"][name]["spec"].pop("params"), "spec.params: expected an object"),
        (lambda d: d["cases"][name]["spec"]["params"].update(stifness=1.0), "spec.params: unknown key 'stifness'"),
    ]:
        d = copy.deepcopy(ref)
        edit(d)
        path = tmp_path / "ref.json"
        path.write_text(json.dumps(d))
        with pytest.raises(ReferenceFileError, match=re.escape(named)):
            check_files([path])
