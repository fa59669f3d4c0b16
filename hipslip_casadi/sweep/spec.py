"""What a sweep computes: the grid axes, :class:`SweepSpec`, grid and assignment parsing, TOML sweep files."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from ..backends import BACKENDS, check_backend_name  # noqa: F401 - BACKENDS re-exported by the sweep package
from ..exceptions import ParameterError
from ..gait.equations import GaitEquations, Given, equations_for
from ..model import GaitModel, check_model, stored_model
from ..schema import parameter_key
from ..parameters import (
    NOMINAL_GRAVITY,
    NOMINAL_MASS,
    Parameters,
    stiffness_from_relative,
)
from ..validation import check_real
from ..vocabulary import SPEED, resolve_parameter, vocabulary

_VOCABULARY = vocabulary()
#: Sweepable parameters of every model: name -> (unit, low, high, low_open), the whole vocabulary
#: (:func:`hipslip_casadi.vocabulary.vocabulary`: ``landing_angle_deg`` in degrees, ``landing_angle`` in rad).
AXES = {name: spec.range for name, spec in _VOCABULARY.items()}
#: Value suffixes: gravity in units of g0 = 9.81 m/s^2, mass in units of m0 = 63.3 kg.
_SUFFIXES = {"gravity": (("g0", NOMINAL_GRAVITY), ("g", NOMINAL_GRAVITY)), "mass": (("m0", NOMINAL_MASS),)}
#: Largest number of values on one axis.
MAX_AXIS_VALUES = 10_000
#: Largest number of points in one sweep.
#: The parent holds about 20 bytes a point (its state and where its journal record is: the rows are streamed
#: to disk), so memory does not set the cap; disk and time do: a point's journal record is about 0.7 kB and its
#: CSV row as much (10^7 points: about 15 GB on disk, days of solving on a few cores).
MAX_POINTS = 10_000_000
#: The format number in :meth:`SweepSpec.spec_hash`: that of the JSON-lines journal it was named for (2: every line
#: sealed with its SHA-256). Kept at 2 since the binary journal (its own number, ``journal.FORMAT``, 3, in its file
#: head and header): published results record their spec hash, and loading them checks it.
JOURNAL_FORMAT = 2


def sweep_parameters(model=None):
    """The parameters a sweep of ``model`` (default the paper's) can grid or fix: name -> (unit, low, high, low_open).

    :data:`AXES` and the model's own parameters: its whole vocabulary.
    """
    return {name: spec.range for name, spec in vocabulary(check_model(model)).items()}


def canonical_name(text, model=None):
    """The canonical axis name of ``text`` (``relative-stiffness``, ``Krel`` ...) or ParameterError.

    Parameters
    ----------
    text : str
        A parameter name in any spelling :func:`hipslip_casadi.vocabulary.resolve_parameter` reads: a key
        of :func:`sweep_parameters`, its spelling with ``-`` or an alias (``krel``, ``beta``, ``beta_deg``,
        ``l0``, ``k``, ``c``, ``m``, ``g``, ``v``), any case.
    model : GaitModel, optional
        Whose own parameters are also accepted; default the paper's model. A walking model's sweep names what it
        has in the message of a name that is none of them (it has no speed, torque or damping to sweep).
    """
    model = check_model(model)
    try:
        return resolve_parameter(text, model)
    except ParameterError:
        if not _walks(model):
            raise
        own = [n for n in vocabulary(model) if n not in ("speed", "damping")]
        raise ParameterError(f"{str(text).strip()}: not a parameter of a sweep of {model.name} (a walking step has "
                             f"no hip torque, no speed to set and no damping); its parameters: "
                             f"{', '.join(own)}") from None


def _value(name, v, model=None):
    """One value of parameter ``name`` (a number or a string, gravity/mass with a g0/m0 suffix) in its unit.

    Returns (value, relative) where relative says whether a g0/m0 suffix was used.
    """
    unit, low, high, low_open = sweep_parameters(model)[name]
    factor, relative, text = 1.0, False, v
    if isinstance(v, str):
        text = v.strip()
        for suffix, f in _SUFFIXES.get(name, ()):
            if text.lower().endswith(suffix) and text[: -len(suffix)].strip():
                text, factor, relative = text[: -len(suffix)].strip(), f, True
                break
    try:
        if isinstance(text, bool):
            raise TypeError
        number = float(text)
    except (TypeError, ValueError):
        suffix = {"gravity": " (or a multiple of g0 such as 0.5g0)", "mass": " (or a multiple of m0 such as 1.2m0)"}
        raise ParameterError(
            f"{name} must be a real number in {_range_text(low, high, low_open)} {unit}{suffix.get(name, '')}, "
            f"got {v!r}"
        ) from None
    val = check_real(name, number * factor, unit, low=low, high=high, low_open=low_open, text=True)
    return val, relative


def _range_text(low, high, low_open):
    return f"{'(' if low_open else '['}{low:g}, {high:g})"


@dataclass(frozen=True)
class Axis:
    """One axis of a sweep grid.

    Parameters
    ----------
    name : str
        A key of :data:`AXES` (``landing_angle_deg`` in degrees, ``landing_angle`` in rad) or a parameter of
        ``model``, in any spelling :func:`canonical_name` accepts (stored canonical).
    values : tuple of float
        1 to :data:`MAX_AXIS_VALUES` distinct values, in the parameter's unit (SI; degrees for
        ``landing_angle_deg``) and each in its range (:func:`sweep_parameters`), swept in this order.
    relative : bool
        The values were given as multiples of g0 (gravity) or m0 (mass); figures label them so.
        Default False; ignored (stored False) for any other parameter.
    model : GaitModel, optional
        Whose parameter ``name`` is, for a model's own parameter (default the paper's model).
    """

    name: str
    values: Tuple[float, ...]
    relative: bool = False
    # None, the default, stands for the paper's model: __post_init__ stores a GaitModel (check_model)
    model: GaitModel = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", check_model(self.model))
        name = canonical_name(self.name, self.model)
        object.__setattr__(self, "name", name)
        vals = tuple(_value(name, v, self.model)[0] for v in self.values)
        if not 1 <= len(vals) <= MAX_AXIS_VALUES:
            raise ParameterError(f"{name} needs 1 to {MAX_AXIS_VALUES} grid values, got {len(vals)}")
        if len(set(vals)) != len(vals):
            raise ParameterError(f"{name}: grid values must be distinct, got {list(vals)}")
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "relative", bool(self.relative) and name in _SUFFIXES)

    @property
    def label(self) -> str:
        """Axis label for figures."""
        if self.relative:
            return f"{self.name} ({'g/g0' if self.name == 'gravity' else 'm/m0'})"
        unit = sweep_parameters(self.model)[self.name][0]
        return self.name if unit.startswith("(") else f"{self.name} ({unit})"

    @property
    def display_values(self) -> List[float]:
        """The values as plotted (multiples of g0/m0 for a relative axis)."""
        if not self.relative:
            return list(self.values)
        base = NOMINAL_GRAVITY if self.name == "gravity" else NOMINAL_MASS
        return [v / base for v in self.values]


def parse_axis(text, name=None, model=None):
    """Parse a grid axis ``NAME=START:STOP:N``, ``NAME=V1,V2,...`` or ``NAME=V`` (or, with ``name``, just the values).

    ``START:STOP:N`` is N evenly spaced values from START to STOP inclusive
    (N >= 2, START != STOP; descending allowed). Gravity values may carry a
    ``g0`` (or ``g``) suffix, mass values an ``m0`` suffix: ``0.2g0`` is
    0.2 x 9.81 m/s^2. A value list may also be a TOML array (a Python list).

    Parameters
    ----------
    text : str, or with ``name`` also a number, a list of values or a dict
        ``NAME=SPEC`` (NAME a parameter of the paper's model, see :func:`canonical_name`); with ``name``
        the SPEC only: ``"START:STOP:N"``, ``"V1,V2,..."``, a number, a list of values, or a TOML table
        ``{start, stop, num}`` (exactly these keys). N is an integer in [2, :data:`MAX_AXIS_VALUES`];
        START and STOP both carry the g0/m0 suffix or neither; every value must be in the parameter's range.
    name : str, optional
        The parameter's name (a TOML ``[grid]`` key); default None: it is read from ``text``.
    model : GaitModel, optional
        Whose own parameters NAME may also be (``hardening_length=0.1:0.4:4``); default the paper's model.

    Returns
    -------
    Axis
    """
    if name is None:
        text = str(text)
        if "=" not in text:
            raise ParameterError(
                f"grid must be NAME=START:STOP:N, NAME=V1,V2,... or NAME=V (NAME one of {', '.join(sweep_parameters(model))}); "
                f"got {text!r}"
            )
        name, _, spec = text.partition("=")
    else:
        spec = text
    name = canonical_name(name, model)
    if isinstance(spec, (list, tuple)):
        parts = list(spec)
        if not parts:
            raise ParameterError(f"{name}: the list of grid values is empty")
        vals = [_value(name, v, model) for v in parts]
        return Axis(name, tuple(v for v, _ in vals), relative=all(r for _, r in vals), model=model)
    if isinstance(spec, dict):
        unknown = set(spec) - {"start", "stop", "num"}
        if unknown or not {"start", "stop", "num"} <= set(spec):
            raise ParameterError(f"{name}: a grid table needs exactly the keys start, stop, num; got {sorted(spec)}")
        spec = f"{spec['start']}:{spec['stop']}:{spec['num']}"
    if not isinstance(spec, (str, int, float)) or isinstance(spec, bool):
        raise ParameterError(f"{name}: grid values must be 'START:STOP:N', a list or a number, got {spec!r}")
    spec = str(spec).strip()
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ParameterError(f"{name}: a range is START:STOP:N (three fields), got {spec!r}")
        (start, r0), (stop, r1) = _value(name, parts[0], model), _value(name, parts[1], model)
        n = check_real(f"{name} number of values N", parts[2].strip(), "values", low=2, high=MAX_AXIS_VALUES,
                        low_open=False, high_open=False, text=True)
        if n != int(n):
            raise ParameterError(f"{name} number of values N must be an integer in [2, {MAX_AXIS_VALUES}], "
                                 f"got {parts[2].strip()!r}")
        if start == stop:
            raise ParameterError(f"{name}: START and STOP of a range must differ (for one value give {name}=V)")
        if r0 != r1:
            raise ParameterError(f"{name}: give START and STOP both with or both without the "
                                 f"{'g0' if name == 'gravity' else 'm0'} suffix, got {spec!r}")
        base = 1.0
        if r0:
            base = NOMINAL_GRAVITY if name == "gravity" else NOMINAL_MASS
        values = np.linspace(start / base, stop / base, int(n)) * base
        values[0], values[-1] = start, stop
        return Axis(name, tuple(float(v) for v in values), relative=r0, model=model)
    if not spec:
        raise ParameterError(f"{name}: no grid values given")
    vals = [_value(name, v, model) for v in spec.split(",")]
    return Axis(name, tuple(v for v, _ in vals), relative=all(r for _, r in vals), model=model)


def parse_assignments(text, what, model=None):
    """Parse ``NAME=VALUE,NAME=VALUE`` (e.g. a reference point) into ``{canonical name: value}``.

    Parameters
    ----------
    text : str
        Comma-separated assignments; each NAME a parameter of the paper's model (:func:`canonical_name`),
        at most once, each VALUE in its unit and range (gravity may carry ``g0``, mass ``m0``). Empty
        items are skipped.
    what : str
        What the assignments are (``"reference"``), named in the error messages.
    model : GaitModel, optional
        Whose own parameters a NAME may also be; default the paper's model.
    """
    out = {}
    for part in str(text).split(","):
        if not part.strip():
            continue
        if "=" not in part:
            raise ParameterError(f"{what} must be NAME=VALUE[,NAME=VALUE...], got {text!r}")
        name, _, v = part.partition("=")
        name = canonical_name(name, model)
        if name in out:
            raise ParameterError(f"{what}: {name} is given twice")
        out[name] = _value(name, v, model)[0]
    return out


def _si(name):
    """The quantity in SI units a sweep parameter gives: ``landing_angle`` for ``landing_angle_deg`` (a view in
    another unit, :attr:`~hipslip_casadi.vocabulary.ParameterSpec.factor`), any other parameter itself."""
    return _VOCABULARY[name].si_name if name in _VOCABULARY else name


def _to_si(name, values):
    """``values`` of sweep parameter ``name`` in the unit of :func:`_si`'s quantity (degrees to rad)."""
    factor = _VOCABULARY[name].factor if name in _VOCABULARY else 1.0
    return [v * factor for v in values]


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes: the grid, the fixed parameters, the model (its damping law included) and the backend.

    Parameters
    ----------
    axes : tuple of Axis
        The grid, in order; the lines of the continuation run along the last axis.
        At least one axis, each parameter once, not both stiffness and
        relative_stiffness nor both landing_angle and landing_angle_deg, at most
        :data:`MAX_POINTS` points in all.
    fixed : dict or tuple of (str, float)
        Values of the parameters that are not swept, SI units (``landing_angle``
        in rad, or ``landing_angle_deg`` in degrees): any of mass, gravity,
        stiffness *or* relative_stiffness, damping, leg_length, landing_angle,
        speed, each once and in its range. Default ``()``: missing ones take the
        defaults of :class:`Parameters` and 3 m/s (a walking model's: its preset, the energy included; it
        has no speed and no damping but 0, :attr:`walking`); a value for a swept parameter
        (for either stiffness kind when one is swept) is dropped. With ``relative_stiffness`` fixed (or swept), k = m g Krel / l0
        follows mass and gravity at every point (eq 6); with ``stiffness``, k is held.
    backend : str
        The name of the backend of every point (:func:`hipslip_casadi.backend_for`): ``"cvodes"`` (default,
        the reference), ``"compiled"``, ``"batched"`` (the compiled code on each chain's points as lines in
        lock step, not for a walking model) or one registered under the entry-point group
        ``hipslip_casadi.backends`` (a name, not an object: the spec is journaled and the workers, other
        processes, find the backend by it).
    model : GaitModel, optional
        The model (default the paper's); its own parameters may be swept or fixed
        like the others (missing ones take their defaults). Its damping law
        (``HipSlip(damping_model="linear")``) is the sweep's, :attr:`damping_model`.

    Raises
    ------
    ParameterError
        An invalid grid, fixed value, combination or backend; the message names it.
    """

    axes: Tuple[Axis, ...]
    fixed: Union[Mapping[str, float], Tuple[Tuple[str, float], ...]] = ()
    backend: str = "cvodes"
    # None, the default, stands for the paper's model: __post_init__ stores a GaitModel (check_model)
    model: GaitModel = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        model = check_model(self.model)
        object.__setattr__(self, "model", model)
        axes = tuple(self.axes)
        if not axes:
            raise ParameterError("a sweep needs at least one grid axis")
        for a in axes:
            if not isinstance(a, Axis):
                raise ParameterError(f"axes must be Axis objects, got {type(a).__name__}")
            if a.model != model and a.name not in AXES:
                raise ParameterError(f"axis {a.name} is a parameter of {a.model!r}, not of the sweep's model {model!r}")
        names = [a.name for a in axes]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ParameterError(f"grid parameter {dup[0]} is given more than once")
        if {"stiffness", "relative_stiffness"} <= set(names):
            raise ParameterError("sweep either stiffness or relative_stiffness, not both")
        if {"landing_angle", "landing_angle_deg"} <= set(names):
            raise ParameterError("sweep either landing_angle (rad) or landing_angle_deg, not both")
        object.__setattr__(self, "axes", axes)
        fixed = dict(self.fixed)
        clean = {}
        for key, v in fixed.items():
            name = canonical_name(key, model)
            if _si(name) != name:
                name, v = _si(name), _to_si(name, [_value(name, v)[0]])[0]
            if name in clean:
                raise ParameterError(f"fixed parameter {name} is given twice")
            clean[name] = _value(name, v, model)[0]
        if {"stiffness", "relative_stiffness"} <= set(clean):
            raise ParameterError("fix either stiffness or relative_stiffness, not both")
        swept = {_si(n) for n in names}
        if "stiffness" in swept or "relative_stiffness" in swept:
            clean.pop("stiffness", None)
            clean.pop("relative_stiffness", None)
        for n in swept:
            clean.pop(n, None)
        order = [n for n in vocabulary(model) if _si(n) == n]
        object.__setattr__(self, "fixed", tuple((n, clean[n]) for n in order if n in clean))
        targets = {"speed", "energy"} & (swept | set(clean))
        if _walks(model):
            _check_walking(model, axes, clean)
        if len(targets) > 1:
            raise ParameterError("a sweep fixes the speed or the energy of its gaits (grid or fixed), not both")
        check_backend_name("backend", self.backend)
        n = 1
        for a in axes:
            n *= len(a.values)
        if n > MAX_POINTS:
            raise ParameterError(f"a sweep has at most {MAX_POINTS} points, this grid has {n}")

    @property
    def walking(self) -> bool:
        """Whether the sweep's gaits are walking steps (a model whose mode sequence is ``"walking"``, e.g.
        :class:`~hipslip_casadi.model.SpringMassWalking`): each point a
        :class:`~hipslip_casadi.gait.WalkingGait` of given energy, its rows those of schema
        ``"walking_sweep_row"``."""
        return _walks(self.model)

    @property
    def row_schema(self) -> str:
        """The schema of the sweep's rows (sweep.csv): ``"walking_sweep_row"`` for a walking sweep, else
        ``"sweep_row"``."""
        return "walking_sweep_row" if self.walking else "sweep_row"

    @property
    def damping_model(self) -> str:
        """The damping law of the sweep's model (recorded in its spec and rows)."""
        return self.model.damping_model

    @property
    def given(self) -> Given:
        """What the gaits' third equation fixes: ``"energy"`` where the energy is swept or fixed, else ``"speed"``."""
        if self.walking:  # a walking step is solved at a given energy (the model's preset's by default)
            return "energy"
        return "energy" if "energy" in {_si(a.name) for a in self.axes} | dict(self.fixed).keys() else "speed"

    @property
    def equations(self) -> GaitEquations:
        """The gait equations of the sweep's model, with :attr:`given` fixed by the third."""
        return equations_for(self.model).with_given(self.given)

    @property
    def shape(self) -> Tuple[int, ...]:
        """Number of values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        """Number of grid points."""
        return int(np.prod(self.shape))

    @property
    def names(self) -> List[str]:
        return [a.name for a in self.axes]

    def axis(self, name: str) -> Axis:
        """The axis called ``name`` (any accepted spelling)."""
        name = canonical_name(name, self.model)
        for a in self.axes:
            if a.name == name:
                return a
        raise ParameterError(f"{name} is not an axis of this sweep; the axes are {', '.join(self.names)}")

    def base_values(self):
        """The fixed parameters with defaults filled in: dict of SI values plus the stiffness kind.

        The defaults are those of :class:`Parameters` and 3 m/s; a walking sweep's (:attr:`walking`) those of its
        model's preset (:meth:`~hipslip_casadi.model.GaitModel.reference_start`: for
        :class:`~hipslip_casadi.model.SpringMassWalking` :data:`~hipslip_casadi.model.GEYER_2006`, its energy
        816 J included)."""
        d, target = (self.model.reference_start("energy")[:2] if self.walking else (Parameters(), SPEED.default))
        base = {"mass": d.mass, "gravity": d.gravity, "damping": d.damping, "leg_length": d.leg_length,
                "landing_angle": d.landing_angle, **({"speed": target} if self.given == "speed" else {}),
                **({"energy": target} if self.walking else {})}
        fixed = dict(self.fixed)
        base.update({sp.name: sp.default for sp in self.model.extra_parameters})
        base.update({k: v for k, v in fixed.items() if k not in ("stiffness", "relative_stiffness")})
        if "relative_stiffness" in fixed:
            base["relative_stiffness"] = fixed["relative_stiffness"]
        else:
            base["stiffness"] = fixed.get("stiffness", d.stiffness)
        return base

    def point_inputs(self, index: Sequence[int]) -> Tuple[Parameters, float]:
        """(Parameters, target) of the grid point with per-axis ``index`` (the target: its speed, or its energy
        where :attr:`given` is energy); ParameterError if invalid."""
        return self.grid_inputs([index])[0]

    def grid_inputs(self, indices):
        """(Parameters, target) of the grid point of each per-axis index in ``indices``, in order.

        As :meth:`point_inputs` point by point, with the fixed values (:meth:`base_values`) worked out once and one
        validated :class:`Parameters` built a point: every value but a stiffness k = m g Krel / l0 (eq 6) is a
        checked axis or fixed value already, and the Parameters checks them all again, k included.

        Parameters
        ----------
        indices : iterable of tuple of int
            Per-axis indices of grid points.

        Raises
        ------
        ParameterError
            A point's parameters are invalid (a stiffness from Krel out of range); the message names it.
        """
        base = self.base_values()
        equations = self.equations
        relative = "relative_stiffness" in base or "relative_stiffness" in self.names
        extra_names = [sp.name for sp in self.model.extra_parameters]
        axes = []
        for a in self.axes:
            axes.append((_si(a.name), _to_si(a.name, a.values)))
        out = []
        for index in indices:
            values = dict(base)
            for (name, vals), i in zip(axes, index):
                values[name] = vals[i]
            speed = equations.check_target(values[equations.given])  # the speed, or the energy where it is given
            extra = {n: values[n] for n in extra_names if values.get(n) is not None}
            mass, gravity, leg_length = values["mass"], values["gravity"], values["leg_length"]
            k = (stiffness_from_relative(values["relative_stiffness"], mass, gravity, leg_length) if relative
                 else values["stiffness"])
            out.append((Parameters(mass=mass, gravity=gravity, stiffness=k, damping=values["damping"],
                                   leg_length=leg_length, landing_angle=values["landing_angle"],
                                   extra=extra), speed))
        return out

    def to_dict(self) -> Dict[str, object]:
        """JSON-able description (summary.json's ``spec``), parameters by their output key: a landing angle in
        rad is ``landing_angle_rad`` (:func:`hipslip_casadi.schema.parameter_key`), in degrees
        ``landing_angle_deg``. :func:`hipslip_casadi.loaders.load_sweep` reads it back (and the bare
        ``landing_angle`` of earlier versions)."""
        return self._record(parameter_key)

    def _record(self, key: Callable[[str], str]) -> Dict[str, object]:
        """The description with each parameter named ``key(name)``."""
        return {
            "axes": [{"name": key(a.name), "values": list(a.values), "relative": a.relative} for a in self.axes],
            "fixed": {key(n): v for n, v in dict(self.fixed).items()},
            "damping_model": self.damping_model,
            "backend": self.backend,
            "lines_along": key(self.axes[-1].name),
            **({} if stored_model(self.model) is None else {"model": stored_model(self.model)}),
        }

    def spec_hash(self) -> str:
        """SHA-256 of the canonical JSON of the description by canonical names (as :meth:`to_dict` wrote it
        before the unit was in every key, so that published and journaled hashes stand) plus the journal format
        (hex)."""
        record = self._record(lambda name: name)
        text = json.dumps({"format": JOURNAL_FORMAT, **record}, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def reference_index(self, reference: Optional[Mapping[str, float]] = None) -> Tuple[int, ...]:
        """Per-axis index of the reference point.

        Parameters
        ----------
        reference : dict, optional
            ``{axis name: value}`` for some axes; each value must be one of
            the axis's grid values (relative 1e-9). Axes not named take the
            grid value closest (relatively) to the sweep's fixed value (the middle one for the energy, which has
            no default).
        """
        reference = {canonical_name(k, self.model): v for k, v in (reference or {}).items()}
        for k in reference:
            self.axis(k)  # raises for a non-axis
        base = self.base_values()
        base["landing_angle_deg"] = math.degrees(base["landing_angle"])
        if "stiffness" in base:
            base["relative_stiffness"] = base["stiffness"] * base["leg_length"] / (base["mass"] * base["gravity"])
        else:
            base["stiffness"] = stiffness_from_relative(base["relative_stiffness"], base["mass"], base["gravity"],
                                                        base["leg_length"])
        idx = []
        for a in self.axes:
            vals = np.asarray(a.values)
            if a.name in reference:
                v = float(reference[a.name])
                hit = np.flatnonzero(np.abs(vals - v) <= 1e-9 * max(abs(v), 1e-12))
                if hit.size == 0:
                    shown = ", ".join(f"{x:g}" for x in a.display_values[:12])
                    raise ParameterError(f"reference {a.name} must be one of the grid values ({shown}"
                                         f"{', ...' if len(vals) > 12 else ''}), got {v:g}")
                idx.append(int(hit[0]))
            elif a.name not in base:  # a quantity with no default (the energy): the axis's middle
                idx.append(len(vals) // 2)
            else:
                target = base[a.name]
                idx.append(int(np.argmin(np.abs(vals - target) / max(abs(target), 1e-12))))
        return tuple(idx)


def _walks(model):
    """Whether ``model``'s gaits are walking steps (its mode sequence ``"walking"``)."""
    return getattr(model, "mode_sequence", "stance-flight") == "walking"


