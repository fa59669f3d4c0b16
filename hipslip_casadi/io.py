"""Atomic output: single files through a temporary sibling, result sets through a staging folder.

A reader (or a crash) never sees a half-written table, nor a mixture of an old
and a new result set: :func:`write_files` swaps a complete set into place.
:func:`check_output_dir` checks, before any work, that the folder can be written;
:func:`check_new_output` also refuses a non-empty folder unless told to replace it.
It is a ground-floor utility (analyses, studies and commands write through it) and
imports nothing above the exceptions; the loaders, which rebuild gaits and sweeps,
are above the analyses in :mod:`hipslip_casadi.loaders`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np

PathLike = Union[str, "os.PathLike[str]"]

_UMASK = os.umask(0)
os.umask(_UMASK)

__all__ = ["check_output_dir", "check_new_output", "atomic_write_bytes", "atomic_write_text", "csv_text", "json_text", "read_json", "jsonable",
           "write_files", "Cell", "Row"]

#: A value of a result table's cell as the package hands it out (a row of :func:`hipslip_casadi.loaders.read_table`,
#: of a sweep, a family, a simulation): a number, a flag, a text, or None for an empty cell.
Cell = Union[str, int, float, bool, None]
#: One row of a result table: its cells by column name.
Row = Dict[str, Cell]


def atomic_write_bytes(path: PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode of a new file
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: PathLike, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _fmt(v):
    if isinstance(v, np.generic):  # a NumPy scalar: its Python number (repr of np.float64 is "np.float64(1.5)")
        v = v.item()
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return repr(v)
    return "" if v is None else str(v)


#: Cell types the csv module writes as :func:`_fmt` does (str as it is, int and bool by ``str``, None empty).
_CSV_NATIVE = frozenset({str, int, bool, type(None)})


def _cells(row, columns):
    """The cells of one CSV row: the values, with those the csv module would not write as :func:`_fmt` converted.

    The csv module writes a float by ``repr``, None as empty and anything else by ``str``; so only a NaN (written
    empty here) and the types outside :data:`_CSV_NATIVE` (NumPy scalars, float subclasses) need :func:`_fmt`,
    not each of the cells of a sweep's table.
    """
    cells = [row.get(c) for c in columns]
    for i, v in enumerate(cells):
        t = type(v)
        if t is float:
            if v != v:
                cells[i] = ""
        elif t not in _CSV_NATIVE:
            cells[i] = _fmt(v)
    return cells


def csv_text(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """``rows`` (dicts) as CSV text with the given ``columns`` (their order; a missing or None value is empty).

    A float is written by ``repr`` (a NaN empty), a NumPy scalar as its Python number, anything else by ``str``.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(_cells(r, columns) for r in rows)
    return buf.getvalue()


