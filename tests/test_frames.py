"""Results in the tools researchers use: gaits as pandas frames (typed columns, units), a short repr and a
notebook display, show_versions."""

import importlib
import math
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from hipslip_casadi import (GaitResult, ParameterError, Parameters, SwingLegRetraction, gaits_to_pandas,
                            show_versions, solve_gait)
from hipslip_casadi.loaders import load_family, load_study, load_sweep
from hipslip_casadi.frames import records_frame, require
from hipslip_casadi.schema import schema

pd = pytest.importorskip("pandas", reason="pandas is an optional dependency (the test extras install it)")


@pytest.fixture(scope="module")
def gaits():
    paper = solve_gait(Parameters(), speed=3.0)
    retracting = solve_gait(Parameters(extra={"retraction_rate": 0.5}), speed=3.0, model=SwingLegRetraction())
    return [paper, retracting]


def test_a_row_per_gait_with_the_gaits_values(gaits):
    frame = gaits_to_pandas(gaits)
    assert len(frame) == 2
    for i, gait in enumerate(gaits):
        row = frame.iloc[i]
        assert row["torque"] == gait.torque
        assert row["positive_work"] == gait.positive_work
        assert row["mass"] == gait.parameters.mass
        assert row["landing_angle_deg"] == pytest.approx(math.degrees(gait.parameters.landing_angle), rel=1e-15)
        assert row["verification_positive_work"] == gait.verification.positive_work
        assert row["stable"] == gait.stable
    # a model's own parameter is a column of its own, missing (NaN) for the paper's model
    assert frame["retraction_rate"].iloc[1] == 0.5
    assert math.isnan(frame["retraction_rate"].iloc[0])
    assert frame["model_name"].iloc[1] == SwingLegRetraction.name


def test_columns_typed_and_units_from_the_schema(gaits):
    frame = gaits_to_pandas(gaits)
    assert frame["stable"].dtype == bool and frame["regulated_stable"].dtype == bool
    assert frame["torque"].dtype == "float64"
    assert str(frame["continuation_steps"].dtype) == "int64"
    units = frame.attrs["units"]
    gait_schema = schema("gait")
    for key in ("torque", "speed", "positive_work", "touchdown_angle_deg", "stance_time"):
        assert units[key] == gait_schema.field(key).unit
    assert units["mass"] == "kg" and units["torque"] == "N m"
    assert frame.attrs["schema"] == "gait"
    # one-row frame of a single gait: the same columns
    single = gaits[0].to_pandas()
    assert len(single) == 1 and single["torque"].iloc[0] == gaits[0].torque


def test_missing_values_keep_the_column_type():
    frame = records_frame([{"iterations": 3, "stable": True, "torque": 1.5},
                           {"iterations": None, "stable": None, "torque": None}], "gait")
    assert str(frame["iterations"].dtype) == "Int64" and frame["iterations"].isna().iloc[1]
    assert str(frame["stable"].dtype) == "boolean"
    assert frame["torque"].dtype == "float64" and math.isnan(frame["torque"].iloc[1])


def test_without_pandas_the_error_says_how_to_install(monkeypatch):
    real_import = importlib.import_module

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(importlib, "import_module", no_pandas)
    with pytest.raises(ImportError, match=r'pip install "hipslip-casadi\[data\]"'):
        require("pandas")


def test_short_repr_and_notebook_table(gaits):
    gait = gaits[0]
    text = repr(gait)
    assert len(text) < 300 and "\n" not in text
    assert f"torque={gait.torque:.6g} N m" in text and gait.model.name in text
    table = gait._repr_html_()
    assert table.startswith("<table>") and table.endswith("</table>")
    assert "positive work" in table and f"{gait.positive_work:.6g} J" in table
    assert isinstance(gait, GaitResult)


def test_show_versions_names_the_installed_versions(capsys):
    show_versions()
    lines = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines())
    assert lines["casadi"].strip() == metadata.version("casadi")
    assert lines["numpy"].strip() == metadata.version("numpy")
    assert lines["pandas"].strip() == metadata.version("pandas")


# ------------------------------------------------------------------ saved results (the committed examples)

RESULTS = Path(__file__).resolve().parent.parent / "results"


