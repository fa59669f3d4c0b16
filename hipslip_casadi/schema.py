"""The output schema: every key the package writes, with its unit, in one registry.

Every JSON object a command prints or writes and every CSV table has a
:class:`Schema` here: its keys (:class:`Field`: key, unit, kind, description),
in the order they are written. The same key has the same unit everywhere
(a test checks it), JSON and CSV use the same key names, angles carry their
unit in the key (``landing_angle_deg``), every other number is SI as its field
states. The documentation's schema reference is generated from this module
(:func:`markdown`), and the tests check every command's ``--json`` output and
every CSV header against it (:func:`problems`), so the code, this registry and
the docs cannot drift apart.

Adding a group of keys (a new command) is one additive hunk at the end of
this module::

    define(                                   # new keys of the vocabulary (a key once, with its unit)
        Field("fit_error", "1", "float", "relative error of the fit"),
    )
    register(Schema(                          # the object (JSON) or table (CSV), its keys in order
        "calibration", "hipslip calibrate --json, calibration.json",
        "The calibrated parameters and how well they fit.",
        fields=use("kind", "fit_error", "parameters", "provenance")))

:func:`use` takes a field of the vocabulary by key (``use("torque")``) or a
:class:`Field` written in place; :func:`define` refuses a key that exists with
another unit.

A study registers its own tables, in its own module, when it is imported: it
defines the keys it alone uses and names each table's columns with
:func:`study_table` (schema ``"study:NAME/FILE.csv"``)::

    define(Field("paper_torque", "N m", "float", "The paper's Table 2 torque."))
    COLUMNS = ["condition", "setting", "torque", "paper_torque"]
    study_table("teunissen2007", "table2.csv", "Table 2 beside the paper's torques.", *COLUMNS)

This module finds a study's tables without importing the studies: a lookup of
``"study:NAME/..."`` (:func:`schema`, :func:`problems`) that is not registered
yet imports the study named ``NAME`` through the registry ``hipslip study``
runs (the package :data:`STUDY_PACKAGE`, by name: ``STUDIES`` and
``load(name)``), and :func:`all_schemas` (the docs' reference, the loaders of
a study folder) imports every study of it. A study defined elsewhere (another
package, a test) is found once imported, as its tables are registered then.

This module imports only :mod:`.parameters` (it sits at the bottom of the layers).
"""

from __future__ import annotations

import importlib
import math
import re
from dataclasses import dataclass, replace
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from .parameters import DAMPING_MODELS, Parameters
from .validation import check_choice

__all__ = [
    "Field", "Schema", "VOCABULARY", "SCHEMAS", "define", "register", "use", "schema", "problems",
    "check", "markdown", "parameters_record", "parameters_from_record", "describe_value",
    "finite_number", "multiplier_record", "KINDS", "STUDY_PACKAGE", "study_table", "study_names",
    "load_study_schemas", "all_schemas", "STATUSES", "VERIFIED", "FAILED", "LEGACY_KEYS", "LEGACY_STATUS",
    "upgrade", "upgrade_header", "parameter_key", "parameter_name",
]

#: Value kinds of a field: a JSON type (``?``: or null). ``"list"`` holds numbers or pairs of numbers,
#: ``"texts"`` strings; ``"objects"`` a list of objects of the field's ``schema``; ``"object"`` one object
#: of it (or, without a schema, a mapping documented as a whole).
KINDS = ("float", "float?", "int", "int?", "bool", "str", "str?", "list", "list?", "texts", "texts?", "object",
         "object?", "objects")


@dataclass(frozen=True)
class Field:
    """One key of an output object or table.

    Parameters
    ----------
    key : str
        The key (a JSON key or a CSV column). A key with ``{`` is a pattern:
        ``i_{axis}`` stands for ``i_`` followed by a name.
    unit : str
        ``"1"`` for a dimensionless number, ``""`` for text, flags and objects,
        otherwise the SI unit (``"N m"``, ``"m/s"``), ``"deg"`` or ``"BW"``
        (body weights, m g).
    kind : str
        One of :data:`KINDS`.
    description : str
        What the value is (with the paper's equation numbers where they apply).
    optional : bool
        The key may be absent.
    schema : str or None
        For kind ``"object"`` or ``"objects"``: the name of the nested object's schema.
    choices : tuple of str
        The only values a text field may have in a JSON object (``status``: :data:`STATUSES`); empty: any.
    """

    key: str
    unit: str
    kind: str
    description: str
    optional: bool = False
    schema: Optional[str] = None
    choices: Tuple[str, ...] = ()

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"field {self.key!r}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")

    @property
    def pattern(self) -> Optional["re.Pattern[str]"]:
        """The regular expression of a pattern key (None for a plain key or a whole-key placeholder).

        ``{i}`` stands for a number from 1, any other ``{name}`` for a name.
        """
        if "{" not in self.key or self.dynamic:
            return None
        text = re.escape(self.key).replace(r"\{i\}", "[1-9][0-9]*")
        return re.compile("^" + re.sub(r"\\\{[a-z_]+\\\}", "[A-Za-z][A-Za-z0-9_]*", text) + "$")

    @property
    def dynamic(self) -> bool:
        """The whole key is a placeholder (``{parameter}``): it matches only the names given to :func:`problems`."""
        return self.key.startswith("{") and self.key.endswith("}") and self.key.count("{") == 1


@dataclass(frozen=True)
class Schema:
    """The keys of one kind of output object (JSON) or table (CSV).

    Parameters
    ----------
    name : str
        ``"gait"``, ``"sweep_row"``, ``"study:teunissen2007/table2.csv"``, ...
    where : str
        Which commands and files write it.
    description : str
        One or two sentences for the docs.
    fields : tuple of Field
        In the order they are written.
    table : bool
        A CSV table (its header is checked against ``fields``) rather than a JSON object.
    """

    name: str
    where: str
    description: str
    fields: Tuple[Field, ...]
    table: bool = False

    def field(self, key: str, dynamic: Sequence[str] = ()) -> Optional[Field]:
        """The field of ``key`` (a plain key, a key matching a pattern field, or one of the ``dynamic`` names that
        a whole-key placeholder stands for), or None."""
        for f in self.fields:
            if f.key == key:
                return f
        for f in self.fields:
            if f.pattern is not None and f.pattern.match(key):
                return f
        if key in dynamic:
            for f in self.fields:
                if f.dynamic:
                    return f
        return None

    @property
    def keys(self) -> List[str]:
        """The keys in order (pattern keys as written, e.g. ``i_{axis}``)."""
        return [f.key for f in self.fields]


#: Every key of the package's outputs, by key: its unit and default description.
VOCABULARY: Dict[str, Field] = {}
#: Every output object and table, by name.
SCHEMAS: Dict[str, Schema] = {}


def define(*fields: Field) -> None:
    """Add keys to :data:`VOCABULARY`; a key defined again must have the same unit (ValueError otherwise)."""
    for f in fields:
        old = VOCABULARY.get(f.key)
        if old is not None and old.unit != f.unit:
            raise ValueError(f"key {f.key!r} is defined with unit {old.unit!r}, not {f.unit!r}: one unit per key")
        if old is None:
            VOCABULARY[f.key] = f


def use(*items: Union[str, Field], optional: Sequence[str] = ()) -> Tuple[Field, ...]:
    """Fields by key from :data:`VOCABULARY` (or given in place); the keys in ``optional`` may be absent.

    A :class:`Field` given in place is also added to the vocabulary (so its unit is checked against
    every other use of its key).
    """
    out = []
    for item in items:
        if isinstance(item, Field):
            define(item)
            f = item
        else:
            if item not in VOCABULARY:
                raise KeyError(f"key {item!r} is not in the vocabulary: define() it first")
            f = VOCABULARY[item]
        if f.key in optional:
            f = replace(f, optional=True)
        out.append(f)
    return tuple(out)