def jsonable(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, infinity) replaced by None, so that it is standard JSON.

    ``json.dumps`` writes NaN as a bare ``NaN``, which is not JSON: jq, JavaScript and
    most JSON readers other than Python's reject the whole file. A value that is not a
    number (a failed case's force, an undefined ratio) is written as ``null`` instead,
    as an empty cell in the CSV tables.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj


def read_json(path: PathLike) -> Any:
    """The JSON value in the file ``path``; ParameterError (one line naming the file) when it cannot be read, is
    not JSON, or nests its arrays and objects deeper than Python's parser can follow (about a thousand levels).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    """
    import sys

    from .exceptions import ParameterError

    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise ParameterError(f"cannot read {str(path)!r} ({err.strerror or type(err).__name__})") from None
    except ValueError as err:
        raise ParameterError(f"{str(path)!r} is not JSON ({err})") from None
    except RecursionError:
        raise ParameterError(f"{str(path)!r} nests its arrays or objects too deeply to be read "
                             f"(Python's limit is about {sys.getrecursionlimit()} levels)") from None


def json_text(obj: Any, *, indent: Optional[int] = 2) -> str:
    """``obj`` as standard JSON text (see :func:`jsonable`) with a trailing newline; ``indent=None``: one line."""
    return json.dumps(jsonable(obj), indent=indent, sort_keys=False, allow_nan=False) + "\n"


def _set_siblings(out_dir):
    """Staging and retired folders of earlier result-set writes beside ``out_dir``: (path, kind, pid)."""
    found = []
    parent = out_dir.parent
    prefix = f".{out_dir.name}."
    try:
        entries = list(parent.iterdir()) if parent.is_dir() else []
    except OSError:
        return found
    for entry in entries:
        name = entry.name
        if not name.startswith(prefix):
            continue
        kind, _, rest = name[len(prefix):].partition("-")
        pid = rest.partition("-")[0]
        if kind in ("staging", "retired") and pid.isdigit():
            found.append((entry, kind, int(pid)))
    return found


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def _recover(out_dir):
    """Clean up after a write of a result set that was killed: no debris, and no result set lost.

    A kill between the two renames of :func:`write_files` leaves the previous set
    retired beside an absent ``out_dir``: it is put back. Staging folders of dead
    processes (partial sets) are removed.
    """
    for path, kind, pid in _set_siblings(out_dir):
        if pid == os.getpid() or _pid_alive(pid):
            continue
        if kind == "retired" and not out_dir.exists():
            os.replace(path, out_dir)
        elif path.is_symlink():  # a retired link (left by versions that renamed a symlinked folder away)
            path.unlink()
        else:
            shutil.rmtree(path, ignore_errors=True)


def _real_folder(path: Path) -> Path:
    """``path`` (absolute) with its symbolic links resolved: the folder a result set is really swapped into.

    The staging and retired folders of :func:`write_files` are made beside this
    one, on its file system; renaming a symlinked ``path`` itself would replace
    the link by a real folder and leave the link's target without the results.
    """
    return Path(os.path.realpath(path))


def check_output_dir(out_dir: PathLike) -> Path:
    """Check, before any work, that ``out_dir`` can receive a result set; return it as a Path.

    The folder is created if needed and a probe file is written in it and
    removed, so an unwritable place (under a regular file, read-only, no
    permission, a full disk) is reported before hours of work rather than
    after. Debris of an earlier write that was killed is cleaned up (see
    :func:`write_files`). A symbolic link to a folder is checked as that
    folder, which receives the results (:func:`write_files` writes into the
    link's target and leaves the link as it is).

    Raises
    ------
    ParameterError
        ``out_dir`` is empty, exists and is not a folder, is a symbolic link
        to nothing, holds sub-folders (a result folder holds files only:
        ``.`` or a home folder is refused), is or holds the current folder, or
        cannot be written; the message names the folder and the reason.
    """
    from .exceptions import ParameterError

    if isinstance(out_dir, (bytes, bytearray)) or not isinstance(out_dir, (str, os.PathLike)):
        raise ParameterError(f"output folder must be a path, got {out_dir!r}")
    if not os.fspath(out_dir).strip():
        raise ParameterError("output folder must not be empty (give a folder name, e.g. results/NAME)")
    shown = str(out_dir)
    out_dir = Path(os.path.abspath(out_dir))
    real = _real_folder(out_dir)
    if out_dir.is_symlink() and not real.exists():
        raise ParameterError(f"output folder {shown!r} is a symbolic link to {str(real)!r}, which does not exist; "
                             "create that folder or give another --out")
    if real.exists() and not real.is_dir():
        raise ParameterError(f"output folder {shown!r} exists and is not a directory")
    cwd = _real_folder(Path(os.getcwd()))
    if real == cwd or real in cwd.parents:
        raise ParameterError(f"output folder {shown!r} is the current folder or holds it; give a folder for the results")
    created = []  # folders made for the probe, removed again: a failed run leaves nothing behind
    try:
        _recover(real)
        for folder in reversed([real, *real.parents]):
            if not folder.exists():
                folder.mkdir()
                created.append(folder)
        nested = sorted(e.name for e in real.iterdir() if e.is_dir() and e.name not in KEPT_FOLDERS)
        if nested:
            raise ParameterError(
                f"output folder {shown!r} holds sub-folders ({', '.join(nested[:3])}); a result folder "
                "holds files only: give a new or empty folder"
            )
        fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=".tmp", dir=real)
        try:
            os.write(fd, b"hipslip write probe\n")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except ParameterError:
        raise
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise ParameterError(f"output folder {shown!r} cannot be written ({reason})") from None
    finally:
        for folder in reversed(created):
            try:
                folder.rmdir()
            except OSError:  # pragma: no cover - someone else put something there meanwhile
                pass
    return out_dir


