"""Build hook of hipslip-casadi (everything else is in pyproject.toml).

A non-editable install (``pip install .``) copies the package out of its git checkout, so provenance
could not name the commit it was built from. This build step records that commit in the built package
(``hipslip_casadi/_build_commit.txt``, read by :func:`hipslip_casadi.provenance.git_commit`), with
``-dirty`` when tracked files other than ``results/`` differed from it. An editable install reads git
at run time instead; a build outside a checkout records nothing.
"""

import importlib.util
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def _provenance():
    """The package's provenance module, loaded from its file: the package itself cannot be imported here (its
    dependencies are not in the build environment), and that module needs only the standard library."""
    spec = importlib.util.spec_from_file_location("_hipslip_provenance", ROOT / "hipslip_casadi" / "provenance.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class BuildPyWithCommit(build_py):
    """build_py, then the checkout's commit written into the built package (not for an editable install)."""

    def run(self):
        super().run()
        provenance = _provenance()
        commit = provenance.git_commit(ROOT)  # the run-time rule: -dirty unless only results/ changed
        if commit and not getattr(self, "editable_mode", False):
            target = Path(self.build_lib) / "hipslip_casadi" / provenance.BUILD_COMMIT_FILE
            target.write_text(commit + "\n", encoding="utf-8")


setup(cmdclass={"build_py": BuildPyWithCommit})
