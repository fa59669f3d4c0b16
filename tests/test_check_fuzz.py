"""The damaged-reference fuzz test of ``hipslip check``: deletions, type swaps, nesting and huge numbers.

Each example damages one key that the check reads, in one of the four forms of a file (a gait of
``hipslip solve --json``, a list of them, ``{"gaits": ...}``, the package's reference file), and runs
``hipslip check`` in-process through :func:`hipslip_casadi.cli.main`. A damaged file must never pass and
never give a traceback: exit 2 with one line on stderr naming the file, found before any gait is solved;
only a huge but finite stored quantity is readable, and then it has moved (exit 1).

The re-solve is replaced by the stored gait itself (``testing._solve``), so an example costs milliseconds
and "moved" means the damaged value differs from the undamaged one; the real re-solve is what
tests/test_check.py runs.
"""

import contextlib
import copy
import io
import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import hipslip_casadi.testing as testing
from hipslip_casadi.cli import main
from hipslip_casadi.testing import DEFAULT_TOLERANCES

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_gaits.json").read_text())
CASE = "k=15kN/m 130/130"  # a case with parameters of its own
KREL_CASE = "Krel=25 100/25"
RECORDED = ("mass", "gravity", "stiffness", "damping", "damping_model", "leg_length")  # a saved gait's parameters
DERIVED = ("relative_stiffness", "landing_angle_deg", "landing_angle_rad")  # one landing angle form suffices

#: (path in the gait object, may it be deleted): the keys the check reads; the other keys of a gait are not read.
GAIT_PATHS = ([((q,), True) for q in DEFAULT_TOLERANCES] + [(("speed",), True), (("parameters",), True)]
              + [(("parameters", k), True) for k in RECORDED] + [(("parameters", k), False) for k in DERIVED]
              + [((k,), False) for k in ("kind", "model", "speed_measure", "liftoff_rule")])
#: The same for the reference file; a case's ``spec.params`` keys and ``krel`` are optional (documented defaults).
REFERENCE_PATHS = ([(("tolerances",), True), (("cases",), True), (("cases", CASE), False)]
                   + [(("tolerances", q), True) for q in REFERENCE["tolerances"]]
                   + [(("tolerances", "torque", "rel"), True)]
                   + [(("cases", CASE, k), True) for k in ("spec", "values")]
                   + [(("cases", CASE, "spec", k), True) for k in ("speed", "params")]
                   + [(("cases", CASE, "spec", "params", k), False) for k in REFERENCE["cases"][CASE]["spec"]["params"]]
                   + [(("cases", KREL_CASE, "spec", "krel"), False)]
                   + [(("cases", CASE, "values", q), True) for q in REFERENCE["cases"][CASE]["values"]])
FORMS = ("gait", "list", "gaits", "reference")
#: Texts that are valid values of some key (a valid edit, not damage).
VALID_TEXTS = ("gait", "stride", "vertical_force", "bilinear", "linear")
HUGE = (1e300, -1e300, 10 ** 400, -10 ** 400, float("inf"), float("-inf"), float("nan"))

VALUES = st.one_of(
    st.none(), st.booleans(), st.text(max_size=12), st.sampled_from(["3", "210", "1e3", "NaN", ""]),
    st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=3),
    st.dictionaries(st.sampled_from(["", "?", "x 1"]), st.integers(), max_size=2), st.sampled_from(HUGE))
DAMAGE = st.one_of(st.just(("delete", None)), st.tuples(st.just("value"), VALUES),
                   st.tuples(st.just("nest"), st.integers(1, 3000)))

HOLE = "\u0000hole"  # put in the document, replaced by the nested text after json.dumps


@pytest.fixture(scope="module")
def gait():
    """``hipslip solve --json`` (solved once)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["solve", "--relative-stiffness", "20", "--gravity", "4.905", "--json"]) == 0
    return json.loads(out.getvalue())


def _document(form, gait):
    """The undamaged file of ``form`` and the prefix of the gait paths in it."""
    if form == "gait":
        return copy.deepcopy(gait), ()
    if form == "list":
        return [copy.deepcopy(gait), copy.deepcopy(gait)], (1,)
    if form == "gaits":
        return {"gaits": {"a": copy.deepcopy(gait)}}, ("gaits", "a")
    return copy.deepcopy(REFERENCE), ()


def _expected(path, kind, value):
    """2 for damage found on reading; 1 for a readable stored quantity that moved; None: not damage, skipped."""
    if kind == "delete" or kind == "nest":
        return 2
    if isinstance(value, str) and value in VALID_TEXTS:
        return None
    if path[-1] == "params" and value == {}:
        return None  # Table 1: the documented default of a case's parameters
    finite_huge = isinstance(value, float) and abs(value) == 1e300
    if finite_huge and (path[-1] in DEFAULT_TOLERANCES and path[-2:-1] != ("tolerances",)):
        return 1  # a stored quantity of 1e300: readable, and it has moved
    if finite_huge and value > 0 and path[-1] in ("rel", "abs"):
        return None  # a tolerance of 1e300 is a (loose) tolerance
    return 2


def _damage(doc, path, kind, value):
    """``doc`` (JSON text) with the key at ``path`` deleted, replaced by ``value`` or nested ``value`` deep."""
    *head, last = path
    holder = doc
    for k in head:
        holder = holder[k]
    if kind == "delete":
        del holder[last]
        return json.dumps(doc)
    if kind == "value":
        holder[last] = value
        return json.dumps(doc)
    inner = json.dumps(holder.get(last) if isinstance(holder, dict) else holder[last])
    holder[last] = HOLE
    return json.dumps(doc).replace(json.dumps(HOLE), "[" * value + inner + "]" * value)


@settings(max_examples=200, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(form=st.sampled_from(FORMS), pick=st.integers(0, 10 ** 6), damage=DAMAGE)
def test_a_damaged_reference_never_passes_and_never_gives_a_traceback(gait, tmp_path, monkeypatch, form, pick,
                                                                      damage):
    doc, prefix = _document(form, gait)
    paths = REFERENCE_PATHS if form == "reference" else [(prefix + p, d) for p, d in GAIT_PATHS]
    path, deletable = paths[pick % len(paths)]
    kind, value = damage
    if kind == "delete" and not deletable:
        kind, value = "nest", 1
    if kind == "delete" and path[-1] not in _holder(doc, path):
        return
    expected = _expected(path, kind, value)
    if expected is None:
        event("a valid edit: skipped")
        return
    file = tmp_path / "damaged.json"
    file.write_text(_damage(doc, path, kind, value))
    solved = []

    def solve(case, backend):  # the stored, undamaged gait: what a re-solve of the model finds
        solved.append(case.name)
        values = REFERENCE["cases"][case.name]["values"] if form == "reference" else gait
        return type("Gait", (), {"to_dict": lambda self: dict(values)})()

    monkeypatch.setattr(testing, "_solve", solve)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["check", str(file)])  # a traceback would propagate out of main
    lines = err.getvalue().splitlines()
    event(f"{form}: exit {code}")
    assert code == expected and len(lines) == 1, (path, kind, value, err.getvalue())
    if code == 2:
        assert lines[0].startswith("hipslip: invalid input: ") and str(file) in lines[0] and not solved
        assert out.getvalue() == ""
    else:
        assert lines[0].startswith("hipslip: check failed: ") and f"{path[-1]} moved from" in lines[0]


def _holder(doc, path):
    holder = doc
    for k in path[:-1]:
        holder = holder[k]
    return holder if isinstance(holder, dict) else dict(enumerate(holder))
