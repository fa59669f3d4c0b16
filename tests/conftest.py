"""Shared fixtures: solved gaits are expensive enough to share within a session; the C compiler probe."""

import functools
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from hipslip_casadi import Parameters, solve_gait


@pytest.fixture(scope="session")
def nominal_gait():
    """The nominal gait: Table 1 parameters, k = 10 kN/m, 3 m/s."""
    return solve_gait(Parameters(), speed=3.0)


@pytest.fixture(autouse=True)
def _no_files_in_cwd(tmp_path, monkeypatch):
    """Run every test from its own temporary folder, so nothing lands in the checkout."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="session", autouse=True)
def _compiled_code_cache(tmp_path_factory):
    """The fast path's compiled code goes to a session folder, never to ~/.cache (subprocesses inherit it).

    Under pytest-xdist the workers of one run share the folder (the run's own base folder, made afresh for each
    run), so each library is built once a run rather than once a worker; concurrent first builds of one
    library are atomic (tests/test_fast_path.py)."""
    import os

    old = os.environ.get("HIPSLIP_CACHE_DIR")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        folder = tmp_path_factory.getbasetemp().parent / "hipslip-cache"
        folder.mkdir(mode=0o700, exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("hipslip-cache")
    os.environ["HIPSLIP_CACHE_DIR"] = str(folder)
    yield
    if old is None:
        os.environ.pop("HIPSLIP_CACHE_DIR", None)
    else:
        os.environ["HIPSLIP_CACHE_DIR"] = old


@functools.lru_cache(maxsize=None)
def c_compiler_problem():
    """Why the compiled backend cannot build here, or ``""`` where it can.

    The probe does what the backend's build does (``hipslip_casadi.backends.compiled.build``): the default
    ``FastOptions().compiler`` looked up on ``PATH`` (``shutil.which``), run with the backend's flags to make a
    shared library, which is then loaded and called. A machine without a working compiler skips the tests that
    need one, with this reason; where the probe passes, a failing build is a failure as it should be.
    """
    import ctypes

    from hipslip_casadi.backends.compiled import FastOptions

    compiler = FastOptions().compiler
    exe = shutil.which(compiler)
    if exe is None:
        return f"the C compiler {compiler!r} is not on PATH"
    with tempfile.TemporaryDirectory(prefix="hipslip-cc-probe.") as folder:
        src, lib = Path(folder) / "probe.c", Path(folder) / "probe.so"
        src.write_text("double hipslip_probe(double x) { return 2.0 * x; }\n")
        try:
            proc = subprocess.run([exe, "-O1", "-ffp-contract=off", "-fPIC", "-shared", "-o", str(lib), str(src),
                                   "-lm"], capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.SubprocessError) as err:
            return f"the C compiler {exe} cannot be run ({err})"
        if proc.returncode != 0:
            tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-2:])
            return f"the C compiler {exe} cannot build a shared library (exit {proc.returncode}: {tail[:200]})"
        try:
            probe = ctypes.CDLL(str(lib)).hipslip_probe
            probe.restype, probe.argtypes = ctypes.c_double, [ctypes.c_double]
            if probe(1.5) != 3.0:
                return f"a shared library built by {exe} computes wrong values"
        except OSError as err:
            return f"a shared library built by {exe} cannot be loaded ({err})"
    return ""


@pytest.fixture(scope="session")
def c_compiler():
    """Use in a test (or a fixture) that needs the compiled backend: skips it, with the reason, where no C
    compiler works (:func:`c_compiler_problem`)."""
    problem = c_compiler_problem()
    if problem:
        pytest.skip(f"the compiled backend needs a working C compiler: {problem}")


class JournalBytes:
    """The journal layout of :mod:`hipslip_casadi.sweep.journal`, written here again from its documented form
    (file head, blocks sealed and chained with SHA-256), sharing no code with the module: journals made here
    read back only if the module reads what its documentation says it writes."""

    MAGIC, FORMAT = b"HSJOURNL", 3

    @classmethod
    def seal(cls, header, blocks, *, magic=None, version=None):
        """The bytes of a journal: ``header`` (a dict, or raw bytes) in block 0, then one block per list of
        packed records (``hipslip_casadi.sweep.journal.pack_record``)."""
        import hashlib
        import json
        import struct

        head = struct.pack("<8sI", cls.MAGIC if magic is None else magic, cls.FORMAT if version is None else version)
        prev, out = hashlib.sha256(head).digest(), [head]
        payloads = [(header if isinstance(header, bytes) else json.dumps(header).encode(), 0)]
        payloads += [(b"".join(records), len(records)) for records in blocks]
        for seq, (payload, n) in enumerate(payloads):
            block_head = struct.pack("<4sIII", b"BLCK", seq, n, len(payload))
            check = hashlib.sha256(prev + block_head).digest()[:8]
            prev = hashlib.sha256(prev + block_head + payload).digest()
            out += [block_head, check, payload, prev]
        return b"".join(out)

    @staticmethod
    def blocks(data):
        """(start, end) of every whole block of the journal bytes ``data`` (by their heads' lengths only)."""
        import struct

        o, spans = 12, []
        while o + 24 <= len(data):
            length = struct.unpack_from("<I", data, o + 12)[0]
            end = o + 24 + length + 32
            if end > len(data):
                break
            spans.append((o, end))
            o = end
        return spans


@pytest.fixture(scope="session")
def journal_bytes():
    """:class:`JournalBytes`: journals written from the documented layout."""
    return JournalBytes
