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

Tolerances are ``{quantity: {"rel": r, "abs": a}}`` (as :func:`math.isclose`);
without them :data:`DEFAULT_TOLERANCES`. Quantities are keys of the ``gait``
schema (:mod:`hipslip_casadi.schema`).
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from .backends import BACKENDS
from .exceptions import GaitNotFoundError, ParameterError, ReferenceMismatchError
from .parameters import Parameters
from .schema import parameters_from_record
from .validation import check_choice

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


def _check_tolerances(tol: Any, path: str) -> Dict[str, Dict[str, float]]:
    if not isinstance(tol, dict) or not tol:
        raise ParameterError(f"{path}: tolerances must be an object {{quantity: {{'rel': r, 'abs': a}}}}")
    for q, t in tol.items():
        if not (isinstance(t, dict) and t and set(t) <= {"rel", "abs"}
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0 for v in t.values())):
            raise ParameterError(f"{path}: tolerance of {q} must be {{'rel': r, 'abs': a}} with r, a >= 0, got {t!r}")
    return tol


def _gait_case(name: str, g: Any, tol: Dict[str, Dict[str, float]], path: str) -> _Case:
    from .model import model_from_dict

    if not isinstance(g, dict) or "parameters" not in g or "speed" not in g:
        raise ParameterError(f"{path}, {name!r}: not a gait saved by hipslip solve --json (no parameters and speed)")
    stored = {q: g[q] for q in tol if isinstance(g.get(q), (int, float)) and not isinstance(g.get(q), bool)}
    if not stored:
        raise ParameterError(f"{path}, {name!r}: none of the quantities {', '.join(tol)} is stored")
    return _Case(name, parameters_from_record(g["parameters"]), float(g["speed"]), model_from_dict(g.get("model")),
                 stored, g, True)


def _spec_case(name: str, c: Any, tol: Dict[str, Dict[str, float]], path: str) -> _Case:
    try:
        spec, values = c["spec"], c["values"]
        kwargs = dict(spec.get("params", {}))
        params = (Parameters.from_relative_stiffness(spec["krel"], **kwargs) if "krel" in spec
                  else Parameters(**kwargs))
        speed = float(spec["speed"])
    except (KeyError, TypeError) as err:
        raise ParameterError(f"{path}, case {name!r}: needs spec (params, speed) and values ({err})") from None
    unknown = sorted(set(values) - set(tol))
    if unknown:
        raise ParameterError(f"{path}, case {name!r}: no tolerance for {', '.join(unknown)}")
    return _Case(name, params, speed, None, dict(values), values, False)


def _read(path: Union[str, "os.PathLike[str]"]) -> Tuple[Any, List[_Case]]:
    from .io import read_json

    shown = str(path)
    data = read_json(path)
    tol = DEFAULT_TOLERANCES
    if isinstance(data, dict) and "tolerances" in data:
        tol = _check_tolerances(data["tolerances"], shown)
    if isinstance(data, dict) and isinstance(data.get("cases"), dict):
        cases = [_spec_case(n, c, tol, shown) for n, c in data["cases"].items()]
    elif isinstance(data, dict) and isinstance(data.get("gaits"), dict):
        cases = [_gait_case(n, g, tol, shown) for n, g in data["gaits"].items()]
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


def _solve(case: _Case, backend: str):
    if backend == "compiled":
        from .backends.compiled import solve_gait_fast

        return solve_gait_fast(case.params, case.speed, model=case.model)
    from .backends.cvodes import solve_gait

    return solve_gait(case.params, case.speed, model=case.model)


def _check_one(path: str, case: _Case, tol: Dict[str, Dict[str, float]], backend: str) -> GaitCheck:
    result = GaitCheck(path, case.name, checked=sorted(case.stored))
    try:
        gait = _solve(case, backend)
    except GaitNotFoundError as err:
        result.error = str(err)
        return result
    result.current = gait.to_dict()
    for q in result.checked:
        t, stored, now = tol[q], case.stored[q], result.current[q]
        if not math.isclose(now, stored, rel_tol=t.get("rel", 0.0), abs_tol=t.get("abs", 0.0)):
            result.moved.append({"quantity": q, "stored": stored, "current": now, "tolerance": dict(t)})
    return result


def check_files(paths: Sequence[Union[str, "os.PathLike[str]"]], *, names: Optional[Sequence[str]] = None,
                backend: str = "cvodes", update: bool = False,
                command: Optional[str] = None) -> List[GaitCheck]:
    """Re-solve every gait stored in ``paths``; with ``update``, rewrite each file (atomically) with the
    current values.

    Parameters
    ----------
    paths : sequence of path
        The files (see the module docstring for their forms).
    names : sequence of str, optional
        Check only the gaits of these names (ParameterError if one is not in any file).
    backend : {"cvodes", "compiled"}
        The solver of the re-solve (default the reference, CVODES).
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

    check_choice("backend", backend, BACKENDS)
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
    from .study import provenance

    g = {**({"kind": "gait"} if "kind" in case.holder else {}), **result.current}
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
                backend: str = "cvodes") -> List[GaitCheck]:
    """Re-solve the gaits stored in ``path`` and fail if one moved: the pytest helper of ``hipslip check``.

    Parameters
    ----------
    path : path
        A file of gaits (see the module docstring).
    names : sequence of str, optional
        Only these gaits of the file.
    backend : {"cvodes", "compiled"}
        The solver of the re-solve.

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
