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
    ok = [r for r in sweep.rows if r["status"] == "ok"]
    r = ok[len(ok) // 2]
    cell = ds.isel({a.name: r[f"i_{a.name}"] for a in sweep.spec.axes})
    assert cell["positive_work"].item() == r["positive_work"] and cell["status"].item() == "ok"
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
    """docs/howto/data.md's code, pasted in order, from the repository's root (its committed results/)."""
    pytest.importorskip("xarray", reason="xarray is an optional dependency (the test extras install it)")
    pytest.importorskip("jsonschema", reason="jsonschema is in the test extras")
    import re

    page = RESULTS.parent / "docs" / "howto" / "data.md"
    blocks = re.findall(r"^```python\n(.*?)^```", page.read_text(encoding="utf-8"), re.M | re.S)
    assert len(blocks) == 2
    monkeypatch.chdir(RESULTS.parent)
    namespace = {"__name__": "data_page"}
    code = "".join(blocks).replace('write_json_schemas("json-schemas")', f'write_json_schemas({str(tmp_path)!r})')
    exec(compile(code, str(page), "exec"), namespace)
    assert len(namespace["written"]) >= 10 and namespace["gaits"]["stable"].dtype == bool
    assert "m/s^2" in capsys.readouterr().out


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