def register(s: Schema) -> Schema:
    """Add ``s`` to :data:`SCHEMAS` (ValueError if the name is taken); returns it."""
    if s.name in SCHEMAS:
        raise ValueError(f"schema {s.name!r} is registered already")
    for f in s.fields:
        known = VOCABULARY.get(f.key)
        if known is None or known.unit != f.unit:
            raise ValueError(f"schema {s.name!r}: key {f.key!r} is not in the vocabulary with unit {f.unit!r}")
    SCHEMAS[s.name] = s
    return s


def schema(name: str) -> Schema:
    """The registered schema ``name`` (KeyError naming the known ones).

    A study's table (``"study:NAME/FILE.csv"``) not registered yet is looked for in the study ``NAME``
    (:func:`load_study_schemas`).
    """
    if name not in SCHEMAS and name.startswith("study:"):
        load_study_schemas(_study_of(name))
    try:
        return SCHEMAS[name]
    except KeyError:
        raise KeyError(f"no output schema {name!r}; known: {', '.join(SCHEMAS)}") from None


# --------------------------------------------------------------------------- the studies' tables

#: The package of the studies that ``hipslip study NAME`` runs: its ``STUDIES`` (name -> module) and
#: ``load(name)`` (the module, imported). Imported by name when a study's table is looked up, never by an
#: import of this module: the studies sit above every analysis and plug their tables in from there.
STUDY_PACKAGE = "hipslip_studies"
_STUDY_WHERE = "hipslip study {name}: results/{name}/{file}"


def _study_of(name: str) -> str:
    return name.split(":", 1)[1].split("/", 1)[0]


def _study_registry() -> Any:
    """The module :data:`STUDY_PACKAGE`, or None when it is not installed."""
    try:
        return importlib.import_module(STUDY_PACKAGE)
    except ModuleNotFoundError as err:
        if err.name != STUDY_PACKAGE:  # the package is there, but something it imports is not
            raise
        return None


def study_names() -> Tuple[str, ...]:
    """The studies: those of the registry ``hipslip study`` runs (:data:`STUDY_PACKAGE`), in its order, then
    any other whose tables are registered (a study of another package or a test, once imported)."""
    registry = _study_registry()
    names = list(registry.STUDIES) if registry is not None else []
    return tuple(names + sorted({_study_of(n) for n in SCHEMAS if n.startswith("study:")} - set(names)))


def load_study_schemas(study: Optional[str] = None) -> None:
    """Import study ``study`` (default: every study of the registry) so that its tables are registered.

    Parameters
    ----------
    study : str, optional
        A study's name as ``hipslip study`` takes it; a name the registry does not know is left alone (a study
        registered from elsewhere, or none: :func:`schema` then names the known schemas).
    """
    registry = _study_registry()
    if registry is None:
        return
    for name in (registry.STUDIES if study is None else (study,)):
        if name in registry.STUDIES:
            registry.load(name)


def study_table(study: str, file: str, description: str, *columns: Union[str, Field],
                fields: Sequence[Field] = ()) -> Schema:
    """Register the CSV table ``file`` of study ``study`` (schema ``"study:STUDY/FILE"``); returns its schema.

    Parameters
    ----------
    study : str
        The study's name, as ``hipslip study`` takes it.
    file : str
        The table's file name in the study's folder (``results/STUDY/FILE``).
    description : str
        One sentence for the docs.
    *columns : str or Field
        The columns in the order written: keys of the vocabulary (a column such as ``multiplier_1_re``
        takes the pattern field ``multiplier_{i}_re`` that matches it), or fields written in place.
    fields : sequence of Field
        Fields written in place for some of the columns, by key (another kind or description than the
        vocabulary's, e.g. a value that may be empty here).
    """
    given = {f.key: f for f in fields}
    items: List[Union[str, Field]] = []
    for c in columns:
        if isinstance(c, Field) or c in given or c in VOCABULARY:
            items.append(given.get(c, c) if isinstance(c, str) else c)
            continue
        pattern = next((f for f in VOCABULARY.values() if f.pattern is not None and f.pattern.match(c)), None)
        items.append(pattern.key if pattern is not None else c)  # an unknown key: use() says so
    return register(Schema(f"study:{study}/{file}", _STUDY_WHERE.format(name=study, file=file), description,
                           use(*items), table=True))


def all_schemas() -> Dict[str, Schema]:
    """Every schema by name, the studies' tables loaded (:func:`load_study_schemas`): the package's own objects
    in the order registered, then each study's tables, study by study (:func:`study_names`)."""
    load_study_schemas()
    order = {name: i for i, name in enumerate(study_names())}
    own = [n for n in SCHEMAS if not n.startswith("study:")]
    studies = sorted((n for n in SCHEMAS if n.startswith("study:")), key=lambda n: order[_study_of(n)])
    return {n: SCHEMAS[n] for n in own + studies}


# --------------------------------------------------------------------------- checking


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def finite_number(v: Any) -> Optional[float]:
    """``v`` as a float when it is a finite JSON number; None for anything else (a bool, text, null, NaN,
    infinity, an integer beyond the float range).

    Parameters
    ----------
    v : object
        A value of a parsed JSON document.
    """
    if not _is_number(v):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def _kind_ok(kind: str, v: Any) -> bool:
    if v is None:
        return kind.endswith("?")
    base = kind.rstrip("?")
    if base == "float":
        return _is_number(v)
    if base == "int":
        return isinstance(v, int) and not isinstance(v, bool)
    if base == "bool":
        return isinstance(v, bool)
    if base == "str":
        return isinstance(v, str)
    if base == "list":
        return isinstance(v, list) and all(_is_number(x) or (isinstance(x, list) and all(_is_number(y) for y in x))
                                           for x in v)
    if base == "texts":
        return isinstance(v, list) and all(isinstance(x, str) for x in v)
    if base == "object":
        return isinstance(v, dict)
    if base == "objects":
        return isinstance(v, list) and all(isinstance(x, dict) for x in v)
    return False  # pragma: no cover - KINDS is checked on construction


def problems(name: str, obj: Union[Dict[str, Any], Sequence[str]], where: str = "",
             dynamic: Sequence[str] = ()) -> List[str]:
    """What in ``obj`` does not match schema ``name``: an empty list when it matches.

    Parameters
    ----------
    name : str
        The schema.
    obj : dict or sequence of str
        A parsed JSON object (keys, kinds and nested objects are checked) or, for
        a table, its CSV header (every column must be a field, every required
        field a column).
    where : str
        How the messages name ``obj`` (default the schema's name).
    dynamic : sequence of str
        The names that the schema's whole-key placeholders stand for (the continued parameter of a family,
        the model parameters of a sweep).

    Returns
    -------
    list of str
        One message per problem.
    """
    s = schema(name)
    at = where or name
    out = []
    if isinstance(obj, dict):
        keys = list(obj)
    else:
        keys = list(obj)
        if not all(isinstance(k, str) for k in keys):
            return [f"{at}: not a header or an object"]
    for k in keys:
        f = s.field(k, dynamic)
        if f is None:
            home = "the study's study_table()" if name.startswith("study:") else "hipslip_casadi/schema.py"
            out.append(f"{at}: key {k!r} is not in the schema (add it to {home})")
            continue
        if not isinstance(obj, dict):
            continue
        v = obj[k]
        if not _kind_ok(f.kind, v):
            out.append(f"{at}.{k}: expected {f.kind}, got {type(v).__name__}")
        elif f.choices and v not in f.choices:
            out.append(f"{at}.{k}: expected one of {', '.join(f.choices)}, got {describe_value(v)}")
        elif f.schema is not None and v is not None:
            if f.kind.startswith("object") and not f.kind.startswith("objects"):
                out += problems(f.schema, v, f"{at}.{k}")
            elif f.kind == "objects":
                for i, x in enumerate(v):
                    out += problems(f.schema, x, f"{at}.{k}[{i}]")
    for f in s.fields:
        if f.optional or f.pattern is not None or f.dynamic:
            continue
        if f.key not in keys:
            out.append(f"{at}: key {f.key!r} is missing")
    return out


