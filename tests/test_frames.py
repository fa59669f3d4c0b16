"""Results in the tools researchers use: gaits as pandas frames (typed columns, units), a short repr and a
notebook display, show_versions."""

import importlib
import math
from importlib import metadata

import pytest

from hipslip_casadi import GaitResult, Parameters, SwingLegRetraction, gaits_to_pandas, show_versions, solve_gait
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
