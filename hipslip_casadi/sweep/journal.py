"""The resumable, append-only journal of a sweep: packed records in sealed blocks, written with a lock and group
commit, read back.

A journal is a cache of candidates, never of results: the runner verifies every journaled gait again before it
publishes it (:mod:`hipslip_casadi.sweep`, "Resumability"). What this module guarantees is that what it reads
back is what was written, or a clear refusal.

Layout (little-endian), format :data:`FORMAT`:

* the file head: :data:`MAGIC` and the format number (``<8sI``);
* blocks, one per ``write`` call. A block is its head (``b"BLCK"``, its sequence number from 0, its number of
  records, its payload's length: ``<4sIII``), 8 bytes of the SHA-256 of the previous block's digest and the
  head (the *head check*: a damaged length is damage, not a torn write), the payload, and the SHA-256 of the
  previous block's digest, the head and the payload (the *seal*; the first block chains from the SHA-256 of the
  file head). Chained, the seals also refuse a block dropped, repeated or moved from elsewhere.
* Block 0 holds the header, as JSON: the spec hash, the versions and the fingerprint of the gait code
  (:func:`code_fingerprint`), so a journal is resumed only by the same code. Every later block holds the
  point records of one finished task (:func:`pack_record`): flags (ok, retry, replaces, walking), the numbers
  as packed float64 (the id, the warm start, the solve time, the retry's round and attempts, every number of
  the gait: its parameters, its fields in :class:`~hipslip_casadi.gait.GaitResult`'s order (a walking step's,
  flagged, in :class:`~hipslip_casadi.gait.WalkingGait`'s), tuples by length and width, its verification),
  and its text (failure type and reason; the solver, status and verification
  method; the names of the model's extra parameters) as UTF-8.

:func:`read_journal` reads a journal back. A torn tail (a power cut during the last write: a block whose end
is past the end of the file, fewer bytes than a block head, or only zero bytes) is dropped, and its points are
solved again: an interrupted write loses at most its own block, never an earlier one. Anything else that is
not a sealed, well-formed block of well-formed records makes it refuse the journal with one "corrupted"
message naming the block. The seal is unkeyed, a checksum and not a signature: an edited block sealed again
reads back, and what keeps such an edit out of the results is the verification on resume. A journal of an
older hipslip_casadi (JSON lines, ``journal.jsonl``) is refused with what to do.
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import hashlib
import json
import math
import os
import struct
import time
from pathlib import Path
from typing import Optional, Union

import numpy as np

from .. import __version__
from ..exceptions import ParameterError, SweepError
from ..gait import GaitEquations, GaitResult, ModelCheck, WalkingCheck, WalkingEquations, WalkingGait
from ..model import SpringMassWalking
from ..gait.options import GaitOptions
from ..parameters import Parameters

FSYNC_INTERVAL = 0.1  # s between journal fsyncs (group commit)

#: The first bytes of a journal file.
MAGIC = b"HSJOURNL"
#: The journal's layout: 1 and 2 were JSON lines (2: each sealed with its SHA-256), 3 packed records in sealed
#: blocks. (The spec hash holds :data:`~hipslip_casadi.sweep.spec.JOURNAL_FORMAT`, 2, unchanged: published
#: results record their spec hash.)
FORMAT = 3
_FILE_HEAD = struct.Struct("<8sI")
_BLOCK_HEAD = struct.Struct("<4sIII")  # b"BLCK", sequence number, records, payload bytes
_BLOCK_MAGIC = b"BLCK"
_HEAD_CHECK = 8  # bytes of the head check
_SEAL = 32  # bytes of the seal (a SHA-256 digest)
_RECORD_HEAD = struct.Struct("<BHH")  # flags, float64 numbers, texts
_OK, _RETRY, _REPLACES = 1, 2, 4  # record flags

#: The fields of a point record (a dict, as the runner holds it), besides ``type``.
POINT_FIELDS = ("id", "status", "failure_type", "failure_reason", "warm_start", "gait", "solve_time")
#: The optional field of a point recovered by a retry (the sweep's second pass over its failures):
#: ``{"round": r, "attempts": n}``, the retry round (from 1) and the starts tried, the winning one included.
#: Such a record follows the point's failed record in the journal and replaces it.
RETRY_FIELD = "retry"

# --------------------------------------------------------------------------- records


class _Corrupt(ValueError):
    """A block or record that is not sealed and well-formed (the reason; the caller adds where)."""


_PARAMETER_FIELDS = tuple(f.name for f in dataclasses.fields(Parameters))
_CORE_PARAMETERS = tuple(k for k in _PARAMETER_FIELDS if k != "extra")
_WALKING = 8  # record flag: the gait is a walking step's (a WalkingGait, :data:`_LAYOUTS`)


def _type_name(field):
    """The kind of a gait field its record is packed by: its annotation, a tuple's (``Tuple[...]``) as
    ``"tuple"``, an optional int's (the iterations) as ``"object"`` and the verification's as ``"check"``."""
    name = field.type if isinstance(field.type, str) else getattr(field.type, "__name__", str(field.type))
    if name.startswith("Tuple["):
        return "tuple"
    if name in ("ModelCheck", "WalkingCheck"):
        return "check"
    return "object" if name == "Optional[int]" else name


def _layout(kinds):
    """The gait fields as steps of the packed layout, in field order: ("floats", names) for a run of float
    fields (packed one after another), else (kind, name)."""
    steps = []
    for name, kind in kinds:
        if kind == "float" and steps and steps[-1][0] == "floats":
            steps[-1] = ("floats", steps[-1][1] + (name,))
        else:
            steps.append(("floats", (name,)) if kind == "float" else (kind, name))
    return tuple(steps)


@dataclasses.dataclass(frozen=True)
class _GaitLayout:
    """How the journal packs the gaits of one result class (:class:`~hipslip_casadi.gait.GaitResult`, a
    stance-flight gait; :class:`~hipslip_casadi.gait.WalkingGait`, a walking step): its fields in order, read
    from the dataclass, and its verification's (the method as text, the numbers, then the tuples)."""

    gait: type
    check: type
    flag: int

    @functools.cached_property
    def fields(self):
        return tuple(f.name for f in dataclasses.fields(self.gait))

    @functools.cached_property
    def record_fields(self):
        return tuple(n for n in self.fields if n != "equations")

    @functools.cached_property
    def types(self):
        return {f.name: _type_name(f) for f in dataclasses.fields(self.gait)}

    @functools.cached_property
    def steps(self):
        return _layout(tuple((n, self.types[n]) for n in self.record_fields))

    @functools.cached_property
    def check_fields(self):
        return tuple(f.name for f in dataclasses.fields(self.check))

    @functools.cached_property
    def check_tuples(self):
        return tuple(f.name for f in dataclasses.fields(self.check) if _type_name(f) == "tuple")

    @functools.cached_property
    def check_numbers(self):
        return tuple(k for k in self.check_fields if k != "method" and k not in self.check_tuples)

    @functools.cached_property
    def texts(self):
        """Texts of a gait's record (its ``str`` fields and the verification's method), before the extra
        parameters' names."""
        return sum(kind == "str" for kind in self.types.values()) + 1

    def build_check(self, d):
        """The verification of record ``d`` (a dict of :attr:`check_fields`)."""
        return self.check(**{k: tuple(float(x) for x in v) if k in self.check_tuples else v for k, v in d.items()})


