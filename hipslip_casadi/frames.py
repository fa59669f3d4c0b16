"""Results as pandas data frames: one row per record, typed columns, the units kept.

The package's outputs are records of a registered :mod:`~hipslip_casadi.schema` (a gait is schema
``"gait"``, a sweep row ``"sweep_row"`` ...). :func:`records_frame` turns a list of them into a
:class:`pandas.DataFrame` whose column names are the record's keys (the CSV columns of the command
line), flattened where a record nests an object (``parameters`` gives ``mass``, ``gravity`` ...;
``verification`` gives ``verification_positive_work`` ...; a list gives ``residual_vector_1`` ...).
Each column has the dtype of its schema kind: ``bool`` for flags (``stable``), ``Int64`` for counts
that may be missing, ``float64`` for numbers; ``frame.attrs["units"]`` maps each column to its unit
(``"N m"``, ``"m/s"``, ``"1"`` for dimensionless, ``""`` for text and flags). An empty text is a missing
value (None), as it is in a CSV table, so that a live result (``run_sweep(...).to_pandas()``) and the
table it wrote, read back (``load_sweep(folder).to_pandas()``), give the same frame.

:func:`grid_dataset` turns the rows of a rectangular grid (a sweep) into an :class:`xarray.Dataset` whose
dimensions are the swept axes (coordinates with their units) and whose variables are the columns.

pandas and xarray are optional dependencies (``pip install "hipslip-casadi[data]"``): each is imported
when a frame or a dataset is asked for, and its absence is an ImportError saying how to install it.
"""

from __future__ import annotations

import importlib
import math
from types import ModuleType
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .schema import Field, Schema, schema

__all__ = ["require", "flatten_record", "records_frame", "sweep_frame", "family_frame", "grid_dataset", "DATA_EXTRA"]

#: The optional dependency group that brings pandas and xarray.
DATA_EXTRA = "data"

