"""The one door to the backends: a backend defined here, not in the package, is used by every analysis.

:class:`Counting` wraps the CVODES backend and counts the calls of each protocol member; every analysis is
given it (as an object, or by the name it is registered under in an entry-point group of a distribution
made here) and the test asserts the calls it needs were made on it. An analysis that took its backend from
anywhere else (a string test, an options type test, the CVODES stride map directly) would leave a counter
at zero and fail here. The last test greps the package for such choices.
"""

from __future__ import annotations

import collections
import importlib.metadata
import io
import re
import sys
import tokenize
from contextlib import redirect_stdout
from pathlib import Path

import pytest

from hipslip_casadi.model import HipSlip
from hipslip_casadi import GaitBackend, Parameters, backend_for, solve_gait, verify_gait
from hipslip_casadi.backends.cvodes import cvodes_backend
from hipslip_casadi.calibration import CalibrationTarget, TargetPoint, calibrate, predict
from hipslip_casadi.cli import main
from hipslip_casadi.continuation import continue_gait
from hipslip_casadi.exceptions import ParameterError
from hipslip_casadi.sensitivities import gait_sensitivities
from hipslip_casadi.simulation import simulate, stance_forces
from hipslip_casadi.stability import scan_stability
from hipslip_casadi.sweep import SweepSpec, parse_axis, run_sweep
from hipslip_casadi.testing import check_gaits

PACKAGE = Path(__file__).resolve().parents[1] / "hipslip_casadi"
#: The name the counting backend is registered under (an entry point of a distribution made by a fixture).
NAME = "counting-test"


class Counting:
    """The CVODES backend of the same equations, counting the calls of each member (a third backend)."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = collections.Counter()
        self.name = NAME
        for attr in ("label", "solver_label", "equations", "options", "quick_intermediate",
                     "reference"):
            setattr(self, attr, getattr(inner, attr))

    @property
    def last_matrix(self):
        return self.inner.last_matrix


#: The protocol's methods, each counted on the way to the wrapped backend.
METHODS = ("solve", "evaluate", "polish", "model_check", "stance_trajectory", "locate_liftoff", "prepare",
           "residual_function", "stride_function")


def _counted(member):
    def call(self, *args, **kwargs):
        self.calls[member] += 1
        return getattr(self.inner, member)(*args, **kwargs)

    call.__name__ = member
    return call


for _member in METHODS:
    setattr(Counting, _member, _counted(_member))


_MADE = {}


def counting_factory(options, *, model=None, equations=None):
    """The registered factory: one Counting backend per CVODES backend (so that repeated lookups share counts)."""
    inner = cvodes_backend(options, model=model, equations=equations)
    return _MADE.setdefault(inner, Counting(inner))


@pytest.fixture
def counting():
    """A fresh counting backend of the default CVODES backend (bilinear damping, the paper's model)."""
    return Counting(cvodes_backend())


@pytest.fixture(scope="module")
def gait():
    return solve_gait(Parameters(), 3.0)


@pytest.fixture
def registered(tmp_path, monkeypatch):
    """:func:`counting_factory` registered under :data:`NAME` in the entry-point group, by a distribution
    made here (a dist-info folder on sys.path): no package edit, as another package would register it."""
    dist = tmp_path / "hipslip_counting_test-0.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: hipslip-counting-test\nVersion: 0.0\n")
    (dist / "entry_points.txt").write_text(f"[hipslip_casadi.backends]\n{NAME} = {__name__}:counting_factory\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, __name__, sys.modules[__name__])
    importlib.invalidate_caches()
    _MADE.clear()
    return NAME


def test_the_lookup(counting, registered):
    assert isinstance(counting, GaitBackend)
    assert backend_for(counting) is counting
    assert backend_for(registered) is counting_factory(None)
    assert backend_for("cvodes") is cvodes_backend() and backend_for(None) is cvodes_backend()
    linear = HipSlip(damping_model="linear")
    assert backend_for(counting_factory, model=linear).equations.model == linear
    with pytest.raises(ParameterError, match="backend must be one of cvodes, compiled, batched, counting-test"):
        backend_for("nope")
    with pytest.raises(ParameterError, match=r"built for hipslip, not hipslip \(linear damping\)"):
        backend_for(counting, model=linear)


def test_solve_and_verify(counting, gait):
    g = solve_gait(Parameters(), 3.0, backend=counting)
    assert counting.calls["solve"] > 0 and counting.calls["model_check"] == 1
    assert g.unknowns() == pytest.approx(gait.unknowns(), rel=1e-9)
    v = verify_gait(g.parameters, g.speed, g.unknowns(), backend=counting)
    assert counting.calls["model_check"] == 2 and v.residual == g.residual


def test_stability(counting, gait):
    scan = scan_stability(gait, "damping", floor=19000.0, ratio=0.96, tolerance=2000.0, backend=counting)
    assert counting.calls["solve"] > 0 and counting.calls["model_check"] == len(scan.values) - 1


def test_sensitivities(counting, gait):
    s = gait_sensitivities(gait, backend=counting)
    assert counting.calls["stride_function"] == 1
    assert s.elasticity("torque", "mass") == pytest.approx(gait_sensitivities(gait).elasticity("torque", "mass"),
                                                           rel=1e-5)


def test_simulation(counting, gait):
    sim = simulate(gait.parameters, 2, gait.touchdown_velocity, gait.torque, backend=counting)
    assert counting.calls["locate_liftoff"] == 2
    ref = simulate(gait.parameters, 2, gait.touchdown_velocity, gait.torque)
    assert [s.stance_time for s in sim.strides] == [s.stance_time for s in ref.strides]
    forces = stance_forces(gait.parameters, gait, 20, backend=counting)
    assert counting.calls["stance_trajectory"] == 1 and len(forces["F_y"]) == 21


def test_continuation(counting, gait):
    result = continue_gait(gait, "speed", 3.02, max_points=3, backend=counting)
    assert counting.calls["residual_function"] == 1
    assert counting.calls["model_check"] >= len(result.points)


def test_sweep_by_registered_name(registered, tmp_path):
    spec = SweepSpec((parse_axis("speed=2.95:3.05:2"),), backend=registered)
    result = run_sweep(spec, tmp_path / "sweep", command="test door")
    backend = counting_factory(None)
    assert [r["status"] for r in result.rows] == ["verified", "verified"]
    assert backend.calls["prepare"] == 1 and backend.calls["solve"] > 0 and backend.calls["model_check"] == 2


def test_calibration(counting, gait):
    target = CalibrationTarget("one point", (TargetPoint("100/50", 1.0, 0.5, 62.0, 2.1),), "test")
    made = predict(target, {"relative_stiffness": 16.0}, backend=counting)
    assert counting.calls["model_check"] == 2  # the reference condition and the point's
    result = calibrate(target.with_values(made.values), ("relative_stiffness",), start={"relative_stiffness": 16.5},
                       backend=counting)
    assert counting.calls["model_check"] > 4
    assert result.values["relative_stiffness"] == pytest.approx(16.0, rel=1e-4)


def test_check_gaits_and_the_command_line(counting, registered, tmp_path):
    """check_gaits with the object; ``hipslip solve`` and ``hipslip check`` with the registered name."""
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["solve", "--json", "--backend", registered]) == 0
    by_name = counting_factory(None)
    assert by_name.calls["model_check"] == 1
    path = tmp_path / "gait.json"
    path.write_text(out.getvalue())
    assert check_gaits(path, backend=counting)[0].ok
    assert counting.calls["model_check"] == 1
    with redirect_stdout(io.StringIO()):
        assert main(["check", str(path), "--backend", registered]) == 0
    assert by_name.calls["model_check"] == 2