#: The gait layouts by result class; the flag marks a record of the second.
_LAYOUTS = {GaitResult: _GaitLayout(GaitResult, ModelCheck, 0),
            WalkingGait: _GaitLayout(WalkingGait, WalkingCheck, _WALKING)}
_RUNNING_LAYOUT = _LAYOUTS[GaitResult]


def _layout_of_equations(equations):
    """The layout of the gaits of ``equations`` (None: the paper's)."""
    return _LAYOUTS[WalkingGait] if isinstance(equations, WalkingEquations) else _RUNNING_LAYOUT


def _layout_of_record(d):
    """The layout whose fields ``d`` (a :func:`gait_record`) has; _Corrupt if none."""
    for layout in _LAYOUTS.values():
        if set(d) == set(layout.record_fields):
            return layout
    raise _Corrupt("the gait record has fields that match neither GaitResult nor WalkingGait")


def gait_record(g: Union[GaitResult, WalkingGait]) -> dict:
    """The journal's record of ``g``: its dataclass fields by name, read back by :func:`gait_from_record`.

    This is the journal's own format, not the flat dict of :meth:`GaitResult.to_dict` (the
    schema's, for users): it holds every field exactly, so a resumed sweep rebuilds the same
    GaitResult (or WalkingGait, a walking step). The ``equations`` are left out (the sweep's, stated once in its
    spec), the parameters are a dict (``extra`` only when given), the verification its ``to_dict``.
    Built field by field, without the deep copies of ``dataclasses.asdict`` (one record a point).
    """
    d = {}
    for name in _LAYOUTS[type(g)].fields:
        v = getattr(g, name)
        if name == "equations":  # the sweep's, stated once in its spec
            continue
        if name == "parameters":
            extra = v.extra
            v = {k: getattr(v, k) for k in _PARAMETER_FIELDS if k != "extra"}
            if extra:  # as Parameters.to_dict: a dict, only when given
                v["extra"] = dict(extra)
        elif name == "verification":
            v = v.to_dict()
        elif isinstance(v, tuple):
            v = [list(x) if isinstance(x, tuple) else x for x in v]
        d[name] = v
    return d


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_json_value(name, kind, v):
    """ValueError unless ``v`` (parsed JSON) has the type of gait field ``name`` (``kind``: its annotation)."""
    if kind == "float":
        ok = _is_number(v)
    elif kind == "bool":
        ok = isinstance(v, bool)
    elif kind == "int":
        ok = isinstance(v, int) and not isinstance(v, bool)
    elif kind == "str":
        ok = isinstance(v, str)
    elif kind == "tuple":  # numbers, or pairs of numbers (multipliers)
        ok = isinstance(v, list) and all(
            _is_number(x) or (isinstance(x, list) and all(_is_number(y) for y in x)) for x in v)
    else:  # Parameters (checked where built), "object" (iterations: int or None) and any other annotation
        ok = True
    if not ok:
        raise _Corrupt(f"gait field {name} has the wrong type ({type(v).__name__})")


def gait_from_record(d, equations=None) -> Union[GaitResult, WalkingGait]:
    """Rebuild a GaitResult (a WalkingGait for walking equations) from :func:`gait_record` (floats round-trip
    exactly).

    Parameters
    ----------
    d : dict
        The parsed JSON of a :func:`gait_record`.
    equations : GaitEquations or WalkingEquations, optional
        The sweep's gait equations, stored in the result (the record must be of their gaits); default None:
        the paper's for a stance-flight record, :class:`~hipslip_casadi.model.SpringMassWalking`'s for a walking
        step's.

    Raises
    ------
    ValueError
        ``d`` is not such a dict (fields missing, extra or of the wrong type).
    """

    def tup(v):
        return tuple(tup(x) for x in v) if isinstance(v, list) else v

    if not isinstance(d, dict):
        raise _Corrupt("the gait is not a JSON object")
    layout = _layout_of_record(d) if equations is None else _layout_of_equations(equations)
    names = set(layout.record_fields)
    if set(d) != names:
        raise _Corrupt(f"the gait record has fields {sorted(set(d) ^ names)} that do not match "
                       f"{layout.gait.__name__}")
    for name, kind in layout.types.items():
        if name != "equations":
            _check_json_value(name, kind, d[name])
    p = d["parameters"]
    core = set(_CORE_PARAMETERS)
    if not isinstance(p, dict) or set(p) - {"extra"} != core or not all(
            _is_number(p[k]) for k in core):
        raise _Corrupt("the gait's parameters are not those of Parameters")
    if "extra" in p and not (isinstance(p["extra"], dict) and p["extra"] and all(
            isinstance(k, str) and _is_number(v) for k, v in p["extra"].items())):
        raise _Corrupt("the gait's model parameters are not a dict of names to numbers")
    try:
        params = Parameters(**p)
    except (TypeError, ValueError) as err:  # ParameterError is a ValueError
        raise _Corrupt(f"the gait's parameters are invalid ({err})") from None
    check = d["verification"]
    if not (isinstance(check, dict) and set(check) == set(layout.check_fields) and isinstance(check["method"], str)
            and all(_is_number(check[k]) for k in layout.check_numbers)
            and all(isinstance(check[k], list) and all(_is_number(v) for v in check[k])
                    for k in layout.check_tuples)):
        raise _Corrupt(f"the gait's verification record is not a {layout.check.__name__}")
    if equations is None:
        equations = GaitEquations() if layout is _RUNNING_LAYOUT else WalkingEquations(SpringMassWalking())
    fields = {k: tup(v) for k, v in d.items() if k not in ("parameters", "verification")}
    return layout.gait(parameters=params, verification=layout.build_check(check), equations=equations, **fields)


