"""Load results back: a gait saved as JSON, a CSV table, a gait family, a sweep, a study folder.

Every loader reads what the package writes (the keys and units of
:mod:`hipslip_casadi.schema`) and types the values by the schema: numbers as
float or int, flags as bool, an empty CSV cell as None. pandas is not needed;
``pandas.DataFrame(read_table(path))`` makes a frame of any table.

>>> from hipslip_casadi.loaders import load_gait, load_sweep     # doctest: +SKIP
>>> gait = load_gait("gait.json")                                 # a GaitResult (hipslip solve --json > gait.json)
>>> sweep = load_sweep("results/sweep-example")                   # SavedSweep: spec, rows, summary
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Union, cast

import numpy as np

from . import schema as _schema
from .exceptions import ParameterError
from .frames import family_frame, grid_dataset, records_frame, sweep_frame
from .gait import GaitResult
from .io import Row, read_json
from .validation import check_choice

if TYPE_CHECKING:  # the sweep is imported where a sweep is loaded (it imports the io layer's writers)
    from .sweep import SweepSpec

__all__ = ["load_gait", "load_gaits", "read_table", "read_object", "load_family", "load_sweep", "load_study",
           "SavedFamily", "SavedSweep", "SavedStudy"]

PathLike = Union[str, "os.PathLike[str]"]


def load_gaits(path: PathLike) -> Dict[str, GaitResult]:
    """The gaits of a JSON file: one gait object (``hipslip solve --json``), a list of them, or
    ``{"gaits": {name: gait, ...}}``; by name (``"gait"`` for a single one, ``"gait 1"``, ... for a list).

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file.

    Returns
    -------
    dict of str to GaitResult

    Raises
    ------
    ParameterError
        The file cannot be read, is not JSON or holds no gait; the message names it.
    """
    d = read_json(path)
    if isinstance(d, dict) and isinstance(d.get("gaits"), dict):
        items = list(d["gaits"].items())
    elif isinstance(d, list):
        items = [(f"gait {i + 1}", g) for i, g in enumerate(d)]
    else:
        items = [("gait", d)]
    out = {}
    for name, g in items:
        try:
            out[name] = GaitResult.from_dict(g)
        except ParameterError as err:
            raise ParameterError(f"{str(path)!r}, {name}: {err}") from None
    return out


def load_gait(path: PathLike) -> GaitResult:
    """The gait of a JSON file written by ``hipslip solve --json`` (or ``json.dump(gait.to_dict(), f)``).

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file (one gait).

    Returns
    -------
    GaitResult
        Every value as saved (floats round-trip exactly).
    """
    gaits = load_gaits(path)
    if len(gaits) != 1:
        raise ParameterError(f"{str(path)!r} holds {len(gaits)} gaits; use load_gaits")
    return next(iter(gaits.values()))


def read_object(path: PathLike, schema: Optional[str] = None) -> Dict[str, Any]:
    """The JSON object of a file the package wrote (a command's ``--json`` output saved, a ``summary.json``, a
    simulation.json), in today's keys and checked against its schema.

    An object written by an earlier version is read as today's (:func:`hipslip_casadi.schema.upgrade`): a
    ``solve_time`` or ``compute_time`` is the ``wall_time``, a calibration's ``points`` its ``rows`` and its
    ``landing_angle`` the ``landing_angle_rad``, a status that was the solver's word the ``solver_status``.

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file (one object).
    schema : str, optional
        Its schema (``"calibration"``, ``"optimum"``, ...); default the object's ``kind``.

    Returns
    -------
    dict
        The object; its nested objects as written.

    Raises
    ------
    ParameterError
        The file cannot be read, is not one object, names no schema, or does not match it; the message says which.
    """
    d = read_json(path)
    name = schema if schema is not None else d.get("kind") if isinstance(d, dict) else None
    if not isinstance(d, dict) or not isinstance(name, str) or name not in _schema.SCHEMAS:
        raise ParameterError(f"{str(path)!r} is not an object the package writes (give its schema, or a 'kind' "
                             f"of {', '.join(n for n in _schema.SCHEMAS if not n.startswith('study:'))})")
    d = _schema.upgrade(name, d)
    found = _schema.problems(name, d, where=str(path))
    if found:
        raise ParameterError("; ".join(found))
    return d


def _convert(kind: str, text: str, column: str, path: PathLike, line: int) -> Any:
    if text == "":
        return None
    base = kind.rstrip("?")
    try:
        if base == "float":
            return float(text)
        if base == "int":
            return int(text)
        if base == "bool":
            if text not in ("True", "False"):
                raise ValueError(text)
            return text == "True"
    except ValueError:
        raise ParameterError(f"{str(path)!r} line {line}, column {column}: {text!r} is not a {base}") from None
    return text


def read_table(path: PathLike, schema: Optional[str] = None, *, dynamic: Sequence[str] = ()) -> List[Row]:
    """The rows of a CSV table written by the package, values typed by the output schema.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    schema : str, optional
        Its schema (``"sweep_row"``, ``"study:teunissen2007/table2.csv"``, ...); the header is checked
        against it. Without it each column is typed by the vocabulary (an unknown column stays text).
    dynamic : sequence of str
        Columns named after a parameter (a family's parameter, a sweep model's own parameters): numbers.

    Returns
    -------
    list of dict
        One dict per row, in file order; an empty cell is None. With ``schema``, a table written by an earlier
        version is read in today's names (:data:`hipslip_casadi.schema.LEGACY_KEYS`: a renamed column under its
        new name, a timing column left out; a status ``ok`` as ``verified``).
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            body = list(reader)
    except OSError as err:
        raise ParameterError(f"cannot read {str(path)!r} ({err.strerror or type(err).__name__})") from None
    if header is None:
        raise ParameterError(f"{str(path)!r} is empty (no header)")
    kinds = []
    columns: List[Optional[str]] = list(header)
    if schema is not None:
        columns = _schema.upgrade_header(schema, header)  # a table of an earlier version: today's names
        found = _schema.problems(schema, [c for c in columns if c is not None], where=str(path), dynamic=dynamic)
        if found:
            raise ParameterError("; ".join(found))
        s = _schema.schema(schema)
        for col in columns:
            f = s.field(col, dynamic) if col is not None else None
            assert f is not None or col is None  # problems() above names every column without a field
            kinds.append(f.kind if f is not None else "str")
    else:
        for col in header:
            f = None if col in dynamic else _field_of(col)
            kinds.append("float?" if col in dynamic else (f.kind if f is not None else "str"))
    rows = []
    for n, cells in enumerate(body, start=2):
        if len(cells) != len(header):
            raise ParameterError(f"{str(path)!r} line {n} has {len(cells)} cells, the header {len(header)}")
        row = {c: _convert(k, v, c, path, n) for c, k, v in zip(columns, kinds, cells) if c is not None}
        if schema is not None and row.get("status") in _schema.LEGACY_STATUS:  # 'ok' of an earlier version
            row["status"] = _schema.LEGACY_STATUS[row["status"]]
        rows.append(row)
    return rows


