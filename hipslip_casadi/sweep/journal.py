"""The resumable, append-only journal of a sweep: sealed records, writing with a lock and group commit, reading back.

Each finished point is one JSON line (:func:`record_line`) written by a
single ``write`` call; the first line is a header with the spec hash, the
versions and the fingerprint of the gait code (:func:`code_fingerprint`): a
journal is resumed only by the same code. Every line is *sealed*: it ends in
the SHA-256 of the rest of the line (:func:`parse_record_line` checks it), so
a record damaged on disk (a flipped bit, a careless edit) is refused. The seal
is unkeyed, a checksum and not a signature: an edited line sealed again reads
back. What keeps such an edit out of the results is that a record is only a
candidate: the runner verifies every journaled gait again before it publishes
it (:mod:`hipslip_casadi.sweep`, "Resumability"). :func:`read_journal` reads a journal back,
dropping a torn last line; any other line that is not a sealed, well-formed
record makes it refuse the journal with one "corrupted" message.
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import hashlib
import json
import math
import os
import time
from pathlib import Path

from .. import __version__
from ..exceptions import ParameterError, SweepError
from ..gait import GaitEquations, GaitResult, ModelCheck
from ..gait.options import GaitOptions
from ..parameters import Parameters
from .spec import JOURNAL_FORMAT

FSYNC_INTERVAL = 0.1  # s between journal fsyncs (group commit)

#: The key of the checksum that ends every journal line: the SHA-256 (hex) of the line without it.
CHECKSUM_KEY = "sha256"
_SEAL = f',"{CHECKSUM_KEY}":"'.encode()
_DIGEST_LEN = 64

#: The fields of a point record, besides ``type`` (and the checksum).
POINT_FIELDS = ("id", "status", "failure_type", "failure_reason", "warm_start", "gait", "solve_time")
#: The optional field of a point recovered by a retry (the sweep's second pass over its failures):
#: ``{"round": r, "attempts": n}``, the retry round (from 1) and the starts tried, the winning one included.
#: Such a record follows the point's failed record in the journal and replaces it.
RETRY_FIELD = "retry"

# --------------------------------------------------------------------------- records


def record_line(rec: dict) -> bytes:
    """A journal line: ``rec`` as compact JSON, sealed with the SHA-256 of that JSON, and a newline.

    The checksum is the last key, ``"sha256"``, over the bytes of the JSON of
    ``rec`` without it; :func:`parse_record_line` verifies it. It detects
    damage, not a deliberate edit (anyone can compute it).
    """
    if not (isinstance(rec, dict) and rec and CHECKSUM_KEY not in rec):
        raise ValueError("a journal record is a non-empty dict without a checksum key")
    body = json.dumps(rec, separators=(",", ":")).encode("utf-8")
    digest = hashlib.sha256(body).hexdigest().encode()
    return body[:-1] + _SEAL + digest + b'"}\n'


class _Corrupt(ValueError):
    """A journal line that is not a sealed, well-formed record (the reason; the caller adds where)."""


def parse_record_line(raw: bytes) -> dict:
    """The record of a journal line written by :func:`record_line`; ValueError if it is not one.

    The checksum is verified on the bytes as written, before the JSON is
    parsed, and removed from the returned dict.

    Parameters
    ----------
    raw : bytes
        One line of a journal, with or without its newline.
    """
    raw = raw.rstrip(b"\n")
    cut = raw.rfind(_SEAL)
    if cut < 0 or len(raw) != cut + len(_SEAL) + _DIGEST_LEN + 2 or not raw.endswith(b'"}'):
        raise _Corrupt("the line has no checksum")
    body = raw[:cut] + b"}"
    if hashlib.sha256(body).hexdigest().encode() != raw[cut + len(_SEAL):-2]:
        raise _Corrupt("the line fails its checksum (edited or damaged on disk)")
    try:
        rec = json.loads(body)
    except (ValueError, RecursionError):  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise _Corrupt("the line is not JSON") from None
    if not isinstance(rec, dict):
        raise _Corrupt("the line is not a JSON object")
    return rec


_GAIT_FIELDS = tuple(f.name for f in dataclasses.fields(GaitResult))
_RECORD_FIELDS = tuple(n for n in _GAIT_FIELDS if n != "equations")
_PARAMETER_FIELDS = tuple(f.name for f in dataclasses.fields(Parameters))
_CHECK_FIELDS = tuple(f.name for f in dataclasses.fields(ModelCheck))


def gait_record(g: GaitResult) -> dict:
    """The journal's record of ``g``: its dataclass fields by name, read back by :func:`gait_from_record`.

    This is the journal's own format, not the flat dict of :meth:`GaitResult.to_dict` (the
    schema's, for users): it holds every field exactly, so a resumed sweep rebuilds the same
    GaitResult. The ``equations`` are left out (the sweep's, stated once in its spec), the
    parameters are a dict (``extra`` only when given), the verification its ``to_dict``.
    Built field by field, without the deep copies of ``dataclasses.asdict`` (one record a point).
    """
    d = {}
    for name in _GAIT_FIELDS:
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


def _type_name(field):
    return field.type if isinstance(field.type, str) else getattr(field.type, "__name__", str(field.type))


_GAIT_TYPES = {f.name: _type_name(f) for f in dataclasses.fields(GaitResult)}


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_json_value(name, kind, v):
    """ValueError unless ``v`` (parsed JSON) has the type of GaitResult field ``name`` (``kind``: its annotation)."""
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


def gait_from_record(d, equations=None) -> GaitResult:
    """Rebuild a GaitResult from :func:`gait_record` (floats round-trip exactly through JSON).

    Parameters
    ----------
    d : dict
        The parsed JSON of a :func:`gait_record`.
    equations : GaitEquations, optional
        The sweep's gait equations, stored in the result; default the paper's.

    Raises
    ------
    ValueError
        ``d`` is not such a dict (fields missing, extra or of the wrong type).
    """

    def tup(v):
        return tuple(tup(x) for x in v) if isinstance(v, list) else v

    if not isinstance(d, dict):
        raise _Corrupt("the gait is not a JSON object")
    names = set(_RECORD_FIELDS)
    if set(d) != names:
        raise _Corrupt(f"the gait record has fields {sorted(set(d) ^ names)} that do not match GaitResult")
    for name, kind in _GAIT_TYPES.items():
        if name != "equations":
            _check_json_value(name, kind, d[name])
    p = d["parameters"]
    core = set(_PARAMETER_FIELDS) - {"extra"}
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
    if not (isinstance(check, dict) and set(check) == set(_CHECK_FIELDS) and isinstance(check["method"], str)
            and all(_is_number(check[k]) for k in _CHECK_FIELDS if k not in ("method", "model_residual_vector"))
            and isinstance(check["model_residual_vector"], list)
            and all(_is_number(v) for v in check["model_residual_vector"])):
        raise _Corrupt("the gait's verification record is not a ModelCheck")
    fields = {k: tup(v) for k, v in d.items() if k not in ("parameters", "verification")}
    return GaitResult(parameters=params, verification=ModelCheck.from_dict(check),
                      equations=GaitEquations() if equations is None else equations, **fields)


def _check_point(rec, equations=None):
    """A parsed point record: its fields and their types; returns its GaitResult (None for a failure)."""
    have = set(rec) - {"type", RETRY_FIELD}
    if have != set(POINT_FIELDS):
        missing, extra = sorted(set(POINT_FIELDS) - have), sorted(have - set(POINT_FIELDS))
        raise _Corrupt("a point record " + "; ".join(
            ([f"lacks {', '.join(missing)}"] if missing else []) + ([f"has unknown {', '.join(extra)}"] if extra else [])))
    pid = rec["id"]
    if not (isinstance(pid, int) and not isinstance(pid, bool) and pid >= 0):
        raise _Corrupt(f"point id {pid!r} is not a non-negative integer")
    ws = rec["warm_start"]
    if not (ws is None or (isinstance(ws, int) and not isinstance(ws, bool) and ws >= 0)):
        raise _Corrupt(f"point {pid}: warm_start {ws!r} is not a point id")
    if not (_is_number(rec["solve_time"]) and math.isfinite(rec["solve_time"]) and rec["solve_time"] >= 0):
        raise _Corrupt(f"point {pid}: solve_time {rec['solve_time']!r} is not a time")
    if not (isinstance(rec["failure_type"], str) and isinstance(rec["failure_reason"], str)):
        raise _Corrupt(f"point {pid}: failure_type and failure_reason must be strings")
    status = rec["status"]
    if RETRY_FIELD in rec:
        r = rec[RETRY_FIELD]
        if not (status == "ok" and isinstance(r, dict) and set(r) == {"round", "attempts"} and all(
                isinstance(r[k], int) and not isinstance(r[k], bool) and r[k] >= 1 for k in r)):
            raise _Corrupt(f"point {pid}: its retry record is not a success with a round and attempts >= 1")
    if status == "ok":
        if rec["failure_type"] or rec["gait"] is None:
            raise _Corrupt(f"point {pid} has status ok but no gait")
        try:
            return gait_from_record(rec["gait"], equations)
        except _Corrupt as err:
            raise _Corrupt(f"point {pid}: {err}") from None
    if status == "failed":
        if not rec["failure_type"] or rec["gait"] is not None:
            raise _Corrupt(f"point {pid} has status failed but no failure type, or a gait")
        return None
    raise _Corrupt(f"point {pid} has status {status!r} (not ok or failed)")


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


def journal_path(out_dir) -> Path:
    """Path of the journal of an unfinished sweep in ``out_dir``."""
    return Path(out_dir) / ".partial" / "journal.jsonl"


def _corrupted(path, lineno, reason):
    return ParameterError(f"journal {str(path)!r} is corrupted (line {lineno}: {reason}); "
                          "delete its .partial folder to start over")


_HEADER_FIELDS = ("format", "spec_hash")  # required; the versions and fingerprint are compared on opening


def _old_format(raw):
    """The format number of a header line that parses as JSON but is not sealed (an older journal), else None."""
    try:
        rec = json.loads(raw)
    except (ValueError, RecursionError):
        return None
    if isinstance(rec, dict) and rec.get("type") == "header" and CHECKSUM_KEY not in rec:
        fmt = rec.get("format")
        return fmt if fmt != JOURNAL_FORMAT else None
    return None


def read_journal(path, *, gaits=False, equations=None):
    """(header, {point id: record}) of a journal; with ``gaits=True`` also {point id: GaitResult or None}.

    A torn last line (no newline: a power cut during the write) is ignored;
    its point is recomputed. Every other line must be a sealed record
    (:func:`record_line`): the header first, then well-formed point records
    with distinct ids (a point recovered by a retry, :data:`RETRY_FIELD`, has its failure's record first:
    the retry's replaces it).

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
        The journal cannot be read, is of another format, or is corrupted: a
        line without its checksum or failing it, not a JSON object, a
        malformed record (missing fields, a non-integer id, a success without a
        gait ...) or a duplicate; one line naming the journal, the line and the reason.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ParameterError(f"journal {str(path)!r} cannot be read ({err.strerror or type(err).__name__})") from None
    lines = data.split(b"\n")
    lines = lines[:-1]  # the part after the last newline: b"" or a torn last line, dropped and recomputed
    header, records, results = None, {}, {}
    for lineno, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            rec = parse_record_line(raw)
        except _Corrupt as err:
            if header is None:
                fmt = _old_format(raw)
                if fmt is not None:
                    raise ParameterError(
                        f"journal {str(path)!r} has format {fmt!r} (an older hipslip_casadi, without checksums), "
                        f"this version reads format {JOURNAL_FORMAT}: finish it with that version, or delete "
                        "its .partial folder to start over") from None
            raise _corrupted(path, lineno, err) from None
        kind = rec.get("type")
        if header is None:
            if kind != "header" or not set(_HEADER_FIELDS) <= set(rec):
                raise _corrupted(path, lineno, "the first record is not a journal header")
            if rec["format"] != JOURNAL_FORMAT:
                raise ParameterError(f"journal {str(path)!r} has format {rec['format']!r}, this version reads "
                                     f"format {JOURNAL_FORMAT}: delete its .partial folder to start over")
            header = rec
            continue
        if kind != "point":
            raise _corrupted(path, lineno, f"a record of type {kind!r} after the header")
        try:
            gait = _check_point(rec, equations)
        except _Corrupt as err:
            raise _corrupted(path, lineno, err) from None
        pid = rec["id"]
        if pid in records and not (RETRY_FIELD in rec and (records[pid]["status"] == "failed"
                                                           or RETRY_FIELD in records[pid])):
            raise _corrupted(path, lineno, f"point {pid} is journaled twice")  # a retry replaces a failure
        del rec["type"]
        records[pid] = {"type": "point", **rec}
        results[pid] = gait
    if header is None:
        raise ParameterError(f"journal {str(path)!r} has no header; delete its .partial folder to start over")
    return (header, records, results) if gaits else (header, records)


class Journal:
    """Append-only JSON-lines journal: one write per record, fsync at most every FSYNC_INTERVAL s.

    Opening it reads (:func:`read_journal`) and checks an existing journal:
    same spec, versions and gait code; ``existing`` and ``existing_gaits``
    hold its points. A failed write (a full disk) is undone, so the journal
    never holds a partial line before a later one, and raised as SweepError.

    Parameters
    ----------
    path : str or Path
        The journal file (:func:`journal_path`); its folder is created if missing. Held under an exclusive
        ``flock`` while open (ParameterError if another sweep holds it).
    spec : SweepSpec
        The sweep: an existing journal must have its spec hash (and these versions and gait code), a new one
        gets it in its header.
    command : str
        The command line, recorded in a new journal's header (and quoted when another sweep finds it).
    """

    def __init__(self, path, spec, command):
        self.path = Path(path)
        self.dirty = False
        self.last_sync = time.monotonic()
        folder_existed, existed = self.path.parent.is_dir(), self.path.exists()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        except OSError as err:
            raise SweepError(f"cannot create the journal {str(self.path)!r} ({err.strerror or err})") from None
        try:
            self._lock()  # before reading: a journal being written by another sweep is not read
            data = self.path.read_bytes()
            keep = data.rfind(b"\n") + 1
            self.existing, self.existing_gaits = self._check_existing(spec) if keep else ({}, {})
            if keep != len(data):  # a torn last line: cut it so the next record starts a fresh line
                os.ftruncate(self.fd, keep)
            if not keep:  # a new journal (or only a torn header, killed at its first write): the header
                local = _worker_versions()
                header = {"type": "header", "format": JOURNAL_FORMAT, "spec_hash": spec.spec_hash(),
                          "spec": spec.to_dict(), "hipslip_casadi": local[0], "casadi": local[1],
                          "code_fingerprint": code_fingerprint(), "command": command,
                          "created": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
                self._write_bytes(record_line(header))
                self.sync()
        except BaseException:
            os.close(self.fd)
            if not existed:  # leave no empty journal behind (an interrupt, a lock held by another sweep)
                remove_journal(self.path) if not folder_existed else _unlink(self.path)
            raise

    def _check_existing(self, spec):
        """Points of the existing journal, after checking it is this sweep's, by these versions and gait code."""
        header, existing, gaits = read_journal(self.path, gaits=True, equations=spec.equations)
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
        return existing, gaits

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
        """One ``write`` call: a killed process leaves whole lines (or a torn last one after a power cut).

        A write that fails or is short (a full disk) is cut back to the
        previous size and raised as SweepError: the journal keeps whole lines only.
        """
        size = os.fstat(self.fd).st_size
        try:
            n = os.write(self.fd, data)
            if n != len(data):
                raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (wrote {n} of {len(data)} bytes)")
        except OSError as err:
            try:
                os.ftruncate(self.fd, size)
            except OSError:  # pragma: no cover - a torn last line is dropped on resume anyway
                pass
            raise SweepError(f"cannot write the journal {str(self.path)!r} ({err.strerror or err}); "
                             "the finished points before this one are kept") from None
        self.dirty = True

    def append_bytes(self, data):
        """Append complete journal lines; fsync at most every FSYNC_INTERVAL s (group commit).

        Parameters
        ----------
        data : bytes
            Whole lines (:func:`record_line`), written by one ``write`` call; SweepError if it fails.
        """
        self._write_bytes(data)
        if time.monotonic() - self.last_sync >= FSYNC_INTERVAL:
            self.sync()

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
        if Parameters(**g["parameters"]) != params or g["speed"] != speed:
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
