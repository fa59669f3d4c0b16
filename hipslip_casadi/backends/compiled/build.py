"""The compiled backend's build: compile the generated C, keep it in a disk cache, load it.

The library of a set of gait equations (its model's damping law included) and step count is built
once: cached in the process and on disk (see :func:`cache_dir`), under a file
name keyed by a hash of the generated source, the CasADi version, the model, the
damping model and the compiler flags, and built atomically (compiled to a
temporary name, then ``os.replace``), so worker processes and later runs load it
without compiling.

The disk cache keeps beside each library its C source and a manifest
(``.json``: the library's size and sha256, the source's sha256, the CasADi
version, the compiler, its path and version, the flags), written atomically
after the library is in place; builds hold an exclusive ``flock`` on the
folder, so concurrent first builds compile once. Loading a library runs
its code in the process (a truncated one is a Bus error, one with flipped
bytes a Segmentation fault), so a library is loaded only

* from a folder that belongs to the current user and is writable by no one
  else (no group or other write bit). Any other folder is refused with a
  one-line :class:`CompilationError` naming it and what to do (``chmod
  go-w``, or another folder): nothing is built or loaded there. A private
  fallback folder was not chosen: it would rebuild in every process and hide
  where the code is. A missing folder is created with mode 0700; one that
  cannot be created, read or written is a one-line CompilationError;
* if its size and sha256 match its manifest and the manifest names the same
  code and flags (this finds a library damaged or replaced after its build, at
  the cost of hashing the library); and
* if a child process has loaded this very file and resolved its functions
  (``dlopen`` and ``dlsym``, as the loading here does) and exited normally.
  The manifest lives in the same folder as the library, so a manifest
  rewritten to match a damaged library (a tool or a person "repairing" the
  cache by recomputing the size and sha256) passes the first check; the
  child's load is not fooled by anything written in the folder: a library
  that would crash this process when loaded (a truncated file is a Bus
  error) crashes the child instead, and is rebuilt. "This very file" is the
  library's identity (device, inode, size, modification and inode-change
  times), recorded in the manifest (``loaded``) when a child loaded the file
  or this package built it: the inode-change time (ctime) is kept by the
  kernel, changes with every write, truncation, chmod or replacement of the
  file, and cannot be set back through the file system, so a damaged
  library no longer matches the identity recorded before the damage, whatever
  else the manifest says. The child check therefore runs once per library
  file, not on every load (a child process is the costly part; a warm load
  reads the manifest, stats and hashes the library, much less than code
  generation and loading).

  What this protects against: any damage or replacement of the library (a
  full disk, a partial copy or restore, an edit), with its manifest
  rewritten to match or not, that makes loading crash or fail. Not against
  someone who also writes the damaged file's new identity into the manifest
  on purpose (only the folder's owner can, see above, who can run any code
  as that user anyway); nor against altered code that loads and crashes or
  computes wrong values only when called (a child load does not run the
  functions): the size and sha256 find such damage unless the manifest was
  rewritten, and every gait the functions give is still verified.

A library that fails a check, or has no manifest, is rebuilt (with a
warning on the ``hipslip_casadi.fast_path`` logger, which prints one line
on stderr when the application configured no logging), never loaded. A
folder (or anything but a file) where the library, its source or its
manifest belongs is not removed: it is reported as such, in one line.

The compiled functions are not re-entrant per buffer: each thread gets its
own buffers; processes each load the library.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

import casadi as ca
import numpy as np

from ...exceptions import CompilationError
from ...provenance import package_version
from ...gait import GaitEquations, WalkingEquations
from ...gait.equations import equations_for
from ...model import GaitModel
from ...quiet import captured_stderr
from ...validation import check_instance
from .check import StepDoubling, step_doubling_name, step_doubling_of
from .codegen import generate_source
from .dense import DenseSummary, summary_name, summary_of
from .options import CACHE_ENV, FastOptions
from .statement import DETAIL_OUTPUTS, function_suffix

__all__ = ["CompiledGaitFunctions", "compiled_gait_functions", "cache_dir", "load_library"]


def cache_dir(options: Optional[FastOptions] = None) -> Path:
    """The folder where compiled libraries are cached (resolved now, absolute).

    A library is loaded from it only if it belongs to the current user and is
    not writable by group or others (see the module docstring).

    Parameters
    ----------
    options : FastOptions, optional
        Its ``cache_dir`` if not None; otherwise (and for None, the default) ``$HIPSLIP_CACHE_DIR``, else
        ``$XDG_CACHE_HOME/hipslip-casadi``, else ``~/.cache/hipslip-casadi``.
    """
    explicit = None if options is None else options.cache_dir
    return _resolve_cache_dir(None if explicit is None else os.fspath(explicit), os.environ.get(CACHE_ENV),
                              os.environ.get("XDG_CACHE_HOME"), os.environ.get("HOME"))


@functools.lru_cache(maxsize=64)
def _resolve_cache_dir(explicit, env, xdg, home):
    if explicit is not None:
        return Path(explicit).expanduser().resolve()
    if env:
        return Path(env).expanduser().resolve()
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return (base / "hipslip-casadi").resolve()



class CompiledGaitFunctions:
    """The loaded compiled functions of one set of gait equations (their model's damping law included) and step count.

    Attributes
    ----------
    equations : GaitEquations
    steps : int
    library_path : pathlib.Path
        The shared library in the cache folder.
    manifest_path : pathlib.Path
        Its manifest beside it (JSON: size and sha256 of the library, sha256 of
        the C source, CasADi version, compiler and flags), checked before every load.
    built : bool
        True if this process compiled the library, False if it was loaded from the disk cache.
    build_time : float
        Wall time (s) to generate, (compile) and load.
    newton, details : casadi.Function
        The external functions ``(w, p, speed) -> (r, J, dw)`` and ``-> DETAIL_OUTPUTS``.
    summary : casadi.Function
        The external dense check of the stance nodes (:func:`.dense.summary_function`).
    doubling : casadi.Function or None
        The external step-doubling check against ``steps / 2`` steps (:func:`.check.step_doubling_function`);
        None for an odd ``steps``.
    residual_function : casadi.Function
        The external ``(w, p, speed) -> r``: the residual alone, from the stance without sensitivities.
    """

    def __init__(self, equations, steps, library_path, built, build_time, newton, details, summary,
                 doubling, residual_function):
        self.equations = equations
        self.steps = steps
        self.library_path = library_path
        self.built = built
        self.build_time = build_time
        self.newton = newton
        self.details = details
        self.summary = summary
        self.doubling = doubling
        self.residual_function = residual_function
        self._local = threading.local()

    @property
    def manifest_path(self):
        return _manifest_path(self.library_path)

    def _buffers(self):
        """Per-thread input/output arrays bound to CasADi function buffers."""
        b = getattr(self._local, "b", None)
        if b is None:
            b = {"w": np.zeros(4), "p": np.zeros(self.equations.model.size), "speed": np.zeros(1), "r": np.zeros(4),
                 "J": np.zeros(16), "dw": np.zeros(4)}
            nbuf, nev = self.newton.buffer()
            for i, key in enumerate(("w", "p", "speed")):
                nbuf.set_arg(i, memoryview(b[key]))
            for i, key in enumerate(("r", "J", "dw")):
                nbuf.set_res(i, memoryview(b[key]))
            rbuf, rev = self.residual_function.buffer()
            for i, key in enumerate(("w", "p", "speed")):
                rbuf.set_arg(i, memoryview(b[key]))
            b["r_only"] = np.zeros(4)
            rbuf.set_res(0, memoryview(b["r_only"]))
            b["rbuf"], b["rev"] = rbuf, rev
            out = {}
            dbuf, dev = self.details.buffer()
            for i, key in enumerate(("w", "p", "speed")):
                dbuf.set_arg(i, memoryview(b[key]))
            for i, name in enumerate(DETAIL_OUTPUTS):
                out[name] = np.zeros(self.details.numel_out(i))
                if self.details.nnz_out(i) != out[name].size:  # pragma: no cover - densified when built
                    raise CompilationError(f"the compiled output {name} is not dense; delete the library to rebuild")
                dbuf.set_res(i, memoryview(out[name]))
            b["details"] = out
            b["scalar_details"] = tuple(name for name, arr in out.items() if arr.size == 1 and name != "jacobian")
            sbuf, sev = self.summary.buffer()
            b["summary_in"] = [np.zeros(self.summary.nnz_in(i)) for i in range(self.summary.n_in())]
            b["summary"] = np.zeros(self.summary.nnz_out(0))
            for i, arr in enumerate(b["summary_in"]):
                sbuf.set_arg(i, memoryview(arr))
            sbuf.set_res(0, memoryview(b["summary"]))
            b["sbuf"], b["sev"] = sbuf, sev
            if self.doubling is not None:
                kbuf, kev = self.doubling.buffer()
                b["doubling_in"] = [np.zeros(self.doubling.nnz_in(i)) for i in range(3, 6)]
                b["doubling"] = np.zeros(self.doubling.nnz_out(0))
                for i, arr in enumerate([b["w"], b["p"], b["speed"], *b["doubling_in"]]):
                    kbuf.set_arg(i, memoryview(arr))
                kbuf.set_res(0, memoryview(b["doubling"]))
                b["kbuf"], b["kev"] = kbuf, kev
            b["nbuf"], b["nev"], b["dbuf"], b["dev"] = nbuf, nev, dbuf, dev
            self._local.b = b
        return b

    def _call(self, which, w, p, speed):
        """Evaluate the compiled ``which`` ("nev" newton, "dev" details, "rev" residual or "kev" step doubling, its
        other inputs set) at (w, p, speed); its buffers."""
        b = self._buffers()
        b["w"][:] = w
        b["p"][:] = p
        b["speed"][0] = speed
        b[which]()
        return b

    def residual_jacobian(self, w, p, speed):
        """Residual r[4] and Jacobian dr/dw[4x4] of the discrete gait equations (new arrays).

        Parameters
        ----------
        w, p, speed
            The unknowns (tau N m, vx m/s, vy m/s, T_s s), the model's parameter vector
            (:meth:`~hipslip_casadi.model.GaitModel.vector`, SI units) and the target speed (m/s).
        """
        b = self._call("nev", w, p, speed)
        return b["r"].copy(), b["J"].reshape(4, 4, order="F").copy()

    def residual(self, w, p, speed):
        """The residual r[4] of the discrete gait equations (a new array), without the Jacobian: about a fifth of
        the work of :meth:`residual_jacobian`, the same values bit for bit.

        Parameters
        ----------
        w, p, speed
            As in :meth:`residual_jacobian`.
        """
        return self._call("rev", w, p, speed)["r_only"].copy()

    def newton_step(self, w, p, speed):
        """Residual r[4] and Newton step dw = -J^-1 r[4] (new arrays; dw is NaN/inf if J is singular).

        Parameters
        ----------
        w, p, speed
            As in :meth:`residual_jacobian`.
        """
        b = self._call("nev", w, p, speed)
        return b["r"].copy(), b["dw"].copy()

    def dense_summary(self, f, d, Fy, dFy, value_error) -> DenseSummary:
        """The dense check of the liftoff force ``f``, ``d`` and the peak of the vertical force ``Fy``, ``dFy`` on
        this stance's ``steps + 1`` nodes (body weights, rates along the scaled stance time; ``value_error``
        bounds the node values): what the step-doubling check uses of
        :func:`~hipslip_casadi.gait.dense_force_check`, in compiled code (see :mod:`.dense`)."""
        b = self._buffers()
        for arr, v in zip(b["summary_in"], (f, d, Fy, dFy, value_error)):
            arr[:] = v
        b["sev"]()
        return summary_of(b["summary"])

    def step_doubling(self, w, p, speed, coarse_residual, coarse_force, weight) -> StepDoubling:
        """The step-doubling check of a ``steps / 2``-step evaluation at ``(w, p, speed)`` against these steps
        (:func:`.check.step_doubling_function`, in compiled code); ValueError for an odd ``steps``.

        Parameters
        ----------
        w, p, speed
            As in :meth:`residual_jacobian`.
        coarse_residual : array_like of 3 or more floats
            The coarse evaluation's residual (its first three rows are read: periodicity and speed).
        coarse_force : array_like of ``steps / 2 + 1`` floats
            Its ``node_liftoff_force`` (N).
        weight : float
            m g (N): forces are compared in body weights.
        """
        if self.doubling is None:
            raise ValueError(f"step doubling needs an even step count; these functions have {self.steps} steps")
        r1, f1, bw = self._buffers()["doubling_in"]
        r1[:] = coarse_residual[:3]
        f1[:] = coarse_force
        bw[0] = weight
        return step_doubling_of(self._call("kev", w, p, speed)["doubling"])

    def evaluate(self, w, p, speed, copy=True):
        """Every stride quantity of :data:`DETAIL_OUTPUTS` (floats or new arrays).

        ``copy=False``: the output buffers themselves (arrays, a scalar as an array of one), valid until the next
        call of these functions in this thread.

        Parameters
        ----------
        w, p, speed
            As in :meth:`residual_jacobian`.
        copy : bool
            Default True: floats and new arrays (the Jacobian as 4x4); False: the buffers, as above.
        """
        b = self._call("dev", w, p, speed)
        if not copy:
            return b["details"]
        res = {name: arr.copy() for name, arr in b["details"].items()}
        for name in b["scalar_details"]:
            res[name] = float(res[name][0])
        res["jacobian"] = res["jacobian"].reshape(4, 4, order="F")
        return res


#: Version of the manifest written beside each library (a manifest of another format is not trusted).
_MANIFEST_FORMAT = 1

_log = logging.getLogger(__name__)

_CACHE_ADVICE = (
    f"set FastOptions.cache_dir or ${CACHE_ENV} to a folder of your own, or use the CVODES path "
    "(hipslip_casadi.solve_gait; the CLI's default backend)"
)


def _reason(err):
    """An OSError in a few words, without the path it repeats ("Permission denied")."""
    return err.strerror or type(err).__name__


def _check_cache_folder(folder):
    """Create the cache folder if it is missing (mode 0700) and check that it may be trusted.

    The compiled code is loaded into the process, so the folder must belong to
    the current user and be writable by nobody else (no group or other write
    bit): otherwise another user could replace a library and its manifest.
    Such a folder is refused, not worked around (a private fallback would
    rebuild in every process and hide where the code lives).

    Raises
    ------
    CompilationError
        One line naming the folder, what is wrong and what to do.
    """
    try:
        st = os.stat(folder)
    except (FileNotFoundError, NotADirectoryError):
        try:
            folder.mkdir(mode=0o700, parents=True, exist_ok=True)  # the parents get the default mode
            st = os.stat(folder)
        except OSError as err:
            raise CompilationError(
                f"cannot create the fast-path cache folder {folder} ({_reason(err)}); {_CACHE_ADVICE}"
            ) from None
    except OSError as err:
        raise CompilationError(f"cannot read the fast-path cache folder {folder} ({_reason(err)}); {_CACHE_ADVICE}") \
            from None
    if not stat.S_ISDIR(st.st_mode):
        raise CompilationError(f"the fast-path cache folder {folder} is not a folder; {_CACHE_ADVICE}")
    if st.st_uid != os.geteuid():
        raise CompilationError(
            f"the fast-path cache folder {folder} belongs to another user (uid {st.st_uid}), who could replace the "
            f"compiled code loaded from it; {_CACHE_ADVICE}"
        )
    if st.st_mode & 0o022:
        who = " and ".join(w for bit, w in ((0o020, "its group"), (0o002, "other users")) if st.st_mode & bit)
        raise CompilationError(
            f"the fast-path cache folder {folder} is writable by {who} (mode {stat.S_IMODE(st.st_mode):04o}), who "
            f"could replace the compiled code loaded from it; run chmod go-w {folder}, or {_CACHE_ADVICE}"
        )


def _manifest_path(library):
    """The manifest beside a library: same name, ``.json``."""
    return library.with_suffix(".json")


def _identity(st):
    """What the manifest's ``loaded`` records of a library file: it changes with any change of the file (the
    ctime cannot be set back), see the module docstring."""
    return [st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]


def _library_problem(library, expected):
    """``(problem, manifest, identity)``: why ``library`` must not be loaded (``None`` if it matches its
    manifest, ``""`` if there is none yet), the manifest read and the library's :func:`_identity`.

    ``expected`` holds the manifest entries that identify the library (the
    code and how it is compiled); the manifest's size and sha256 must then
    match the file. Reads at most the library and its manifest; an error
    other than a missing file propagates (the folder is unreadable).
    """
    try:
        st = os.lstat(library)
    except FileNotFoundError:
        return "", None, None
    if not stat.S_ISREG(st.st_mode):
        return "is not a regular file", None, None
    if st.st_uid not in (os.geteuid(), 0) or st.st_mode & 0o022:
        return "is owned or writable by another user", None, None
    try:
        with open(_manifest_path(library), "rb") as fh:
            raw = fh.read(1 << 16)
    except FileNotFoundError:
        return "has no manifest (built by an older version, or the build was interrupted)", None, None
    try:
        manifest = json.loads(raw)
    except (ValueError, RecursionError):  # UnicodeDecodeError is a ValueError
        return "has a manifest that is not valid JSON", None, None
    if not isinstance(manifest, dict) or any(manifest.get(k) != v for k, v in expected.items()):
        return "has a manifest written for other code or damaged", None, None
    if manifest.get("size") != st.st_size:
        return (f"is {st.st_size} bytes but its manifest says {manifest.get('size')!r} (truncated or damaged)",
                None, None)
    with open(library, "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    if manifest.get("sha256") != digest:
        return "does not match the sha256 in its manifest (damaged)", None, None
    return None, manifest, _identity(st)


def _record_loaded(library, manifest, identity, locked):
    """Write ``identity`` into the manifest as ``loaded`` (the child loaded this file), if the library and its
    manifest are still those checked: under the folder lock (taken here unless ``locked``: a second ``flock``
    of the folder by this process would wait for the first), so a concurrent rebuild's manifest is not
    overwritten. Nothing happens where it cannot be written (the check then runs again next time)."""
    with contextlib.nullcontext() if locked else _folder_lock(library.parent):
        try:
            if _identity(os.lstat(library)) != identity or json.loads(_manifest_path(library).read_bytes()) != manifest:
                return
            _write_atomically(_manifest_path(library),
                              (json.dumps(dict(manifest, loaded=identity), indent=1) + "\n").encode())
        except (OSError, ValueError):
            pass


#: The child process's load of a library (argv: the library, then its function names): dlopen with RTLD_NOW
#: and dlsym, as ``casadi.external`` does; a missing symbol is an OSError (exit 1 with its message).
_LOAD_CHECK = "import _ctypes, sys; h = _ctypes.dlopen(sys.argv[1], 2); [_ctypes.dlsym(h, n) for n in sys.argv[2:]]"


def _load_problem(library, names):
    """Why ``library`` must not be loaded here: loading it in a child process crashed or failed; None if it loaded.

    The child is this Python in isolated mode (``-I -S``: no site packages, so it starts quickly), see the module
    docstring for what it protects against.
    """
    try:
        proc = subprocess.run([sys.executable, "-I", "-S", "-c", _LOAD_CHECK, str(library), *names],
                              capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.SubprocessError) as err:
        return f"could not be loaded in a child process ({err})"
    if proc.returncode == 0:
        return None
    if proc.returncode < 0:
        try:
            how = f"it died of {signal.Signals(-proc.returncode).name}"
        except ValueError:
            how = f"it died of signal {-proc.returncode}"
    else:
        lines = proc.stderr.strip().splitlines()
        how = lines[-1][:200] if lines else f"exit {proc.returncode}"
    return f"could not be loaded in a child process ({how}) although it matches its manifest"


def _not_a_file(library):
    """One line naming what is where the library, its C source or its manifest belongs, if it is not a file.

    A folder there is not removed (it may hold someone's files), nor is anything else that is not a file or a
    symbolic link (which a rebuild replaces).
    """
    for path in (library, library.with_suffix(".c"), _manifest_path(library)):
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            continue
        if stat.S_ISREG(mode) or stat.S_ISLNK(mode):
            continue
        what = "a folder" if stat.S_ISDIR(mode) else "not a file"
        return (f"the cached fast-path {'library' if path == library else 'file'} {path} is {what}; remove it "
                f"(it is rebuilt), or {_CACHE_ADVICE}")
    return None


def _checked_library(library, expected, names, locked=False):
    """:func:`_library_problem`, then :func:`_load_problem` if it found none and no child loaded this file yet;
    an unreadable cache folder, or a folder in a file's place, reported as one line (CompilationError).
    ``locked``: this process holds the folder lock."""
    try:
        blocked = _not_a_file(library)
        problem, manifest, identity = (None, None, None) if blocked else _library_problem(library, expected)
    except OSError as err:
        raise CompilationError(
            f"cannot read the fast-path cache folder {library.parent} ({_reason(err)}); {_CACHE_ADVICE}"
        ) from None
    if blocked:
        raise CompilationError(blocked)
    if problem is None and manifest.get("loaded") != identity:  # a file no child has loaded yet
        problem = _load_problem(library, names)
        if problem is None:
            _record_loaded(library, manifest, identity, locked)
    return problem


@contextlib.contextmanager
def _folder_lock(folder):
    """Hold an exclusive ``flock`` on the cache folder while a library is re-checked and built.

    Concurrent first builds then compile once: the others wait and load what
    the first one built. Where ``flock`` is unavailable (no ``fcntl``, some
    network file systems) there is no lock; the atomic renames of
    :func:`_compile` still let no process load a partial library.
    """
    fd = None
    try:
        fd = os.open(folder, os.O_RDONLY)
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)
    except OSError:
        pass
    try:
        yield
    finally:
        if fd is not None:
            os.close(fd)


def _compiler_version(exe):
    """First line of ``exe --version`` (for the manifest), or None."""
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return out.strip().splitlines()[0] if out.strip() else None


def _write_atomically(path, data):
    """Write bytes to ``path`` through a temporary file in its folder and ``os.replace``."""
    fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp" + path.suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _compile(source, library, compiler, flags, manifest):
    """Compile ``source`` into ``library`` atomically, then write its manifest; raise CompilationError on failure.

    The library is compiled to a temporary name and renamed into place, so a
    reader sees no library or a complete one; the manifest (``manifest`` plus
    the library's size and sha256, the compiler's path and version) is
    written the same way after the library is in place.
    """
    exe = shutil.which(compiler)
    if exe is None:
        raise CompilationError(
            f"C compiler {compiler!r} not found on PATH: the compiled fast path needs it "
            "(install gcc or set FastOptions.compiler); the CVODES path, hipslip_casadi.solve_gait, "
            "needs no compiler"
        )
    folder = library.parent
    tmp_so = tmp_c = None
    try:
        try:
            fd, tmp_so = tempfile.mkstemp(prefix=library.stem + ".", suffix=".tmp.so", dir=folder)
            os.close(fd)
            src_fd, tmp_c = tempfile.mkstemp(prefix=library.stem + ".", suffix=".tmp.c", dir=folder)
            with os.fdopen(src_fd, "w") as fh:
                fh.write(source)
        except OSError as err:
            raise CompilationError(
                f"cannot write to the fast-path cache folder {folder} ({_reason(err)}); {_CACHE_ADVICE}"
            ) from None
        cmd = [exe, *flags, "-o", tmp_so, tmp_c, "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
            if proc.returncode != 0:
                tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
                raise CompilationError(
                    f"compiling the fast-path C code failed ({' '.join(cmd[:4])} ... exit {proc.returncode}): "
                    f"{tail[:400]}; the CVODES path, hipslip_casadi.solve_gait, needs no compiler"
                )
            with open(tmp_so, "rb") as fh:
                binary = fh.read()
            manifest = dict(manifest, size=len(binary), sha256=hashlib.sha256(binary).hexdigest(),
                            compiler_path=exe, compiler_version=_compiler_version(exe))
            os.chmod(tmp_c, 0o644)
            os.chmod(tmp_so, 0o755)
            os.replace(tmp_c, library.with_suffix(".c"))  # kept beside the library for inspection
            os.replace(tmp_so, library)  # atomic: a reader sees no library or a complete one
            # the compiler's own output, read whole above: recorded as loaded, no child needs to load it
            manifest["loaded"] = _identity(os.lstat(library))
            _write_atomically(_manifest_path(library), (json.dumps(manifest, indent=1) + "\n").encode())
        except (OSError, subprocess.SubprocessError) as err:
            raise CompilationError(
                f"running the C compiler {compiler!r} failed ({err}); the CVODES path, "
                "hipslip_casadi.solve_gait, needs no compiler"
            ) from None
    finally:
        for tmp in (tmp_so, tmp_c):
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)


def _label(equations):
    """The manifest's name of the equations: the same in every process.

    Not ``equations.describe()``: it leaves out the default speed measure and liftoff rule by identity, and
    equations unpickled in a sweep's worker hold copies of them, so the parent and its workers wrote
    different manifests for the same code and rebuilt each other's library on every sweep.
    """
    if not hasattr(equations, "speed_measure"):  # a model with its own phases: its equations say it all
        return equations.describe()
    return (f"{equations.model.describe()}, speed {equations.speed_measure.name}, "
            f"liftoff {equations.liftoff_rule.name}")


def load_library(source: str, stem: str, names: List[str], equations: "GaitEquations | WalkingEquations",
                 steps: int, folder: Path, compiler: str, optimization: str,
                 identity: Optional[Dict[str, Any]] = None,
                 extra_flags: Tuple[str, ...] = ()) -> Tuple[Path, bool, List[Any]]:
    """Compile C ``source`` (or find it in the disk cache, checked as the module docstring says) and load its
    functions ``names``: ``(library path, built here, the external functions in the order of names)``.

    The one build of every generated library of the backends: the compiled backend's own
    (:func:`compiled_gait_functions`) and any other generated from :mod:`.statement` (the batched backend's
    mapped functions), each under a file name keyed by a hash of its source, the CasADi version, the damping
    model, the step count, the compiler and its flags.

    Parameters
    ----------
    source : str
        The generated C source.
    stem : str
        The library's file name before the hash (``hipslip_fast_`` and :func:`.statement.function_suffix`).
    names : list of str
        The functions to load from it.
    equations, steps
        What it computes (recorded in the manifest, the model's damping law too).
    folder : pathlib.Path
        The cache folder (:func:`cache_dir`).
    compiler, optimization : str
        As in :class:`FastOptions`.
    identity : dict, optional
        More manifest entries that identify the library (checked before a load like the others).
    extra_flags : tuple of str, optional
        Compiler flags after the compiled backend's (in the key and the manifest too): the vector library's
        ``-x c++`` (:mod:`.simd`).

    Raises
    ------
    CompilationError
        As :func:`compiled_gait_functions`.
    """
    # no contraction of a * b + c into one fused multiply-add: where a target has FMA in its base set (aarch64)
    # the compiler would fuse a product in one function and not in another that shares it, and the functions
    # without sensitivities would no longer give the same bits as those with them
    flags = [optimization, "-ffp-contract=off", "-fPIC", "-shared", *extra_flags]
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # casadi's types do not declare it
    key = "\n".join([source, casadi_version, equations.model.damping_model, str(steps), compiler, *flags])
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    library = Path(folder) / f"{stem}_{digest}.so"
    expected = {  # what identifies the library; _compile adds its size, sha256 and the compiler's version
        "format": _MANIFEST_FORMAT, "library": library.name, "casadi": casadi_version,
        "source_sha256": hashlib.sha256(source.encode()).hexdigest(), "model": _label(equations),
        "damping_model": equations.model.damping_model,
        "steps": steps, "compiler": compiler, "flags": flags, **(identity or {}),
    }
    _check_cache_folder(library.parent)
    built = False
    if _checked_library(library, expected, names) is not None:
        with _folder_lock(library.parent):
            problem = _checked_library(library, expected, names, locked=True)  # another process may have built it
            if problem is not None:
                if problem:
                    _log.warning("hipslip-casadi: the cached fast-path library %s %s; rebuilding it", library,
                                 problem)
                _compile(source, library, compiler, flags, dict(expected, hipslip_casadi=package_version()))
                built = True
    try:
        with captured_stderr():
            functions = [ca.external(n, str(library)) for n in names]
    except RuntimeError as err:
        raise CompilationError(
            f"loading the compiled fast-path library {library} failed ({str(err).strip().splitlines()[-1][:200]}); "
            "delete it to rebuild, or use the CVODES path, hipslip_casadi.solve_gait"
        ) from None
    return library, built, functions


@functools.lru_cache(maxsize=None)
def _compiled(equations, steps, folder, compiler, optimization):
    t0 = time.perf_counter()
    try:
        source, newton_name, details_name, residual_name = generate_source(equations, steps)
    except RuntimeError as err:  # pragma: no cover - CasADi failure
        raise CompilationError(f"CasADi code generation of the fast path failed: {err}") from None
    names = [newton_name, details_name, residual_name, summary_name(steps)]
    if steps % 2 == 0:
        names.append(step_doubling_name(steps))
    library, built, (newton, details, residual, summary, *doubling) = load_library(
        source, f"hipslip_fast_{function_suffix(equations, steps)}", names, equations,
        steps, folder, compiler, optimization)
    return CompiledGaitFunctions(equations, steps, library, built, time.perf_counter() - t0, newton,
                                 details, summary, doubling[0] if doubling else None, residual)


def compiled_gait_functions(options: "FastOptions | None" = None, *,
                            model: "GaitModel | None" = None,
                            equations: "GaitEquations | None" = None) -> CompiledGaitFunctions:
    """The compiled functions of a model (default the paper's; its damping law included): built once, cached on disk.

    Parameters
    ----------
    options : FastOptions, optional
        Default ``FastOptions()``. Its ``steps``, ``cache_dir``, ``compiler`` and ``optimization`` select the library.
    model, equations : optional
        The model, or its gait equations (see :func:`hipslip_casadi.solve_gait`).

    Returns
    -------
    CompiledGaitFunctions

    Raises
    ------
    CompilationError
        No compiler, compilation failed, the cache folder cannot be created, read or written, belongs to
        another user or is writable by group or others, or the library cannot be loaded.
    """
    options = FastOptions() if options is None else check_instance("options", options, FastOptions)
    return _compiled(equations_for(model, equations), options.steps, cache_dir(options),
                     options.compiler, options.optimization)