def check(name: str, obj: Union[Dict[str, Any], Sequence[str]], dynamic: Sequence[str] = ()) -> None:
    """Raise ValueError listing :func:`problems` of ``obj`` against schema ``name`` (nothing when it matches);
    ``dynamic`` as for :func:`problems`."""
    found = problems(name, obj, dynamic=dynamic)
    if found:
        raise ValueError("; ".join(found))


# --------------------------------------------------------------------------- documentation


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown() -> str:
    """The schema reference (MyST Markdown): every schema (:func:`all_schemas`) with its keys, units and
    descriptions."""
    lines = []
    for s in all_schemas().values():
        lines += [f"### `{s.name}`", "", f"*{'CSV table' if s.table else 'JSON object'}*: {_cell(s.where)}. "
                  f"{s.description}", "", "| key | unit | kind | description |", "| --- | --- | --- | --- |"]
        for f in s.fields:
            nested = f" (see `{f.schema}`)" if f.schema else ""
            opt = " Optional." if f.optional else ""
            lines.append(f"| `{f.key}` | {_cell(f.unit) or '—'} | {f.kind} | {_cell(f.description)}{nested}{opt} |")
        lines.append("")
    return "\n".join(lines)


# --------------------------------------------------------------------------- one vocabulary, old files read

#: The words of ``status``, in every object and table that has one: the result passed the model's own checks
#: (the package reports nothing else), or there is none. A solver's own word is ``solver_status``: a solver that
#: says it converged is not enough here.
STATUSES = ("verified", "failed")
VERIFIED, FAILED = STATUSES
#: Keys written by earlier versions, by schema: the old key and the key it is read as now (None: dropped, a
#: timing that left its table so that a rerun diffs clean). One name for a wall time, ``wall_time``; ``points``
#: only ever a count (a calibration's list of points is its ``rows``, as a sweep's and a family's are).
LEGACY_KEYS: Dict[str, Dict[str, Optional[str]]] = {
    "gait": {"solve_time": "wall_time"},
    "optimum": {"solve_time": "wall_time", "ipopt_time": "ipopt_wall_time"},
    "calibration": {"compute_time": "wall_time", "points": "rows"},
    "sweep_row": {"solve_time": None},
}
#: ``status`` words of earlier versions and the word of :data:`STATUSES` each is read as.
LEGACY_STATUS = {"ok": VERIFIED}
#: Parameters whose name does not carry their unit, and the key that does (the unit-in-the-key rule).
_UNIT_KEYS = {"landing_angle": "landing_angle_rad"}
#: The objects whose ``status`` was the solver's own word before ``solver_status`` (each is verified when written).
_SOLVED = ("gait", "optimum")
#: The keys of an object that hold parameters by name (their keys or items named by :func:`parameter_key`).
_BY_PARAMETER = {"calibration": ("free", "units", "values", "fixed", "standard_errors", "confidence_intervals_95",
                                 "start")}


def parameter_key(name: str) -> str:
    """The output key of parameter ``name``: the name, with its unit where it is an angle (``landing_angle`` in
    rad is written ``landing_angle_rad``).

    Parameters
    ----------
    name : str
        A canonical parameter name (:mod:`hipslip_casadi.vocabulary`).
    """
    return _UNIT_KEYS.get(name, name)


def parameter_name(key: str) -> str:
    """The canonical parameter name of output key ``key`` (the inverse of :func:`parameter_key`; an old file's
    bare ``landing_angle`` is its own name).

    Parameters
    ----------
    key : str
        A key as written (``landing_angle_rad``, ``damping``).
    """
    return next((n for n, k in _UNIT_KEYS.items() if k == key), key)


def upgrade(name: str, obj: Dict[str, Any]) -> Dict[str, Any]:
    """``obj`` (a parsed object or table row of schema ``name``) with the keys and status words of earlier
    versions renamed to today's (:data:`LEGACY_KEYS`, :data:`LEGACY_STATUS`); a new dict, ``obj`` unchanged.

    Parameters
    ----------
    name : str
        The schema.
    obj : dict
        The object as read.
    """
    renames, keys = LEGACY_KEYS.get(name, {}), schema(name).keys
    out: Dict[str, Any] = {}
    for k, v in obj.items():
        new = k if k in keys else renames.get(k, k)
        if new is not None and (new == k or new not in obj):
            out[new] = v
    if name in _SOLVED and "solver_status" not in out and "status" in out:  # status was the solver's word
        out["solver_status"], out["status"] = out["status"], VERIFIED
    if isinstance(out.get("status"), str) and out["status"] in LEGACY_STATUS:
        out["status"] = LEGACY_STATUS[out["status"]]
    for k in _BY_PARAMETER.get(name, ()):  # objects and lists by parameter: the unit in every key
        if isinstance(out.get(k), dict):
            out[k] = {parameter_key(n): v for n, v in out[k].items()}
        elif isinstance(out.get(k), list):
            out[k] = [parameter_key(n) if isinstance(n, str) else n for n in out[k]]
    return out


def upgrade_header(name: str, header: Sequence[str]) -> List[Optional[str]]:
    """The columns of a CSV ``header`` of table ``name`` as read now: an old column renamed, None for one dropped
    (:data:`LEGACY_KEYS`).

    Parameters
    ----------
    name : str
        The table's schema.
    header : sequence of str
        The header as written.
    """
    renames = LEGACY_KEYS.get(name, {})
    keys = schema(name).keys
    return [c if c in keys or c not in renames or renames[c] in header else renames[c] for c in header]


# --------------------------------------------------------------------------- records of package objects


def parameters_record(p: Parameters, damping_model: str) -> Dict[str, Any]:
    """The ``parameters`` object of an output (schema ``"parameters"``) of ``p`` for a model of damping law
    ``damping_model`` (the model's option, recorded beside the physics as files have always had it).

    The landing angle is given in degrees (``landing_angle_deg``, as on the
    command line) and in radians (``landing_angle_rad``, the exact value that
    :func:`parameters_from_record` reads back); ``relative_stiffness`` is
    derived (eq 5); ``extra`` (the model's own parameters) only when set.
    """
    d = {"mass": p.mass, "gravity": p.gravity, "stiffness": p.stiffness, "relative_stiffness": p.relative_stiffness,
         "damping": p.damping, "damping_model": damping_model, "leg_length": p.leg_length,
         "landing_angle_deg": math.degrees(p.landing_angle), "landing_angle_rad": p.landing_angle}
    if p.extra:
        d["extra"] = dict(p.extra)
    return d


def describe_value(v: Any) -> str:
    """A JSON value in a few words for a one-line message: ``null``, ``true``, ``-1.5``, ``NaN``, ``the text
    'abc'``, ``a list of 3 items``, ``an object of 2 keys``.

    Never the contents of a list or object, nor all the digits of a huge integer, so that a deep or huge
    value still gives a short line.

    Parameters
    ----------
    v : object
        A value of a parsed JSON document.
    """
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        bits = v.bit_length()
        return repr(v) if bits <= 64 else f"the integer {float(v):.6g}" if bits <= 1024 else \
            "an integer beyond the float range"
    if isinstance(v, float):
        return "NaN" if v != v else ("-" if v < 0 else "") + "Infinity" if math.isinf(v) else repr(v)
    if isinstance(v, str):
        text = repr(v)
        return "the text " + (text if len(text) <= 40 else f"{text[:36]}...' ({len(v)} characters)")
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)} item{'s' if len(v) != 1 else ''}"
    if isinstance(v, dict):
        return f"an object of {len(v)} key{'s' if len(v) != 1 else ''}"
    return f"a {type(v).__name__}"


#: The parameters a saved gait must record (:func:`parameters_from_record` with ``complete=True``), and the
#: landing angle in one of its forms. ``relative_stiffness`` is derived; ``extra`` is written only when set
#: (a model's own parameter left out is its documented default).
_RECORDED = ("mass", "gravity", "stiffness", "damping", "damping_model", "leg_length")
_LANDING_ANGLE = ("landing_angle_rad", "landing_angle_deg", "landing_angle")


