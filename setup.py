"""Build hook of hipslip-casadi (everything else is in pyproject.toml).

A non-editable install (``pip install .``) copies the package out of its git checkout, so provenance
could not name the commit it was built from. This build step records that commit in the built package
(``hipslip_casadi/_build_commit.txt``, read by :func:`hipslip_casadi.provenance.git_commit`), with
``-dirty`` when tracked files other than ``results/`` differed from it. An editable install reads git
at run time instead; a build outside a checkout records nothing.
"""

import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
COMMIT_FILE = "_build_commit.txt"


def checkout_commit():
    """The commit of the checkout being built (``-dirty`` appended when it has changes), or None."""
    def git(*args):
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=10)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0 or not (ROOT / ".git").exists():
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results")
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")


class BuildPyWithCommit(build_py):
    """build_py, then the checkout's commit written into the built package (not for an editable install)."""

    def run(self):
        super().run()
        commit = checkout_commit()
        if commit and not getattr(self, "editable_mode", False):
            target = Path(self.build_lib) / "hipslip_casadi" / COMMIT_FILE
            target.write_text(commit + "\n", encoding="utf-8")


setup(cmdclass={"build_py": BuildPyWithCommit})
