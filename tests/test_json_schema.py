"""The exported JSON Schemas: valid documents, generated from the registry, rejecting what the registry rejects.

(Every command's --json output is validated against them in tests/test_schema.py.)"""

import copy
import json

import jsonschema
import pytest

from hipslip_casadi import schema
from hipslip_casadi.json_schema import json_schema, object_schemas, write_json_schemas


def _valid(name, obj):
    return jsonschema.Draft202012Validator(json_schema(name)).is_valid(obj)


def test_every_object_schema_is_a_valid_json_schema():
    names = object_schemas()
    assert "gait" in names and "sweep" in names and "calibration" in names
    assert not any(schema.schema(n).table for n in names)
    for name in names:
        jsonschema.Draft202012Validator.check_schema(json_schema(name))


def test_a_table_has_no_json_schema():
    with pytest.raises(ValueError, match="CSV table"):
        json_schema("sweep_row")


def test_units_and_descriptions_come_from_the_registry():
    gait = json_schema("gait")
    for f in schema.schema("gait").fields:
        if f.pattern is None and not f.dynamic:
            assert gait["properties"][f.key]["description"] == f.description
            assert gait["properties"][f.key].get("unit", "") == f.unit
    assert set(gait["required"]) == {f.key for f in schema.schema("gait").fields
                                     if not f.optional and f.pattern is None and not f.dynamic}
    assert "parameters" in gait["$defs"] and "verification" in gait["$defs"]


@pytest.mark.parametrize("damage", [
    lambda d: d.update(torque="210"),                   # a number as text
    lambda d: d.pop("torque"),                          # a required key missing
    lambda d: d.update(torque_newtons=1.0),             # an unknown key
    lambda d: d.update(stable=1),                       # a number for a flag
    lambda d: d["parameters"].update(mass=None),        # a nested object damaged
    lambda d: d["verification"].pop("positive_work"),
    lambda d: d.update(multiplier_1_re="x"),            # a pattern key's value
    lambda d: d.update(residual_vector=["a"]),
])
def test_what_the_registry_rejects_the_json_schema_rejects(nominal_gait, damage):
    good = json.loads(json.dumps(nominal_gait.to_dict()))
    assert schema.problems("gait", good) == [] and _valid("gait", good)
    bad = copy.deepcopy(good)
    damage(bad)
    assert schema.problems("gait", bad) != []
    assert not _valid("gait", bad)


def test_written_files_and_no_overwrite(tmp_path):
    written = write_json_schemas(tmp_path, ["gait", "sweep"])
    assert [p.name for p in written] == ["gait.schema.json", "sweep.schema.json"]
    assert json.loads(written[0].read_text()) == json_schema("gait")
    before = written[1].read_text()
    with pytest.raises(FileExistsError, match="sweep.schema.json|gait.schema.json"):
        write_json_schemas(tmp_path, ["sweep"])
    assert written[1].read_text() == before
    write_json_schemas(tmp_path, ["sweep"], overwrite=True)