def _field_of(key: str, *, studies: bool = True) -> Optional[_schema.Field]:
    """The field of ``key`` in the vocabulary (a plain key or a pattern's), the studies' keys loaded when it is
    not the package's own."""
    if key in _schema.VOCABULARY:
        return _schema.VOCABULARY[key]
    for f in _schema.VOCABULARY.values():
        if f.pattern is not None and f.pattern.match(key):
            return f
    if studies:
        _schema.load_study_schemas()
        return _field_of(key, studies=False)
    return None


@dataclass(frozen=True)
class SavedFamily:
    """A gait family written by ``hipslip continue`` (continuation.csv and summary.json).

    Attributes
    ----------
    summary : dict
        summary.json (schema ``"family"``).
    rows : list of dict
        continuation.csv (schema ``"family_point"``), in order of arclength.
    parameter : str
        The continued parameter (the first column's name).
    """

    summary: Dict[str, object]
    rows: List[Row]
    parameter: str

    @property
    def points(self) -> List[Row]:
        """The rows of the family's points (not the special points)."""
        return [r for r in self.rows if not r["special_point"]]

    @property
    def special_points(self) -> List[Row]:
        """The rows of the located (or bracketed) special points."""
        return [r for r in self.rows if r["special_point"]]

    @property
    def parameter_values(self) -> np.ndarray:
        """The parameter at every point (the family's ``unit``)."""
        return np.array([r[self.parameter] for r in self.points], float)

    def column(self, key: str) -> np.ndarray:
        """Quantity ``key`` at every point, as an array (NaN where empty)."""
        return np.array([np.nan if r[key] is None else r[key] for r in self.points], float)

    def to_pandas(self) -> Any:
        """continuation.csv as a pandas DataFrame (every row, the special points included: the column
        ``special_point`` tells them), typed columns, units in ``attrs["units"]`` (needs pandas)."""
        return family_frame(self.rows, self.parameter, str(self.summary.get("unit", "")))


