"""Results as pandas data frames: one row per record, typed columns, the units kept.

The package's outputs are records of a registered :mod:`~hipslip_casadi.schema` (a gait is schema
``"gait"``, a sweep row ``"sweep_row"`` ...). :func:`records_frame` turns a list of them into a
:class:`pandas.DataFrame` whose column names are the record's keys (the CSV columns of the command
line), flattened where a record nests an object (``parameters`` gives ``mass``, ``gravity`` ...;
``verification`` gives ``verification_positive_work`` ...; a list gives ``residual_vector_1`` ...).
Each column has the dtype of its schema kind: ``bool`` for flags (``stable``), ``Int64`` for counts
that may be missing, ``float64`` for numbers; ``frame.attrs["units"]`` maps each column to its unit
(``"N m"``, ``"m/s"``, ``"1"`` for dimensionless, ``""`` for text and flags).

pandas is an optional dependency (``pip install "hipslip-casadi[data]"``): it is imported when a frame
is asked for, and its absence is an ImportError saying how to install it.
"""

from __future__ import annotations

import importlib
import math
from types import ModuleType
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from .schema import Field, Schema, schema

__all__ = ["require", "flatten_record", "records_frame", "DATA_EXTRA"]

#: The optional dependency group that brings pandas and xarray.
DATA_EXTRA = "data"

#: The dtype of a column by its schema kind (kinds not listed keep pandas' inference).
_DTYPES = {"float": "float64", "float?": "float64", "int": "int64", "int?": "Int64", "bool": "bool",
           "bool?": "boolean"}


def require(module: str) -> ModuleType:
    """Import an optional dependency (``"pandas"``, ``"xarray"``), or ImportError saying how to install it.

    Parameters
    ----------
    module : str
        The module's import name.
    """
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ImportError(f"this needs {module}, an optional dependency of hipslip-casadi: "
                          f"pip install \"hipslip-casadi[{DATA_EXTRA}]\" (or pip install {module})") from err


def _nested_schema(field: Optional[Field]) -> Optional[Schema]:
    if field is None or field.schema is None:
        return None
    try:
        return schema(field.schema)
    except KeyError:
        return None


def flatten_record(record: Mapping[str, Any], record_schema: Optional[Schema] = None,
                   prefix: str = "") -> Tuple[Dict[str, Any], Dict[str, Tuple[str, str]]]:
    """A record as one flat row, and each column's (unit, kind) from its schema.

    ``parameters`` is flattened without a prefix (its keys are the parameters' names, and ``extra``'s
    entries, a model's own parameters, come out under their names); any other nested object ``obj``
    gives ``obj_key`` columns; a list gives ``key_1``, ``key_2`` ...; ``provenance`` is left out (it is
    the same for every row of a result: keep it beside the frame).

    Parameters
    ----------
    record : mapping
        A JSON-able record (``GaitResult.to_dict()``, a sweep row ...).
    record_schema : Schema, optional
        Its schema, for units and kinds; unknown columns get unit ``""`` and no kind.
    prefix : str
        Prefix of the column names (used for nested objects).

    Returns
    -------
    row : dict
        Column name to value.
    columns : dict
        Column name to (unit, kind); kind ``""`` when the schema does not say.
    """
    row: Dict[str, Any] = {}
    columns: Dict[str, Tuple[str, str]] = {}
    for key, value in record.items():
        if key in ("provenance", "kind"):
            continue
        field = record_schema.field(key) if record_schema is not None else None
        if isinstance(value, Mapping):
            inner = "" if key in ("parameters", "extra") else f"{prefix}{key}_"
            sub_row, sub_columns = flatten_record(value, _nested_schema(field), inner if key != "extra" else prefix)
            row.update(sub_row)
            columns.update(sub_columns)
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value, start=1):
                name = f"{prefix}{key}_{i}"
                row[name] = item
                columns[name] = (field.unit if field is not None else "", "")
        else:
            name = f"{prefix}{key}"
            row[name] = value
            columns[name] = (field.unit, field.kind) if field is not None else ("", "")
    return row, columns


def _typed(pd: ModuleType, values: List[Any], kind: str) -> Any:
    dtype = _DTYPES.get(kind)
    if kind in ("float", "float?"):
        values = [math.nan if v is None else v for v in values]
    if kind == "int" and any(v is None for v in values):
        dtype = "Int64"
    if kind == "bool" and any(v is None for v in values):
        dtype = "boolean"
    return pd.array(values, dtype=dtype) if dtype is not None else values


def records_frame(records: Iterable[Mapping[str, Any]], schema_name: Optional[str] = None) -> Any:
    """A pandas DataFrame of records of one schema: a row per record, typed columns, units in ``attrs``.

    Parameters
    ----------
    records : iterable of mapping
        The records (each flattened by :func:`flatten_record`); columns missing from a record are NaN
        (None for text).
    schema_name : str, optional
        Their schema's name (``"gait"``, ``"sweep_row"`` ...), which gives each column its dtype and unit.

    Returns
    -------
    pandas.DataFrame
        ``attrs["units"]``: column name to unit; ``attrs["schema"]``: the schema's name (if given).
    """
    pd = require("pandas")
    record_schema = schema(schema_name) if schema_name is not None else None
    rows: List[Dict[str, Any]] = []
    columns: Dict[str, Tuple[str, str]] = {}
    for record in records:
        row, cols = flatten_record(record, record_schema)
        rows.append(row)
        for name, info in cols.items():
            columns.setdefault(name, info)
    data = {name: _typed(pd, [row.get(name) for row in rows], kind) for name, (_, kind) in columns.items()}
    frame = pd.DataFrame(data, columns=list(columns))
    frame.attrs["units"] = {name: unit for name, (unit, _) in columns.items()}
    if schema_name is not None:
        frame.attrs["schema"] = schema_name
    return frame

