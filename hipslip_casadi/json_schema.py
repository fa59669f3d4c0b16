"""The output schemas as JSON Schema documents, so that a downstream project can validate what it stores.

Generated from the registry of :mod:`hipslip_casadi.schema` (nothing is written twice): each JSON object
the package writes (``gait``, ``simulation``, ``family``, ``optimum``, ``sweep``, ``calibration``,
``check`` ...) becomes a JSON Schema (draft 2020-12) with its keys, their JSON types, their units and
descriptions (``"unit"`` and ``"description"`` annotations), the nested objects as ``$defs`` and the
required keys. A key that stands for a name (``{parameter}``, a model's own parameter) admits any other
key of that field's type; pattern keys (``multiplier_{i}_re``) become ``patternProperties``. CSV tables are
described by :func:`hipslip_casadi.schema.markdown`, not here.

``hipslip_casadi.json_schema.write_json_schemas(folder)`` writes one ``NAME.schema.json`` file per
object; with the ``jsonschema`` package, ``jsonschema.validate(obj, json_schema("gait"))`` checks a
stored ``hipslip solve --json`` output.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

from .io import atomic_write_text
from .schema import Field, Schema, all_schemas, schema

__all__ = ["DIALECT", "json_schema", "object_schemas", "write_json_schemas"]

#: The JSON Schema dialect of the generated documents.
DIALECT = "https://json-schema.org/draft/2020-12/schema"

_NUMBER = {"type": "number"}
_PAIR = {"type": "array", "items": _NUMBER}
#: The JSON type of each kind of :data:`hipslip_casadi.schema.KINDS` (without its ``?``).
_TYPES: Dict[str, Dict[str, Any]] = {
    "float": _NUMBER,
    "int": {"type": "integer"},
    "bool": {"type": "boolean"},
    "str": {"type": "string"},
    "list": {"type": "array", "items": {"anyOf": [_NUMBER, _PAIR]}},
    "texts": {"type": "array", "items": {"type": "string"}},
    "object": {"type": "object"},
    "objects": {"type": "array", "items": {"type": "object"}},
}


def object_schemas() -> List[str]:
    """The names of the registered JSON objects (every schema but the CSV tables; the studies' included)."""
    return [name for name, s in all_schemas().items() if not s.table]


def _ref(name: str) -> Dict[str, str]:
    return {"$ref": f"#/$defs/{name}"}


def _value(f: Field, needed: List[str]) -> Dict[str, Any]:
    base = f.kind.rstrip("?")
    if f.schema is not None and base in ("object", "objects"):
        needed.append(f.schema)
        value: Dict[str, Any] = _ref(f.schema) if base == "object" else {"type": "array", "items": _ref(f.schema)}
    else:
        value = dict(_TYPES[base])
    if f.choices:
        value["enum"] = list(f.choices)
    if f.kind.endswith("?"):
        value = {"anyOf": [value, {"type": "null"}]}
    value["description"] = f.description
    if f.unit:
        value["unit"] = f.unit
    return value


def _object(s: Schema, needed: List[str]) -> Dict[str, Any]:
    properties: Dict[str, Any] = {}
    patterns: Dict[str, Any] = {}
    extra: Union[bool, Dict[str, Any]] = False
    required = []
    for f in s.fields:
        value = _value(f, needed)
        if f.dynamic:
            extra = value
        elif f.pattern is not None:
            patterns[f.pattern.pattern] = value
        else:
            properties[f.key] = value
            if not f.optional:
                required.append(f.key)
    out: Dict[str, Any] = {"type": "object", "description": s.description, "properties": properties}
    if patterns:
        out["patternProperties"] = patterns
    out["additionalProperties"] = extra
    out["required"] = required
    return out


def json_schema(name: str) -> Dict[str, Any]:
    """The JSON Schema document of the registered object ``name`` (KeyError naming the known ones; ValueError
    for a CSV table).

    Parameters
    ----------
    name : str
        A schema of :func:`object_schemas` (``"gait"``, ``"sweep"`` ...).

    Returns
    -------
    dict
        A JSON Schema (draft 2020-12): the object, with every nested object it uses under ``$defs``.
    """
    top = schema(name)
    if top.table:
        raise ValueError(f"schema {name!r} is a CSV table, not a JSON object: its columns are in the schema "
                         "reference (hipslip_casadi.schema.markdown)")
    needed: List[str] = []
    document: Dict[str, Any] = {"$schema": DIALECT, "$id": f"hipslip-casadi/{name}.schema.json",
                                "title": f"hipslip-casadi {name}", **_object(top, needed)}
    defs: Dict[str, Any] = {}
    while needed:
        inner = needed.pop()
        if inner not in defs:
            defs[inner] = _object(schema(inner), needed)
    if defs:
        document["$defs"] = dict(sorted(defs.items()))
    return document


def write_json_schemas(folder: Union[str, Path], names: Optional[List[str]] = None, *,
                       overwrite: bool = False) -> List[Path]:
    """Write ``NAME.schema.json`` for each object schema into ``folder`` (created if needed; each file written
    atomically).

    Parameters
    ----------
    folder : str or pathlib.Path
    names : list of str, optional
        Default every object of :func:`object_schemas`.
    overwrite : bool
        Replace files that exist; default False: FileExistsError naming the first, before anything is written.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    documents = {folder / f"{name.replace(':', '-').replace('/', '-')}.schema.json": json_schema(name)
                 for name in (names if names is not None else object_schemas())}
    if not overwrite:
        for path in documents:
            if path.exists():
                raise FileExistsError(f"{path} exists: pass overwrite=True to replace it")
    for path, document in documents.items():
        atomic_write_text(path, json.dumps(document, indent=1) + "\n")
    return list(documents)