def _column_name(parameter: str) -> str:
    return parameter.replace("-", "_")


def load_family(folder: PathLike) -> SavedFamily:
    """A family written by ``hipslip continue --out FOLDER``.

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder (continuation.csv, summary.json).

    Returns
    -------
    SavedFamily
    """
    folder = Path(folder)
    summary = read_json(folder / "summary.json")
    if not isinstance(summary, dict) or "parameter" not in summary:
        raise ParameterError(f"{str(folder / 'summary.json')!r} is not the summary of a family")
    column = _column_name(summary["parameter"])
    rows = read_table(folder / "continuation.csv", "family_point", dynamic=(column,))
    return SavedFamily(summary, rows, column)


@dataclass(frozen=True)
class SavedSweep:
    """A sweep written by ``hipslip sweep`` (sweep.csv and summary.json).

    Attributes
    ----------
    spec : SweepSpec
        The sweep's specification, rebuilt (its hash checked against the summary's).
    summary : dict
        summary.json (schema ``"sweep"``, a walking sweep's ``"walking_sweep"``), in today's keys (an earlier
        version's spec as written now).
    rows : list of dict
        sweep.csv (schema ``"sweep_row"``, a walking sweep's ``"walking_sweep_row"``), by point id.
    """

    spec: SweepSpec
    summary: Dict[str, object]
    rows: List[Row]

    @property
    def verified(self) -> List[Row]:
        """The rows of the points with a verified gait."""
        return [r for r in self.rows if r["status"] == _schema.VERIFIED]

    def grid(self, key: str) -> np.ndarray:
        """``key`` on the grid: an array of the spec's shape, NaN where a point has no value."""
        out = np.full(self.spec.shape, np.nan)
        for r in self.rows:
            v = r.get(key)
            if v is not None:
                out[tuple(cast(int, r[f"i_{a.name}"]) for a in self.spec.axes)] = float(v)
        return out

    def to_pandas(self) -> Any:
        """sweep.csv as a pandas DataFrame: a row per point, typed columns (``stable`` is bool where every
        point has a value), units in ``attrs["units"]`` (needs pandas)."""
        return sweep_frame(self.rows, self.spec)

    def to_xarray(self) -> Any:
        """The sweep as an xarray Dataset: one dimension per swept axis (named after it, its values as the
        coordinate with their unit), one variable per column of sweep.csv, the spec hash and the provenance
        as attributes (needs xarray)."""
        import json

        from .sweep.spec import sweep_parameters

        row_schema, ranges = _schema.schema(self.spec.row_schema), sweep_parameters(self.spec.model)
        # an axis's unit as its column states it (a model's own parameter: as the model states it)
        columns = {a.name: row_schema.field(a.name) for a in self.spec.axes}
        axes = [(a.name, a.values, f.unit if (f := columns[a.name]) is not None else ranges[a.name][0])
                for a in self.spec.axes]
        attrs = {"spec_hash": self.summary.get("spec_hash", ""),
                 "provenance": json.dumps(self.summary.get("provenance", {}))}
        return grid_dataset(self.rows, axes, self.spec.row_schema, dynamic=self._model_parameters(), attrs=attrs)

    def _model_parameters(self) -> tuple:
        return tuple(sp.name for sp in self.spec.model.extra_parameters)


def load_sweep(folder: PathLike) -> SavedSweep:
    """A sweep written by ``hipslip sweep --out FOLDER`` (or :func:`hipslip_casadi.sweep.run_sweep`).

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder (sweep.csv, summary.json).

    Returns
    -------
    SavedSweep

    Raises
    ------
    ParameterError
        A file is missing or damaged, or the spec does not match its hash.
    """
    from .model import model_from_dict
    from .sweep import Axis, SweepSpec

    folder = Path(folder)
    summary = read_json(folder / "summary.json")
    try:
        d = summary["spec"]
        model = model_from_dict(d.get("model"), damping_model=d["damping_model"])
        name = _schema.parameter_name  # landing_angle_rad (or an earlier version's landing_angle) is landing_angle
        axes = tuple(Axis(name(a["name"]), tuple(a["values"]), a.get("relative", False), model=model)
                     for a in d["axes"])
        spec = SweepSpec(axes, tuple((name(k), v) for k, v in d["fixed"].items()), backend=d["backend"], model=model)
    except (KeyError, TypeError, AttributeError) as err:
        raise ParameterError(f"{str(folder / 'summary.json')!r} is not the summary of a sweep ({err})") from None
    if spec.spec_hash() != summary.get("spec_hash"):
        raise ParameterError(f"{str(folder / 'summary.json')!r}: the spec does not match its spec_hash "
                             "(edited, or written by another version)")
    extra = [sp.name for sp in spec.model.extra_parameters]
    rows = read_table(folder / "sweep.csv", spec.row_schema, dynamic=extra)
    return SavedSweep(spec, _sweep_summary(summary, spec), rows)