def parameters_from_record(d: Dict[str, Any], *, complete: bool = False) -> Parameters:
    """The :class:`~hipslip_casadi.parameters.Parameters` of a ``parameters`` object ``d``.

    Reads ``landing_angle_rad`` (exact) or, without it, ``landing_angle_deg``;
    also the older form of :meth:`Parameters.to_dict` (``landing_angle`` in rad).
    ``relative_stiffness`` is derived and not read, but must agree with the
    stiffness when given. Raises ParameterError (a ValueError) for a bad object:
    an unknown key, a value of the wrong kind (text for a number), a value out of
    its range, or two forms of one value that disagree.

    ``damping_model`` is the model's option, not a :class:`Parameters` field: it is checked here and left
    out; :func:`hipslip_casadi.model.model_from_dict` takes it (``damping_model=d.get("damping_model")``).

    Parameters
    ----------
    d : dict
        The object (schema ``"parameters"``).
    complete : bool
        Every parameter :func:`parameters_record` writes must be present (mass, gravity, stiffness,
        damping, damping_model, leg_length and the landing angle), as in a saved gait: none is
        defaulted. Default False: a missing one takes the default of :class:`Parameters`.
    """
    from .exceptions import ParameterError

    if not isinstance(d, dict):
        raise ParameterError(f"parameters: expected an object, found {describe_value(d)}")
    fields = schema("parameters")
    for k, v in d.items():
        f = fields.field(k) if isinstance(k, str) else None
        kind = "float" if k == "landing_angle" else f.kind if f is not None else None
        if kind is None:
            raise ParameterError(f"parameters: unknown key {describe_value(k).removeprefix('the text ')} (known: "
                                 f"{', '.join(fields.keys)})")
        if not _kind_ok(kind, v) or (kind == "float" and finite_number(v) is None):
            unit = f.unit if f is not None else "rad"
            what = {"float": "a finite number" + (f" ({unit})" if unit != "1" else ""), "str": "text",
                    "object": "an object {name: number}"}[kind]
            raise ParameterError(f"parameters.{k}: expected {what}, found {describe_value(v)}")
    if complete:
        missing = [k for k in _RECORDED if k not in d] + ([] if any(k in d for k in _LANDING_ANGLE)
                                                          else ["landing_angle_rad"])
        if missing:
            raise ParameterError(f"parameters: {', '.join(missing)} {'is' if len(missing) == 1 else 'are'} missing "
                                 "(expected every parameter: a saved gait records them all, none is defaulted)")
    if "damping_model" in d:
        check_choice("parameters.damping_model", d["damping_model"], DAMPING_MODELS)
    values = {k: v for k, v in d.items()
              if k not in ("relative_stiffness", "landing_angle_deg", "landing_angle_rad", "damping_model")}
    if "landing_angle_rad" in d:
        values["landing_angle"] = d["landing_angle_rad"]
        deg: Any = d.get("landing_angle_deg")
        if deg is not None and not math.isclose(math.radians(deg), d["landing_angle_rad"], rel_tol=1e-12,
                                                abs_tol=1e-15):
            raise ParameterError(f"parameters: landing_angle_deg ({deg!r}) and landing_angle_rad "
                                 f"({d['landing_angle_rad']!r}) disagree: edit both, or remove one")
    elif "landing_angle_deg" in d:
        values["landing_angle"] = math.radians(d["landing_angle_deg"])
    try:
        p = Parameters(**values)
    except ParameterError as err:  # a value out of its range
        raise ParameterError(f"parameters: {err}") from None
    krel = d.get("relative_stiffness")
    if krel is not None and not math.isclose(krel, p.relative_stiffness, rel_tol=1e-9):
        raise ParameterError(f"parameters: relative_stiffness ({krel!r}) disagrees with the stiffness "
                             f"(k l0 / (m g) = {p.relative_stiffness!r}): edit both, or remove relative_stiffness")
    return p


def multiplier_record(prefix: str, multipliers: Iterable[Sequence[float]]) -> Dict[str, float]:
    """``{prefix}max_multiplier`` and ``{prefix}multiplier_{i}_re/_im`` of ``multipliers``, (re, im) pairs with
    the largest modulus first."""
    pairs = [tuple(m) for m in multipliers]
    d = {f"{prefix}max_multiplier": math.hypot(*pairs[0]) if pairs else float("nan")}
    for i, (re_, im) in enumerate(pairs, 1):
        d[f"{prefix}multiplier_{i}_re"] = re_
        d[f"{prefix}multiplier_{i}_im"] = im
    return d


# =========================================================================== the vocabulary