def check_new_output(out_dir: PathLike, *, force: bool = False, resumable: Sequence[str] = ()) -> Path:
    """:func:`check_output_dir`, and refuse a folder that already holds something unless ``force``.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The output folder.
    force : bool
        Replace what is there (the command line's ``--force``).
    resumable : sequence of str
        Entries that do not count (a sweep's own journal folder, ``.partial``, which it resumes).

    Returns
    -------
    pathlib.Path
        The absolute folder.

    Raises
    ------
    ParameterError
        As :func:`check_output_dir`, or the folder is not empty and ``force`` is false; the message
        names the folder, what is in it and ``--force``.
    """
    from .exceptions import ParameterError

    checked = check_output_dir(out_dir)  # its reasons (not a folder, the current folder, ...) come first
    if not force:
        path = Path(out_dir)
        if path.is_dir():
            try:
                found = sorted(e.name for e in path.iterdir() if e.name not in resumable
                               and not e.name.startswith(".probe."))
            except OSError:
                found = []  # check_output_dir names the reason
            if found:
                shown = ", ".join(found[:3]) + (", ..." if len(found) > 3 else "")
                raise ParameterError(
                    f"output folder {str(out_dir)!r} is not empty ({len(found)} entr{'y' if len(found) == 1 else 'ies'}: "
                    f"{shown}); give --force to replace its results, or a new --out")
    return checked


#: Sub-folders of a result folder that belong to the package and are carried over
#: when a new result set replaces the folder (the sweep journal).
KEPT_FOLDERS = (".partial",)


def write_files(out_dir: PathLike, files: Mapping[str, Union[bytes, str, "os.PathLike[str]"]]) -> List[Path]:
    """Write a result set ``{name: bytes, str or path}`` into ``out_dir``: a reader sees all of it or none.

    A path names a file the caller wrote and fsynced (too large to hold in memory: a sweep's rows); it is
    hard-linked into the set (copied where it cannot be) and left where it is.

    Every file is written into a staging folder beside ``out_dir`` (on the same
    file system) and fsynced; files already in ``out_dir`` that the set does not
    replace, and the package's own sub-folders (:data:`KEPT_FOLDERS`), are
    carried over (hard links where possible). The staging folder then replaces
    ``out_dir`` by two renames: the old folder is retired, the new one renamed
    into place and the retired one removed. An error (a full disk) or an
    interrupt before the swap removes the staging folder and leaves ``out_dir``
    as it was; a kill is cleaned up by the next :func:`check_output_dir`.
    Everything is rendered before this is called, so a failed computation
    writes nothing. An OSError while writing (a full disk) is raised again
    naming ``out_dir`` rather than the staging file. A symbolic link
    ``out_dir`` stays a link: the set is swapped into the folder it points to.

    Returns
    -------
    list of Path
        The written files, in the order given (under ``out_dir`` as given, made absolute).
    """
    shown = check_output_dir(out_dir)
    out_dir = _real_folder(shown)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tag = f"{os.getpid()}-{os.urandom(4).hex()}"
    staging = out_dir.parent / f".{out_dir.name}.staging-{tag}"
    retired = out_dir.parent / f".{out_dir.name}.retired-{tag}"
    try:
        staging.mkdir()
        for name, data in files.items():
            if Path(name).name != name or name in ("", ".", ".."):
                raise ValueError(f"result file name {name!r} must be a plain file name")
            if isinstance(data, os.PathLike):  # a file written (and fsynced) by the caller: linked, or copied
                _link_or_copy(data, staging / name)
                continue
            _write_synced(staging / name, data.encode("utf-8") if isinstance(data, str) else data)
        for entry in (out_dir.iterdir() if out_dir.exists() else ()):
            if entry.name in files or entry.name.startswith(".probe."):
                continue
            if entry.is_dir():
                if entry.name in KEPT_FOLDERS:
                    shutil.copytree(entry, staging / entry.name, copy_function=_link_or_copy)
            else:
                _link_or_copy(entry, staging / entry.name)
        _fsync_dir(staging)
        if out_dir.exists():
            os.replace(out_dir, retired)
        os.replace(staging, out_dir)
    except BaseException as err:
        shutil.rmtree(staging, ignore_errors=True)
        if retired.exists() and not out_dir.exists():
            os.replace(retired, out_dir)
        if isinstance(err, OSError) and err.errno is not None:  # name the result folder, not the staging file
            raise OSError(err.errno, err.strerror, str(shown)) from err
        raise
    shutil.rmtree(retired, ignore_errors=True)
    _fsync_dir(out_dir.parent)
    return [shown / name for name in files]


def _write_synced(path, data):
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.chmod(path, 0o666 & ~_UMASK)


def _link_or_copy(src, dst):
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
    return dst


def _fsync_dir(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - not every platform opens folders
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)