def _put_tuple(nums, v):
    """Append a tuple field (numbers, or pairs of numbers) as its length, width and values."""
    if v and isinstance(v[0], list):
        nums += (len(v), 2)
        for x in v:
            if len(x) != 2:
                raise ValueError("a tuple field of pairs holds an element that is not a pair")
            nums += x
    else:
        nums += (len(v), 1)
        nums += v


def pack_record(rec: dict, *, replaces: bool = False) -> bytes:
    """The packed bytes of a point record (its numbers float64, its text UTF-8), read back by :func:`read_journal`.

    Parameters
    ----------
    rec : dict
        A point record as the sweep's tasks build it: :data:`POINT_FIELDS`, ``type`` and, for a recovered
        point, :data:`RETRY_FIELD`; a success's ``gait`` is a :func:`gait_record`.
    replaces : bool
        Mark the record as replacing the point's earlier record (:func:`needs_replacement`); default False.
    """
    ok = rec["status"] == "ok"
    warm = rec["warm_start"]
    nums = [rec["id"], math.nan if warm is None else warm, rec["solve_time"]]
    flags = (_OK if ok else 0) | (_REPLACES if replaces else 0)
    retry = rec.get(RETRY_FIELD)
    if retry is not None:
        flags |= _RETRY
        nums += (retry["round"], retry["attempts"])
    if not ok:
        texts = [rec["failure_type"], rec["failure_reason"]]
    else:
        g = rec["gait"]
        layout = _layout_of_record(g)
        flags |= layout.flag
        p = g["parameters"]
        extra = p.get("extra", {})
        nums += [p[k] for k in _CORE_PARAMETERS]
        nums.append(len(extra))
        nums += extra.values()
        texts = []
        for kind, name in layout.steps:
            if kind == "floats":
                nums += [g[n] for n in name]
            elif kind == "str":
                texts.append(g[name])
            elif kind == "tuple":
                _put_tuple(nums, g[name])
            elif kind == "check":
                v = g[name]
                texts.append(v["method"])
                nums += [v[k] for k in layout.check_numbers]
                for k in layout.check_tuples:
                    _put_tuple(nums, v[k])
            elif kind != "Parameters":  # int, bool; iterations: an int or None; the energy: a float or None
                v = g[name]
                nums.append(math.nan if v is None else v)
        texts += extra
    encoded = [t.encode("utf-8") for t in texts]
    return b"".join((_RECORD_HEAD.pack(flags, len(nums), len(encoded)),
                     struct.pack(f"<{len(encoded)}I{len(nums)}d", *map(len, encoded), *nums), *encoded))


def replacement(packed: bytes) -> bytes:
    """A record of :func:`pack_record` marked as replacing the point's earlier record.

    Parameters
    ----------
    packed : bytes
        The record, as :func:`pack_record` made it.
    """
    return bytes((packed[0] | _REPLACES,)) + packed[1:]


def _int(v):
    """An integral float as an int (anything else as it is: the record's checks refuse it)."""
    return int(v) if math.isfinite(v) and v.is_integer() else v


_FEWER = "a record holds fewer numbers than its layout needs"


def _tuple_at(nums, i, n):
    """(the tuple field at ``nums[i]`` (its length, width and values: :func:`_put_tuple`), the index after it)."""
    if i + 2 > n:
        raise _Corrupt(_FEWER)
    count, width = nums[i], nums[i + 1]
    if not (count >= 0 and count.is_integer() and width in (1, 2)) or (count == 0 and width != 1):
        raise _Corrupt("a record's tuple field has an impossible length or width")
    i += 2
    j = i + int(count * width)
    if j > n:
        raise _Corrupt(_FEWER)
    v = nums[i:j]
    return (list(v) if width == 1 else [list(v[k:k + 2]) for k in range(0, len(v), 2)]), j