F = Field
define(
    # --- what an object is, and where it came from
    F("kind", "", "str", "The object's schema name (gait, simulation, family, optimum, sweep, study, check, "
                            "calibration, error)."),
    F("provenance", "", "object", "Versions, git commit, command line and UTC date of the run.",
      schema="provenance"),
    F("hipslip_casadi", "", "str", "Version of the hipslip-casadi package."),
    F("casadi", "", "str", "CasADi version."),
    F("numpy", "", "str", "NumPy version."),
    F("matplotlib", "", "str?", "matplotlib version (null when it is not installed)."),
    F("python", "", "str", "Python version."),
    F("platform", "", "str", "Operating system and machine (platform.platform())."),
    F("git_commit", "", "str?", "Commit of the checkout the package was run from (with '-dirty' when it has "
                                "uncommitted changes); null when not run from a git checkout."),
    F("command", "", "str", "The command line (or the study's command) that produced the result."),
    F("date", "", "str", "UTC date and time of the run, ISO 8601 (YYYY-MM-DDTHH:MM:SSZ)."),
    F("files", "", "texts", "Paths of the files written (empty when nothing was written): absolute in a command's "
                            "--json, relative to its own folder in a file written beside them."),
    # --- model parameters (Table 1)
    F("parameters", "", "object", "The model parameters.", schema="parameters"),
    F("mass", "kg", "float", "Body mass m."),
    F("gravity", "m/s^2", "float", "Gravitational acceleration g."),
    F("stiffness", "N/m", "float", "Leg stiffness k."),
    F("relative_stiffness", "1", "float", "Relative stiffness Krel = k l0 / (m g) (eq 5)."),
    F("damping", "Ns/m^2", "float", "Leg damping c: Ns/m^2 for the bilinear model (eq 4), Ns/m for the linear one."),
    F("damping_model", "", "str", "'bilinear' (eq 4, the paper's) or 'linear': the model's damping law "
      "(HipSlip(damping_model=...)), recorded with its parameters."),
    F("leg_length", "m", "float", "Rest leg length l0."),
    F("landing_angle_deg", "deg", "float", "Landing angle beta of the leg at touchdown (eq 10)."),
    F("landing_angle_rad", "rad", "float", "The landing angle beta in rad: the exact value loaders read."),
    F("extra", "", "object", "The model's own parameters by name (units: the model's parameter_specs).",
      optional=True),
    F("model", "", "object", "The gait model when it is not the paper's (GaitModel.to_dict): its 'name', its "
      "options and, when its name does not find it again, its 'source' (path/to/file.py:Class or an entry point's "
      "name, as given; hipslip check loads it from there).", optional=True),
    F("speed_measure", "", "str", "The speed measure when it is not the paper's.", optional=True),
    F("liftoff_rule", "", "str", "The liftoff rule when it is not the paper's (eq 11).", optional=True),
    F("mass_factor", "1", "float", "Body mass relative to m0 = 63.3 kg."),
    F("gravity_factor", "1", "float", "Gravity relative to g0 = 9.81 m/s^2 (the share of body weight)."),
    # --- a periodic gait
    F("speed", "m/s", "float", "Target (and achieved) average forward speed, step length / stride time."),
    F("torque", "N m", "float", "Constant hip torque tau of the stride (eq 7)."),
    F("touchdown_vx", "m/s", "float", "Forward velocity at touchdown."),
    F("touchdown_vy", "m/s", "float", "Vertical velocity at touchdown (< 0: descending)."),
    F("touchdown_speed", "m/s", "float", "v0 = |(vx, vy)| at touchdown, as the paper states it."),
    F("touchdown_angle_deg", "deg", "float", "delta = atan2(vy, vx) at touchdown, negative below the horizontal."),
    F("stance_time", "s", "float", "Duration of stance, touchdown to liftoff (eq 11)."),
    F("flight_time", "s", "float", "Duration of flight, liftoff to the next touchdown."),
    F("stride_time", "s", "float", "Touchdown to touchdown: stance_time + flight_time."),
    F("step_length", "m", "float", "Forward distance travelled in one stride."),
    F("liftoff_x", "m", "float", "x - x_f at liftoff: the centre of mass relative to the foot."),
    F("liftoff_y", "m", "float", "Height y of the centre of mass at liftoff."),
    F("liftoff_vx", "m/s", "float", "Forward velocity at liftoff."),
    F("liftoff_vy", "m/s", "float", "Vertical velocity at liftoff."),
    F("liftoff_leg_length", "m", "float", "Leg length l at liftoff (< l0: the spring is still compressed)."),
    F("liftoff_leg_angle_deg", "deg", "float", "Leg angle theta at liftoff (past 90 deg: behind the foot)."),
    F("liftoff_leg_angle_rad", "rad", "float", "The leg angle theta at liftoff in rad: the exact value loaders read."),
    F("peak_vertical_force", "N", "float", "Largest vertical ground force in stance."),
    F("positive_work", "J", "float", "Positive hip-torque work per stride, int max(tau dtheta/dt, 0) dt (eqs 14-16)."),
    F("positive_work_per_second", "W", "float", "positive_work / stride_time."),
    F("positive_work_per_metre", "J/m", "float", "positive_work / step_length."),
    F("net_work", "J", "float", "Net hip-torque work per stride."),
    F("damper_dissipation", "J", "float", "Energy dissipated by the leg damper in stance."),
    F("spring_energy_at_liftoff", "J", "float", "Elastic energy left in the leg at liftoff, lost in flight."),
    F("max_multiplier", "1", "float", "Largest |Floquet multiplier| of the open-loop stride map (fixed torque); "
                                      "< 1: stable."),
    F("multiplier_{i}_re", "1", "float", "Real part of the i-th open-loop Floquet multiplier (largest modulus "
                                         "first)."),
    F("multiplier_{i}_im", "1", "float", "Imaginary part of the i-th open-loop Floquet multiplier."),
    F("stable", "", "bool", "Every open-loop multiplier has modulus < 1."),
    F("regulated_max_multiplier", "1", "float", "Largest |multiplier| of the regulated map (torque re-solved every "
                                                "stride for the target speed, the paper's regulation); NaN where "
                                                "that map does not exist."),
    F("regulated_multiplier_{i}_re", "1", "float", "Real part of the i-th regulated multiplier."),
    F("regulated_multiplier_{i}_im", "1", "float", "Imaginary part of the i-th regulated multiplier."),
    F("regulated_stable", "", "bool", "Every regulated multiplier has modulus < 1."),
    F("residual", "1", "float", "Max-norm of the re-evaluated gait equations (m/s and body weights, "
                                "dimensionless in practice: <= 1e-9 for a verified gait)."),
    F("residual_vector", "", "list", "The four gait-equation residuals: periodicity vx, vy (m/s), speed (m/s), "
                                     "liftoff force (BW)."),
    F("solver", "", "str", "Rootfinder (kinsol, newton) or 'compiled'."),
    F("status", "", "str", "How the computation ended, one word of STATUSES: 'verified' (a result that passed the "
                         "model's own checks) or 'failed' (no result: failure_type and failure_reason say why).",
      choices=STATUSES),
    F("solver_status", "", "str", "The solver's own word for how its last solve ended (newton's converged, "
                                  "KINSOL's KIN_SUCCESS, IPOPT's Solve_Succeeded, ...): a detail, not the verdict, "
                                  "which is status."),
    F("iterations", "", "int?", "Newton iterations over the continuation steps (null when the solver does not "
                                "report them), those of the model's reference gait included when the solve "
                                "started from it, solved again or not: the count describes the path, so a sweep "
                                "reports the same serial or in parallel; IPOPT iterations for an optimum."),
    F("continuation_steps", "", "int", "Number of rootfinder solves of the continuation to this gait."),
    F("verification", "", "object", "The re-simulation under the model's own rules behind 'verified'.",
      schema="verification"),
    # --- verification (ModelCheck)
    F("method", "", "str", "How the stance was re-simulated."),
    F("liftoff_time", "s", "float", "First zero of the vertical ground force (eq 11) after touchdown, re-simulated."),
    F("liftoff_shift", "s", "float", "liftoff_time minus the solver's stance time."),
    F("model_residual", "m/s", "float", "Max-norm of periodicity and speed residuals of the re-simulated stride."),
    F("model_residual_vector", "", "list", "Those residuals (m/s)."),
    F("min_interior_force", "BW", "float", "Smallest vertical ground force inside stance (body weights)."),
    F("error_bound", "BW", "float", "Bound on the dense interpolation error of the force (body weights)."),
    # --- a simulated stride
    F("stride", "", "int", "Index of the stride, from 0."),
    F("system_energy", "J", "float", "System energy at touchdown: kinetic, potential above the ground and spring "
                                     "(GaitModel.system_energy)."),
    F("given", "", "str", "What the gait's third equation fixed: 'energy' (absent: the speed)."),
    F("energy", "J", "float", "The target system energy of a gait solved with the energy given (its speed is the "
                              "measured one)."),
    F("apex_map_slope", "1", "float?", "Slope of the return map at fixed energy (the apex map) of a gait solved with "
                                       "the energy given whose stride conserves energy: self-stable where |slope| < 1; "
                                       "null otherwise."),
    F("average_speed", "m/s", "float", "step_length / stride_time of the stride (the paper's per-stride speed)."),
    F("kinetic_energy_change", "J", "float", "Kinetic energy at the next touchdown minus at this one."),
    F("apex_height", "m", "float", "Highest centre-of-mass height in flight."),
    F("next_touchdown_vx", "m/s", "float", "Forward velocity at the next touchdown."),
    F("next_touchdown_vy", "m/s", "float", "Vertical velocity at the next touchdown."),
    # --- a simulation
    F("regulator", "", "str", "'none' (torque held), 'solve' (the paper's) or 'proportional'."),
    F("gain", "N m s/m", "float", "Gain of the proportional regulator (N m of torque per m/s of speed error)."),
    F("strides", "", "objects", "One object per stride.", schema="stride"),
    F("final_touchdown_vx", "m/s", "float", "Forward velocity at the touchdown after the last stride."),
    F("final_touchdown_vy", "m/s", "float", "Vertical velocity at the touchdown after the last stride."),
    F("next_torque", "N m", "float", "The torque the regulator would apply next (for 'solve': the last solved)."),
    F("inputs", "", "object", "What the simulation was asked to do.", schema="simulation_inputs"),
    F("strides_requested", "", "int", "Number of strides simulated."),
    F("perturb", "1", "float", "Relative perturbation of the fixed point's torque and touchdown vy for the "
                               "default start."),
    F("start_torque", "N m", "float", "Torque given for the first stride (or the first guess of 'solve')."),
    F("start_touchdown_vx", "m/s", "float", "Forward velocity at the first touchdown."),
    F("start_touchdown_vy", "m/s", "float", "Vertical velocity at the first touchdown."),
    F("first_stride_torque", "N m", "float", "Torque of the first stride as simulated."),
    F("fixed_point", "", "object", "The verified periodic gait of the same parameters and speed.", schema="gait"),
    F("last_stride", "", "object", "How close the last stride is to the fixed point.", schema="last_stride"),
    F("torque_relative_to_fixed_point", "1", "float", "Last torque / fixed-point torque - 1."),
    F("touchdown_velocity_distance", "m/s", "float", "|last touchdown velocity - fixed point's|."),
    # --- a family (continuation)
    F("point", "", "int?", "Index of the point (of the family, or of the sweep grid); empty for a special point."),
    F("special_point", "", "str", "Special-point type (fold, stability_change, period_doubling, ...; "
                                  "'(bracketed)' when not located); empty for an ordinary point."),
    F("{parameter}", "", "float", "The continued parameter (its command-line name: speed, stiffness, "
                                  "landing_angle_deg, ...), in the family's `unit`."),
    F("arclength", "1", "float", "Scaled arclength from the start of the family."),
    F("parameter", "", "str", "The continued parameter (its command-line name)."),
    F("unit", "", "str", "Unit of the continued parameter's values in this object (its command-line unit)."),
    F("start_value", "", "float", "The parameter at the start, in `unit`."),
    F("target", "", "float", "The requested end value, in `unit`."),
    F("reached_target", "", "bool", "The family reached the target."),
    F("stop_reason", "", "str", "Why the continuation stopped."),
    F("points", "", "int", "Number of points (verified gaits; of a sweep: grid points)."),
    F("rejected_steps", "", "int", "Continuation steps rejected by the step control."),
    F("backend", "", "str", "The backend every point was solved and verified on: cvodes, compiled or batched."),
    F("max_residual", "1", "float?", "Largest residual of the verified gaits (null when none)."),
    F("all_points_verified", "", "bool", "Every point is a verified gait: only verified gaits join a family, and "
                                         "each point's residual is re-checked against the residual tolerance "
                                         "when the summary is written."),
    F("start_parameters", "", "object", "Parameters of the start gait.", schema="parameters"),
    F("start_speed", "m/s", "float", "Speed of the start gait."),
    F("start_energy", "J", "float", "Given system energy of the start gait (a family of given energy)."),
    F("special_points", "", "objects", "The special points located on the family.", schema="special_point"),
    F("wall_time", "s", "float", "Wall-clock time of the computation the object describes: a gait's solve and "
                                 "verification, an optimum's whole solve, a fit with its re-solve, a run. Never a "
                                 "column of a result table, so that a rerun diffs clean."),
    F("rows", "", "objects", "The table's rows (as in its CSV).", optional=True),
    F("type", "", "str", "Special-point type: fold, stability_change, regulated_stability_change, "
                         "period_doubling, ..."),
    F("parameter_value", "", "float", "The parameter's value, in the unit given beside it (`unit`, "
                                      "`parameter_unit`)."),
    F("located", "", "bool", "The special point was located (not only bracketed)."),
    F("between_points", "", "list", "Indices of the two family points that bracket it."),
    F("description", "", "str", "What crosses there, in words."),
    # --- an optimum (optimal control)
    F("problem", "", "object", "The optimal control problem.", schema="optimal_problem"),
    F("intervals", "", "int", "Number of stance intervals of the torque profile."),
    F("profile", "", "str", "'piecewise-constant' or 'piecewise-linear'."),
    F("objective", "", "str", "What is minimised ('positive-work', 'torque-squared', ...)."),
    F("torque_bound", "N m", "float", "Bound |tau| <= torque_bound."),
    F("stance_time_bounds", "", "list", "Bounds of the stance time (s)."),
    F("min_flight_time", "s", "float", "Least flight time (0: the optimum may give up the aerial phase)."),
    F("vertical_force_margin", "BW", "float", "F_y >= this inside stance (body weights)."),
    F("transcription", "", "str", "How the problem was transcribed (direct multiple shooting)."),
    F("torque_profile", "", "object", "The optimal torque profile.", schema="torque_profile"),
    F("node_times", "", "list", "Times of the profile's nodes from touchdown (s)."),
    F("node_torques", "", "list", "Torque of each interval (piecewise-constant) or at each node (piecewise-linear) "
                                  "(N m)."),
    F("interpolation", "", "str", "'piecewise-constant' or 'piecewise-linear'."),
    F("nlp_positive_work", "J", "float?", "The NLP's positive work (null for the torque-squared objective)."),
    F("negative_work", "J", "float", "int min(tau dtheta/dt, 0) dt over stance, re-simulated."),
    F("absolute_work", "J", "float", "int |tau dtheta/dt| dt over stance, re-simulated."),
    F("torque_squared", "N^2 m^2 s", "float", "int tau^2 dt over stance."),
    F("objective_value", "", "float", "The NLP's optimal objective (J, or N^2 m^2 s for torque-squared)."),
    F("constant_torque", "N m", "float?", "Torque of the constant-torque gait the optimisation started from."),
    F("constant_torque_positive_work", "J", "float?", "Positive work of that constant-torque gait."),
    F("work_saving", "1", "float?", "1 - positive_work / constant_torque_positive_work."),
    F("flight_phase", "", "bool", "The optimum has a flight phase: flight time >= "
      "hipslip_casadi.optimal_control.NO_FLIGHT_TIME; false for a grounded gait."),
    F("min_vertical_force", "N", "float?", "Smallest local minimum of F_y inside stance (null when F_y has none)."),
    F("min_leg_angular_velocity", "rad/s", "float", "Smallest dtheta/dt in stance (> 0)."),
    F("periodicity_error", "m/s", "float", "|next touchdown velocity - touchdown velocity|, re-simulated."),
    F("speed_error", "m/s", "float", "|step length / stride time - speed|, re-simulated."),
    F("liftoff_force_error", "BW", "float", "|F_y| at the located liftoff (body weights)."),
    F("liftoff_time_error", "s", "float", "Stance time less the re-simulated liftoff time."),
    F("ipopt_wall_time", "s", "float", "The part of wall_time spent inside IPOPT."),
    # --- a sweep
    F("i_{axis}", "", "int", "Index of the point along grid axis {axis}."),
    F("{extra_parameter}", "", "float", "A model parameter of the sweep's model (its unit: the model's "
                                        "parameter_specs); one column per extra parameter.", optional=True),
    F("line", "", "int", "Continuation line of the point."),
    F("failure_type", "", "str", "Exception type when the point has no gait (empty otherwise)."),
    F("failure_reason", "", "str", "Its message, with what was tried and the best residual."),
    F("warm_start", "", "str", "The point the solve continued from ('reference': the package's reference gait)."),
    F("retries", "", "int", "Solves of the point from other starts after its continuation chain left it without a "
                            "gait (its verified grid neighbours, then the reference gait; 0: not retried)."),
    F("recovered", "", "bool", "The point's gait was found by such a retry (warm_start names the start that "
                               "won)."),
    F("percent_positive_work", "%", "float", "100 positive_work / positive_work of the reference point."),
    F("spec", "", "object", "The sweep's specification (SweepSpec.to_dict; a landing angle in rad as "
                            "landing_angle_rad, in degrees as landing_angle_deg)."),
    F("spec_hash", "", "str", "SHA-256 of the spec."),
    F("verified_gaits", "", "int", "Points with a verified gait."),
    F("failed", "", "int", "Points without a gait."),
    F("failures_by_type", "", "object", "Number of points without a gait, by exception type."),
    F("retried_points", "", "int", "Points retried from their verified grid neighbours and the reference gait "
                                   "after their continuation chain left them without a gait."),
    F("retry_attempts", "", "int", "Solves of those retries, in all."),
    F("recovered_points", "", "int", "Retried points that got a verified gait."),
    F("all_gaits_verified", "", "bool", "Every gait in the table is verified: a row is ok only with a verified "
                                        "gait, and each ok row's residual is re-checked against the residual "
                                        "tolerance when the summary is written."),
    F("reference_point", "", "object", "The reference point of percent_positive_work: index and values by axis, "
                                        "status, positive_work (J), definition."),
    F("heatmap_axes", "", "texts?", "The two axes of the heatmaps (null: no heatmap)."),
    F("continuation", "", "str", "The continuation order of the sweep, in words."),
    F("run", "", "object", "resumed_points, computed_points, wall_time (s) of this run."),
    # --- a study
    F("study", "", "str", "Name of the study."),
    F("out", "", "str", "The output folder."),
    # --- a check
    F("ok", "", "bool", "Nothing moved beyond its tolerance."),
    F("file", "", "str", "The checked file."),
    F("name", "", "str", "Name of the gait in its file."),
    F("gaits", "", "objects", "One object per gait of the file.", schema="check_gait"),
    F("moved", "", "objects", "The quantities that moved beyond their tolerance.", schema="check_moved"),
    F("quantity", "", "str", "The key of the quantity (a key of the gait schema)."),
    F("stored", "", "float", "The value stored in the file."),
    F("current", "", "float", "The value the current code computes."),
    F("tolerance", "", "object", "The tolerance: rel and/or abs (math.isclose)."),
    F("checked", "", "texts", "The quantities compared."),
    F("updated", "", "bool", "The file was rewritten with the current values (--update)."),
)