def test_sweep_to_xarray_has_the_axes_as_dimensions_with_units():
    pytest.importorskip("xarray", reason="xarray is an optional dependency (the test extras install it)")
    sweep = load_sweep(RESULTS / "sweep-example")
    ds = sweep.to_xarray()
    names = [a.name for a in sweep.spec.axes]
    assert list(ds.sizes) == names and tuple(ds.sizes.values()) == sweep.spec.shape
    for axis in sweep.spec.axes:
        assert ds[axis.name].values.tolist() == list(axis.values)
        assert ds[axis.name].attrs["units"] == schema("sweep_row").field(axis.name).unit
    assert ds["torque"].attrs["units"] == "N m" and ds["point"].dtype == "int64"
    grid = sweep.grid("torque")
    assert np.array_equal(ds["torque"].values, grid, equal_nan=True)
    ok = [r for r in sweep.rows if r["status"] == "verified"]
    r = ok[len(ok) // 2]
    cell = ds.isel({a.name: r[f"i_{a.name}"] for a in sweep.spec.axes})
    assert cell["positive_work"].item() == r["positive_work"] and cell["status"].item() == "verified"
    if len(ok) < len(sweep.rows):  # a point without a gait: its flag is NaN, not a made-up False
        assert ds["stable"].dtype == float and "NaN" in ds["stable"].attrs["note"]
    assert ds.attrs["spec_hash"] == sweep.summary["spec_hash"]


def test_sweep_family_and_study_tables_to_pandas():
    sweep = load_sweep(RESULTS / "sweep-example")
    frame = sweep.to_pandas()
    assert len(frame) == len(sweep.rows) and frame["torque"].dtype == "float64"
    assert str(frame["stable"].dtype) in ("bool", "boolean") and frame.attrs["units"]["gravity"] == "m/s^2"
    assert frame["torque"].tolist() == pytest.approx([r["torque"] if r["torque"] is not None else math.nan
                                                      for r in sweep.rows], nan_ok=True, rel=0, abs=0)
    family = load_family(RESULTS / "continuation-example")
    fam = family.to_pandas()
    assert len(fam) == len(family.rows) and fam.attrs["units"][family.parameter] == family.summary["unit"]
    located = [r["special_point"] for r in family.rows if r["special_point"]]
    assert located and fam["special_point"].dropna().tolist() == located
    study = load_study(RESULTS / "teunissen2007")
    table = study.to_pandas("table2.csv")
    assert len(table) == len(study.tables["table2.csv"]) and table.attrs["units"]["torque"] == "N m"
    with pytest.raises(ParameterError, match="table"):
        study.to_pandas("nope.csv")


def test_the_data_how_to_runs_as_shown(tmp_path, monkeypatch, capsys):
    """docs/howto/data.md's code, pasted in order, in an empty folder beside the committed results/ (linked as
    ``results``): what it writes stays in the test's folder."""
    pytest.importorskip("xarray", reason="xarray is an optional dependency (the test extras install it)")
    pytest.importorskip("jsonschema", reason="jsonschema is in the test extras")
    import re

    page = RESULTS.parent / "docs" / "howto" / "data.md"
    blocks = re.findall(r"^```python\n(.*?)^```", page.read_text(encoding="utf-8"), re.M | re.S)
    assert len(blocks) == 3
    (tmp_path / "results").symlink_to(RESULTS, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "data_page"}
    exec(compile("".join(blocks), str(page), "exec"), namespace)
    assert len(namespace["written"]) >= 10 and namespace["gaits"]["stable"].dtype == bool
    assert "m/s^2" in capsys.readouterr().out
    pd.testing.assert_frame_equal(namespace["points"], load_sweep("my-sweep").to_pandas()[list(namespace["points"])])
    assert len(namespace["strides"]) == 5 and namespace["speeds"]["speed"].iloc[0] == 3.0


def test_a_sweep_written_before_the_retries_still_loads(tmp_path):
    """sweep.csv and summary.json as written before the retry rounds (no retries/recovered columns, no retry
    counts): still loaded and converted."""
    import csv
    import json
    import shutil

    old = tmp_path / "old-sweep"
    shutil.copytree(RESULTS / "sweep-example", old)
    with open(old / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    columns = [c for c in rows[0] if c not in ("retries", "recovered")]
    with open(old / "sweep.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, columns, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    summary = json.loads((old / "summary.json").read_text())
    for key in ("retried_points", "retry_attempts", "recovered_points"):
        summary.pop(key, None)
    (old / "summary.json").write_text(json.dumps(summary))
    sweep = load_sweep(old)
    assert len(sweep.rows) == len(rows) and "retries" not in sweep.rows[0]
    assert len(sweep.to_pandas()) == len(rows)


# ------------------------------------------------------------------ live results (what the API returns)


@pytest.mark.parametrize("speeds", [(2.8, 3.0), (2.5, 3.0)], ids=["all-verified", "one-failed"])
def test_sweep_result_to_pandas_is_the_frame_its_csv_loads_into(tmp_path, speeds):
    """run_sweep's own result and sweep.csv read back give one frame; a point without a gait (2.5 m/s at the
    defaults has none) has NaN numbers and missing flags, so ``stable`` is ``boolean``, never a made-up False."""
    from hipslip_casadi.sweep import Axis, SweepSpec, run_sweep

    result = run_sweep(SweepSpec((Axis("speed", speeds),), ()), tmp_path / "sweep")
    frame = result.to_pandas()
    saved = load_sweep(tmp_path / "sweep").to_pandas()
    pd.testing.assert_frame_equal(frame, saved[list(frame.columns)])
    assert set(frame.columns) == set(saved.columns) and frame.attrs == saved.attrs
    assert frame["speed"].tolist() == list(speeds) and frame.attrs["units"]["speed"] == "m/s"
    ok = frame["status"] == "verified"
    assert ok.sum() == len(speeds) - result.failed
    if result.failed:
        assert str(frame["stable"].dtype) == "boolean" and frame["stable"][~ok].isna().all()
        assert frame["torque"][~ok].isna().all() and frame["failure_reason"][~ok].str.len().gt(0).all()
    else:
        assert frame["stable"].dtype == bool and frame["recovered"].dtype == bool
    assert frame["torque"][ok].tolist() == [r["torque"] for r in result.rows if r["status"] == "verified"]


def test_simulation_to_pandas_a_typed_row_per_stride(gaits):
    from hipslip_casadi.simulation import STRIDE_COLUMNS, simulate

    gait = gaits[0]
    sim = simulate(gait.parameters, 3, gait.touchdown_velocity, gait.torque)
    frame = sim.to_pandas()
    assert list(frame.columns) == list(STRIDE_COLUMNS) and len(frame) == 3
    assert str(frame["stride"].dtype) == "int64" and frame["stride"].tolist() == [0, 1, 2]
    assert all(frame[c].dtype == "float64" for c in STRIDE_COLUMNS if c != "stride")
    for stride, (_, row) in zip(sim.strides, frame.iterrows()):
        assert row["torque"] == stride.torque and row["apex_height"] == stride.apex_height
        assert (row["liftoff_x"], row["liftoff_vy"]) == (stride.liftoff_state[0], stride.liftoff_state[3])
    # the energy balance of each stride, read from the frame's columns (both touchdowns at one height)
    balance = frame["net_work"] - frame["damper_dissipation"] - frame["spring_energy_at_liftoff"]
    assert np.allclose(frame["kinetic_energy_change"], balance, rtol=0, atol=1e-6)
    units = frame.attrs["units"]
    assert (units["torque"], units["apex_height"], units["positive_work"]) == ("N m", "m", "J")


def test_continuation_result_to_pandas_points_and_special_points_in_order():
    """A short family across the stability change of the k = 15 kN/m family (two special points, located):
    a row per point and per special point, the parameter's column named after it, ``point`` missing (Int64)
    on a special point's row, the flags bool."""
    from hipslip_casadi.continuation import continue_gait

    start = solve_gait(Parameters(stiffness=15000.0), speed=2.0355)
    result = continue_gait(start, "speed", 2.0, max_points=4)
    assert result.special_points, "the family crosses no special point: the test checks nothing about them"
    frame = result.to_pandas()
    assert len(frame) == len(result.points) + len(result.special_points)
    assert frame.columns[0] == "speed" and frame.attrs["units"]["speed"] == "m/s" == result.unit
    assert frame["arclength"].is_monotonic_increasing
    assert str(frame["point"].dtype) == "Int64"
    assert frame["stable"].dtype == bool and frame["regulated_stable"].dtype == bool
    points, special = frame[frame["special_point"].isna()], frame[frame["special_point"].notna()]
    assert points["point"].tolist() == list(range(len(result.points))) and special["point"].isna().all()
    for p, (_, row) in zip(result.points, points.iterrows()):
        assert row["speed"] == p.parameter_value and row["torque"] == p.gait.torque
        assert row["stable"] == p.gait.stable
    assert sorted(special["special_point"]) == sorted(s.type for s in result.special_points if s.located)
    assert sorted(special["speed"]) == sorted(s.parameter_value for s in result.special_points)


def test_a_folder_with_another_study_s_table_is_refused_with_one_line(tmp_path):
    """load_study of a named study on a folder holding another study's table: a ParameterError naming the foreign
    table and the study's own (it was a bare KeyError from the schema lookup); unnamed, no single study matches."""
    import shutil

    for src in (RESULTS / "geyer2006" / "fixed_point.csv", RESULTS / "seyfarth2002" / "window.csv"):
        shutil.copy(src, tmp_path / src.name)
    with pytest.raises(ParameterError, match="not geyer2006's: window.csv .geyer2006 writes fixed_point.csv, region.csv"):
        load_study(tmp_path, "geyer2006")
    with pytest.raises(ParameterError, match="no single study"):
        load_study(tmp_path)