def _unpack_record(buf, o):
    """(record dict, whether it replaces the point's earlier record, offset after it) of the record at ``o``.

    The numbers are read in the layout's order by one index into them (no object a record: the parent reads
    every record of a sweep back for its rows)."""
    try:
        flags, n_nums, n_texts = _RECORD_HEAD.unpack_from(buf, o)
        o += _RECORD_HEAD.size
        values = struct.unpack_from(f"<{n_texts}I{n_nums}d", buf, o)
    except struct.error:
        raise _Corrupt("a record runs past the end of its block") from None
    o += 4 * n_texts + 8 * n_nums
    texts = []
    for n in values[:n_texts]:
        if o + n > len(buf):
            raise _Corrupt("a record's text runs past the end of its block")
        try:
            texts.append(str(buf[o:o + n], "utf-8"))
        except UnicodeDecodeError:
            raise _Corrupt("a record's text is not UTF-8") from None
        o += n
    if flags & ~(_OK | _RETRY | _REPLACES | _WALKING):
        raise _Corrupt(f"a record has unknown flags {flags:#x}")
    nums = values[n_texts:]
    n = len(nums)
    if n < 3:
        raise _Corrupt(_FEWER)
    pid, warm, solve_time = nums[:3]
    i = 3
    rec = {"type": "point", "id": _int(pid), "status": "ok" if flags & _OK else "failed",
           "failure_type": "", "failure_reason": "", "warm_start": None if math.isnan(warm) else _int(warm),
           "gait": None, "solve_time": solve_time}
    if flags & _RETRY:
        if i + 2 > n:
            raise _Corrupt(_FEWER)
        r, attempts = nums[i:i + 2]
        i += 2
        rec[RETRY_FIELD] = {"round": _int(r), "attempts": _int(attempts)}
    if flags & _OK:
        layout = _LAYOUTS[WalkingGait] if flags & _WALKING else _RUNNING_LAYOUT
        text = iter(texts)
        j = i + len(_CORE_PARAMETERS)
        if j + 1 > n:
            raise _Corrupt(_FEWER)
        p = dict(zip(_CORE_PARAMETERS, nums[i:j]))
        n_extra = _int(nums[j])
        i = j + 1
        if not isinstance(n_extra, int) or n_extra < 0:
            raise _Corrupt("a record's count of model parameters is not a count")
        if i + n_extra > n:
            raise _Corrupt(_FEWER)
        extra = nums[i:i + n_extra]
        i += n_extra
        if len(texts) != layout.texts + n_extra:
            raise _Corrupt("a record holds another number of texts than its layout needs")
        g = {}
        for kind, name in layout.steps:
            if kind == "floats":
                j = i + len(name)
                if j > n:
                    raise _Corrupt(_FEWER)
                g.update(zip(name, nums[i:j]))
                i = j
            elif kind == "str":
                g[name] = next(text)
            elif kind == "tuple":
                g[name], i = _tuple_at(nums, i, n)
            elif kind == "Parameters":
                g[name] = p
            elif kind == "check":
                check = {"method": next(text)}
                j = i + len(layout.check_numbers)
                if j > n:
                    raise _Corrupt(_FEWER)
                check.update(zip(layout.check_numbers, nums[i:j]))
                i = j
                for k in layout.check_tuples:
                    check[k], i = _tuple_at(nums, i, n)
                g[name] = {k: check[k] for k in layout.check_fields}
            else:
                if i >= n:
                    raise _Corrupt(_FEWER)
                v = nums[i]
                i += 1
                if kind == "bool":
                    v = bool(v) if v in (0.0, 1.0) else v
                elif kind in ("int", "object"):
                    v = None if kind == "object" and math.isnan(v) else _int(v)
                elif kind == "Optional[float]":  # a gait's target energy: None for a gait of given speed
                    v = None if math.isnan(v) else v
                g[name] = v
        if n_extra:
            p["extra"] = dict(zip(text, extra))
        rec["gait"] = g
    else:
        if len(texts) != 2:
            raise _Corrupt("a failure's record does not hold its failure type and reason")
        rec["failure_type"], rec["failure_reason"] = texts
    if i != n:
        raise _Corrupt("a record holds more numbers than its layout needs")
    return rec, bool(flags & _REPLACES), o


def unpack_record(packed: bytes) -> dict:
    """The point record of :func:`pack_record`'s bytes, checked as :func:`read_journal` checks it; ValueError if
    it is not one.

    Parameters
    ----------
    packed : bytes
        One record, as :func:`pack_record` (or :func:`replacement`) made it.
    """
    rec, _, end = _unpack_record(packed, 0)
    if end != len(packed):
        raise _Corrupt(f"{len(packed) - end} bytes follow the record")
    _check_point(rec)
    return rec


def _check_point(rec, equations=None):
    """A decoded point record: its values; returns its GaitResult (None for a failure)."""
    pid = rec["id"]
    if not (isinstance(pid, int) and pid >= 0):
        raise _Corrupt(f"point id {pid!r} is not a non-negative integer")
    ws = rec["warm_start"]
    if not (ws is None or (isinstance(ws, int) and ws >= 0)):
        raise _Corrupt(f"point {pid}: warm_start {ws!r} is not a point id")
    if not (math.isfinite(rec["solve_time"]) and rec["solve_time"] >= 0):
        raise _Corrupt(f"point {pid}: solve_time {rec['solve_time']!r} is not a time")
    if RETRY_FIELD in rec:
        r = rec[RETRY_FIELD]
        if not (rec["status"] == "ok" and all(isinstance(v, int) and v >= 1 for v in r.values())):
            raise _Corrupt(f"point {pid}: its retry record is not a success with a round and attempts >= 1")
    if rec["status"] == "failed":
        if not rec["failure_type"]:
            raise _Corrupt(f"point {pid} has status failed but no failure type")
        return None
    try:
        return gait_from_record(rec["gait"], equations)
    except _Corrupt as err:
        raise _Corrupt(f"point {pid}: {err}") from None


def _worker_versions():
    """(hipslip_casadi, CasADi) versions of this process: in the journal header, compared on Dask workers."""
    import casadi

    return __version__, casadi.__version__


#: The modules and packages whose code computes and verifies a gait (hipslip_casadi/<name>): their source is in
#: the fingerprint.
GAIT_CODE = ("dynamics.py", "parameters.py", "model", "gait", "backends")