# --------------------------------------------------------------------------- the JSON objects

_GAIT_KEYS = (
    "speed", "torque", "touchdown_vx", "touchdown_vy", "touchdown_speed", "touchdown_angle_deg",
    "stance_time", "flight_time", "stride_time", "step_length",
    "liftoff_x", "liftoff_y", "liftoff_vx", "liftoff_vy", "liftoff_leg_length", "liftoff_leg_angle_deg",
    "liftoff_leg_angle_rad", "peak_vertical_force", "positive_work", "positive_work_per_second",
    "positive_work_per_metre", "net_work", "damper_dissipation", "spring_energy_at_liftoff", "system_energy",
    "max_multiplier", "multiplier_{i}_re", "multiplier_{i}_im", "stable",
    "regulated_max_multiplier", "regulated_multiplier_{i}_re", "regulated_multiplier_{i}_im", "regulated_stable",
    "residual", "residual_vector", "solver", "status", "solver_status", "iterations", "continuation_steps",
    "verification", "wall_time",
)
_PROVENANCE = use("provenance")

register(Schema(
    "provenance", "the provenance block of every JSON object and report",
    "Where a result came from: enough to rerun it.",
    use("hipslip_casadi", "casadi", "numpy", "matplotlib", "python", "platform", "git_commit", "command", "date")))
