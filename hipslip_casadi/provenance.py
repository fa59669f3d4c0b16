"""Where a result comes from: the provenance record of every JSON output and report.

On the ground floor (it imports nothing of the package but its version), so that analyses,
studies and commands all record the same provenance without importing each other.
"""

from __future__ import annotations

import functools
import os
import platform
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

__all__ = ["package_version", "provenance", "provenance_markdown", "git_commit", "command_text", "show_versions",
           "versions", "BUILD_COMMIT_FILE"]


def package_version() -> str:
    """The package's version (``hipslip_casadi.__version__``).

    Read from the package object, which Python imports before any of its modules: an import of the package
    (``from . import __version__``) would reach every layer from this, the lowest.
    """
    return sys.modules[__package__].__version__


#: The file in which a build of the package records the commit it was built from (``setup.py``'s build step).
BUILD_COMMIT_FILE = "_build_commit.txt"


def _recorded_commit(path: Path) -> Optional[str]:
    try:
        text = path.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError):
        return None
    return text if re.fullmatch(r"[0-9a-f]{40}(-dirty)?", text) else None


@functools.lru_cache(maxsize=None)
def git_commit(root: Optional[Path] = None) -> Optional[str]:
    """The commit of the git checkout the package runs from (``-dirty`` appended when tracked files changed).

    The generated ``results/`` do not count: regenerating them study by study changes them, not the code
    that made them.

    An installed copy (``pip install .``, not editable) has no checkout: it answers with the commit its build
    recorded (``_build_commit.txt`` beside this module, written by the build step in ``setup.py``), None when it
    recorded none (built outside a checkout) or git is not there.

    Parameters
    ----------
    root : pathlib.Path, optional
        The checkout; default the one this package is imported from.
    """
    here = Path(__file__).resolve().parent
    if root is None and not (here.parent / ".git").exists():
        return _recorded_commit(here / BUILD_COMMIT_FILE)
    root = here.parent if root is None else Path(root)
    if not (root / ".git").exists():
        return None
    try:
        def git(*args):
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=5,
                                  env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"})

        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results")
        return head.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _version(distribution: str) -> Optional[str]:
    """The installed version of ``distribution`` without importing it (None when it is not installed)."""
    from importlib import metadata

    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def command_text(argv: Optional[Sequence[str]] = None) -> str:
    """A command line as provenance records it: ``hipslip`` and its arguments, shell-quoted.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program's name; default the running process's (``sys.argv[1:]``).
    """
    return " ".join(["hipslip", *(shlex.quote(str(a)) for a in (sys.argv[1:] if argv is None else argv))])


def provenance(command: Optional[str] = None) -> Dict[str, Any]:
    """Where a result comes from, for every JSON output and report (schema ``"provenance"``).

    Parameters
    ----------
    command : str, optional
        The command line to record; default the running process's (:func:`command_text`).

    Returns
    -------
    dict
        The package, CasADi, NumPy, matplotlib and Python versions, the platform,
        the git commit (when run from a checkout, else None), the command and
        the UTC date (ISO 8601).
    """
    import numpy

    return {
        "hipslip_casadi": package_version(),
        "casadi": _version("casadi"),
        "numpy": numpy.__version__,
        "matplotlib": _version("matplotlib"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "git_commit": git_commit(),
        "command": command if command is not None else command_text(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def provenance_markdown(prov: Dict[str, Any]) -> List[str]:
    """The lines of a report's provenance block (Markdown list items) of :func:`provenance`'s dict.

    Parameters
    ----------
    prov : dict
        A :func:`provenance` dict.

    Returns
    -------
    list of str
    """
    return [
        f"- hipslip-casadi {prov.get('hipslip_casadi')}, CasADi {prov.get('casadi')}, NumPy {prov.get('numpy')}, "
        f"matplotlib {prov.get('matplotlib')}, Python {prov.get('python')} ({prov.get('platform')})",
        f"- git commit: {prov.get('git_commit') or 'not run from a git checkout'}",
        f"- command: `{prov.get('command')}`",
        f"- date (UTC): {prov.get('date')}",
    ]


#: The distributions :func:`versions` reports: the package's dependencies, then its optional ones.
_REPORTED = ("casadi", "numpy", "matplotlib", "pandas", "xarray", "dask", "distributed", "scipy", "jsonschema",
             "sphinx", "pytest")


def versions() -> Dict[str, Optional[str]]:
    """What :func:`show_versions` prints, as a dict: the package's version and git commit, Python, the
    platform, a C compiler on PATH (the compiled backend's need) and the installed version of each
    dependency and optional dependency (None when it is not installed).
    """
    import shutil

    compiler = next((c for c in ("gcc", "cc", "clang") if shutil.which(c)), None)
    return {
        "hipslip_casadi": package_version(),
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "c_compiler": compiler,
        **{name: _version(name) for name in _REPORTED},
    }


def show_versions() -> None:
    """Print the versions of the package, Python, the platform, a C compiler and every dependency, one per
    line: what a bug report should carry (``python -c "import hipslip_casadi; hipslip_casadi.show_versions()"``).
    """
    info = versions()
    width = max(len(k) for k in info)
    for key, value in info.items():
        print(f"{key:<{width}}  {value if value is not None else '(not installed)' if key in _REPORTED else '-'}")