def _fingerprint(files, casadi_version):
    """SHA-256 (hex) over the names and bytes of ``files`` (paths; a folder: its ``.py`` files, recursively, sorted)
    and the CasADi version."""
    h = hashlib.sha256()
    h.update(f"casadi {casadi_version}\n".encode())
    for path in files:
        path = Path(path)
        for f in (sorted(path.rglob("*.py")) if path.is_dir() else [path]):
            data = f.read_bytes()
            h.update(f"{f.relative_to(path.parent)} {len(data)}\n".encode())
            h.update(data)
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Fingerprint of the code that computes the gaits: a hash of the :data:`GAIT_CODE` sources and the CasADi version.

    Stored in the journal header; a journal written by other code (another
    commit, an edited solver, another CasADi) is not resumed, because its
    points were verified by that code. The package version alone does not
    change between commits.
    """
    import casadi

    root = Path(__file__).resolve().parents[1]
    return _fingerprint([root / name for name in GAIT_CODE], str(getattr(casadi, "__version__")))


def worker_identity() -> tuple:
    """(hipslip_casadi version, CasADi version, :func:`code_fingerprint`) of this process, compared on Dask workers."""
    return (*_worker_versions(), code_fingerprint())


# --------------------------------------------------------------------------- the journal

# --------------------------------------------------------------------------- the journal


def journal_path(out_dir) -> Path:
    """Path of the journal of an unfinished sweep in ``out_dir``."""
    return Path(out_dir) / ".partial" / "journal.bin"


#: The name of the JSON-lines journal of hipslip_casadi before the binary one (refused, with what to do).
LEGACY_NAME = "journal.jsonl"


def _legacy(path):
    return ParameterError(
        f"journal {str(path)!r} is a JSON-lines journal of an earlier hipslip_casadi (this version writes a binary "
        f"journal, format {FORMAT}): finish that sweep with the version that wrote it, or delete its .partial "
        "folder to start over (its points are then solved again)")


def _corrupted(path, block, at, reason):
    return ParameterError(f"journal {str(path)!r} is corrupted (block {block} at byte {at}: {reason}); "
                          "delete its .partial folder to start over")


_HEADER_FIELDS = ("format", "spec_hash")  # required; the versions and fingerprint are compared on opening


def _first_digest(file_head):
    return hashlib.sha256(file_head).digest()


def _seal_block(prev, seq, payload, n):
    """The bytes of block ``seq`` holding ``n`` records in ``payload``, chained to the digest ``prev``; and its
    digest (the next block's ``prev``)."""
    head = _BLOCK_HEAD.pack(_BLOCK_MAGIC, seq, n, len(payload))
    h = hashlib.sha256(prev)
    h.update(head)
    check = h.copy().digest()[:_HEAD_CHECK]
    h.update(payload)
    digest = h.digest()
    return b"".join((head, check, payload, digest)), digest


@dataclasses.dataclass
class _Scan:
    """What :func:`_scan` read: the header and where writing goes on; the point records went to its sink."""

    header: Optional[dict] = None
    end: int = 0  # bytes of whole blocks (a torn tail after them is dropped)
    digest: bytes = b""  # the last whole block's digest
    blocks: int = 0


class _Records:
    """The sink of :func:`read_journal`: every point's latest record (and GaitResult) by point id, in memory."""

    def __init__(self):
        self.records, self.results = {}, {}

    def previous(self, pid):
        """(ok, recovered by a retry) of the point's record read so far, or None."""
        rec = self.records.get(pid)
        return None if rec is None else (rec["status"] == "ok", RETRY_FIELD in rec)

    def add(self, rec, gait, offset, length):
        self.records[rec["id"]] = rec
        self.results[rec["id"]] = gait


#: Bytes read at a time where a journal is read in pieces (the zeros of a torn tail).
_CHUNK = 1 << 20


def _pread(fd, n, offset):
    """``n`` bytes of ``fd`` at ``offset`` (fewer only at the end of the file)."""
    parts, got = [], 0
    while got < n:
        b = os.pread(fd, n - got, offset + got)
        if not b:
            break
        parts.append(b)
        got += len(b)
    return b"".join(parts)


def _zeros_to(fd, start, size):
    """Whether bytes ``start`` to ``size`` of ``fd`` are all zero (read a chunk at a time)."""
    o = start
    while o < size:
        b = _pread(fd, min(_CHUNK, size - o), o)
        if not b or b.count(0) != len(b):
            return not b
        o += len(b)
    return True


def _scan(path, fd, sink, equations=None):
    """Read the journal ``path`` open as ``fd`` block by block (:class:`_Scan`): the point records go to ``sink``
    (``previous(id)`` and ``add(record, GaitResult or None, offset, length)``, :class:`_Records`); ParameterError if
    it is not a journal. One block is held at a time, never the whole file."""
    scan = _Scan()
    size = os.fstat(fd).st_size
    first = _pread(fd, _FILE_HEAD.size + _BLOCK_HEAD.size + _HEAD_CHECK, 0)
    if (len(first) < _FILE_HEAD.size + _BLOCK_HEAD.size + _HEAD_CHECK and MAGIC.startswith(first[:len(MAGIC)])
            or _zeros_to(fd, 0, size)):
        return scan  # empty, or torn during its first write (zeros: the size written, not the data): no header
    magic, version = _FILE_HEAD.unpack_from(first) if len(first) >= _FILE_HEAD.size else (first, None)
    if magic != MAGIC:
        if first[:1] == b"{":
            raise _legacy(path)
        raise _corrupted(path, 0, 0, "the file does not start as a hipslip_casadi journal")
    if version != FORMAT:
        raise ParameterError(f"journal {str(path)!r} has format {version}, this version reads format {FORMAT}: "
                             "delete its .partial folder to start over")
    prev = _first_digest(first[:_FILE_HEAD.size])
    o, k = _FILE_HEAD.size, 0
    while o < size:
        head_end = o + _BLOCK_HEAD.size + _HEAD_CHECK
        if head_end > size:
            break  # a torn last block: fewer bytes than its head
        both = _pread(fd, _BLOCK_HEAD.size + _HEAD_CHECK, o)
        head = both[:_BLOCK_HEAD.size]
        h = hashlib.sha256(prev)
        h.update(head)
        if h.copy().digest()[:_HEAD_CHECK] != both[_BLOCK_HEAD.size:]:
            if _zeros_to(fd, o, size):
                break  # a torn last block: zeros (the size written, not the data, before a power cut)
            raise _corrupted(path, k, o, "its head fails its checksum (damaged on disk, or not this journal's)")
        magic, seq, n, length = _BLOCK_HEAD.unpack(head)
        if magic != _BLOCK_MAGIC or seq != k:
            raise _corrupted(path, k, o, f"its head is not block {k}'s")
        end = head_end + length + _SEAL
        if end > size:
            break  # a torn last block: the write stopped before its end
        body = _pread(fd, length + _SEAL, head_end)
        h.update(memoryview(body)[:length])
        digest = h.digest()
        if digest != body[length:]:
            raise _corrupted(path, k, o, "it fails its checksum (edited or damaged on disk)")
        try:
            if k == 0:
                scan.header = _read_header(body[:length], n)
            else:
                _read_points(body[:length], n, sink, equations, head_end)
        except _Corrupt as err:
            raise _corrupted(path, k, o, err) from None
        prev, o, k = digest, end, k + 1
        scan.end, scan.digest, scan.blocks = o, digest, k
    return scan


def _read_header(payload, n):
    try:
        header = json.loads(payload) if n == 0 else None
    except (ValueError, RecursionError):  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        header = None
    if not (isinstance(header, dict) and header.get("type") == "header" and set(_HEADER_FIELDS) <= set(header)):
        raise _Corrupt("the first block is not a journal header")
    if header["format"] != FORMAT:
        raise _Corrupt(f"its header says format {header['format']!r}, its file head {FORMAT}")
    return header


def _read_points(payload, n, sink, equations, at=0):
    """Read the ``n`` point records of a block's ``payload`` (at byte ``at`` of the file) into ``sink``."""
    o = 0
    for _ in range(n):
        start = o
        rec, replaces, o = _unpack_record(payload, o)
        gait = _check_point(rec, equations)
        pid = rec["id"]
        before = sink.previous(pid)
        if replaces and before is None:
            raise _Corrupt(f"point {pid} replaces a record the journal does not hold")
        if before is not None and not replaces and not (RETRY_FIELD in rec and (not before[0] or before[1])):
            raise _Corrupt(f"point {pid} is journaled twice")  # a retry replaces a failure
        sink.add(rec, gait, at + start, o - start)
    if o != len(payload):
        raise _Corrupt(f"the block holds {len(payload) - o} bytes after its {n} records")


def read_journal(path, *, gaits=False, equations=None):
    """(header, {point id: record}) of a journal; with ``gaits=True`` also {point id: GaitResult or None}.

    A torn tail (a power cut during the last write) is ignored; its points are solved again. Every other
    block must be sealed and chained: the header first, then well-formed point records with distinct ids (a
    point recovered by a retry, :data:`RETRY_FIELD`, has its failure's record first: the retry's replaces it;
    a record written by :func:`replacement` replaces the point's earlier one).

    Parameters
    ----------
    path : str or Path
        The journal file (:func:`journal_path`).
    gaits : bool
        Also rebuild each success's GaitResult (:func:`gait_from_record`); default False.
    equations : GaitEquations, optional
        The sweep's gait equations, for the rebuilt GaitResults; default the paper's.

    Raises
    ------
    ParameterError
        The journal cannot be read, is of another format (a JSON-lines journal of an earlier version
        included), or is corrupted: a block failing its head check or its seal, out of its place, or holding
        a malformed record (numbers or text its layout does not hold, a non-integer id, a failure without a
        failure type, a gait that is not a GaitResult's ...) or a duplicate; one line naming the journal, the
        block and the reason.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as err:
        raise ParameterError(f"journal {str(path)!r} cannot be read ({err.strerror or type(err).__name__})") from None
    sink = _Records()
    try:
        scan = _scan(path, fd, sink, equations)
    except OSError as err:
        raise ParameterError(f"journal {str(path)!r} cannot be read ({err.strerror or type(err).__name__})") from None
    finally:
        os.close(fd)
    if scan.header is None:
        raise ParameterError(f"journal {str(path)!r} has no header; delete its .partial folder to start over")
    return (scan.header, sink.records, sink.results) if gaits else (scan.header, sink.records)


def journaled_points(path) -> int:
    """Points held by the journal at ``path``, counted from its blocks' heads and its records' ids without
    checking the seals: quick, for a message (an interrupted sweep's); 0 if there is no journal or it is not one.
    Read a block at a time.

    Parameters
    ----------
    path : str or Path
        The journal file (:func:`journal_path`).
    """
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return 0
    ids = set()
    try:
        size = os.fstat(fd).st_size
        if _pread(fd, len(MAGIC), 0) != MAGIC:
            return 0
        o = _FILE_HEAD.size
        while o + _BLOCK_HEAD.size + _HEAD_CHECK <= size:
            _, seq, n, length = _BLOCK_HEAD.unpack(_pread(fd, _BLOCK_HEAD.size, o))
            r, o = o + _BLOCK_HEAD.size + _HEAD_CHECK, o + _BLOCK_HEAD.size + _HEAD_CHECK + length + _SEAL
            if o > size:
                break  # a torn last block
            data, r = _pread(fd, length, r) if seq else b"", 0
            for _ in range(n if seq else 0):  # block 0 is the header
                _, n_nums, n_texts = _RECORD_HEAD.unpack_from(data, r)
                lens = struct.unpack_from(f"<{n_texts}I", data, r + _RECORD_HEAD.size)
                ids.add(struct.unpack_from("<d", data, r + _RECORD_HEAD.size + 4 * n_texts)[0])
                r += _RECORD_HEAD.size + 4 * n_texts + 8 * n_nums + sum(lens)
    except (struct.error, OSError):  # not a journal past here: what was counted
        pass
    finally:
        os.close(fd)
    return len(ids)


class JournalIndex:
    """Where each point's latest record is in a journal file, by point id: arrays of the grid's size, not the
    records (the sink :class:`Journal` reads an existing journal into, and keeps up to date as it appends).

    Parameters
    ----------
    size : int
        Points of the grid; a record of an id outside ``[0, size)`` is refused (ParameterError).
    path : Path
        The journal, named in messages.
    check : callable, optional
        ``check(record)`` on every record read from an existing journal (the runner's: the record belongs to
        this grid point); default none.
    """

    def __init__(self, size, path, check=None):
        self.size, self.path, self.check = size, path, check
        self.offset = np.full(size, -1, dtype=np.int64)  # -1: no record
        self.length = np.zeros(size, dtype=np.uint32)
        self.ok = np.zeros(size, dtype=bool)
        self.retry = np.zeros(size, dtype=bool)
        self.journaled = np.zeros(size, dtype=bool)  # held by the journal when it was opened
        self.recovered = {}  # id -> latest record, for the points whose latest record is a retry's recovery

        # the first record refused (outside the grid, or failing ``check``): raised once the whole journal has
        # been read, so that damage anywhere in it (or another sweep's header) is what is reported first
        self.error = None

    def _inside(self, pid):
        if 0 <= pid < self.size:
            return True
        if self.error is None:
            self.error = ParameterError(f"journal {str(self.path)!r} has point {pid} outside the grid; "
                                        "delete its .partial folder to start over")
        return False

    def previous(self, pid):
        """(ok, recovered by a retry) of point ``pid``'s latest record, or None without one."""
        if not self._inside(pid):
            return None
        return (bool(self.ok[pid]), bool(self.retry[pid])) if self.offset[pid] >= 0 else None

    def add(self, rec, gait, offset, length):
        """Index record ``rec`` (read from the journal, its GaitResult ``gait`` unused) at byte ``offset``,
        ``length`` bytes."""
        pid = rec["id"]
        if not self._inside(pid):
            return
        if self.check is not None and self.error is None:
            try:
                self.check(rec)
            except ParameterError as err:
                self.error = err
        self.journaled[pid] = True
        self.put(pid, rec["status"] == "ok", RETRY_FIELD in rec, offset, length)
        if RETRY_FIELD in rec:
            self.recovered[pid] = rec
        else:
            self.recovered.pop(pid, None)

    def put(self, pid, ok, retry, offset, length):
        """Point ``pid``'s latest record is at byte ``offset``, ``length`` bytes, a gait if ``ok``, a retry's
        recovery if ``retry``."""
        self.offset[pid], self.length[pid], self.ok[pid], self.retry[pid] = offset, length, ok, retry

    def __len__(self):
        return int((self.offset >= 0).sum())


class Journal:
    """Append-only journal: one sealed block per write, fsync at most every FSYNC_INTERVAL s.

    Opening it reads and checks an existing journal, a block at a time: same
    spec, versions and gait code, every record well-formed (and passing
    ``check``); a torn tail is cut. What it keeps of it is ``index``, a
    :class:`JournalIndex`: where each point's latest record is, not the
    records; :meth:`Journal.read` reads one back. A failed write (a full disk) is
    undone, so the journal never holds a partial block before a later one, and
    raised as SweepError.

    Parameters
    ----------
    path : str or Path
        The journal file (:func:`journal_path`); its folder is created if missing. Held under an exclusive
        ``flock`` while open (ParameterError if another sweep holds it). A JSON-lines journal of an earlier
        version in the same folder is refused (ParameterError saying what to do).
    spec : SweepSpec
        The sweep: an existing journal must have its spec hash (and these versions and gait code), a new one
        gets it in its header.
    command : str
        The command line, recorded in a new journal's header (and quoted when another sweep finds it).
    check : callable, optional
        ``check(record)`` on each record of an existing journal (ParameterError to refuse it); default none.
    """

    def __init__(self, path, spec, command, check=None):
        self.path = Path(path)
        self.dirty = False
        self.last_sync = time.monotonic()
        legacy = self.path.with_name(LEGACY_NAME)
        if legacy.exists():
            raise _legacy(legacy)
        folder_existed, existed = self.path.parent.is_dir(), self.path.exists()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        except OSError as err:
            raise SweepError(f"cannot create the journal {str(self.path)!r} ({err.strerror or err})") from None
        try:
            self._lock()  # before reading: a journal being written by another sweep is not read
            self.index = JournalIndex(spec.size, self.path, check)
            scan = _scan(self.path, self.fd, self.index, spec.equations)
            if scan.header is not None:
                self._check_existing(scan.header, spec)
            if self.index.error is not None:
                raise self.index.error
            self.digest, self.blocks = scan.digest, scan.blocks
            if scan.end != os.fstat(self.fd).st_size:  # a torn tail: cut it so the next block follows the last one
                os.ftruncate(self.fd, scan.end)
            self.end = scan.end
            if scan.header is None:  # a new journal (or only a torn header, killed at its first write)
                local = _worker_versions()
                header = {"type": "header", "format": FORMAT, "spec_hash": spec.spec_hash(),
                          "spec": spec.to_dict(), "hipslip_casadi": local[0], "casadi": local[1],
                          "code_fingerprint": code_fingerprint(), "command": command,
                          "created": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
                file_head = _FILE_HEAD.pack(MAGIC, FORMAT)
                block, digest = _seal_block(_first_digest(file_head), 0, json.dumps(header).encode(), 0)
                self._write_bytes(file_head + block)
                self.digest, self.blocks, self.end = digest, 1, len(file_head) + len(block)
                self.sync()
        except BaseException:
            os.close(self.fd)
            if not existed:  # leave no empty journal behind (an interrupt, a lock held by another sweep)
                remove_journal(self.path) if not folder_existed else _unlink(self.path)
            raise

    def _check_existing(self, header, spec):
        """ParameterError unless the existing journal's ``header`` is this sweep's, by these versions and gait
        code."""
        h = spec.spec_hash()
        if header.get("spec_hash") != h:
            raise ParameterError(
                f"{str(self.path.parent)!r} holds an unfinished different sweep (spec hash "
                f"{str(header.get('spec_hash'))[:12]}, this sweep {h[:12]}; its command: "
                f"{header.get('command')}); rerun that command to finish it, or use another --out, "
                "or delete the .partial folder to discard it"
            )
        versions, local = (header.get("hipslip_casadi"), header.get("casadi")), _worker_versions()
        if versions != local:
            raise ParameterError(
                f"the unfinished sweep in {str(self.path.parent)!r} was computed with hipslip_casadi "
                f"{versions[0]} / casadi {versions[1]}, this is {local[0]} / {local[1]}; "
                "finish it with those versions or delete the .partial folder"
            )
        fp = code_fingerprint()
        if header.get("code_fingerprint") != fp:
            raise ParameterError(
                f"the unfinished sweep in {str(self.path.parent)!r} was computed by different gait code "
                f"(code fingerprint {str(header.get('code_fingerprint'))[:12]}, this code {fp[:12]}), so its "
                "points cannot be resumed: delete the .partial folder or use a new --out"
            )

    def _lock(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ParameterError(f"another sweep is writing {str(self.path)!r} right now") from None

    def _write_bytes(self, data):
        """One ``write`` call: a killed process leaves whole blocks (or a torn last one after a power cut).

        A write that fails or is short (a full disk) is cut back to the
        previous size and raised as SweepError: the journal keeps whole blocks only.
        """
        size = os.fstat(self.fd).st_size
        try:
            n = os.write(self.fd, data)
            if n != len(data):
                raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (wrote {n} of {len(data)} bytes)")
        except OSError as err:
            try:
                os.ftruncate(self.fd, size)
            except OSError:  # pragma: no cover - a torn last block is dropped on resume anyway
                pass
            raise SweepError(f"cannot write the journal {str(self.path)!r} ({err.strerror or err}); "
                             "the finished points before this one are kept") from None
        self.dirty = True

    def append(self, records):
        """Append ``records`` as one sealed block, by one ``write`` call; fsync at most every FSYNC_INTERVAL s
        (group commit).

        Parameters
        ----------
        records : sequence of bytes
            Point records (:func:`pack_record`, :func:`replacement`); SweepError if the write fails (the
            journal is then as it was).
        """
        if not records:
            return
        block, digest = _seal_block(self.digest, self.blocks, b"".join(records), len(records))
        self._write_bytes(block)
        o = self.end + _BLOCK_HEAD.size + _HEAD_CHECK
        for packed in records:  # each point's latest record is now this one
            flags, _, n_texts = _RECORD_HEAD.unpack_from(packed)
            pid = int(struct.unpack_from("<d", packed, _RECORD_HEAD.size + 4 * n_texts)[0])
            if 0 <= pid < self.index.size:  # only the grid's points are indexed (a sweep appends no other)
                self.index.put(pid, bool(flags & _OK), bool(flags & _RETRY), o, len(packed))
            o += len(packed)
        self.digest, self.blocks, self.end = digest, self.blocks + 1, self.end + len(block)
        if time.monotonic() - self.last_sync >= FSYNC_INTERVAL:
            self.sync()

    def read_packed(self, pid):
        """The bytes of point ``pid``'s latest record (None if the journal has none)."""
        o = int(self.index.offset[pid])
        return None if o < 0 else _pread(self.fd, int(self.index.length[pid]), o)

    def holds(self, pid, packed):
        """Whether point ``pid``'s latest record is ``packed`` (a :func:`pack_record`) but for its timings (the
        record's and its gait's ``solve_time``: a gait verified again carries the record's, not the solver's; no
        row shows them)."""
        old = self.read_packed(pid)
        if old is None:
            return False
        if old[1:] == packed[1:] and (old[0] | _REPLACES) == (packed[0] | _REPLACES):
            return True
        return _untimed(self.read(pid)) == _untimed(unpack_record(packed))

    def read(self, pid):
        """Point ``pid``'s latest record, read back from the file (None if the journal has none): the record of
        :func:`read_journal`. SweepError if it cannot be read back as written."""
        packed = self.read_packed(pid)
        if packed is None:
            return None
        try:
            rec, _, end = _unpack_record(packed, 0)
        except _Corrupt as err:
            raise SweepError(f"journal {str(self.path)!r}: point {pid}'s record cannot be read back ({err})") from None
        if end != len(packed) or rec["id"] != pid:
            raise SweepError(f"journal {str(self.path)!r}: point {pid}'s record cannot be read back")
        return rec

    def sync(self):
        if self.dirty:
            try:
                os.fsync(self.fd)
            except OSError as err:
                raise SweepError(f"cannot write the journal {str(self.path)!r} ({err.strerror or err})") from None
            self.dirty = False
        self.last_sync = time.monotonic()

    def close(self):
        try:
            self.sync()
        finally:
            os.close(self.fd)


def _untimed(rec):
    """A point record without its timings (see :meth:`Journal.holds`)."""
    rec = dict(rec, solve_time=None)
    if rec["gait"] is not None:
        rec["gait"] = dict(rec["gait"], solve_time=None)
    return rec


def needs_replacement(old: dict, new: dict) -> bool:
    """Whether ``new``, a resumed run's record of a point it solved again, replaces the journaled ``old``.

    A new gait always does (the journaled record was a failure, a gait that failed its verification again, or a
    recovery its chain now solves); a new failure does unless ``old`` is the same failure (type, reason and warm
    start) or a retry's recovery (the chain's failure is journaled before it: the recovery is verified again in
    its round).

    Parameters
    ----------
    old : dict
        The point's journaled record (:func:`read_journal`).
    new : dict
        This run's record of the point.
    """
    if new["status"] == "ok":
        return True
    if RETRY_FIELD in old:
        return False
    keys = ("status", "failure_type", "failure_reason", "warm_start")
    return any(old[k] != new[k] for k in keys)


def check_record(rec, inputs, path):
    """A journaled record must belong to this point (same parameters and speed) and claim a verified gait.

    A record that does not is refused with the whole journal (it is not this sweep's); one that does is
    still only a candidate, verified again before it is published.

    A success must have the point's exact parameters and speed and a residual at most the default
    ``residual_tolerance`` (1e-9); a failure is accepted as it is. ParameterError otherwise.

    Parameters
    ----------
    rec : dict
        A point record read by :func:`read_journal`.
    inputs : (Parameters, float)
        The point's parameters and speed (m/s) in this sweep (:meth:`SweepSpec.point_inputs`).
    path : str or Path
        The journal, named in the message.
    """
    if rec["status"] == "ok":
        params, speed = inputs
        g = rec["gait"]
        target = g["speed"] if g.get("energy") is None else g["energy"]  # what the gait was solved at
        if Parameters(**g["parameters"]) != params or target != speed:
            raise ParameterError(f"journal {str(path)!r}: point {rec['id']} does not match the grid; "
                                 "delete the .partial folder to start over")
        tolerance = GaitOptions().residual_tolerance  # every backend's (the verification's) tolerance
        if not (g["residual"] <= tolerance):
            raise ParameterError(f"journal {str(path)!r}: point {rec['id']} has residual {g['residual']}, "
                                 f"above {tolerance:g}; delete the .partial folder to start over")


def _unlink(path):
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def remove_journal(path):
    """Remove a finished sweep's journal and its .partial folder (left alone if it holds anything else).

    Parameters
    ----------
    path : str or Path
        The journal file (:func:`journal_path`); a missing one is no error.
    """
    path = Path(path)
    _unlink(path)
    try:
        os.rmdir(path.parent)
    except OSError:  # another file in .partial, or already gone: leave it
        pass