register(Schema(
    "parameters", "parameters, start_parameters of every object",
    "The model parameters (Table 1), SI units, the landing angle in degrees and radians.",
    use("mass", "gravity", "stiffness", "relative_stiffness", "damping", "damping_model", "leg_length",
        "landing_angle_deg", "landing_angle_rad", "extra")))
register(Schema(
    "verification", "gait.verification",
    "What the event-located re-simulation of the stride found (GaitResult.verification).",
    use("method", "liftoff_time", "liftoff_shift", "model_residual", "model_residual_vector", "min_interior_force",
        "positive_work", "error_bound", "peak_vertical_force")))
register(Schema(
    "gait", "hipslip solve --json, GaitResult.to_dict(), simulation.json fixed_point",
    "One verified periodic gait. GaitResult.from_dict (and hipslip_casadi.loaders.load_gait) read it back; "
    "`hipslip check` re-solves it.",
    use("kind", "parameters", "model", "speed_measure", "liftoff_rule", "given", "energy", *_GAIT_KEYS,
        "apex_map_slope", "provenance",
        optional=("kind", "provenance", "given", "energy", "apex_map_slope", "system_energy"))))
register(Schema(
    "stride", "strides.csv of hipslip simulate, simulation.json strides, Simulation.rows()",
    "One simulated stride, touchdown to touchdown.",
    use("stride", "torque", "touchdown_vx", "touchdown_vy", "stance_time", "flight_time", "stride_time",
        "step_length", "average_speed", "positive_work", "net_work", "damper_dissipation",
        "spring_energy_at_liftoff", "kinetic_energy_change", "apex_height", "liftoff_x", "liftoff_y", "liftoff_vx",
        "liftoff_vy", "next_touchdown_vx", "next_touchdown_vy"), table=True))
register(Schema(
    "simulation_inputs", "simulation.inputs", "The inputs of hipslip simulate.",
    use("speed", "strides_requested", "regulator", "gain", "perturb", "start_torque", "start_touchdown_vx",
        "start_touchdown_vy", "first_stride_torque")))
register(Schema(
    "last_stride", "simulation.last_stride", "The last stride against the fixed point.",
    use("torque", "torque_relative_to_fixed_point", "touchdown_velocity_distance", "average_speed")))
register(Schema(
    "simulation", "hipslip simulate --json, simulation.json, Simulation.to_dict()",
    "N strides from a touchdown. Simulation.to_dict() has the keys from parameters to next_torque; the command "
    "adds inputs, fixed_point, last_stride, files and provenance.",
    use("kind", "parameters", "model", "regulator", "speed", "gain", "strides", "final_touchdown_vx",
        "final_touchdown_vy", "next_torque", "inputs", "fixed_point", "last_stride", "files", "provenance",
        optional=("kind", "inputs", "fixed_point", "last_stride", "files", "provenance"))))
register(Schema(
    "family_point", "continuation.csv of hipslip continue, family.rows",
    "One point of a gait family, or a located special point. The first column is the continued parameter, "
    "named as on the command line with its unit in the key where it is an angle (speed, stiffness, "
    "landing_angle_deg, ...).",
    use("{parameter}", "point", "special_point", "arclength", "torque", "touchdown_vx", "touchdown_vy", "stance_time",
          "flight_time", "stride_time", "step_length", "positive_work", "max_multiplier", "multiplier_{i}_re",
          "multiplier_{i}_im", "stable", "regulated_max_multiplier", "regulated_multiplier_{i}_re",
          "regulated_multiplier_{i}_im", "regulated_stable", "residual", "speed", "apex_map_slope",
          optional=("speed", "apex_map_slope")), table=True))
register(Schema(
    "special_point", "family.special_points", "A fold, stability change or period doubling on the family.",
    use("type", "parameter_value", "torque", "positive_work", "arclength", "located", "max_multiplier",
        "regulated_max_multiplier", "between_points", "description")))
register(Schema(
    "family", "hipslip continue --json (with rows), summary.json of hipslip continue",
    "A gait family followed in one parameter; its points are in continuation.csv (and in rows with --json).",
    use("kind", "parameter", "unit", "start_value", "target", "reached_target", "stop_reason", "points",
        "rejected_steps", "backend", "max_residual", "all_points_verified", "start_parameters", "start_speed",
        "start_energy", "special_points", "wall_time", "files", "rows", "provenance",
        optional=("files", "rows", "start_energy"))))
register(Schema(
    "optimal_problem", "optimum.problem", "The optimal control problem (OptimalGaitProblem).",
    use("parameters", "model", "speed", "intervals", "profile", "objective", "torque_bound", "stance_time_bounds",
        "min_flight_time", "vertical_force_margin")))
register(Schema(
    "torque_profile", "optimum.torque_profile", "The optimal hip-torque profile over stance.",
    use("node_times", "node_torques", "interpolation")))
register(Schema(
    "optimum", "hipslip optimize --json, OptimalGait.to_dict()",
    "A verified optimal periodic gait: re-simulated with the liftoff located at the first zero of eq (11).",
    use("kind", "problem", "transcription", "torque_profile", "positive_work", "nlp_positive_work", "negative_work",
        "net_work", "absolute_work", "torque_squared", "damper_dissipation", "spring_energy_at_liftoff",
        "objective_value", "constant_torque", "constant_torque_positive_work", "work_saving", "touchdown_vx",
        "touchdown_vy", "touchdown_angle_deg", "stance_time", "flight_time", "flight_phase", "stride_time",
        "step_length", "liftoff_x", "liftoff_y", "liftoff_vx", "liftoff_vy", "peak_vertical_force",
        "min_vertical_force", "min_leg_angular_velocity", "periodicity_error", "speed_error", "liftoff_force_error", "liftoff_time_error",
        "status", "solver_status", "iterations", "ipopt_wall_time", "wall_time", "provenance",
        optional=("kind", "provenance"))))
