"""Shared fixtures: solved gaits are expensive enough to share within a session."""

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
