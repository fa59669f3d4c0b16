"""Parameter sweeps: a grid of gaits, continued along grid lines, in parallel, resumable.

A sweep is a rectangular grid over any gait parameters (:data:`AXES`): every
combination of the axis values is one point, solved with
:func:`hipslip_casadi.solve_gait` (or the compiled fast path) and verified.

Continuation order
    The grid is cut into *lines* along its **last** axis. Each line is swept
    from its first value on, every point continued from its predecessor on
    the line (``initial_guess=`` the neighbour's :class:`GaitResult`). The
    first points of the lines form the *spine*: the lines are visited in
    boustrophedon ("snake") order over the leading axes, so consecutive lines
    are grid neighbours, and the first point of each line is continued from
    the first point of the previous line. The very first point starts from
    the package's reference gait. A point without a verified gait is recorded
    (status ``"failed"``, with the reason) and the next point on its chain is
    continued from the last success on that chain, or from the reference
    gait when there is none. The warm start of every point therefore depends
    only on the grid, never on the scheduling: serial, ``workers=N``
    processes and a Dask cluster give the same results.

Resumability
    Each finished point is appended to ``DIR/.partial/journal.jsonl`` as one
    JSON line, written by a single ``write`` call (a killed process leaves
    either the whole line or nothing; a torn last line after a power cut is
    dropped on resume) and flushed to disk with ``fsync`` at least every
    0.1 s. The journal's first line holds the sweep's spec hash: rerunning
    the same sweep continues from the journal, without recomputing a
    journaled point and without duplicates; a different sweep in the same
    folder is refused. The result files are rendered from the journal and
    written atomically (:mod:`hipslip_casadi.io`) only once every point is
    done; the journal is then removed.

Percent positive work
    ``percent_positive_work = 100 W / W_ref``, where ``W_ref`` is the
    positive work per stride at the *reference point*: by default the grid
    point whose every coordinate is the grid value closest (relatively) to
    the sweep's fixed value of that parameter (the gait options, default
    Table 1: 63.3 kg, 9.81 m/s^2, k = 10 kN/m, c = 20,000 Ns/m^2, 65 deg,
    1 m, 3 m/s); ``reference=`` chooses other grid values.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import difflib
import hashlib
import heapq
import json
import math
import multiprocessing
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .exceptions import GaitNotFoundError, HipSlipError, ParameterError
from .gait_solver import GaitResult
from .parameters import DAMPING_MODELS, NOMINAL_GRAVITY, NOMINAL_MASS, Parameters, _check_real, check_speed

__all__ = [
    "AXES",
    "BACKENDS",
    "CSV_COLUMNS",
    "Axis",
    "SweepSpec",
    "SweepError",
    "SweepResult",
    "parse_axis",
    "parse_assignments",
    "load_config",
    "run_sweep",
    "read_journal",
    "journal_path",
    "sweep_rows",
    "heatmap_figure",
]

#: Sweepable parameters: name -> (unit, low, high, low_open). Ranges are those of :class:`Parameters`.
AXES = {
    "mass": ("kg", 0.0, 1e5, True),
    "gravity": ("m/s^2", 0.0, 1e3, True),
    "stiffness": ("N/m", 0.0, 1e9, True),
    "relative_stiffness": ("(dimensionless)", 0.0, 1e6, True),
    "damping": ("Ns/m^2 (bilinear) or Ns/m (linear)", 0.0, 1e9, False),
    "landing_angle_deg": ("deg", 0.0, 90.0, True),
    "landing_angle": ("rad", 0.0, math.pi / 2, True),
    "leg_length": ("m", 0.0, 100.0, True),
    "speed": ("m/s", 0.0, 100.0, True),
}
_ALIASES = {"krel": "relative_stiffness", "beta": "landing_angle", "beta_deg": "landing_angle_deg",
            "l0": "leg_length", "k": "stiffness", "c": "damping", "m": "mass", "g": "gravity", "v": "speed"}
#: Value suffixes: gravity in units of g0 = 9.81 m/s^2, mass in units of m0 = 63.3 kg.
_SUFFIXES = {"gravity": (("g0", NOMINAL_GRAVITY), ("g", NOMINAL_GRAVITY)), "mass": (("m0", NOMINAL_MASS),)}
#: Largest number of values on one axis and of points in one sweep.
MAX_AXIS_VALUES = 10_000
MAX_POINTS = 250_000  # the journal and the rows are held in memory (~3 kB a point)
#: Solver backends: the CVODES reference path and the compiled fast path (hipslip_casadi.fast_path).
BACKENDS = ("cvodes", "compiled")
JOURNAL_FORMAT = 1
FSYNC_INTERVAL = 0.1  # s between journal fsyncs (group commit)

_PARAM_COLUMNS = ["mass", "mass_factor", "gravity", "gravity_factor", "stiffness", "relative_stiffness",
                  "damping", "damping_model", "leg_length", "landing_angle_deg", "speed"]
_GAIT_COLUMNS = [
    "torque", "touchdown_vx", "touchdown_vy", "touchdown_speed", "touchdown_angle_deg",
    "stance_time", "flight_time", "stride_time", "step_length", "peak_vertical_force",
    "positive_work", "percent_positive_work", "positive_work_per_second", "positive_work_per_metre",
    "net_work", "damper_dissipation", "spring_energy_at_liftoff",
    "max_multiplier", "multiplier_1_re", "multiplier_1_im", "multiplier_2_re", "multiplier_2_im", "stable",
    "regulated_max_multiplier", "regulated_multiplier_1_re", "regulated_multiplier_1_im",
    "regulated_multiplier_2_re", "regulated_multiplier_2_im", "regulated_stable",
    "residual", "continuation_steps",
]
#: CSV columns after the per-axis index columns ``i_<axis>``.
CSV_COLUMNS = ["point", "line", *_PARAM_COLUMNS, "status", "failure_type", "failure_reason", "warm_start",
               *_GAIT_COLUMNS, "solve_time"]


class SweepError(HipSlipError, RuntimeError):
    """A sweep could not run to the end (a worker died, the cluster is unusable, an unexpected error)."""


# --------------------------------------------------------------------------- the grid


def canonical_name(text):
    """The canonical axis name of ``text`` (``relative-stiffness``, ``Krel`` ...) or ParameterError."""
    key = str(text).strip().lower().replace("-", "_")
    key = _ALIASES.get(key, key)
    if key not in AXES:
        close = difflib.get_close_matches(key, list(AXES), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ParameterError(f"parameter must be one of {', '.join(AXES)}; got {str(text)!r}{hint}")
    return key


def _value(name, v):
    """One value of parameter ``name`` (a number or a string, gravity/mass with a g0/m0 suffix) in its unit.

    Returns (value, relative) where relative says whether a g0/m0 suffix was used.
    """
    unit, low, high, low_open = AXES[name]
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
            f"{name} must be a real number in {_range_text(name)} {unit}{suffix.get(name, '')}, got {v!r}"
        ) from None
    val = _check_real(name, number * factor, unit, low=low, high=high, low_open=low_open)
    return val, relative


def _range_text(name):
    unit, low, high, low_open = AXES[name]
    return f"{'(' if low_open else '['}{low:g}, {high:g})"


@dataclass(frozen=True)
class Axis:
    """One axis of a sweep grid.

    Parameters
    ----------
    name : str
        A key of :data:`AXES` (``landing_angle_deg`` in degrees, ``landing_angle`` in rad).
    values : tuple of float
        Distinct values, in the parameter's unit (SI; degrees for ``landing_angle_deg``),
        swept in this order.
    relative : bool
        The values were given as multiples of g0 (gravity) or m0 (mass); figures label them so.
    """

    name: str
    values: tuple
    relative: bool = False

    def __post_init__(self):
        name = canonical_name(self.name)
        object.__setattr__(self, "name", name)
        vals = tuple(_value(name, v)[0] for v in self.values)
        if not 1 <= len(vals) <= MAX_AXIS_VALUES:
            raise ParameterError(f"{name} needs 1 to {MAX_AXIS_VALUES} grid values, got {len(vals)}")
        if len(set(vals)) != len(vals):
            raise ParameterError(f"{name}: grid values must be distinct, got {list(vals)}")
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "relative", bool(self.relative) and name in _SUFFIXES)

    @property
    def label(self):
        """Axis label for figures."""
        if self.relative:
            return f"{self.name} ({'g/g0' if self.name == 'gravity' else 'm/m0'})"
        unit = AXES[self.name][0]
        return self.name if unit.startswith("(") else f"{self.name} ({unit})"

    @property
    def display_values(self):
        """The values as plotted (multiples of g0/m0 for a relative axis)."""
        if not self.relative:
            return list(self.values)
        base = NOMINAL_GRAVITY if self.name == "gravity" else NOMINAL_MASS
        return [v / base for v in self.values]


def parse_axis(text, name=None):
    """Parse a grid axis ``NAME=START:STOP:N``, ``NAME=V1,V2,...`` or ``NAME=V`` (or, with ``name``, just the values).

    ``START:STOP:N`` is N evenly spaced values from START to STOP inclusive
    (N >= 2, START != STOP; descending allowed). Gravity values may carry a
    ``g0`` (or ``g``) suffix, mass values an ``m0`` suffix: ``0.2g0`` is
    0.2 x 9.81 m/s^2. A value list may also be a TOML array (a Python list).

    Returns
    -------
    Axis
    """
    if name is None:
        text = str(text)
        if "=" not in text:
            raise ParameterError(
                f"grid must be NAME=START:STOP:N, NAME=V1,V2,... or NAME=V (NAME one of {', '.join(AXES)}); "
                f"got {text!r}"
            )
        name, _, spec = text.partition("=")
    else:
        spec = text
    name = canonical_name(name)
    if isinstance(spec, (list, tuple)):
        parts = list(spec)
        if not parts:
            raise ParameterError(f"{name}: the list of grid values is empty")
        vals = [_value(name, v) for v in parts]
        return Axis(name, tuple(v for v, _ in vals), relative=all(r for _, r in vals))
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
        (start, r0), (stop, r1) = _value(name, parts[0]), _value(name, parts[1])
        n = _check_real(f"{name} number of values N", parts[2].strip(), "values", low=2, high=MAX_AXIS_VALUES,
                        low_open=False, high_open=False)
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
        return Axis(name, tuple(float(v) for v in values), relative=r0)
    if not spec:
        raise ParameterError(f"{name}: no grid values given")
    vals = [_value(name, v) for v in spec.split(",")]
    return Axis(name, tuple(v for v, _ in vals), relative=all(r for _, r in vals))


def parse_assignments(text, what):
    """Parse ``NAME=VALUE,NAME=VALUE`` (e.g. a reference point) into ``{canonical name: value}``."""
    out = {}
    for part in str(text).split(","):
        if not part.strip():
            continue
        if "=" not in part:
            raise ParameterError(f"{what} must be NAME=VALUE[,NAME=VALUE...], got {text!r}")
        name, _, v = part.partition("=")
        name = canonical_name(name)
        if name in out:
            raise ParameterError(f"{what}: {name} is given twice")
        out[name] = _value(name, v)[0]
    return out


_FIXED_NAMES = ("mass", "gravity", "stiffness", "relative_stiffness", "damping", "leg_length", "landing_angle",
                "speed")


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes: the grid, the fixed parameters, the damping model and the backend.

    Parameters
    ----------
    axes : tuple of Axis
        The grid, in order; the lines of the continuation run along the last axis.
    fixed : dict or tuple of (name, value)
        Values of the parameters that are not swept, SI units (``landing_angle``
        in rad, or ``landing_angle_deg`` in degrees): any of mass, gravity,
        stiffness *or* relative_stiffness, damping, leg_length, landing_angle,
        speed. Missing ones take the defaults of :class:`Parameters` and 3 m/s.
        With ``relative_stiffness`` fixed (or swept), k = m g Krel / l0 follows
        mass and gravity at every point (eq 6); with ``stiffness``, k is held.
    damping_model : {"bilinear", "linear"}
        Fixed for the whole sweep.
    backend : {"cvodes", "compiled"}
        ``"cvodes"``: :func:`hipslip_casadi.solve_gait` (the reference);
        ``"compiled"``: ``hipslip_casadi.fast_path.solve_gait_fast``.

    Raises
    ------
    ParameterError
        An invalid grid, fixed value, combination or backend; the message names it.
    """

    axes: tuple
    fixed: tuple = ()
    damping_model: str = "bilinear"
    backend: str = "cvodes"

    def __post_init__(self):
        axes = tuple(self.axes)
        if not axes:
            raise ParameterError("a sweep needs at least one grid axis")
        for a in axes:
            if not isinstance(a, Axis):
                raise ParameterError(f"axes must be Axis objects, got {type(a).__name__}")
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
            name = canonical_name(key)
            if name == "landing_angle_deg":
                name, v = "landing_angle", math.radians(_value("landing_angle_deg", v)[0])
            if name in clean:
                raise ParameterError(f"fixed parameter {name} is given twice")
            clean[name] = _value(name, v)[0]
        if {"stiffness", "relative_stiffness"} <= set(clean):
            raise ParameterError("fix either stiffness or relative_stiffness, not both")
        swept = {("landing_angle" if n == "landing_angle_deg" else n) for n in names}
        if "stiffness" in swept or "relative_stiffness" in swept:
            clean.pop("stiffness", None)
            clean.pop("relative_stiffness", None)
        for n in swept:
            clean.pop(n, None)
        object.__setattr__(self, "fixed", tuple((n, clean[n]) for n in _FIXED_NAMES if n in clean))
        if self.damping_model not in DAMPING_MODELS:
            raise ParameterError(f"damping_model must be one of {', '.join(DAMPING_MODELS)}, "
                                 f"got {self.damping_model!r}")
        if self.backend not in BACKENDS:
            raise ParameterError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        n = 1
        for a in axes:
            n *= len(a.values)
        if n > MAX_POINTS:
            raise ParameterError(f"a sweep has at most {MAX_POINTS} points, this grid has {n}")

    @property
    def shape(self):
        """Number of values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self):
        """Number of grid points."""
        return int(np.prod(self.shape))

    @property
    def names(self):
        return [a.name for a in self.axes]

    def axis(self, name):
        """The axis called ``name`` (any accepted spelling)."""
        name = canonical_name(name)
        for a in self.axes:
            if a.name == name:
                return a
        raise ParameterError(f"{name} is not an axis of this sweep; the axes are {', '.join(self.names)}")

    def base_values(self):
        """The fixed parameters with defaults filled in: dict of SI values plus the stiffness kind."""
        d = Parameters(damping_model=self.damping_model)
        base = {"mass": d.mass, "gravity": d.gravity, "damping": d.damping, "leg_length": d.leg_length,
                "landing_angle": d.landing_angle, "speed": 3.0}
        fixed = dict(self.fixed)
        base.update({k: v for k, v in fixed.items() if k not in ("stiffness", "relative_stiffness")})
        if "relative_stiffness" in fixed:
            base["relative_stiffness"] = fixed["relative_stiffness"]
        else:
            base["stiffness"] = fixed.get("stiffness", d.stiffness)
        return base

    def point_inputs(self, index):
        """(Parameters, speed) of the grid point with per-axis ``index``; ParameterError if invalid."""
        values = self.base_values()
        for a, i in zip(self.axes, index):
            name, v = a.name, a.values[i]
            if name == "landing_angle_deg":
                name, v = "landing_angle", math.radians(v)
            if name in ("stiffness", "relative_stiffness"):
                values.pop("stiffness", None)
                values.pop("relative_stiffness", None)
            values[name] = v
        speed = check_speed(values.pop("speed"))
        common = dict(mass=values["mass"], gravity=values["gravity"], damping=values["damping"],
                      leg_length=values["leg_length"], landing_angle=values["landing_angle"],
                      damping_model=self.damping_model)
        if "relative_stiffness" in values:
            return Parameters.from_relative_stiffness(values["relative_stiffness"], **common), speed
        return Parameters(stiffness=values["stiffness"], **common), speed

    def to_dict(self):
        """JSON-able description (the basis of :meth:`spec_hash`)."""
        return {
            "axes": [{"name": a.name, "values": list(a.values), "relative": a.relative} for a in self.axes],
            "fixed": dict(self.fixed),
            "damping_model": self.damping_model,
            "backend": self.backend,
            "lines_along": self.axes[-1].name,
        }

    def spec_hash(self):
        """SHA-256 of the canonical JSON of :meth:`to_dict` plus the journal format (hex)."""
        text = json.dumps({"format": JOURNAL_FORMAT, **self.to_dict()}, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def reference_index(self, reference=None):
        """Per-axis index of the reference point.

        Parameters
        ----------
        reference : dict, optional
            ``{axis name: value}`` for some axes; each value must be one of
            the axis's grid values (relative 1e-9). Axes not named take the
            grid value closest (relatively) to the sweep's fixed value.
        """
        reference = {canonical_name(k): v for k, v in (reference or {}).items()}
        for k in reference:
            self.axis(k)  # raises for a non-axis
        base = self.base_values()
        base["landing_angle_deg"] = math.degrees(base["landing_angle"])
        if "stiffness" in base:
            base["relative_stiffness"] = base["stiffness"] * base["leg_length"] / (base["mass"] * base["gravity"])
        else:
            base["stiffness"] = base["mass"] * base["gravity"] * base["relative_stiffness"] / base["leg_length"]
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
            else:
                target = base[a.name]
                idx.append(int(np.argmin(np.abs(vals - target) / max(abs(target), 1e-12))))
        return tuple(idx)


def load_config(path):
    """Read a sweep from a TOML file.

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

    Returns
    -------
    dict
        ``axes`` (list of Axis), ``fixed`` (dict), and when given
        ``damping_model``, ``backend``, ``heatmap`` (list of 2 names) and
        ``reference`` (dict).
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise ParameterError("reading a TOML sweep file needs Python >= 3.11 or the tomli package "
                                 "(pip install tomli); or give the grid with --grid") from None
    path = Path(path)
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"config file {str(path)!r} does not exist") from None
    except OSError as err:
        raise ParameterError(f"config file {str(path)!r} cannot be read: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"config file {str(path)!r} is not valid TOML: {err}") from None
    allowed = {"grid", "fixed", "damping_model", "backend", "heatmap", "reference"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise ParameterError(f"config file {str(path)!r}: unknown key {unknown[0]!r}; "
                             f"allowed: {', '.join(sorted(allowed))}")
    grid = doc.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise ParameterError(f"config file {str(path)!r} needs a non-empty [grid] table")
    out = {"axes": [parse_axis(v, name=k) for k, v in grid.items()], "fixed": {}}
    fixed = doc.get("fixed", {})
    if not isinstance(fixed, dict):
        raise ParameterError(f"config file {str(path)!r}: [fixed] must be a table")
    for k, v in fixed.items():
        out["fixed"][canonical_name(k)] = v
    for key in ("damping_model", "backend"):
        if key in doc:
            if not isinstance(doc[key], str):
                raise ParameterError(f"config file {str(path)!r}: {key} must be a string")
            out[key] = doc[key]
    if "heatmap" in doc:
        hm = doc["heatmap"]
        if not (isinstance(hm, list) and len(hm) == 2 and all(isinstance(h, str) for h in hm)):
            raise ParameterError(f"config file {str(path)!r}: heatmap must be a list of two axis names")
        out["heatmap"] = [canonical_name(h) for h in hm]
    if "reference" in doc:
        ref = doc["reference"]
        if not isinstance(ref, dict):
            raise ParameterError(f"config file {str(path)!r}: reference must be a table of axis = value")
        out["reference"] = {canonical_name(k): _value(canonical_name(k), v)[0] for k, v in ref.items()}
    return out


# --------------------------------------------------------------------------- the plan


def _snake(shape):
    """Index tuples of a grid in boustrophedon order: consecutive tuples differ by 1 in one index."""
    if not shape:
        return [()]
    sub = _snake(shape[1:])
    out = []
    for i in range(shape[0]):
        out.extend((i,) + s for s in (sub if i % 2 == 0 else sub[::-1]))
    return out


@dataclass(frozen=True)
class _Plan:
    """Point ids (flat C-order grid indices), their per-axis indices and continuation predecessors."""

    spec: SweepSpec
    order: tuple  # every point id, spine first in line order then along lines (a topological order)
    pred: dict  # id -> predecessor id or None
    children: dict
    spine: frozenset
    index: dict  # id -> per-axis index tuple
    line: dict  # id -> line number (position of its line in snake order)


def _plan(spec):
    shape = spec.shape
    lead, n_last = shape[:-1], shape[-1]
    lines = _snake(lead)
    pred, index, line, children = {}, {}, {}, {}
    order, spine = [], []
    prev_first = None
    for li, lead_idx in enumerate(lines):
        ids = [int(np.ravel_multi_index(lead_idx + (j,), shape)) for j in range(n_last)]
        for j, pid in enumerate(ids):
            index[pid] = lead_idx + (j,)
            line[pid] = li
            pred[pid] = (prev_first if j == 0 else ids[j - 1])
            children[pid] = []
        spine.append(ids[0])
        prev_first = ids[0]
    for pid, p in pred.items():
        if p is not None:
            children[p].append(pid)
    for li, lead_idx in enumerate(lines):
        for j in range(n_last):
            order.append(int(np.ravel_multi_index(lead_idx + (j,), shape)))
    return _Plan(spec, tuple(order), pred, children, frozenset(spine), index, line)


# --------------------------------------------------------------------------- solving one point

_SOLVE_LOCK = threading.Lock()  # CasADi functions and captured_stderr are per process: one solve at a time


def _solver(backend):
    """The solve function of a backend (imports the fast path lazily)."""
    if backend == "cvodes":
        from .gait_solver import solve_gait

        return solve_gait
    try:
        from .fast_path import solve_gait_fast
    except ImportError as err:
        raise ParameterError(
            f"backend 'compiled' needs hipslip_casadi.fast_path.solve_gait_fast, which is not available "
            f"({err}); use backend 'cvodes'"
        ) from None
    return solve_gait_fast


def _prepare_backend(spec):
    """Import the backend's solver; for the compiled backend build (or load) its library once, here."""
    _solver(spec.backend)
    if spec.backend == "compiled":
        from .fast_path import compiled_gait_functions

        compiled_gait_functions(spec.damping_model)  # CompilationError (a HipSlipError) if it cannot be built


def _solve_task(task):
    """Solve a run of grid points along one continuation chain (in a worker process, a Dask worker or inline).

    ``task`` is (points, warm GaitResult or None, its point id or None,
    backend), ``points`` a list of (point id, Parameters, speed) in which each
    point's predecessor is the one before it (the first one's is the warm
    start's chain). Each point is continued from the last success so far (or
    from the reference gait when there is none). Returns (entries, warm
    GaitResult or None, its id or None) with one entry (id, ok, solve time,
    journal line bytes) per point. A GaitNotFoundError is a recorded failure;
    any other exception propagates and stops the sweep.
    """
    points, warm, warm_id, backend = task
    solve = _solver(backend)
    entries = []
    with _SOLVE_LOCK:
        for pid, params, speed in points:
            t0 = time.perf_counter()
            try:
                gait = solve(params, speed, initial_guess=warm)
            except GaitNotFoundError as err:
                rec = {"type": "point", "id": pid, "status": "failed", "failure_type": type(err).__name__,
                       "failure_reason": str(err), "warm_start": warm_id, "gait": None}
                gait = None
            else:
                if not isinstance(gait, GaitResult):
                    raise SweepError(f"backend {backend!r} returned {type(gait).__name__}, not a GaitResult")
                rec = {"type": "point", "id": pid, "status": "ok", "failure_type": "", "failure_reason": "",
                       "warm_start": warm_id, "gait": _gait_dict(gait)}
            rec["solve_time"] = time.perf_counter() - t0
            entries.append((pid, gait is not None, rec["solve_time"], _line(rec)))
            if gait is not None:
                warm, warm_id = gait, pid
    return entries, warm, warm_id


def _line(rec):
    return (json.dumps(rec, separators=(",", ":")) + "\n").encode("utf-8")


_GAIT_FIELDS = tuple(f.name for f in dataclasses.fields(GaitResult))
_PARAMETER_FIELDS = tuple(f.name for f in dataclasses.fields(Parameters))


def _gait_dict(g):
    """:meth:`GaitResult.to_dict` without the deep copies of ``dataclasses.asdict`` (10x faster, same dict)."""
    d = {}
    for name in _GAIT_FIELDS:
        v = getattr(g, name)
        if name == "parameters":
            v = {k: getattr(v, k) for k in _PARAMETER_FIELDS}
        elif isinstance(v, tuple):
            v = [list(x) if isinstance(x, tuple) else x for x in v]
        d[name] = v
    return d


def _gait_from_dict(d):
    """Rebuild a GaitResult from :meth:`GaitResult.to_dict` (floats round-trip exactly through JSON)."""

    def tup(v):
        return tuple(tup(x) for x in v) if isinstance(v, list) else v

    names = {f.name for f in dataclasses.fields(GaitResult)}
    if set(d) != names:
        raise ParameterError(f"journal gait record has fields {sorted(set(d) ^ names)} that do not match GaitResult")
    fields = {k: tup(v) for k, v in d.items() if k != "parameters"}
    return GaitResult(parameters=Parameters(**d["parameters"]), **fields)


def _worker_versions():
    import casadi

    from . import __version__ as v

    return v, casadi.__version__


# --------------------------------------------------------------------------- the journal


def journal_path(out_dir):
    """Path of the journal of an unfinished sweep in ``out_dir``."""
    return Path(out_dir) / ".partial" / "journal.jsonl"


def read_journal(path):
    """(header, {point id: record}) of a journal; a torn last line is ignored, a duplicate id keeps the first."""
    path = Path(path)
    data = path.read_bytes()
    lines = data.split(b"\n")
    if data and not data.endswith(b"\n"):
        lines = lines[:-1]  # torn last line (power cut): dropped, recomputed
    header, records = None, {}
    for raw in lines:
        if not raw.strip():
            continue
        try:
            rec = json.loads(raw)
        except json.JSONDecodeError:
            raise ParameterError(f"journal {str(path)!r} is corrupted (a line is not JSON); "
                                 "delete its .partial folder to start over") from None
        if rec.get("type") == "header":
            if header is None:
                header = rec
        elif rec.get("type") == "point":
            records.setdefault(int(rec["id"]), rec)
    if header is None:
        raise ParameterError(f"journal {str(path)!r} has no header; delete its .partial folder to start over")
    return header, records


class _Journal:
    """Append-only JSON-lines journal: one write per record, fsync at most every FSYNC_INTERVAL s."""

    def __init__(self, path, spec, command):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        existing = {}
        h = spec.spec_hash()
        if self.path.exists() and self.path.stat().st_size > 0:
            header, existing = read_journal(self.path)
            if header.get("spec_hash") != h:
                raise ParameterError(
                    f"{str(self.path.parent)!r} holds an unfinished different sweep (spec hash "
                    f"{str(header.get('spec_hash'))[:12]}, this sweep {h[:12]}; its command: "
                    f"{header.get('command')}); rerun that command to finish it, or use another --out, "
                    "or delete the .partial folder to discard it"
                )
            versions = (header.get("hipslip_casadi"), header.get("casadi"))
            if versions != _worker_versions():
                raise ParameterError(
                    f"the unfinished sweep in {str(self.path.parent)!r} was computed with hipslip_casadi "
                    f"{versions[0]} / casadi {versions[1]}, this is {__version__} / {_worker_versions()[1]}; "
                    "finish it with those versions or delete the .partial folder"
                )
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            self._lock()
            size = os.fstat(self.fd).st_size
            if size:
                data = Path(self.path).read_bytes()
                keep = data.rfind(b"\n") + 1
                if keep != len(data):  # a torn last line: cut it so the next record starts a fresh line
                    os.ftruncate(self.fd, keep)
            else:
                header = {"type": "header", "format": JOURNAL_FORMAT, "spec_hash": h, "spec": spec.to_dict(),
                          "hipslip_casadi": __version__, "casadi": _worker_versions()[1], "command": command,
                          "created": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
                self._write(header)
                self.sync()
        except BaseException:
            os.close(self.fd)
            raise
        self.existing = existing
        self.last_sync = time.monotonic()
        self.dirty = False

    def _lock(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ParameterError(f"another sweep is writing {str(self.path)!r} right now") from None

    def _write(self, rec):
        self._write_bytes(_line(rec))

    def _write_bytes(self, data):
        """One ``write`` call: a killed process leaves whole lines (or a torn last one after a power cut)."""
        n = os.write(self.fd, data)
        if n != len(data):  # pragma: no cover - regular files write fully
            raise SweepError(f"short write to {str(self.path)!r}")
        self.dirty = True

    def append_bytes(self, data):
        """Append complete journal lines; fsync at most every FSYNC_INTERVAL s (group commit)."""
        self._write_bytes(data)
        if time.monotonic() - self.last_sync >= FSYNC_INTERVAL:
            self.sync()

    def sync(self):
        if self.dirty:
            os.fsync(self.fd)
            self.dirty = False
        self.last_sync = time.monotonic()

    def close(self):
        try:
            self.sync()
        finally:
            os.close(self.fd)


# --------------------------------------------------------------------------- executors


class _Inline:
    """Runs tasks in this process, synchronously."""

    capacity = 1

    def submit(self, fn, arg):
        fut = concurrent.futures.Future()
        try:
            fut.set_result(fn(arg))
        except Exception as err:  # handed to the caller through the future
            fut.set_exception(err)
        return fut

    def close(self, cancel=False):
        pass


def _worker_init():
    """Worker processes leave Ctrl-C to the parent, which stops submitting and keeps the journal consistent."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Pool:
    """A ProcessPoolExecutor with the forkserver (POSIX) or spawn context."""

    def __init__(self, workers):
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        self.pool = concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                                           initializer=_worker_init)
        self.capacity = 2 * workers

    def submit(self, fn, arg):
        return self.pool.submit(fn, arg)

    def close(self, cancel=False):
        self.pool.shutdown(wait=True, cancel_futures=cancel)


class _Dask:
    """A dask.distributed Client: an address (ours, closed at the end) or a Client given by the caller."""

    def __init__(self, scheduler):
        try:
            import distributed
        except ImportError:
            raise ParameterError("scheduler needs dask.distributed: pip install 'hipslip-casadi[dask]' "
                                 "(or pip install 'dask[distributed]')") from None
        if isinstance(scheduler, distributed.Client):
            self.client, self.own = scheduler, False
        else:
            try:
                self.client = distributed.Client(str(scheduler), timeout="10s", set_as_default=False)
            except (OSError, TimeoutError, ValueError) as err:
                raise ParameterError(f"scheduler: cannot connect to {scheduler!r}: {err}") from None
            self.own = True
        try:
            versions = self.client.run(_worker_versions)
            threads = sum(self.client.nthreads().values())
        except BaseException:
            self.close()
            raise
        local = _worker_versions()
        bad = {w: v for w, v in versions.items() if tuple(v) != local}
        if not versions:
            self.close()
            raise SweepError(f"the Dask cluster at {scheduler!r} has no workers")
        if bad:
            self.close()
            w, v = next(iter(bad.items()))
            raise SweepError(f"Dask worker {w} runs hipslip_casadi {v[0]} / casadi {v[1]}, "
                             f"this client {local[0]} / {local[1]}: install the same versions on every worker")
        self.capacity = 2 * max(threads, 1)

    def submit(self, fn, arg):
        return self.client.submit(fn, arg, pure=False)

    def close(self, cancel=False):
        if self.own:
            self.client.close()


# --------------------------------------------------------------------------- running


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    spec : SweepSpec
    records : tuple of dict
        One journal record per point, by point id.
    rows : tuple of dict
        The CSV rows, by point id.
    reference : tuple of int
        Per-axis index of the reference point of ``percent_positive_work``.
    written : tuple of Path
        Files written.
    resumed : int
        Points taken from an earlier run's journal (not recomputed).
    computed : int
        Points solved in this run.
    failed : int
        Points without a verified gait.
    wall_time : float
        Seconds of this run.
    """

    spec: SweepSpec
    records: tuple
    rows: tuple
    reference: tuple
    written: tuple
    resumed: int
    computed: int
    failed: int
    wall_time: float


def run_sweep(spec, out_dir, *, workers=1, scheduler=None, reference=None, heatmap=None, progress=None,
              command=None):
    """Solve every point of a sweep (resuming its journal) and write the results to ``out_dir``.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : str or Path
        Output folder; the journal lives in ``out_dir/.partial/`` until the end.
    workers : int
        Worker processes (1: in this process).
    scheduler : str or distributed.Client, optional
        Address of a dask.distributed scheduler (or a Client) to run the points
        on instead; its workers need the same hipslip_casadi and CasADi versions.
    reference : dict, optional
        ``{axis: value}`` of the reference point (see :meth:`SweepSpec.reference_index`).
    heatmap : (str, str), optional
        x and y axes of the figures; default the first two axes.
    progress : callable, optional
        ``progress(done, total, failed, elapsed_s)`` after each point.
    command : str, optional
        The command line, for the provenance record.

    Returns
    -------
    SweepResult

    Raises
    ------
    ParameterError
        Invalid input, or ``out_dir`` holds the journal of a different sweep.
    SweepError
        A worker or the cluster failed; the journal keeps every finished point.
    """
    from .io import write_files
    from .study import provenance

    t_start = time.perf_counter()
    if not isinstance(spec, SweepSpec):
        raise ParameterError(f"spec must be a SweepSpec, got {type(spec).__name__}")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise ParameterError(f"workers must be an integer in [1, 256], got {workers!r}")
    if scheduler is not None and workers != 1:
        raise ParameterError("give either workers (local processes) or scheduler (a Dask cluster), not both")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ParameterError(f"output folder {str(out_dir)!r} exists and is not a directory")
    ref_index = spec.reference_index(reference)
    hm = _heatmap_axes(spec, heatmap)
    _prepare_backend(spec)  # fails early (and builds the compiled code once, for every worker)
    plan = _plan(spec)
    inputs = {pid: spec.point_inputs(idx) for pid, idx in plan.index.items()}  # validates every point
    command = command if command is not None else "hipslip sweep (Python API)"

    journal = _Journal(journal_path(out_dir), spec, command)
    records, gaits = {}, {}
    try:
        for pid, rec in journal.existing.items():
            if pid not in plan.index:
                raise ParameterError(f"journal {str(journal.path)!r} has point {pid} outside the grid")
            _check_record(rec, inputs[pid], journal.path)
            records[pid] = rec
            gaits[pid] = _gait_from_dict(rec["gait"]) if rec["status"] == "ok" else None
        resumed = len(records)
        computed = _execute(plan, inputs, records, gaits, journal, workers, scheduler, progress, t_start)
    finally:
        journal.close()
    _parse_new(records)

    rows = sweep_rows(spec, plan, records, ref_index, inputs)
    files = _render(spec, rows, records, ref_index, hm, provenance(command), resumed, computed,
                    time.perf_counter() - t_start)
    written = write_files(out_dir, files)
    _remove_journal(journal.path)
    failed = sum(1 for r in records.values() if r["status"] != "ok")
    return SweepResult(spec, tuple(records[i] for i in sorted(records)), tuple(rows), ref_index, tuple(written),
                       resumed, computed, failed, time.perf_counter() - t_start)


def _check_record(rec, inputs, path):
    """A journaled record must belong to this point (same parameters and speed) and be a verified gait."""
    if rec.get("status") not in ("ok", "failed"):
        raise ParameterError(f"journal {str(path)!r}: point {rec.get('id')} has status {rec.get('status')!r}")
    if rec["status"] == "ok":
        params, speed = inputs
        g = rec["gait"]
        if g is None or Parameters(**g["parameters"]) != params or g["speed"] != speed:
            raise ParameterError(f"journal {str(path)!r}: point {rec['id']} does not match the grid; "
                                 "delete the .partial folder to start over")
        if not (g["residual"] <= 1e-9):
            raise ParameterError(f"journal {str(path)!r}: point {rec['id']} has residual {g['residual']}")


def _remove_journal(path):
    try:
        os.unlink(path)
        os.rmdir(path.parent)
    except OSError:  # pragma: no cover - another file in .partial: leave it
        pass


#: A task solves consecutive points of one line, about this long (s), so that the parent's per-task
#: cost (inter-process transfer, journal write) stays small against the solves: the fast path takes < 1 ms a point.
TASK_SECONDS = 0.05
MAX_TASK_POINTS = 256


def _execute(plan, inputs, records, gaits, journal, workers, scheduler, progress, t_start):
    """Run every point not in ``records`` in dependency order; journal each as its task finishes.

    ``records`` holds the journaled points (parsed) on entry and gets the
    new ones; ``gaits`` the GaitResults of the journaled successes. Returns
    the number of points solved here.
    """
    total = len(plan.order)
    todo = [pid for pid in plan.order if pid not in records]
    if not todo:
        if progress is not None:
            progress(total, total, _n_failed(records), time.perf_counter() - t_start)
        return 0
    warm = {}  # id -> (GaitResult or None, its id or None): the last success on the chain up to and with id

    def carry(pid):
        """Warm start handed on by a finished point: the last success on its chain (memoised)."""
        stack, p = [], pid
        while p is not None and p not in warm:
            stack.append(p)
            p = plan.pred[p]
        base = warm[p] if p is not None else (None, None)
        for q in reversed(stack):
            if gaits.get(q) is not None:
                base = (gaits[q], q)
            warm[q] = base
        return warm[pid]

    rank = {pid: k for k, pid in enumerate(plan.order)}

    def priority(pid):
        return (0 if pid in plan.spine else 1, rank[pid])

    def line_next(pid):
        """The next point on pid's line (its child that is not a spine point), or None."""
        for c in plan.children[pid]:
            if c not in plan.spine:
                return c
        return None

    heap = [(priority(p), p) for p in todo if plan.pred[p] is None or plan.pred[p] in records]
    heapq.heapify(heap)
    if scheduler is not None:
        ex = _Dask(scheduler)
    elif workers > 1:
        ex = _Pool(workers)
    else:
        ex = _Inline()
    done_q = queue.Queue()
    in_flight = {}  # task number -> list of point ids
    n_failed = _n_failed(records)
    computed, task_no, time_sum = 0, 0, 0.0
    ok = False
    try:
        while heap or in_flight:
            while heap and len(in_flight) < ex.capacity:
                _, pid = heapq.heappop(heap)
                chain = [pid]
                if pid not in plan.spine:  # extend along the line: a run of consecutive points, one task
                    size = 1 if computed == 0 else int(min(MAX_TASK_POINTS, max(1, TASK_SECONDS * computed / max(time_sum, 1e-9))))
                    nxt = line_next(pid)
                    while nxt is not None and nxt not in records and len(chain) < size:
                        chain.append(nxt)
                        nxt = line_next(nxt)
                p = plan.pred[pid]
                w_gait, w_id = carry(p) if p is not None else (None, None)
                task = ([(q, *inputs[q]) for q in chain], w_gait, w_id, plan.spec.backend)
                task_no += 1
                in_flight[task_no] = chain
                fut = ex.submit(_solve_task, task)
                fut.add_done_callback(lambda f, n=task_no: done_q.put((n, f)))
            try:
                n, fut = done_q.get(timeout=FSYNC_INTERVAL)
            except queue.Empty:
                journal.sync()
                continue
            chain = in_flight.pop(n)
            try:
                entries, w_gait, w_id = fut.result()
            except (ParameterError, SweepError):
                raise
            except Exception as err:
                raise SweepError(
                    f"point {chain[0]} {_point_text(plan, chain[0])} stopped the sweep with {type(err).__name__}: "
                    f"{err}; the {len(records)} finished points are kept in {str(journal.path)!r}"
                ) from err
            if [e[0] for e in entries] != chain:  # pragma: no cover - defensive
                raise SweepError(f"a task returned points {[e[0] for e in entries]}, expected {chain}")
            journal.append_bytes(b"".join(e[3] for e in entries))
            for pid, success, t, line in entries:
                records[pid] = line  # parsed at the end
                computed += 1
                time_sum += t
                n_failed += not success
            last = chain[-1]
            warm[last] = (w_gait, w_id)  # only the last point of a run has successors outside it
            for c in plan.children[last]:
                if c not in records:
                    heapq.heappush(heap, (priority(c), c))
            if progress is not None:
                progress(len(records), total, n_failed, time.perf_counter() - t_start)
        ok = True
    finally:
        ex.close(cancel=not ok)
    return computed


def _n_failed(records):
    return sum(1 for r in records.values() if r["status"] != "ok")


def _parse_new(records):
    """Journal lines (bytes) of the points solved in this run, parsed in place."""
    for pid, rec in records.items():
        if isinstance(rec, bytes):
            records[pid] = json.loads(rec)


def _point_text(plan, pid):
    spec = plan.spec
    return "(" + ", ".join(f"{a.name}={a.values[i]:g}" for a, i in zip(spec.axes, plan.index[pid])) + ")"


# --------------------------------------------------------------------------- output


def sweep_rows(spec, plan, records, ref_index, inputs=None):
    """Tidy CSV rows, one per point by id (see :data:`CSV_COLUMNS`); ``inputs`` caches ``spec.point_inputs``."""
    ref_id = int(np.ravel_multi_index(ref_index, spec.shape))
    ref = records.get(ref_id)
    w_ref = ref["gait"]["positive_work"] if ref is not None and ref["status"] == "ok" else float("nan")
    rows = []
    for pid in sorted(records):
        rec = records[pid]
        params, speed = inputs[pid] if inputs is not None else spec.point_inputs(plan.index[pid])
        row = {f"i_{a.name}": i for a, i in zip(spec.axes, plan.index[pid])}
        row.update({
            "point": pid, "line": plan.line[pid],
            "mass": params.mass, "mass_factor": params.mass / NOMINAL_MASS,
            "gravity": params.gravity, "gravity_factor": params.gravity / NOMINAL_GRAVITY,
            "stiffness": params.stiffness, "relative_stiffness": params.relative_stiffness,
            "damping": params.damping, "damping_model": params.damping_model, "leg_length": params.leg_length,
            "landing_angle_deg": params.landing_angle_deg, "speed": speed,
            "status": rec["status"], "failure_type": rec["failure_type"], "failure_reason": rec["failure_reason"],
            "warm_start": "reference" if rec.get("warm_start") is None else rec["warm_start"],
            "solve_time": rec["solve_time"],
        })
        g = rec["gait"]
        if g is not None:
            mu, mr = g["floquet_multipliers"], g["regulated_multipliers"]
            row.update({
                "torque": g["torque"], "touchdown_vx": g["touchdown_velocity"][0],
                "touchdown_vy": g["touchdown_velocity"][1], "touchdown_speed": g["touchdown_speed"],
                "touchdown_angle_deg": math.degrees(g["touchdown_angle"]),
                "percent_positive_work": 100.0 * g["positive_work"] / w_ref,
                "max_multiplier": math.hypot(*mu[0]), "regulated_max_multiplier": math.hypot(*mr[0]),
                "multiplier_1_re": mu[0][0], "multiplier_1_im": mu[0][1],
                "multiplier_2_re": mu[1][0], "multiplier_2_im": mu[1][1],
                "regulated_multiplier_1_re": mr[0][0], "regulated_multiplier_1_im": mr[0][1],
                "regulated_multiplier_2_re": mr[1][0], "regulated_multiplier_2_im": mr[1][1],
            })
            for k in ("stance_time", "flight_time", "stride_time", "step_length", "peak_vertical_force",
                      "positive_work", "positive_work_per_second", "positive_work_per_metre", "net_work",
                      "damper_dissipation", "spring_energy_at_liftoff", "stable", "regulated_stable", "residual",
                      "continuation_steps"):
                row[k] = g[k]
        rows.append(row)
    return rows


def _heatmap_axes(spec, heatmap):
    if heatmap is None:
        if len(spec.axes) < 2:
            return None
        return spec.axes[0].name, spec.axes[1].name
    hm = [str(h) for h in heatmap]
    if len(hm) != 2:
        raise ParameterError(f"heatmap must name two axes X,Y, got {','.join(hm)!r}")
    x, y = spec.axis(hm[0]).name, spec.axis(hm[1]).name
    if x == y:
        raise ParameterError(f"heatmap needs two different axes, got {x} twice")
    return x, y


def heatmap_figure(spec, rows, ref_index, x, y, quantity):
    """A heatmap of ``quantity`` ("percent_positive_work" or "max_multiplier") over axes x and y.

    Other axes are held at the reference point's values. Cells without a
    verified gait are grey; the reference point is marked; for the
    multipliers the |mu| = 1 stability boundary is drawn when it is crossed.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib
    from matplotlib import colors
    from matplotlib.figure import Figure

    names = spec.names
    ax_x, ax_y = spec.axis(x), spec.axis(y)
    ix, iy = names.index(ax_x.name), names.index(ax_y.name)
    Z = np.full((len(ax_y.values), len(ax_x.values)), np.nan)
    for r in rows:
        idx = [r[f"i_{n}"] for n in names]
        if all(idx[k] == ref_index[k] for k in range(len(names)) if k not in (ix, iy)):
            v = r.get(quantity)
            Z[idx[iy], idx[ix]] = np.nan if v is None else float(v)
    xs, ys = np.asarray(ax_x.display_values), np.asarray(ax_y.display_values)
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.subplots()
    cmap = matplotlib.colormaps["viridis" if quantity == "percent_positive_work" else "RdYlBu_r"]
    cmap = cmap.with_extremes(bad="0.8")
    finite = Z[np.isfinite(Z)]
    norm = None
    if quantity == "max_multiplier" and finite.size:  # the colour scale is anchored at |mu| = 1 (red: unstable side)
        lo, hi = float(finite.min()), float(finite.max())
        if lo < 1.0 < hi:
            norm = colors.TwoSlopeNorm(vcenter=1.0, vmin=lo, vmax=hi)
        elif hi <= 1.0:
            norm = colors.Normalize(vmin=min(lo, 1.0 - 1e-6), vmax=1.0)
        else:
            norm = colors.Normalize(vmin=1.0, vmax=max(hi, 1.0 + 1e-6))
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(Z), cmap=cmap, norm=norm, shading="flat")
    label = {"percent_positive_work": "% positive work (of the reference point)",
             "max_multiplier": "max |Floquet multiplier| (open loop)"}[quantity]
    fig.colorbar(mesh, ax=ax, label=label)
    if quantity == "max_multiplier" and finite.size and finite.min() < 1.0 < finite.max() and min(Z.shape) > 1:
        ax.contour(xs, ys, np.ma.masked_invalid(Z), levels=[1.0], colors="k", linewidths=1.2)
    ax.plot(xs[ref_index[ix]], ys[ref_index[iy]], "w*", ms=12, mec="k")
    ax.set_xlabel(ax_x.label)
    ax.set_ylabel(ax_y.label)
    others = [f"{a.name} = {a.display_values[ref_index[k]]:g}" for k, a in enumerate(spec.axes) if k not in (ix, iy)]
    n_fail = int(np.isnan(Z).sum())
    ax.set_title(f"{label}\n{len(finite)} verified gaits, {n_fail} without a gait (grey); star: reference point"
                 + (f"\nat {', '.join(others)}" if others else ""), fontsize=9)
    return fig


def _line_figure(spec, rows, quantity):
    from matplotlib.figure import Figure

    a = spec.axes[0]
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.subplots()
    xs = a.display_values
    ys = [np.nan if r.get(quantity) is None else float(r[quantity]) for r in sorted(rows, key=lambda r: r["point"])]
    ax.plot(xs, ys, "-o")
    ax.set_xlabel(a.label)
    ax.set_ylabel(quantity.replace("_", " "))
    ax.grid(alpha=0.3)
    return fig


def _edges(v):
    """Cell edges around grid values (midpoints; the outer cells mirrored)."""
    v = np.asarray(v, float)
    if v.size == 1:
        d = 0.5 * max(abs(v[0]), 1.0) * 0.1
        return np.array([v[0] - d, v[0] + d])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _render(spec, rows, records, ref_index, hm, prov, resumed, computed, wall):
    from .io import csv_text, figure_png_bytes, json_text

    columns = [f"i_{n}" for n in spec.names] + CSV_COLUMNS
    files = {"sweep.csv": csv_text(rows, columns)}
    ok = [r for r in rows if r["status"] == "ok"]
    ref_id = int(np.ravel_multi_index(ref_index, spec.shape))
    ref_row = next(r for r in rows if r["point"] == ref_id)
    reasons = {}
    for r in rows:
        if r["status"] != "ok":
            reasons[r["failure_type"]] = reasons.get(r["failure_type"], 0) + 1
    summary = {
        "spec": spec.to_dict(),
        "spec_hash": spec.spec_hash(),
        "points": len(rows),
        "verified_gaits": len(ok),
        "failed": len(rows) - len(ok),
        "failures_by_type": reasons,
        "max_residual": max((r["residual"] for r in ok), default=None),
        "all_gaits_verified": True,
        "reference_point": {
            "index": dict(zip(spec.names, ref_index)),
            "values": {a.name: a.values[i] for a, i in zip(spec.axes, ref_index)},
            "status": ref_row["status"],
            "positive_work": ref_row.get("positive_work"),
            "definition": "percent_positive_work = 100 W / W_ref; reference: the grid point nearest the fixed "
                          "parameters unless chosen with reference",
        },
        "heatmap_axes": list(hm) if hm else None,
        "continuation": "lines along the last axis, each continued from its first point; first points continued "
                        "from the first point of the previous line (snake order); after a failure from the last "
                        "success on the chain, else the reference gait",
        "run": {"resumed_points": resumed, "computed_points": computed, "wall_time_s": wall},
        "provenance": prov,
    }
    files["summary.json"] = json_text(summary)
    if hm is not None:
        for q in ("percent_positive_work", "max_multiplier"):
            files[f"{q}.png"] = figure_png_bytes(heatmap_figure(spec, rows, ref_index, hm[0], hm[1], q))
    elif len(spec.axes) == 1:
        for q in ("percent_positive_work", "max_multiplier"):
            files[f"{q}.png"] = figure_png_bytes(_line_figure(spec, rows, q))
    files["report.md"] = _report(spec, summary, rows, hm)
    return files


def _report(spec, summary, rows, hm):
    prov = summary["provenance"]
    lines = [
        "# Parameter sweep", "",
        f"Command: `{prov['command']}`  ",
        f"hipslip_casadi {prov['hipslip_casadi']}, CasADi {prov['casadi']}, Python {prov['python']}, "
        f"{prov['date']}; backend {spec.backend}; spec hash `{summary['spec_hash'][:16]}`", "",
        "## Grid", "",
        "| axis | values | from | to |", "| --- | --- | --- | --- |",
    ]
    for a in spec.axes:
        vals = a.display_values
        lines.append(f"| {a.label} | {len(vals)} | {vals[0]:g} | {vals[-1]:g} |")
    fixed = ", ".join(f"landing_angle_deg = {math.degrees(v):g}" if k == "landing_angle" else f"{k} = {v:g}"
                      for k, v in spec.fixed) or "the defaults of Parameters (Table 1) and 3 m/s"
    lines += ["", f"Fixed: {fixed}; damping model {spec.damping_model}. Lines of the continuation run along "
              f"{spec.axes[-1].name}.", "", "## Results", ""]
    text = f"{summary['points']} points: {summary['verified_gaits']} verified gaits"
    if summary["max_residual"] is not None:
        text += f" (max residual {summary['max_residual']:.2g})"
    text += f", {summary['failed']} without a gait"
    if summary["failures_by_type"]:
        text += " (" + ", ".join(f"{k}: {v}" for k, v in summary["failures_by_type"].items()) + ")"
    lines += [text + ".", ""]
    ref = summary["reference_point"]
    vals = ", ".join(f"{a.label} = {a.display_values[ref['index'][a.name]]:g}" for a in spec.axes)
    if ref["positive_work"] is not None:
        lines += [f"% positive work is relative to the reference point {vals} "
                  f"(W_ref = {ref['positive_work']:.6g} J per stride).", ""]
    else:
        lines += [f"The reference point {vals} has no gait, so % positive work is empty.", ""]
    ok = [r for r in rows if r["status"] == "ok"]
    if ok and ref["positive_work"] is not None:
        lo = min(ok, key=lambda r: r["percent_positive_work"])
        hi = max(ok, key=lambda r: r["percent_positive_work"])

        def where(r):
            return ", ".join(f"{a.label} = {a.display_values[r[f'i_{a.name}']]:g}" for a in spec.axes)

        lines += [f"* lowest % positive work {lo['percent_positive_work']:.1f} at {where(lo)}",
                  f"* highest {hi['percent_positive_work']:.1f} at {where(hi)}"]
    if ok:
        lines += [f"* open-loop stable (max |mu| < 1): {sum(1 for r in ok if r['stable'])} of {len(ok)}; "
                  f"regulated stable: {sum(1 for r in ok if r['regulated_stable'])} of {len(ok)}", ""]
    if hm is not None or len(spec.axes) == 1:
        lines += ["![% positive work](percent_positive_work.png)", "", "![max multiplier](max_multiplier.png)", ""]
    lines += ["Files: `sweep.csv` (one row per point), `summary.json` (spec, reference point, provenance).", ""]
    return "\n".join(lines)