register(Schema(
    "sweep_row", "sweep.csv of hipslip sweep",
    "One grid point: its parameters, its status and, when it has a verified gait, the gait. Gait columns are "
    "empty for a point without a gait.",
    use("i_{axis}", "point", "line", "mass", "mass_factor", "gravity", "gravity_factor", "stiffness",
        "relative_stiffness", "damping", "damping_model", "leg_length", "landing_angle_deg", "speed", "energy",
        "{extra_parameter}", "status", "failure_type", "failure_reason", "warm_start", "retries", "recovered",
        "torque", "touchdown_vx",
        "touchdown_vy", "touchdown_speed", "touchdown_angle_deg", "stance_time", "flight_time", "stride_time",
        "step_length", "peak_vertical_force", "positive_work", "percent_positive_work", "positive_work_per_second",
        "positive_work_per_metre", "net_work", "damper_dissipation", "spring_energy_at_liftoff", "max_multiplier",
        "multiplier_{i}_re", "multiplier_{i}_im", "stable", "regulated_max_multiplier",
        "regulated_multiplier_{i}_re", "regulated_multiplier_{i}_im", "regulated_stable", "apex_map_slope",
        "residual", "continuation_steps",
        # a sweep written before the retries has neither; energy and apex_map_slope: a sweep of given energy
        optional=("retries", "recovered", "energy", "apex_map_slope")), table=True))
register(Schema(
    "sweep", "hipslip sweep --json (with rows), summary.json of hipslip sweep",
    "A sweep's summary; its points are in sweep.csv (and in rows with --json).",
    use("kind", "spec", "spec_hash", "points", "verified_gaits", "failed", "failures_by_type", "retried_points",
        "retry_attempts", "recovered_points", "max_residual",
        "all_gaits_verified", "reference_point", "heatmap_axes", "continuation", "run", "files", "rows",
        "provenance", optional=("files", "rows", "retried_points", "retry_attempts", "recovered_points"))))
register(Schema(
    "study", "hipslip study NAME --json", "The files a study wrote (its report carries the same provenance).",
    use("kind", "study", "out", "files", "provenance")))
register(Schema(
    "check_moved", "check.gaits[].moved", "One quantity that moved beyond its tolerance.",
    use("quantity", "stored", "current", "tolerance")))
register(Schema(
    "check_gait", "check.gaits", "One stored gait re-solved by hipslip check.",
    use("file", "name", "ok", "checked", "moved")))
register(Schema(
    "check", "hipslip check --json", "The result of re-solving stored gaits.",
    use("kind", "ok", "updated", "gaits", "provenance")))

# --------------------------------------------------------------------------- hipslip calibrate
# ("%" of a percentage is % of the 100/100 condition; a difference of two such percentages is in percentage
# points, also "%")

define(
    F("condition", "", "str", "Teunissen et al. (2007) condition, '% body mass / % body weight' (e.g. 100/25)."),
    F("normalisation", "", "str", "How cost is normalised: per-stride, per-second or per-metre (positive work "
                                  "per stride, per second, per metre travelled)."),
    F("start", "", "int", "Which of the fit's starting points (1, 2, ...)."),
    F("chi_square", "1", "float", "Weighted sum of squares: sum of ((model - data) / uncertainty)^2."),
    F("degrees_of_freedom", "", "int", "Target points minus free parameters."),
    F("reduced_chi_square", "1", "float?", "chi_square / degrees_of_freedom (null without degrees of freedom)."),
    F("p_value", "1", "float?", "Probability of a chi_square at least this large if the model and the stated "
                                "uncertainties were right (null without degrees of freedom)."),
    F("evaluations", "", "int", "Gait-set evaluations of the fit."),
    F("verification_difference_percent", "%", "float", "Largest difference of the predictions of the optimum "
                                                       "re-solved from scratch and of the fit (percentage points)."),
    F("prediction_percent", "%", "float", "The fitted model's prediction, % of 100/100."),
    F("uncertainty_label", "", "str", "What the target's uncertainties are (e.g. mean ± s.e.m., n = 10 runners)."),
    F("stiffness_law", "", "str", "How the stiffness follows the condition: relative_stiffness (Krel fixed) or "
                                  "stiffness (k fixed)."),
    F("free", "", "texts", "The free parameters, in fit order, by key (landing_angle_rad: the landing angle in "
                           "rad)."),
    F("units", "", "object", "The unit of every free and fixed parameter, by key."),
    F("values", "", "object", "The fitted value of every free parameter, by key (SI; the landing angle in rad as "
                              "landing_angle_rad)."),
    F("fixed", "", "object", "The value of every parameter held, by key."),
    F("standard_errors", "", "object", "The standard error of every free parameter, by key (its unit)."),
    F("confidence_intervals_95", "", "object", "The 95 % interval [low, high] of every free parameter, by key "
                                               "(linearised)."),
    F("covariance", "", "list", "Covariance of the free parameters, in fit order (their units squared)."),
    F("max_gait_residual", "1", "float", "Largest residual of the optimum's re-solved gaits."),
    F("value_percent", "%", "float", "The measured value, % of the reference condition."),
    F("uncertainty_percent", "%", "float", "Its uncertainty (percentage points)."),
    F("difference_percent", "%", "float", "prediction minus value (percentage points)."),
    F("normalised_residual", "1", "float", "(prediction - value) / uncertainty."),
    F("quantity", "", "str", "The measured quantity the point gives (positive work or a timing measure)."),
)
register(Schema(
    "calibration_point", "calibration.points", "One target point against the fitted model.",
    use("condition", "quantity", "value_percent", "uncertainty_percent", "prediction_percent",
        "difference_percent", "normalised_residual")))
register(Schema(
    "calibration", "hipslip calibrate --json, CalibrationResult.to_dict()",
    "A verified fit of free parameters to measured data: the optimum re-solved from scratch, its covariance "
    "and goodness of fit.",
    use("kind", F("target", "", "str", "The measured data fitted (a calibration target's name)."),
        "uncertainty_label", "normalisation", "stiffness_law", "free", "units", "values", "fixed",
        "standard_errors", "confidence_intervals_95", "covariance", "chi_square", "degrees_of_freedom",
        "reduced_chi_square", "p_value",
        F("rows", "", "objects", "Every target point against the fit, one row each.", schema="calibration_point"),
        F("start", "", "object", "The starting value of every free parameter, by key."),
        F("iterations", "", "int", "Levenberg-Marquardt iterations."), "evaluations",
        "verification_difference_percent", "max_gait_residual", "speed", "wall_time", "landing_angle_deg",
        "model", F("model_parameters", "", "object", "The model's own parameters the fit held, by name (units: "
                   "the model's parameter_specs); only with 'model'.", optional=True),
        F("accepted", "", "bool", "hipslip calibrate --json: whether the data accept the fit (false: the best fit "
                                  "misses the target by far more than its uncertainty; exit 1)", optional=True),
        F("rejected_because", "", "str", "hipslip calibrate --json, a fit not accepted: why (the line on stderr's "
                                         "reason)", optional=True),
        "provenance", optional=("landing_angle_deg", "model"))))

# --------------------------------------------------------------------------- a failed command (--json)

register(Schema(
    "error", "any command's --json when it fails (exit 1 or 2), beside its one line on stderr",
    "Why a command gave no result, made from the error's type and fields (as its line on stderr is).",
    use("kind",
        F("error_type", "", "str", "The error's type name (hipslip_casadi.exceptions, e.g. NonConvergenceError, "
                                   "ParameterError; UsageError for a command line the parser refused)."),
        F("message", "", "str", "The one line on stderr."),
        F("exit_code", "", "int", "The command's exit code (1: no verified result, 2: invalid input)."),
        F("tried", "", "str", "What was attempted (method, start point, continuation steps); empty when not "
                              "known."),
        F("best_residual", "1", "float?", "The smallest max-norm residual of the gait equations seen (null when "
                                          "none was finite or the error has none)."),
        F("remedy", "", "str?", "What to try next, the kind of hipslip_casadi.exceptions.Remedy (closer_start, "
                                "raise_max_iter, other_method, finer_steps); null when there is none."),
        "condition",
        F("best", "", "object?", "The best point the failure reached, when it has one: a calibration's "
                                 "{chi_square, values} (values by key, SI, landing_angle_rad in rad), a continuation's "
                                 "last verified gait (schema gait); null otherwise."),
        "provenance", optional=("condition",))))
