"""Atomic output: every file is written to a temporary sibling and renamed into place.

A reader (or a crash) never sees a half-written table: either the previous
file or the complete new one is there.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)

__all__ = ["check_output_dir", "atomic_write_bytes", "atomic_write_text", "csv_text", "json_text", "figure_png_bytes", "write_files"]


def atomic_write_bytes(path, data):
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


def atomic_write_text(path, text):
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _fmt(v):
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return repr(v)
    return "" if v is None else str(v)


def csv_text(rows, columns):
    """Rows (dicts) as CSV text with the given column order."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_fmt(r.get(c)) for c in columns])
    return buf.getvalue()


def json_text(obj):
    """Pretty JSON text with a trailing newline."""
    return json.dumps(obj, indent=2, sort_keys=False) + "\n"


def figure_png_bytes(fig, dpi=150):
    """Render a matplotlib Figure to PNG bytes (no pyplot state involved)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def check_output_dir(out_dir):
    """Raise ParameterError unless ``out_dir`` is a directory or does not exist yet (checked before any work)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        from .exceptions import ParameterError

        raise ParameterError(f"output folder {str(out_dir)!r} exists and is not a directory")
    return out_dir


def write_files(out_dir, files):
    """Write a mapping ``{name: bytes or str}`` into ``out_dir``, each file atomically.

    Everything is rendered before this is called, so a failed computation
    writes nothing.
    """
    out_dir = check_output_dir(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, data in files.items():
        path = out_dir / name
        if isinstance(data, str):
            atomic_write_text(path, data)
        else:
            atomic_write_bytes(path, data)
        written.append(path)
    return written