def _code_tokens(path):
    with open(path, "rb") as fh:
        return [t for t in tokenize.tokenize(fh.readline)
                if t.type not in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.ENCODING)]


#: Where a backend may be chosen by name or options type: the lookup (and the backends' own modules, which
#: check their own options) and the command line's choices of backend flags.
CHOOSERS = ("backends", "commands/arguments.py")


def _choices(path):
    """(line, text) of each backend name compared, and each options type tested, in a module's code."""
    toks = _code_tokens(path)
    found = []
    for i, t in enumerate(toks):
        if t.type == tokenize.STRING and re.fullmatch(r"[\"'](cvodes|compiled)[\"']", t.string):
            near = [toks[j].string for j in (i - 1, i + 1) if 0 <= j < len(toks)]
            if any(s in ("==", "!=", "in") for s in near):
                found.append((t.start[0], t.line.strip()))
        if t.type == tokenize.NAME and t.string in ("isinstance", "check_instance", "issubclass"):
            depth, j = 0, i + 1
            while j < len(toks):
                s = toks[j].string
                depth += s == "("
                depth -= s == ")"
                if depth == 0:
                    break
                if toks[j].type == tokenize.NAME and s in ("FastOptions", "SolverOptions"):
                    found.append((t.start[0], t.line.strip()))
                    break
                j += 1
        if t.type == tokenize.NAME and t.string == "getattr" and i + 2 < len(toks) and toks[i + 2].string == "backend":
            found.append((t.start[0], t.line.strip()))  # an undeclared member read off a backend
    return found


def test_backends_are_chosen_only_at_the_door(tmp_path):
    """A grep: backend names compared and FastOptions/SolverOptions type tests appear only in the lookup and the
    CLI's choices (the check fails on the code before the door: stability.py tested ``FastOptions``)."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith(CHOOSERS):
            continue
        offenders += [f"{rel}:{line}: {text}" for line, text in _choices(path)]
    assert offenders == []
    # the check sees what it looks for, and not a name in a message
    assert _choices(PACKAGE / "commands" / "arguments.py")
    sample = tmp_path / "sample.py"
    sample.write_text('if isinstance(options, FastOptions):\n    pass\nif "compiled" != name:\n    pass\n'
                      'x = getattr(backend, "quick_intermediate", False)\nmessage = "use \'cvodes\' or SolverOptions"\n'
                      'check_instance("solver", solver, GaitOptions, "SolverOptions or FastOptions")\n')
    assert [line for line, _ in _choices(sample)] == [1, 3, 5]

