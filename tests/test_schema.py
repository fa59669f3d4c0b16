"""The output schema: every command's --json output and every CSV header match hipslip_casadi.schema.

The documentation's schema reference is generated from that module (docs/_ext/hipslip_docs.py), so an
output key that changes without a change of the schema (and so of the docs) fails here.
"""

import csv
import importlib
import json
import math
import subprocess
import sys
import types
from pathlib import Path

import jsonschema
import pytest

from hipslip_casadi import GaitResult, ParameterError, Parameters, schema
from hipslip_casadi.json_schema import json_schema
from hipslip_casadi.cli import main
from hipslip_casadi.loaders import load_family, load_gait, load_study, load_sweep, read_object, read_table
from hipslip_casadi.vocabulary import vocabulary

DATA = Path(__file__).resolve().parent / "data"


def _json(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def _assert_matches(name, obj, dynamic=()):
    found = schema.problems(name, obj, dynamic=dynamic)
    assert found == [], "\n".join(found)
    if isinstance(obj, dict):  # and the exported JSON Schema accepts it (what a downstream project validates with)
        jsonschema.validate(obj, json_schema(name), cls=jsonschema.Draft202012Validator)
        _assert_one_vocabulary(obj)


#: Parameter names in an angle unit that do not end with it (landing_angle, in rad): never a key of an output.
BARE_ANGLES = {n for n, spec in vocabulary().items() if spec.unit in ("rad", "deg") and not n.endswith(f"_{spec.unit}")}
#: The timings' names of earlier versions: one name now, wall_time (ipopt_wall_time its part inside IPOPT).
OLD_TIMINGS = {"solve_time", "compute_time", "ipopt_time"}


def _items(obj):
    """Every (key, value) of ``obj`` and of the objects nested in it."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield k, v
            yield from _items(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _items(v)


def _assert_one_vocabulary(obj):
    """The unit in every angle key (nested objects by parameter name too, and the names of a sweep's axes), one
    name for a wall time, ``status`` one of STATUSES, ``points`` a count."""
    items = list(_items(obj))
    keys = {k for k, _ in items}
    assert not keys & BARE_ANGLES and not keys & OLD_TIMINGS, sorted(keys & (BARE_ANGLES | OLD_TIMINGS))
    named = [v for k, v in items if k in ("name", "lines_along")] + \
        [n for k, v in items if k in ("free", "heatmap_axes") and isinstance(v, list) for n in v]
    assert not set(n for n in named if isinstance(n, str)) & BARE_ANGLES
    assert all(v in schema.STATUSES for k, v in items if k == "status"), [v for k, v in items if k == "status"]
    assert all(isinstance(v, int) for k, v in items if k == "points")


# ------------------------------------------------------------------ the registry itself


def test_one_unit_per_key_and_angles_carry_their_unit():
    for s in schema.all_schemas().values():  # the studies' tables and keys too
        for f in s.fields:
            assert schema.VOCABULARY[f.key].unit == f.unit, (s.name, f.key)
    for f in schema.VOCABULARY.values():
        suffix = {"deg": "_deg", "rad": "_rad", "deg/s": "_deg_per_s"}.get(f.unit)
        if suffix:
            assert f.key.endswith(suffix), f"{f.key} is in {f.unit}: its key must end with {suffix}"
        if "angle" in f.key and "angular" not in f.key and f.kind.startswith("float"):
            # an angle in deg or rad; a ratio of two angles says so in its key (``..._percent``)
            assert f.unit in ("deg", "rad") or (f.unit == "%" and f.key.endswith("_percent")), f.key
        assert f.description.strip(), f.key


def test_problems_finds_unknown_missing_and_mistyped_keys(nominal_gait):
    d = json.loads(json.dumps(nominal_gait.to_dict()))
    assert schema.problems("gait", d) == []
    d["torque_newtons"] = d.pop("torque")  # a renamed key: both ends are reported
    d["stable"] = "yes"
    found = " | ".join(schema.problems("gait", d))
    assert "'torque_newtons' is not in the schema" in found and "'torque' is missing" in found
    assert "gait.stable: expected bool, got str" in found
    with pytest.raises(ValueError, match="multiplier1_re"):
        schema.check("family_point", ["speed", "multiplier1_re"], dynamic=("speed",))


def test_status_is_one_small_vocabulary_in_the_objects_and_their_json_schemas(nominal_gait):
    d = nominal_gait.to_dict()
    assert (d["status"], d["solver_status"]) == ("verified", nominal_gait.status)
    assert schema.problems("gait", {**d, "status": "converged"}) == [
        "gait.status: expected one of verified, failed, got the text 'converged'"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**d, "status": "KIN_SUCCESS"}, json_schema("gait"), cls=jsonschema.Draft202012Validator)


def test_a_key_cannot_change_its_unit():
    with pytest.raises(ValueError, match="one unit per key"):
        schema.define(schema.Field("torque", "kN m", "float", "torque in another unit"))
    with pytest.raises(ValueError, match="registered already"):
        schema.register(schema.schema("gait"))


def test_markdown_documents_every_key_with_its_unit():
    text = schema.markdown()
    for s in schema.all_schemas().values():
        assert f"### `{s.name}`" in text
        for f in s.fields:
            assert f"| `{f.key}` | {f.unit.replace('|', '') or '—'} |" in text, f.key


# ------------------------------------------------------------------ every command's --json and files


def test_solve_json_is_a_gait_and_loads_back_exactly(capsys, tmp_path):
    d = _json(capsys, "solve", "--json", "--landing-angle-deg", "66")
    _assert_matches("gait", d)
    assert d["kind"] == "gait" and d["parameters"]["landing_angle_deg"] == pytest.approx(66.0, rel=1e-15)
    p = tmp_path / "gait.json"
    p.write_text(json.dumps(d))
    g = load_gait(p)
    assert g.to_dict() == {k: v for k, v in d.items() if k not in ("kind", "provenance")}
    assert GaitResult.from_dict(g.to_dict()) == g
    prov = d["provenance"]
    assert prov["command"] == "hipslip solve --json --landing-angle-deg 66"
    assert prov["date"].endswith("Z") and prov["numpy"] and prov["casadi"]


def test_optimize_json_and_file(capsys, tmp_path):
    d = _json(capsys, "optimize", "--intervals", "4", "--json", "--out", "opt")
    _assert_matches("optimum", d)
    saved = json.loads((tmp_path / "opt" / "optimum.json").read_text())
    _assert_matches("optimum", saved)
    assert saved["positive_work"] == d["positive_work"]


def test_simulate_json_and_files(capsys, tmp_path):
    d = _json(capsys, "simulate", "--strides", "2", "--json", "--out", "sim")
    _assert_matches("simulation", d)
    _assert_matches("stride", _header(tmp_path / "sim" / "strides.csv"))
    _assert_matches("simulation", json.loads((tmp_path / "sim" / "simulation.json").read_text()))
    rows = read_table(tmp_path / "sim" / "strides.csv", "stride")
    assert rows == d["strides"]
    # without --out nothing is written
    d = _json(capsys, "simulate", "--strides", "1", "--json")
    assert d["files"] == [] and sorted(p.name for p in tmp_path.iterdir()) == ["sim"]


def test_continue_json_and_files(capsys, tmp_path):
    code = main(["continue", "--parameter", "landing-angle-deg", "--to", "66", "--points", "3", "--json",
                 "--out", "fam"])
    out, err = capsys.readouterr()
    assert code == 1 and "landing_angle_deg = " in err and " rad" not in err  # stopped at --points, in CLI units
    d = json.loads(out)
    _assert_matches("family", d, dynamic=("landing_angle_deg",))
    assert d["unit"] == "deg" and d["start_value"] == pytest.approx(65.0)
    for r in d["rows"]:
        _assert_matches("family_point", list(r), dynamic=("landing_angle_deg",))
    _assert_matches("family_point", _header(tmp_path / "fam" / "continuation.csv"), dynamic=("landing_angle_deg",))
    fam = load_family(tmp_path / "fam")
    assert fam.parameter == "landing_angle_deg" and fam.parameter_values[0] == pytest.approx(65.0)
    assert fam.column("torque").tolist() == [r["torque"] for r in d["rows"] if not r["special_point"]]


def test_sweep_json_and_files(capsys, tmp_path):
    d = _json(capsys, "sweep", "--grid", "relative_stiffness=18,20", "--json", "--out", "sw")
    _assert_matches("sweep", d)
    assert {r["status"] for r in d["rows"]} == {"verified"} and d["spec"]["fixed"]["landing_angle_rad"] == \
        pytest.approx(math.radians(65.0), rel=1e-15)
    assert not [c for c in _header(tmp_path / "sw" / "sweep.csv") if c.endswith("_time") and c not in
                ("stance_time", "flight_time", "stride_time")]  # no timing: a rerun diffs clean
    for r in d["rows"]:
        _assert_matches("sweep_row", [k for k in r if k in _header(tmp_path / "sw" / "sweep.csv")])
        assert set(r) <= set(_header(tmp_path / "sw" / "sweep.csv"))
    _assert_matches("sweep_row", _header(tmp_path / "sw" / "sweep.csv"))
    _assert_matches("sweep", json.loads((tmp_path / "sw" / "summary.json").read_text()))
    sw = load_sweep(tmp_path / "sw")
    assert sw.spec.spec_hash() == d["spec_hash"] and len(sw.rows) == 2
    assert sw.grid("torque").tolist() == [r["torque"] for r in d["rows"]]
    assert isinstance(sw.rows[0]["stable"], bool) and isinstance(sw.rows[0]["point"], int)
    # all_gaits_verified is what the table holds, not a constant: an ok row off its residual tolerance says so
    from hipslip_casadi.sweep.outputs import render

    assert d["all_gaits_verified"] is True
    bad = [dict(r, residual=1e-6) if r["point"] == 1 else r for r in sw.rows]
    again = render(sw.spec, bad, sw.spec.reference_index(), None, d["provenance"], 0, 2, 0.0)
    assert json.loads(again["summary.json"])["all_gaits_verified"] is False


def test_walking_sweep_json_and_files(capsys, tmp_path):
    d = _json(capsys, "sweep", "--model", "spring-mass-walking", "--energy", "816", "--grid", "stiffness=13000,14000",
              "--json", "--out", "wsw", "--format", "png")
    _assert_matches("walking_sweep", d)
    assert d["kind"] == "walking_sweep" and {r["status"] for r in d["rows"]} == {"verified"}
    header = _header(tmp_path / "wsw" / "sweep.csv")
    _assert_matches("walking_sweep_row", header)
    assert "torque" not in header and "damping" not in header and "max_eigenvalue_modulus" in header
    for r in d["rows"]:
        _assert_matches("walking_sweep_row", list(r))
    _assert_matches("walking_sweep", json.loads((tmp_path / "wsw" / "summary.json").read_text()))
    sw = load_sweep(tmp_path / "wsw")
    assert sw.spec.walking and sw.spec.spec_hash() == d["spec_hash"]
    assert sw.grid("foot_spacing").tolist() == [r["foot_spacing"] for r in d["rows"]]
    assert isinstance(sw.rows[0]["stable"], bool)


def test_study_json(capsys, tmp_path, monkeypatch):
    from hipslip_casadi.io import write_files

    import hipslip_studies

    fake = types.SimpleNamespace(run=lambda out, progress=None, command=None, figure_output=None: write_files(out, {"t.csv": "a\n"}))
    monkeypatch.setattr(hipslip_studies, "STUDIES", {"fake": "fake"})
    monkeypatch.setattr(hipslip_studies, "load", {"fake": fake}.__getitem__)
    d = _json(capsys, "study", "fake", "--out", "res", "--json")
    _assert_matches("study", d)
    assert d["files"] == [str(tmp_path / "res" / "t.csv")]


def test_a_sweep_of_the_landing_angle_in_rad_names_its_unit(capsys, tmp_path):
    d = _json(capsys, "sweep", "--grid", "landing_angle=1.13,1.14", "--json", "--out", "sw")
    _assert_matches("sweep", d)
    assert [a["name"] for a in d["spec"]["axes"]] == ["landing_angle_rad"] == [d["spec"]["lines_along"]]
    sw = load_sweep(tmp_path / "sw")
    assert sw.spec.axes[0].name == "landing_angle" and sw.spec.spec_hash() == d["spec_hash"]


def test_error_json(capsys):
    """A failure with --json (here an input error, exit 2) prints one object of schema "error"."""
    assert main(["solve", "--speed", "abc", "--json"]) == 2
    out, err = capsys.readouterr()
    d = json.loads(out)
    _assert_matches("error", d)
    assert d["error_type"] == "ParameterError" and d["exit_code"] == 2 and d["message"] == err.strip()


def test_check_json(capsys, tmp_path, nominal_gait):
    p = tmp_path / "g.json"
    p.write_text(json.dumps(nominal_gait.to_dict()))
    d = _json(capsys, "check", str(p), "--json")
    _assert_matches("check", d)
    assert d["ok"] and d["gaits"][0]["checked"]


# ------------------------------------------------------------------ the studies' tables


STUDY_TABLES = {  # schema name -> (module, the name of its column list)
    "study:teunissen2007/table2.csv": ("teunissen2007", "COLUMNS"),
    "study:torque-gap/speed_measures.csv": ("torque_gap", "MEASURE_COLUMNS"),
    "study:torque-gap/regulation.csv": ("torque_gap", "REGULATION_COLUMNS"),
    "study:torque-gap/paper_torque_gaits.csv": ("torque_gap", "PAPER_TORQUE_COLUMNS"),
    "study:damping-stability/damping_stability.csv": ("damping_stability", "COLUMNS"),
    "study:retraction/retraction.csv": ("retraction", "COLUMNS"),
    "study:sensitivities/sensitivities.csv": ("sensitivities", "COLUMNS"),
    "study:sensitivities/mechanism.csv": ("sensitivities", "MECHANISM_COLUMNS"),
    "study:supplement/supplement_table.csv": ("supplement", "COLUMNS"),
    "study:teunissen2007-optimal/table.csv": ("teunissen2007_optimal", "COLUMNS"),
    "study:teunissen2007-optimal/mesh_convergence.csv": ("teunissen2007_optimal", "MESH_COLUMNS"),
    "study:seyfarth2002/return_map.csv": ("seyfarth2002", "MAP_COLUMNS"),
    "study:seyfarth2002/fixed_points.csv": ("seyfarth2002", "FIXED_COLUMNS"),
    "study:seyfarth2002/window.csv": ("seyfarth2002", "WINDOW_COLUMNS"),
    "study:geyer2006/fixed_point.csv": ("geyer2006", "FIXED_COLUMNS"),
    "study:geyer2006/region.csv": ("geyer2006", "REGION_COLUMNS"),
    "study:slip-presets/presets.csv": ("slip_presets", "COLUMNS"),
    **{f"study:reanalysis/{file}": ("reanalysis", attr) for file, attr in (
        ("normalisation.csv", "NORMALISATION_COLUMNS"), ("normalisation_summary.csv", "SUMMARY_COLUMNS"),
        ("conclusions.csv", "CONCLUSION_COLUMNS"), ("low_body_weight.csv", "LOW_COLUMNS"),
        ("low_body_weight_summary.csv", "LOW_SUMMARY_COLUMNS"), ("mechanics.csv", "MECHANICS_COLUMNS"),
        ("mechanics_findings.csv", "FINDING_COLUMNS"), ("calibration.csv", "CALIBRATION_COLUMNS"),
        ("profile.csv", "PROFILE_COLUMNS"), ("beta_profile.csv", "BETA_COLUMNS"), ("bands.csv", "BAND_COLUMNS"),
        ("band_check.csv", "BAND_CHECK_COLUMNS"))},
}


def test_every_study_table_is_registered():
    registered = {n for n in schema.all_schemas() if n.startswith("study:")}
    assert registered == set(STUDY_TABLES)
    import hipslip_studies

    assert {n.split(":")[1].split("/")[0] for n in registered} == set(hipslip_studies.STUDIES)


@pytest.mark.parametrize("name", sorted(STUDY_TABLES))
def test_study_csv_header_matches_the_schema(name):
    """Each study writes csv_text(rows, COLUMNS): its header is the column list, in the schema's order."""
    module, attr = STUDY_TABLES[name]
    columns = list(getattr(importlib.import_module(f"hipslip_studies.{module}"), attr))
    _assert_matches(name, columns)
    expected = [k.replace("{i}", "1") for k in schema.schema(name).keys]
    assert columns == expected


def test_a_study_table_is_found_through_the_study_registry():
    """schema.py imports no study: a lookup of study:NAME/... imports the study NAME (and what it builds on) through
    the registry hipslip study runs, and no other."""
    code = ("import sys; from hipslip_casadi import schema, loaders, cli; "
            "before = sorted(m for m in sys.modules if m.startswith('hipslip_studies.')); "
            "schema.schema('study:damping-stability/damping_stability.csv'); "
            "print(before, sorted(m for m in sys.modules if m.startswith('hipslip_studies.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.split() == ["[]", "['hipslip_studies.damping_stability',", "'hipslip_studies.teunissen_cases']"]


OUTSIDE_STUDY = '''"""A study of another package: it registers its own table when imported, as the package's do."""
from hipslip_casadi.schema import Field, define, study_table

define(Field("outside_test_ratio", "1", "float?", "A ratio only this study writes."))
COLUMNS = ["condition", "torque", "outside_test_ratio", "multiplier_1_re"]
TABLE = study_table("outside-test", "rows.csv", "The outside study's one table.", *COLUMNS)
'''


@pytest.fixture
def outside_study(tmp_path, monkeypatch):
    """The module of OUTSIDE_STUDY, imported from a folder outside the package; its keys and table are taken
    out of the registry afterwards."""
    (tmp_path / "outside_study_module.py").write_text(OUTSIDE_STUDY)
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        yield importlib.import_module("outside_study_module")
    finally:
        sys.modules.pop("outside_study_module", None)
        schema.SCHEMAS.pop("study:outside-test/rows.csv", None)
        schema.VOCABULARY.pop("outside_test_ratio", None)


def test_a_study_defined_outside_the_package_is_validated_the_same_way(outside_study, tmp_path):
    from hipslip_casadi.io import csv_text, write_files

    name = "study:outside-test/rows.csv"
    assert outside_study.TABLE is schema.schema(name) and "outside-test" in schema.study_names()
    assert schema.schema(name).keys == ["condition", "torque", "outside_test_ratio", "multiplier_{i}_re"]
    assert schema.problems(name, outside_study.COLUMNS) == []
    found = schema.problems(name, ["condition", "torque", "ratio", "multiplier_1_re"])
    assert found == [f"{name}: key 'ratio' is not in the schema (add it to the study's study_table())",
                     f"{name}: key 'outside_test_ratio' is missing"]
    assert f"### `{name}`" in schema.markdown() and "| `outside_test_ratio` | 1 | float? |" in schema.markdown()
    row = {"condition": "100/25", "torque": 12.5, "outside_test_ratio": None, "multiplier_1_re": -0.25}
    write_files(tmp_path / "out", {"rows.csv": csv_text([row], outside_study.COLUMNS), "report.md": "# r\n"})
    st = load_study(tmp_path / "out")  # the study found by its tables, the cells typed by its schema
    assert st.name == "outside-test" and st.tables == {"rows.csv": [row]}
    write_files(tmp_path / "bad", {"rows.csv": csv_text([row], ["condition", "torque", "multiplier_1_re"])})
    for given in ("outside-test", None):  # named, or found by its file names: its header checked all the same
        with pytest.raises(ParameterError, match="rows.csv: key 'outside_test_ratio' is missing"):
            load_study(tmp_path / "bad", given)


def test_teunissen_table_rows_have_the_schema_keys(nominal_gait):
    from hipslip_studies import teunissen2007

    gaits = {(c["condition"], s): nominal_gait for c in teunissen2007.paper_table() for s in teunissen2007.SETTINGS}
    rows = teunissen2007.table_rows(gaits)
    assert set(rows[0]) == set(teunissen2007.COLUMNS)


@pytest.mark.parametrize("study", sorted(__import__("hipslip_studies").STUDIES))
def test_the_committed_results_of_every_study_load_back(study):
    """results/NAME as committed: every table's header is its schema's and every cell has its kind."""
    folder = Path(__file__).resolve().parents[1] / "results" / study
    st = load_study(folder)
    assert st.name == study and st.report.startswith("#")
    assert {f"study:{study}/{f}" for f in st.tables} == {n for n in schema.all_schemas()
                                                                  if n.startswith(f"study:{study}/")}
    assert all(st.tables[f] for f in st.tables), "an empty table"


def test_load_study_types_the_tables(tmp_path):
    from hipslip_casadi.io import csv_text, write_files
    from hipslip_studies import damping_stability

    row = {"condition": "100/100", "setting": "k=10kN/m", "stiffness": 1e4, "torque_at_20000": 210.2,
           "max_multiplier_at_20000": 0.5, "lowest_stable_damping_open_loop": 9000.0,
           "open_loop_limited_by": "x", "lowest_stable_damping_regulated": None, "regulated_limited_by": "y",
           "lowest_damping_with_gait": 100.0}
    write_files(tmp_path / "ds", {"damping_stability.csv": csv_text([row], damping_stability.COLUMNS),
                                  "report.md": "# r\n"})
    st = load_study(tmp_path / "ds")
    assert st.name == "damping-stability" and st.report == "# r\n"
    assert st.tables["damping_stability.csv"] == [row]


def test_parameters_record_round_trips_and_refuses_a_half_edit():
    p = Parameters(landing_angle=math.radians(62.7), damping=900.0)
    d = schema.parameters_record(p, "linear")
    assert d["damping_model"] == "linear" and schema.parameters_from_record(d) == p
    with pytest.raises(ValueError, match="parameters.damping_model must be one of bilinear, linear"):
        schema.parameters_from_record({**d, "damping_model": "quadratic"})
    assert schema.parameters_from_record({k: v for k, v in d.items() if k != "landing_angle_rad"}) \
        .landing_angle == pytest.approx(p.landing_angle, rel=1e-15)
    d["landing_angle_deg"] = 70.0
    with pytest.raises(ValueError, match="disagree"):
        schema.parameters_from_record(d)


# ------------------------------------------------------------------ files of earlier versions


def test_a_sweep_folder_of_the_previous_version_loads_in_todays_vocabulary():
    """tests/data/old_format_sweep: written by the version before one vocabulary (a landing-angle axis named
    landing_angle, statuses ok/failed, a solve_time column): it loads, its hash stands, in today's names."""
    old = json.loads((DATA / "old_format_sweep" / "summary.json").read_text())
    assert old["spec"]["axes"][0]["name"] == "landing_angle" and "solve_time" in _header(DATA / "old_format_sweep"
                                                                                         / "sweep.csv")
    sw = load_sweep(DATA / "old_format_sweep")
    assert sw.spec.spec_hash() == old["spec_hash"]  # the hash is of the canonical names, as before
    assert sw.spec.to_dict()["axes"][0]["name"] == "landing_angle_rad"
    assert [r["status"] for r in sw.rows] == ["verified"] * 3 + ["failed"] and len(sw.verified) == 3
    assert all("solve_time" not in r for r in sw.rows) and sw.rows[3]["failure_type"] == "NonConvergenceError"
    assert sw.grid("torque")[1, 0] == sw.rows[2]["torque"]
    spec = sw.summary["spec"]  # the summary in today's keys too
    assert spec["axes"][0]["name"] == "landing_angle_rad" and spec["lines_along"] == "gravity"
    assert sw.summary["reference_point"]["index"] == {"landing_angle_rad": 1, "gravity": 0}
    assert sw.summary["reference_point"]["status"] == "verified"
    assert sw.summary["heatmap_axes"] == ["landing_angle_rad", "gravity"]


def test_a_calibration_of_the_previous_version_reads_in_todays_keys():
    old = json.loads((DATA / "old_format_calibration.json").read_text())
    assert schema.problems("calibration", old)  # not today's keys
    d = read_object(DATA / "old_format_calibration.json")
    _assert_matches("calibration", d)
    assert d["free"] == ["relative_stiffness", "landing_angle_rad"] and d["wall_time"] == old["compute_time"]
    assert d["values"]["landing_angle_rad"] == old["values"]["landing_angle"] and d["rows"] == old["points"]
    assert d["confidence_intervals_95"]["landing_angle_rad"] == old["confidence_intervals_95"]["landing_angle"]


def test_an_optimum_and_a_gait_of_the_previous_version_read_in_todays_keys():
    old = json.loads((DATA / "old_format_optimum.json").read_text())
    d = read_object(DATA / "old_format_optimum.json")
    _assert_matches("optimum", d)
    assert (d["status"], d["solver_status"]) == ("verified", "Solve_Succeeded") == ("verified", old["status"])
    assert (d["wall_time"], d["ipopt_wall_time"]) == (old["solve_time"], old["ipopt_time"])
    old = json.loads((DATA / "old_format_linear_gait.json").read_text())
    g = load_gait(DATA / "old_format_linear_gait.json")
    assert (g.status, g.solve_time) == (old["status"], old["solve_time"]) == ("converged", old["solve_time"])
    d = g.to_dict()
    _assert_matches("gait", d)
    assert (d["status"], d["solver_status"], d["wall_time"]) == ("verified", "converged", old["solve_time"])
    assert GaitResult.from_dict(d) == g
    with pytest.raises(ParameterError, match="not an object the package writes"):
        read_object(DATA / "old_format_sweep" / "summary.json", "nothing")