def _sweep_summary(summary: Dict[str, Any], spec: Any) -> Dict[str, Any]:
    """A sweep's summary in today's keys: the spec as written now, the reference point and the heatmap axes by
    output key (an earlier version's ``landing_angle`` as ``landing_angle_rad``)."""
    key = _schema.parameter_key
    out = {**summary, "spec": spec.to_dict()}
    ref = summary.get("reference_point")
    if isinstance(ref, dict):
        out["reference_point"] = {**ref, **{k: {key(n): v for n, v in ref[k].items()} for k in ("index", "values")
                                            if isinstance(ref.get(k), dict)}}
        if ref.get("status") in _schema.LEGACY_STATUS:
            out["reference_point"]["status"] = _schema.LEGACY_STATUS[ref["status"]]
    if isinstance(summary.get("heatmap_axes"), list):
        out["heatmap_axes"] = [key(n) for n in summary["heatmap_axes"]]
    return out


@dataclass(frozen=True)
class SavedStudy:
    """A study folder written by ``hipslip study NAME``.

    Attributes
    ----------
    name : str
        The study (from its tables).
    tables : dict[str, list[dict]]
        Every CSV table by file name, typed by its schema.
    report : str
        report.md (with its provenance block).
    files : list of str
        Every file in the folder.
    """

    name: str
    tables: Dict[str, List[Row]]
    report: str
    files: List[str]

    def to_pandas(self, table: str) -> Any:
        """The study's table ``table`` (a file name, ``"table2.csv"``) as a pandas DataFrame, typed by its
        schema, units in ``attrs["units"]`` (needs pandas).

        Parameters
        ----------
        table : str
            One of :attr:`tables`.
        """
        check_choice("table", table, sorted(self.tables))
        return records_frame(self.tables[table], f"study:{self.name}/{table}")


def load_study(folder: PathLike, name: Optional[str] = None) -> SavedStudy:
    """A study folder (``results/teunissen2007``, ...): its tables and report.

    Parameters
    ----------
    folder : str or os.PathLike
        The study's output folder.
    name : str, optional
        The study (default: the one whose tables the folder holds).

    Returns
    -------
    SavedStudy
    """
    folder = Path(folder)
    try:
        files = sorted(e.name for e in folder.iterdir() if e.is_file())
    except OSError as err:
        raise ParameterError(f"cannot read {str(folder)!r} ({err.strerror or type(err).__name__})") from None
    csvs = [f for f in files if f.endswith(".csv")]
    if name is None:
        known = _schema.all_schemas()  # every study's tables (each study registers its own)
        matches = [s for s in sorted(_schema.study_names()) if csvs and all(f"study:{s}/{f}" in known for f in csvs)]
        if len(matches) != 1:
            raise ParameterError(f"{str(folder)!r} holds the tables of no single study ({', '.join(csvs) or 'none'})")
        name = matches[0]
    else:
        check_choice("study name", name, sorted(_schema.study_names()))
        known = _schema.all_schemas()
        foreign = [f for f in csvs if f"study:{name}/{f}" not in known]
        if foreign:
            own = sorted(k.split("/", 1)[1] for k in known if k.startswith(f"study:{name}/"))
            raise ParameterError(f"{str(folder)!r} holds tables that are not {name}'s: {', '.join(foreign)} "
                                 f"({name} writes {', '.join(own)})")
    tables = {f: read_table(folder / f, f"study:{name}/{f}") for f in csvs}
    report = (folder / "report.md").read_text(encoding="utf-8") if "report.md" in files else ""
    return SavedStudy(name, tables, report, files)
