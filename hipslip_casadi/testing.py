"""Checks of stored fixed points for a user's own CI: re-solve saved gaits and compare.

``hipslip check FILE...`` and :func:`check_gaits` (for a pytest suite) read gaits
saved by ``hipslip solve --json`` (or several, with tolerances), solve each again
with the code installed now and name every quantity that moved beyond its
tolerance::

    # tests/test_my_gaits.py
    from hipslip_casadi.testing import check_gaits

    def test_my_gaits_have_not_moved():
        check_gaits("tests/data/my_gait.json")     # raises ReferenceMismatchError (an AssertionError)

The files it reads:

* one gait object (``hipslip solve --json > gait.json``), or a list of them, or
  ``{"gaits": {name: gait, ...}}``; optionally with ``"tolerances"`` beside them;
* a reference file ``{"tolerances": {...}, "cases": {name: {"spec": {...}, "values": {...}}}}``
  (the package's own ``tests/data/reference_gaits.json``): ``spec`` holds ``params``
  (keyword arguments of :class:`~hipslip_casadi.Parameters`, SI units, angles in rad),
  ``speed`` and optionally ``krel`` (then :meth:`Parameters.from_relative_stiffness`).

Tolerances are ``{quantity: {"rel": r, "abs": a}}`` (as :func:`math.isclose`, finite,
>= 0); without them :data:`DEFAULT_TOLERANCES`. Quantities are numbers of the ``gait``
schema (:mod:`hipslip_casadi.schema`) other than the target speed and the solve time.

Every file is read strictly, before any gait is solved; a damaged one raises
:class:`~hipslip_casadi.exceptions.ReferenceFileError` (a ParameterError: exit 2, one
line naming the file, the gait or case, the key, what it holds and what is expected):

* every quantity of the tolerances (the core quantities, the keys of
  :data:`DEFAULT_TOLERANCES`, when the file gives none) is present in every gait,
  and in every case's ``values``, as a finite number (not null, text, a list, NaN or
  an integer beyond the float range); a case's ``values`` hold no other key;
* ``speed`` is a number (not the text ``"3"``) in the range of speeds;
* a gait's ``parameters`` are complete: mass, gravity, stiffness, damping,
  damping_model, leg_length and the landing angle (``landing_angle_rad`` or
  ``landing_angle_deg``), as ``hipslip solve --json`` writes them; a missing one is
  an error, not a default. ``relative_stiffness`` is derived (it must agree when
  given) and ``extra`` is written only when set (a model's own parameter left out
  takes that model's default);
* ``model`` is a model that can be loaded, with options it takes: from its
  ``source`` when recorded (a registered name, or ``path/to/file.py:Class`` with a
  relative path looked up in the current folder, then in the JSON file's folder),
  else from its registered ``name``; one that cannot be loaded is an error naming
  the model and why. ``speed_measure`` and
  ``liftoff_rule`` (absent for the paper's) are the paper's: a gait of another one
  cannot be re-solved from its file; ``kind``, when present, is ``"gait"``;
* a case's ``spec`` holds ``params``, ``speed`` and optionally ``krel`` and nothing
  else. ``params`` are keyword arguments of :class:`~hipslip_casadi.Parameters`, and
  one left out takes its documented default (Table 1, k = 10 kN/m; ``{}`` is the
  nominal gait) -- the reference format's one default; with ``krel`` no stiffness;
* a reference file (``"cases"``) or a ``{"gaits": ...}`` file holds no key beside
  ``"tolerances"`` (a misspelt ``"tolerance"`` is refused, not ignored).

A readable gait that moved, or that has no solution now, is exit 1 (:class:`ReferenceMismatchError`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from .backends import BackendSpec, check_backend_name, solve_gait
from .exceptions import GaitNotFoundError, ParameterError, ReferenceFileError, ReferenceMismatchError
from .gait import STRIDE_AVERAGE, VERTICAL_FORCE
from .parameters import Parameters, check_speed
from .vocabulary import ENERGY
from .schema import describe_value, finite_number, parameters_from_record, schema

__all__ = ["DEFAULT_TOLERANCES", "GaitCheck", "check_gaits", "check_files", "raise_if_moved"]

#: Tolerances of a file that states none. CVODES runs at 1e-10 and the solver converges to ~1e-11, but a
#: legitimate change of integrator method (BDF -> Adams) moves the fixed points by up to ~2e-9; a change of
#: the model (a coefficient off by 1e-5) moves them by far more than these.
DEFAULT_TOLERANCES: Dict[str, Dict[str, float]] = {
    "torque": {"rel": 1e-7},
    "touchdown_vx": {"abs": 1e-7},
    "touchdown_vy": {"abs": 1e-7},
    "stance_time": {"abs": 1e-8},
    "flight_time": {"abs": 1e-8},
    "step_length": {"abs": 1e-7},
    "positive_work": {"rel": 1e-7},
    "peak_vertical_force": {"rel": 1e-5},
    "max_multiplier": {"abs": 1e-6},
}
#: The tolerances of a walking gait's quantities (schema ``"walking_gait"``), used where a file gives none.
WALKING_TOLERANCES: Dict[str, Dict[str, float]] = {
    "touchdown_vx": {"abs": 1e-7},
    "touchdown_vy": {"abs": 1e-7},
    "foot_spacing": {"abs": 1e-7},
    "double_support_time": {"abs": 1e-8},
    "single_support_time": {"abs": 1e-8},
    "peak_vertical_force": {"rel": 1e-5},
    "max_eigenvalue_modulus": {"abs": 1e-6},
}
#: The kinds of gait object a file may hold: a stance-flight gait and a walking step (its model's phases).
_GAIT_KINDS = ("gait", "walking_gait")



@dataclass
class GaitCheck:
    """One stored gait re-solved (schema ``"check_gait"``).

    Attributes
    ----------
    file : str
        The file it is stored in.
    name : str
        Its name in the file.
    checked : list of str
        The quantities compared.
    moved : list of dict
        Those beyond their tolerance: quantity, stored, current, tolerance.
    error : str
        Why no gait was found now (empty when one was).
    current : dict
        The re-solved gait's ``to_dict()`` (empty when none was found).
    """

    file: str
    name: str
    checked: List[str] = field(default_factory=list)
    moved: List[Dict[str, Any]] = field(default_factory=list)
    error: str = ""
    current: Dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        """Nothing moved and a gait was found."""
        return not self.moved and not self.error

    def to_dict(self) -> Dict[str, Any]:
        """Schema ``"check_gait"``."""
        return {"file": self.file, "name": self.name, "ok": self.ok, "checked": list(self.checked),
                "moved": [dict(m) for m in self.moved]}

    def lines(self) -> List[str]:
        """What moved, one line per quantity (or why no gait was found)."""
        if self.error:
            return [f"{self.file}, {self.name!r}: no gait found now: {self.error}"]
        return [f"{self.file}, {self.name!r}: {m['quantity']} moved from {m['stored']!r} to {m['current']!r} "
                f"({_change(m['stored'], m['current'])}; tolerance {_tol_text(m['tolerance'])})" for m in self.moved]


def _change(a: float, b: float) -> str:
    rel = abs(b - a) / abs(a) if a else math.inf
    return f"change {b - a:+.3g}, relative {rel:.2g}"


def _tol_text(tol: Dict[str, float]) -> str:
    return ", ".join(f"{k} {v:g}" for k, v in tol.items())


# --------------------------------------------------------------------------- reading the file


@dataclass
class _Case:
    name: str
    params: Parameters
    speed: float
    model: Any
    stored: Dict[str, float]
    holder: Dict[str, Any]  # the dict whose values --update rewrites
    whole: bool  # holder is a whole gait object (rewritten entirely)
    energy: Optional[float] = None  # the target energy of a gait solved with the energy given (J)
    tolerances: Optional[Dict[str, Dict[str, float]]] = None  # the case's own (a walking step's), else the file's


_MISSING = object()  # a key the file does not have


@dataclass(frozen=True)
class _Where:
    """Where in a file a value is read: the file and the gait or case (``what`` "gait", "case" or "" for the file)."""

    file: str
    what: str = ""
    name: str = ""

    def error(self, key: str, message: str) -> ReferenceFileError:
        at = f"{self.file}, {self.what} {_quoted(self.name)}" if self.what else self.file
        return ReferenceFileError(" ".join(f"{at}: {message}".splitlines()), file=self.file, name=self.name, key=key)

    def bad(self, key: str, value: Any, expected: str) -> ReferenceFileError:
        found = "nothing (the key is missing)" if value is _MISSING else describe_value(value)
        return self.error(key, f"{key}: expected {expected}, found {found}")

    def number(self, key: str, value: Any, expected: str = "a finite number") -> float:
        x = finite_number(value)
        if x is None:
            raise self.bad(key, value, expected)
        return x

    def keys(self, key: str, d: Dict[str, Any], known: Sequence[str]) -> None:
        unknown = [k for k in d if k not in known]
        if unknown:
            where = f"{key}: unknown key" if key else "unknown top-level key"
            raise self.error(key, f"{where} {_quoted(unknown[0])} (expected only {', '.join(known)})")


def _quoted(text: Any) -> str:
    """``repr(text)``, shortened for a one-line message."""
    return describe_value(text).removeprefix("the text ")


def _quantities() -> Tuple[str, ...]:
    """What a tolerance may name: the numbers of the ``gait`` and ``walking_gait`` schemas a re-solve recomputes
    (not the target speed, an input, nor the solve time)."""
    keys = [f.key for kind in _GAIT_KINDS for f in schema(kind).fields
            if f.kind == "float" and f.pattern is None and f.key not in ("speed", "wall_time")]
    return tuple(dict.fromkeys(keys))


def _check_tolerances(tol: Any, at: _Where) -> Dict[str, Dict[str, float]]:
    if not isinstance(tol, dict) or not tol:
        raise at.bad("tolerances", tol, "an object {quantity: {'rel': r, 'abs': a}}")
    known = _quantities()
    at.keys("tolerances", tol, known)
    for q, t in tol.items():
        if not (isinstance(t, dict) and t and set(t) <= {"rel", "abs"}
                and all(finite_number(v) is not None and v >= 0 for v in t.values())):
            raise at.bad(f"tolerances.{q}", t, "{'rel': r, 'abs': a} with finite r, a >= 0")
    return tol


def _model(at: _Where, g: Dict[str, Any], path: Optional[str] = None, damping_model: Optional[str] = None) -> Any:
    """The model of a gait or case: its ``model`` record (or the paper's), with the damping law recorded
    beside its parameters (``damping_model``, the model's option)."""
    from .model import model_from_dict

    if "model" not in g:
        try:
            return model_from_dict(None, damping_model=damping_model)
        except ParameterError as err:
            raise at.error("damping_model", f"damping_model: {err}") from None
    d = g["model"]
    if not (isinstance(d, dict) and isinstance(d.get("name"), str)):
        raise at.bad("model", d, "an object {'name': ..., options} (GaitModel.to_dict)")
    try:
        return model_from_dict(d, folder=None if path is None else os.path.dirname(os.path.abspath(path)),
                               damping_model=damping_model)
    except ParameterError as err:
        raise at.error("model", f"model: {err}") from None
    except (TypeError, ValueError) as err:
        options = ", ".join(_quoted(k) for k in d if k != "name")
        raise at.error("model", f"model: {_quoted(d['name'])} does not take the options {options} ({err})") from None


def _gait_case(name: str, g: Any, tol: Dict[str, Dict[str, float]], path: str) -> _Case:
    at = _Where(path, "gait", name)
    if not isinstance(g, dict):
        raise at.error("", f"expected a gait object (hipslip solve --json), found {describe_value(g)}")
    if "parameters" not in g and "speed" not in g:
        raise at.error("", "not a gait saved by hipslip solve --json (no parameters and speed)")
    if g.get("kind", "gait") not in _GAIT_KINDS:
        raise at.bad("kind", g["kind"], "'gait' or 'walking_gait' (an object of hipslip solve --json)")
    if "parameters" not in g:
        raise at.bad("parameters", _MISSING, "the gait's parameters object")
    try:
        params = parameters_from_record(g["parameters"], complete=True)
    except ParameterError as err:
        raise at.error("parameters", str(err)) from None
    speed = _speed(at, "speed", g.get("speed", _MISSING))
    for hook, default in (("speed_measure", STRIDE_AVERAGE.name), ("liftoff_rule", VERTICAL_FORCE.name)):
        if hook in g and g[hook] != default:
            raise at.bad(hook, g[hook], f"{default!r} (a gait of another {hook.replace('_', ' ')} cannot be "
                                        "re-solved from its file)")
    model = _model(at, g, path, g["parameters"].get("damping_model"))
    try:
        model.check(params)
    except ParameterError as err:
        raise at.error("parameters.extra", f"parameters.extra: {err}") from None
    if getattr(model, "mode_sequence", "stance-flight") != "stance-flight" and tol is DEFAULT_TOLERANCES:
        tol = WALKING_TOLERANCES  # a walking step has its own quantities
    stored = {q: at.number(q, g.get(q, _MISSING)) for q in tol}
    energy = None
    if g.get("given", "speed") != "speed":
        if g["given"] != "energy" or not isinstance(g.get("energy"), (int, float)):
            raise at.bad("given", g["given"], "'energy' with the target energy under 'energy' (J)")
        energy = ENERGY.check(g["energy"], "energy")
    return _Case(name, params, speed, model, stored, g, True, energy, tol)


def _speed(at: _Where, key: str, v: Any) -> float:
    try:
        return check_speed(at.number(key, v, "a finite number (m/s)"))
    except ReferenceFileError:
        raise
    except ParameterError as err:  # out of range; the message names the speed
        raise at.error(key, str(err) if key == "speed" else f"{key}: {err}") from None


#: The keys of a reference case's ``spec``: ``params`` (keyword arguments of Parameters, and ``damping_model``,
#: the paper's model's damping law; one left out takes its documented default) and ``speed`` are required,
#: ``krel`` optional.
_SPEC_KEYS = ("params", "speed", "krel")
_PARAMETER_FIELDS = tuple(f.name for f in dataclasses.fields(Parameters)) + ("damping_model",)


def _spec_case(name: str, c: Any, tol: Dict[str, Dict[str, float]], path: str) -> _Case:
    at = _Where(path, "case", name)
    if not isinstance(c, dict):
        raise at.error("", f"expected an object {{'spec': ..., 'values': ...}}, found {describe_value(c)}")
    at.keys("case", c, ("spec", "values"))
    spec, values = c.get("spec", _MISSING), c.get("values", _MISSING)
    if not isinstance(spec, dict):
        raise at.bad("spec", spec, "an object {'params': {...}, 'speed': v} (and optionally 'krel')")
    at.keys("spec", spec, _SPEC_KEYS)
    kwargs = spec.get("params", _MISSING)
    if not isinstance(kwargs, dict):
        raise at.bad("spec.params", kwargs, "an object of Parameters keyword arguments ({} for Table 1)")
    at.keys("spec.params", kwargs, _PARAMETER_FIELDS)
    for k, v in kwargs.items():
        if k == "damping_model" and not isinstance(v, str):
            raise at.bad(f"spec.params.{k}", v, "text")
        if k == "extra" and not isinstance(v, dict):
            raise at.bad(f"spec.params.{k}", v, "an object {name: number}")
        if k not in ("damping_model", "extra"):
            at.number(f"spec.params.{k}", v)
    speed = _speed(at, "spec.speed", spec.get("speed", _MISSING))
    kwargs = dict(kwargs)
    law = kwargs.pop("damping_model", None)
    try:
        if "krel" in spec:
            params = Parameters.from_relative_stiffness(at.number("spec.krel", spec["krel"]), **kwargs)
        else:
            params = Parameters(**kwargs)
    except ReferenceFileError:
        raise
    except ParameterError as err:
        raise at.error("spec.params", f"spec.params: {err}") from None
    model = _model(at, {}, damping_model=law)  # a reference case is of the paper's model
    try:
        model.check(params)
    except ParameterError as err:
        raise at.error("spec.params.extra", f"spec.params.extra: {err}") from None
    if not isinstance(values, dict):
        raise at.bad("values", values, "an object {quantity: number}")
    unknown = sorted(set(values) - set(tol))
    if unknown:
        raise at.error("values", f"values: no tolerance for {', '.join(map(_quoted, unknown))}")
    stored = {q: at.number(f"values.{q}", values.get(q, _MISSING)) for q in tol}
    return _Case(name, params, speed, model, stored, values, False)


def _read(path: Union[str, "os.PathLike[str]"]) -> Tuple[Any, List[_Case]]:
    from .io import read_json

    shown = str(path)
    at = _Where(shown)
    data = read_json(path)
    tol = DEFAULT_TOLERANCES
    if isinstance(data, dict) and "tolerances" in data:
        tol = _check_tolerances(data["tolerances"], at)
    if isinstance(data, dict) and ("cases" in data or "gaits" in data):
        form = "cases" if "cases" in data else "gaits"
        at.keys("", data, (form, "tolerances"))
        if not isinstance(data[form], dict) or not data[form]:
            raise at.bad(form, data[form], "an object {name: %s, ...}" % ("case" if form == "cases" else "gait"))
        read = _spec_case if form == "cases" else _gait_case
        cases = [read(n, c, tol, shown) for n, c in data[form].items()]
    elif isinstance(data, list):
        cases = [_gait_case(f"gait {i + 1}", g, tol, shown) for i, g in enumerate(data)]
    elif isinstance(data, dict):
        cases = [_gait_case("gait", data, tol, shown)]
    else:
        raise ParameterError(f"{shown!r} holds no gait (a JSON object or list of hipslip solve --json gaits)")
    if not cases:
        raise ParameterError(f"{shown!r} holds no gait")
    return (data, tol), cases


# --------------------------------------------------------------------------- checking


#: The absolute floor of a relative tolerance on a torque or a work (:data:`DEFAULT_TOLERANCES`), in units of
#: m g l0 (N m, J): where the value is zero (the passive SLIP's torque), round-off and the solver's tolerance
#: (residual 1e-10 of m g l0 in the energy) leave ~1e-9 of m g l0 on either backend; below the relative
#: tolerance of every gait with a torque of more than 0.1 m g l0.
ZERO_FLOOR = 1e-8


def _abs_tolerance(q: str, t: Dict[str, float], params: Parameters) -> float:
    """A tolerance's ``abs``; for a torque or work with a relative tolerance only, :data:`ZERO_FLOOR` m g l0."""
    if "abs" in t or q not in ("torque", "positive_work"):
        return t.get("abs", 0.0)
    return ZERO_FLOOR * params.mass * params.gravity * params.leg_length


def _solve(case: _Case, backend: BackendSpec):
    if case.energy is not None:  # solved again as it was: the energy given, the speed measured
        return solve_gait(case.params, energy=case.energy, model=case.model, backend=backend)
    return solve_gait(case.params, case.speed, model=case.model, backend=backend)


def _check_one(path: str, case: _Case, tol: Dict[str, Dict[str, float]], backend: BackendSpec) -> GaitCheck:
    tol = case.tolerances or tol
    result = GaitCheck(path, case.name, checked=sorted(case.stored))
    try:
        gait = _solve(case, backend)
    except GaitNotFoundError as err:
        result.error = str(err)
        return result
    result.current = gait.to_dict()
    for q in result.checked:
        t, stored, now = tol[q], case.stored[q], result.current[q]
        if not math.isclose(now, stored, rel_tol=t.get("rel", 0.0), abs_tol=_abs_tolerance(q, t, case.params)):
            result.moved.append({"quantity": q, "stored": stored, "current": now, "tolerance": dict(t)})
    return result


def check_files(paths: Sequence[Union[str, "os.PathLike[str]"]], *, names: Optional[Sequence[str]] = None,
                backend: BackendSpec = "cvodes", update: bool = False,
                command: Optional[str] = None) -> List[GaitCheck]:
    """Re-solve every gait stored in ``paths``; with ``update``, rewrite each file (atomically) with the
    current values.

    Parameters
    ----------
    paths : sequence of path
        The files (see the module docstring for their forms).
    names : sequence of str, optional
        Check only the gaits of these names (ParameterError if one is not in any file).
    backend : str, GaitBackend or callable
        The backend of the re-solve (:func:`hipslip_casadi.backend_for`; default the reference, ``"cvodes"``).
    update : bool
        Rewrite every file with the values computed now (tolerances kept; a gait object is replaced
        by the new ``hipslip solve --json`` object, with a new provenance).
    command : str, optional
        The command line recorded in the provenance of rewritten gait objects.

    Returns
    -------
    list of GaitCheck
        One per gait checked, in file order; none raises (see :func:`check_gaits`).
    """
    from .io import atomic_write_text, json_text

    if isinstance(backend, str):
        check_backend_name("backend", backend)
    read = [(str(p), *_read(p)) for p in paths]  # every file read (and checked) before any solve
    if names is not None:
        known = {c.name for _, _, cases in read for c in cases}
        missing = [n for n in names if n not in known]
        if missing:
            raise ParameterError(f"no gait named {', '.join(map(repr, missing))} in the files "
                                 f"(they hold {', '.join(map(repr, sorted(known)))})")
    out = []
    for shown, (data, tol), cases in read:
        checks = [(c, _check_one(shown, c, tol, backend)) for c in cases if names is None or c.name in names]
        out += [r for _, r in checks]
        if update:
            if any(r.error for _, r in checks):
                continue  # never rewrite a file with a gait that has no solution now
            new = copy.deepcopy(data)
            for c, r in checks:
                _update(new, c, r, command)
            atomic_write_text(Path(shown), json_text(new))
    return out


def _update(data: Any, case: _Case, result: GaitCheck, command: Optional[str]) -> None:
    """Put the current values of ``case`` into ``data`` (a deep copy of the file's content)."""
    if not case.whole:
        data["cases"][case.name]["values"] = {q: result.current[q] for q in case.stored}
        return
    from .provenance import provenance

    g = {**({"kind": case.holder["kind"]} if "kind" in case.holder else {}), **result.current}
    if "provenance" in case.holder:
        g["provenance"] = provenance(command)
    if isinstance(data, dict) and isinstance(data.get("gaits"), dict):
        data["gaits"][case.name] = g
    elif isinstance(data, list):
        data[int(case.name.split()[-1]) - 1] = g
    else:
        data.clear()
        data.update(g)


def check_gaits(path: Union[str, "os.PathLike[str]"], *, names: Optional[Sequence[str]] = None,
                backend: BackendSpec = "cvodes") -> List[GaitCheck]:
    """Re-solve the gaits stored in ``path`` and fail if one moved: the pytest helper of ``hipslip check``.

    Parameters
    ----------
    path : path
        A file of gaits (see the module docstring).
    names : sequence of str, optional
        Only these gaits of the file.
    backend : str, GaitBackend or callable
        The backend of the re-solve, as in :func:`check_files`.

    Returns
    -------
    list of GaitCheck
        When nothing moved.

    Raises
    ------
    ReferenceMismatchError
        An AssertionError naming every quantity that moved beyond its tolerance (and every gait
        not found now).
    """
    results = check_files([path], names=names, backend=backend)
    raise_if_moved(results)
    return results


def raise_if_moved(results: Sequence[GaitCheck]) -> None:
    """Raise :class:`ReferenceMismatchError` naming everything that moved in ``results`` (nothing when all are ok)."""
    bad = [line for r in results for line in r.lines()]
    if bad:
        moved = [{"file": r.file, "name": r.name, **m} for r in results for m in r.moved]
        n = sum(1 for r in results if not r.ok)
        raise ReferenceMismatchError(f"{n} of {len(results)} stored gait{'s' if len(results) != 1 else ''} moved: "
                                     + "; ".join(bad), moved=moved)
