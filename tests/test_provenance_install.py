"""Provenance names the commit from a non-editable install too: the build step (setup.py) records it."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hipslip_casadi.provenance import BUILD_COMMIT_FILE, _recorded_commit, git_commit

ROOT = Path(__file__).resolve().parent.parent


def test_a_recorded_commit_is_read_and_junk_is_not(tmp_path):
    f = tmp_path / BUILD_COMMIT_FILE
    f.write_text("0123456789abcdef0123456789abcdef01234567-dirty\n")
    assert _recorded_commit(f) == "0123456789abcdef0123456789abcdef01234567-dirty"
    f.write_text("not a commit; rm -rf /\n")
    assert _recorded_commit(f) is None
    assert _recorded_commit(tmp_path / "missing.txt") is None
    assert git_commit(tmp_path) is None  # a folder that is not a checkout


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(),
                    reason="needs git and a git checkout of the repository")
def test_the_build_step_records_the_commit_and_the_built_copy_reads_it(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True, timeout=120)
    head = subprocess.run(["git", "-C", str(clone), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    # the build step a wheel is made from (pip install . runs it in its own build environment)
    site = tmp_path / "site"
    build = subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(site)],
                           capture_output=True, text=True, timeout=300, cwd=clone)
    assert build.returncode == 0, build.stdout + build.stderr
    assert (site / "hipslip_casadi" / BUILD_COMMIT_FILE).read_text().strip() == head
    # the installed copy, run from elsewhere (no checkout above it), names that commit in its provenance
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "site")}
    probe = subprocess.run([sys.executable, "-c", "import hipslip_casadi, hipslip_casadi.provenance as p; "
                            "print(hipslip_casadi.__file__); print(p.provenance()['git_commit'])"],
                           capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    assert probe.returncode == 0, probe.stderr
    where, commit = probe.stdout.split()
    assert Path(where).is_relative_to(tmp_path / "site") and commit == head
