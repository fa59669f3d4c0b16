"""``hipslip check`` and hipslip_casadi.testing.check_gaits: stored gaits re-solved, every moved quantity named."""

import json
import os

import pytest

from hipslip_casadi import ReferenceMismatchError
from hipslip_casadi.cli import main
from hipslip_casadi.testing import DEFAULT_TOLERANCES, check_files, check_gaits


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def stored(capsys, tmp_path):
    """A gait saved by ``hipslip solve --json`` (Krel = 20 at half body weight)."""
    code, out, _ = _run(capsys, "solve", "--relative-stiffness", "20", "--gravity", "4.905", "--json")
    assert code == 0
    path = tmp_path / "gait.json"
    path.write_text(out)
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
