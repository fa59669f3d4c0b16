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
    """The fast path's compiled code goes to a session folder, never to ~/.cache (subprocesses inherit it)."""
    import os

    old = os.environ.get("HIPSLIP_CACHE_DIR")
    os.environ["HIPSLIP_CACHE_DIR"] = str(tmp_path_factory.mktemp("hipslip-cache"))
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