#: The dtype of a column by its schema kind (kinds not listed keep pandas' inference).
_DTYPES = {"float": "float64", "float?": "float64", "int": "int64", "int?": "Int64", "bool": "bool"}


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
                   prefix: str = "", dynamic: Sequence[str] = ()) -> Tuple[Dict[str, Any], Dict[str, Tuple[str, str]]]:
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
    dynamic : sequence of str
        The names a whole-key placeholder of the schema stands for (a family's continued parameter, a
        model's own parameters), as for :func:`hipslip_casadi.schema.problems`.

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
        field = record_schema.field(key, dynamic) if record_schema is not None else None
        if isinstance(value, Mapping):
            inner = prefix if key in ("parameters", "extra") else f"{prefix}{key}_"
            sub_row, sub_columns = flatten_record(value, _nested_schema(field), inner)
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
    if kind in ("str", "str?"):  # as a CSV table reads back: text (a point id too), an empty text is no value
        values = [None if v is None or v == "" else str(v) for v in values]
    if kind == "int" and any(v is None for v in values):
        dtype = "Int64"
    if kind == "bool" and any(v is None for v in values):
        dtype = "boolean"
    return pd.array(values, dtype=dtype) if dtype is not None else values


def records_frame(records: Iterable[Mapping[str, Any]], schema_name: Optional[str] = None,
                  dynamic: Sequence[str] = ()) -> Any:
    """A pandas DataFrame of records of one schema: a row per record, typed columns, units in ``attrs``.

    Parameters
    ----------
    records : iterable of mapping
        The records (each flattened by :func:`flatten_record`); columns missing from a record are NaN
        (None for text, as is an empty text).
    schema_name : str, optional
        Their schema's name (``"gait"``, ``"sweep_row"`` ...), which gives each column its dtype and unit.
    dynamic : sequence of str
        As for :func:`flatten_record`.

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
        row, cols = flatten_record(record, record_schema, dynamic=dynamic)
        rows.append(row)
        for name, info in cols.items():
            columns.setdefault(name, info)
    data = {name: _typed(pd, [row.get(name) for row in rows], kind) for name, (_, kind) in columns.items()}
    frame = pd.DataFrame(data, columns=list(columns))
    frame.attrs["units"] = {name: unit for name, (unit, _) in columns.items()}
    if schema_name is not None:
        frame.attrs["schema"] = schema_name
    return frame


def sweep_frame(rows: Iterable[Mapping[str, Any]], spec: Any) -> Any:
    """A sweep's rows (schema ``"sweep_row"``, a walking sweep's ``"walking_sweep_row"``: the spec's
    ``row_schema``; as in sweep.csv) as a DataFrame: a row per point.

    Parameters
    ----------
    rows : iterable of mapping
        The sweep's rows (:attr:`hipslip_casadi.sweep.SweepResult.rows`, or sweep.csv read back).
    spec : SweepSpec
        The sweep's spec: its model's own parameters are columns too.

    Returns
    -------
    pandas.DataFrame
        As :func:`records_frame`: ``stable`` is bool where every point has a gait (``boolean``, with
        missing values, otherwise).
    """
    return records_frame(rows, spec.row_schema, dynamic=tuple(sp.name for sp in spec.model.extra_parameters))


def family_frame(rows: Iterable[Mapping[str, Any]], parameter: str, unit: str) -> Any:
    """A gait family's rows (schema ``"family_point"``, as in continuation.csv) as a DataFrame.

    Parameters
    ----------
    rows : iterable of mapping
        Every point and special point, in order of arclength (the column ``special_point`` tells them).
    parameter : str
        The continued parameter: the name of the rows' first column.
    unit : str
        Its unit (the schema cannot know it: the column is the family's), in ``attrs["units"]``.

    Returns
    -------
    pandas.DataFrame
        As :func:`records_frame`.
    """
    frame = records_frame(rows, "family_point", dynamic=(parameter,))
    frame.attrs["units"][parameter] = unit
    return frame



def grid_dataset(rows: Sequence[Mapping[str, Any]], axes: Sequence[Tuple[str, Sequence[float], str]],
                 schema_name: str, dynamic: Sequence[str] = (), attrs: Optional[Mapping[str, Any]] = None) -> Any:
    """An xarray Dataset of the rows of a rectangular grid: one dimension per axis, one variable per column.

    Each row carries its grid position as ``i_{axis}`` columns (as ``sweep.csv`` does). A flag or a count
    with a value at every point is a bool or int64 variable; a point without a value is NaN (a number),
    None (text) or, for a flag, makes the variable a float of 1/0/NaN (said in its ``attrs["note"]``). Units are in each variable's and coordinate's ``attrs["units"]``. Needs
    xarray.

    Parameters
    ----------
    rows : sequence of mapping
        The grid's rows (flat records of schema ``schema_name``).
    axes : sequence of (str, sequence of float, str)
        Each axis's name, values (its coordinate) and unit, in grid order.
    schema_name : str
        The rows' schema (dtypes and units of the variables).
    dynamic : sequence of str
        As for :func:`flatten_record`.
    attrs : mapping, optional
        The dataset's attributes (for example the sweep's spec hash and provenance, as JSON text).

    Returns
    -------
    xarray.Dataset
    """
    xr = require("xarray")
    record_schema = schema(schema_name)
    names = [name for name, _, _ in axes]
    shape = tuple(len(values) for _, values, _ in axes)
    index_keys = {f"i_{name}" for name in names}
    positions = [tuple(int(row[f"i_{name}"]) for name in names) for row in rows]
    columns: Dict[str, Tuple[str, str]] = {}
    flat = []
    for row in rows:
        values, cols = flatten_record(row, record_schema, dynamic=dynamic)
        flat.append(values)
        for key, info in cols.items():
            columns.setdefault(key, info)
    variables: Dict[str, Any] = {}
    for key, (unit, kind) in columns.items():
        if key in index_keys or key in names:
            continue
        var_attrs: Dict[str, Any] = {"units": unit}
        cells = [values.get(key) for values in flat]
        complete = len(rows) == int(np.prod(shape)) and all(c is not None for c in cells)
        if kind.startswith("bool") and complete:
            data = np.zeros(shape, bool)
        elif kind.startswith("int") and complete:
            data = np.zeros(shape, np.int64)
        elif kind.startswith(("float", "int", "bool")):
            data = np.full(shape, np.nan)
            if kind.startswith("bool"):
                var_attrs["note"] = "1 true, 0 false, NaN where the point has no value"
        else:
            data = np.full(shape, None, object)
        for position, cell in zip(positions, cells):
            if cell is not None:
                data[position] = cell
        variables[key] = (names, data, var_attrs)
    coords = {name: (name, np.asarray(values, float), {"units": unit}) for name, values, unit in axes}
    return xr.Dataset(variables, coords=coords, attrs=dict(attrs or {}))
