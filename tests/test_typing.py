"""The package type-checks: mypy at its default strictness (annotated functions checked), in CI.

The level is stated in pyproject.toml ([tool.mypy]): mypy's defaults, with imports of packages that
ship no type information (tomli, dask) not followed. Every public function of the package is annotated
(tests/test_api_docs.py or this module's second test says which are not). A user's code sees the public
API fully typed: tests/data/downstream_typing.py passes ``mypy --strict --disallow-any-expr``.
"""

import importlib
import inspect
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import hipslip_casadi

ROOT = Path(hipslip_casadi.__file__).resolve().parent


def test_mypy_passes_on_the_package():
    mypy = pytest.importorskip("mypy")  # in the test extra
    assert mypy
    out = subprocess.run([sys.executable, "-m", "mypy", str(ROOT)], capture_output=True, text=True,
                         cwd=ROOT.parent, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-1000:]


DOWNSTREAM = Path(__file__).parent / "data" / "downstream_typing.py"

#: What a user's ``mypy --strict`` makes of the package: types read from it, its own errors not reported
#: (as for any installed package); what the package imports without type information is not followed.
_DOWNSTREAM_CONFIG = """[mypy]
[mypy-hipslip_casadi.*]
ignore_errors = True
[mypy-tomli,dask.*,distributed.*,hipslip_studies,hipslip_studies.*]
ignore_missing_imports = True
"""


def test_a_downstream_file_passes_mypy_strict_with_no_any_from_the_package(tmp_path):
    """The README's calls, the results' fields, the loaders and the Literal options, as a user writes them:
    every call is to a typed function and no expression's type has an ``Any`` in it (--disallow-any-expr).
    In the same run (one check of the package's types) a misspelt option is a type error in a user's code,
    not only at run time: the options are Literal types."""
    pytest.importorskip("mypy")
    config = tmp_path / "mypy.ini"
    config.write_text(_DOWNSTREAM_CONFIG)
    misspelt = tmp_path / "misspelt.py"
    misspelt.write_text("from hipslip_casadi import Parameters\n"
                        "from hipslip_casadi.calibration import calibrate, metabolic_target\n"
                        "from hipslip_casadi.simulation import simulate\n\n"
                        "simulate(Parameters(), 1, (3.0, -0.5), 10.0, regulator='proportionnal')\n"
                        "calibrate(metabolic_target(), normalisation='per-meter')\n")
    # run from the checkout, so the package is read from its sources (an editable install's import hook is
    # invisible to mypy); the cache in tmp_path, so the package's own check is not mixed with this one
    out = subprocess.run([sys.executable, "-m", "mypy", "--strict", "--disallow-any-expr", "--config-file",
                          str(config), "--cache-dir", str(tmp_path / "cache"), str(DOWNSTREAM), str(misspelt)],
                         capture_output=True, text=True, cwd=ROOT.parent, timeout=300)
    errors = [line for line in out.stdout.splitlines() if ": error:" in line]
    assert out.returncode == 1 and len(errors) == 2, out.stdout[-3000:] + out.stderr[-1000:]
    assert errors[0].startswith(f"{misspelt}:5:") and 'Argument "regulator" to "simulate"' in errors[0]
    assert errors[1].startswith(f"{misspelt}:6:") and 'Argument "normalisation" to "calibrate"' in errors[1]


def _public_functions():
    for info in pkgutil.walk_packages(hipslip_casadi.__path__, "hipslip_casadi."):
        if info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name, None)
            if inspect.isfunction(obj) and obj.__module__ == mod.__name__:
                yield f"{mod.__name__}.{name}", obj


def test_every_public_function_is_annotated():
    missing = []
    for name, fn in _public_functions():
        sig = inspect.signature(fn)
        params = [p for p in sig.parameters.values() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
        if sig.return_annotation is inspect.Signature.empty or any(
                p.annotation is inspect.Parameter.empty for p in params):
            missing.append(name)
    assert not missing, f"{len(missing)} public functions without complete annotations: {missing}"


def test_every_name_a_module_exports_exists():
    """``from module import *`` works and a checker finds each exported name: every entry of each module's
    ``__all__`` is defined (io listed the loaders after they had moved to hipslip_casadi.loaders)."""
    missing = []
    for info in pkgutil.walk_packages(hipslip_casadi.__path__, "hipslip_casadi."):
        if info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        missing += [f"{info.name}.{name}" for name in getattr(mod, "__all__", []) if not hasattr(mod, name)]
    assert not missing, f"names in __all__ that the module does not define: {missing}"

