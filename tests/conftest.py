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