def _check_walking(model, axes, fixed):
    """ParameterError unless a walking sweep's grid ``axes`` and ``fixed`` values (SI, by canonical name) are
    parameters of the walking ``model``: no speed (its gaits are solved at a given energy, their speed is
    measured) and no damping but 0 (its legs are springs)."""
    given = [(a.name, list(_to_si(a.name, a.values))) for a in axes] + [(n, [v]) for n, v in fixed.items()]
    for name, values in given:
        if _si(name) == "speed":
            raise ParameterError(f"speed: {model.name} has no speed to sweep or fix: its gaits are solved at a "
                                 "given energy (J) and their mean speed is measured; sweep or fix energy instead")
        if name == "damping" and any(v != 0 for v in values):
            bad = next(v for v in values if v != 0)
            raise ParameterError(f"damping: {model.name} has no leg damping: damping must be 0, got {bad:g}")


def _quantity(name):
    """The physical quantity a sweep parameter sets: the landing angle in degrees or rad is one, and so are the
    stiffness and the relative stiffness (k = m g Krel / l0, eq 6); any other parameter is its own."""
    spec = _VOCABULARY.get(name)
    return spec.sets if spec is not None and spec.sets else name


def load_config(path, model=None):
    """Read a sweep from a TOML file (ParameterError if it is missing, unreadable, not TOML or has an unknown key).

    Layout (every key but ``[grid]`` optional)::

        damping_model = "bilinear"
        backend = "cvodes"
        heatmap = ["relative_stiffness", "gravity"]      # x, y axes of the figures
        reference = { relative_stiffness = 20, gravity = "1g0" }

        [fixed]                  # parameters held fixed
        mass = 63.3
        speed = 3.0

        [grid]                   # one entry per axis, lines along the last
        relative_stiffness = "10:30:21"
        gravity = "0.2g0:1.5g0:14"      # or [2.0, 4.9, 9.81] or {start = 2, stop = 10, num = 5}

    A parameter may be in ``[grid]`` or in ``[fixed]``, not in both, by any of
    its names (``m`` and ``mass``; ``beta`` and ``landing_angle_deg``;
    ``stiffness`` and ``relative_stiffness``, which eq 6 ties together): the
    grid would override the fixed value, so the file is refused instead of run
    with it ignored. ``[fixed]`` names each parameter once.

    Parameters
    ----------
    path : str or Path
        The TOML file (UTF-8). Needs Python >= 3.11 or the tomli package.
    model : GaitModel, optional
        Whose own parameters the tables may also name; default the paper's model.

    Returns
    -------
    dict
        ``axes`` (list of Axis), ``fixed`` (dict), and when given
        ``damping_model``, ``backend``, ``heatmap`` (list of 2 names) and
        ``reference`` (dict).
    """
    path = Path(path)
    doc = _read_toml(path)
    allowed = {"grid", "fixed", "damping_model", "backend", "heatmap", "reference"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise ParameterError(f"config file {str(path)!r}: unknown key {unknown[0]!r}; "
                             f"allowed: {', '.join(sorted(allowed))}")
    grid = doc.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise ParameterError(f"config file {str(path)!r} needs a non-empty [grid] table")
    axes = [parse_axis(v, name=k, model=model) for k, v in grid.items()]
    out = {"axes": axes, "fixed": _fixed_table(doc.get("fixed", {}), axes, list(grid), path, model)}
    for key in ("damping_model", "backend"):
        if key in doc:
            if not isinstance(doc[key], str):
                raise ParameterError(f"config file {str(path)!r}: {key} must be a string")
            out[key] = doc[key]
    if "heatmap" in doc:
        hm = doc["heatmap"]
        if not (isinstance(hm, list) and len(hm) == 2 and all(isinstance(h, str) for h in hm)):
            raise ParameterError(f"config file {str(path)!r}: heatmap must be a list of two axis names")
        out["heatmap"] = [canonical_name(h, model) for h in hm]
    if "reference" in doc:
        ref = doc["reference"]
        if not isinstance(ref, dict):
            raise ParameterError(f"config file {str(path)!r}: reference must be a table of axis = value")
        out["reference"] = {canonical_name(k, model): _value(canonical_name(k, model), v, model)[0] for k, v in ref.items()}
    return out


def _read_toml(path):
    """The TOML document of sweep file ``path`` (a Path), or ParameterError saying why it cannot be read."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise ParameterError("reading a TOML sweep file needs Python >= 3.11 or the tomli package "
                                 "(pip install tomli); or give the grid with --grid") from None
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"config file {str(path)!r} does not exist") from None
    except OSError as err:
        raise ParameterError(f"config file {str(path)!r} cannot be read: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"config file {str(path)!r} is not valid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ParameterError(f"config file {str(path)!r} is not valid TOML: not UTF-8 text "
                             f"(byte {err.start}: {err.reason})") from None
    except RecursionError:
        raise ParameterError(f"config file {str(path)!r} is not a sweep file: its arrays or tables are "
                             "nested too deeply to read") from None


def _fixed_table(fixed, axes, keys, path, model):
    """The ``[fixed]`` table by canonical names (values as written), refused where it names a quantity the
    ``[grid]`` (``axes``, written as ``keys``) sweeps."""
    if not isinstance(fixed, dict):
        raise ParameterError(f"config file {str(path)!r}: [fixed] must be a table")
    swept = {_quantity(a.name): (a.name, k) for a, k in zip(axes, keys)}
    out = {}
    for k, v in fixed.items():
        name = canonical_name(k, model)
        if name in out:
            raise ParameterError(f"config file {str(path)!r}: [fixed] gives {name} twice ({k!r} and another name)")
        q = _quantity(name)
        if q in swept:
            axis, key = swept[q]
            same = "it" if axis == name else f"{name}, which {axis} determines"
            raise ParameterError(
                f"config file {str(path)!r}: [grid] sweeps {axis} (as {key!r}) and [fixed] gives {k!r} = {v!r}: "
                f"the grid would override {same}; remove it from one of the tables")
        out[name] = v
    return out
