"""What a gait solve returns: the verified :class:`GaitResult` with its evidence (:class:`ModelCheck`), and
:class:`GaitGuess`, a starting point."""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, Mapping, Optional, Tuple

import numpy as np

from ..exceptions import ParameterError
from ..frames import records_frame
from ..model import GaitModel, model_from_dict, stored_model
from ..parameters import Parameters
from ..schema import VERIFIED, multiplier_record, parameters_from_record, parameters_record, upgrade
from ..validation import check_real
from .equations import STRIDE_AVERAGE, VERTICAL_FORCE, GaitEquations

__all__ = ["GaitGuess", "GaitResult", "ModelCheck", "gaits_to_pandas"]


@dataclass(frozen=True)
class ModelCheck:
    """What the event-located re-simulation of a candidate stride found.

    Attributes
    ----------
    method : str
        How the stance was re-simulated.
    liftoff_time : float
        First zero of the vertical ground force (eq 11), s after touchdown.
    liftoff_shift : float
        ``liftoff_time`` minus the candidate's stance time (s).
    model_residual : float
        Max-norm of the periodicity and speed residuals of the re-simulated stride (m/s).
    model_residual_vector : tuple of float
        Those residuals: the first three of :attr:`GaitEquations.residual_names`.
    min_interior_force : float
        Smallest vertical ground force inside stance, excluding the last node
        interval before liftoff (body weights), from the dense check.
    positive_work : float
        Positive torque work of the re-simulated stance to the located liftoff (J), integrated with error
        control, piecewise between the sign changes of the hip power where it has any.
    error_bound : float
        Bound on the dense interpolation error of the force (body weights).
    peak_vertical_force : float
        Largest vertical ground force in stance (N), the maximum of the dense interpolant.
    """

    method: str
    liftoff_time: float
    liftoff_shift: float
    model_residual: float
    model_residual_vector: Tuple[float, ...]
    min_interior_force: float
    positive_work: float
    error_bound: float
    peak_vertical_force: float

    def to_dict(self) -> Dict[str, object]:
        """A JSON-able dict."""
        return {
            "method": self.method,
            "liftoff_time": self.liftoff_time,
            "liftoff_shift": self.liftoff_shift,
            "model_residual": self.model_residual,
            "model_residual_vector": list(self.model_residual_vector),
            "min_interior_force": self.min_interior_force,
            "positive_work": self.positive_work,
            "error_bound": self.error_bound,
            "peak_vertical_force": self.peak_vertical_force,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "ModelCheck":
        """Inverse of :meth:`to_dict`."""
        return cls(**{**d, "model_residual_vector": tuple(float(v) for v in d["model_residual_vector"])})


@dataclass(frozen=True)
class GaitGuess:
    """A starting point for the gait solver.

    Parameters
    ----------
    torque : float
        Hip torque tau (N m).
    vx, vy : float
        Touchdown velocity (m/s); vy < 0 when descending.
    stance_time : float
        Stance duration (s), > 0.
    """

    torque: float
    vx: float
    vy: float
    stance_time: float

    def __post_init__(self):
        object.__setattr__(self, "torque", check_real("torque", self.torque, "N m", low=-1e6, high=1e6))
        object.__setattr__(self, "vx", check_real("vx", self.vx, "m/s", low=-100.0, high=100.0))
        object.__setattr__(self, "vy", check_real("vy", self.vy, "m/s", low=-100.0, high=100.0))
        object.__setattr__(self, "stance_time", check_real("stance_time", self.stance_time, "s", low=0.0, high=100.0))

    def vector(self) -> np.ndarray:
        """The unknowns (tau, vx, vy, T_s) as an array."""
        return np.array([self.torque, self.vx, self.vy, self.stance_time], float)


@dataclass(frozen=True)
class GaitResult:
    """A verified periodic gait (SI units throughout).

    Attributes
    ----------
    parameters : Parameters
        The model parameters.
    equations : GaitEquations
        The model and gait equations the gait solves (``model`` is a shortcut).
    speed : float
        Target (and achieved) average forward speed (m/s).
    torque : float
        Constant hip torque tau (N m).
    touchdown_velocity : tuple of float
        (vx, vy) at touchdown (m/s).
    touchdown_speed : float
        v0 = |(vx, vy)| (m/s), as the paper states it.
    touchdown_angle : float
        delta = atan2(vy, vx) (rad), negative below the horizontal.
    stance_time, flight_time, stride_time : float
        Durations (s); a stride is touchdown to touchdown.
    step_length : float
        Forward distance travelled in one stride (m).
    liftoff_state : tuple of float
        (x - x_f, y, vx, vy) at liftoff (m, m/s), relative to the foot.
    liftoff_leg_length : float
        l at liftoff (m), < l0: the spring is still compressed.
    liftoff_leg_angle : float
        theta at liftoff (rad).
    peak_vertical_force : float
        Maximum vertical ground force in stance (N), the maximum of the dense
        interpolant of the event-located re-simulation.
    positive_work : float
        Positive torque work per stride, int max(tau thetadot, 0) dt (eqs 14-16), J: the solver's within
        :data:`~hipslip_casadi.gait.verification.WORK_TOLERANCE` (relative) of ``verification.positive_work``,
        else that (where the hip power changes sign in stance).
    positive_work_per_second, positive_work_per_metre : float
        Positive work per stride divided by stride time (W) and by step length (J/m).
    net_work : float
        Net torque work per stride (J), the solver's, checked by the verification.
    damper_dissipation : float
        Energy dissipated by the damper in stance (J), the solver's, checked by the verification.
    spring_energy_at_liftoff : float
        Elastic energy left in the leg at liftoff, lost when the massless leg resets (J).
    floquet_multipliers : tuple of (float, float)
        Eigenvalues (re, im) of the Jacobian of the touchdown-to-touchdown map
        in (vx, vy) at fixed torque (open loop), largest modulus first, from
        CasADi's exact sensitivities.
    stable : bool
        Every open-loop multiplier has modulus < 1.
    regulated_multipliers : tuple of (float, float)
        The same for the map in which the torque is re-solved every stride so
        that the stride's average speed equals the target (the paper's regulation);
        NaN where that map does not exist (a speed measure the torque does not move).
    regulated_stable : bool
        Every regulated multiplier has modulus < 1.
    residual : float
        Max-norm of the re-evaluated gait equations (m/s and body weights).
    residual_vector : tuple of float
        The four residuals, in the order of ``RESIDUAL_NAMES``.
    solver : str
        Rootfinder plugin.
    status : str
        Rootfinder return status of the final solve.
    iterations : int or None
        Newton iterations summed over the continuation steps (None when the
        plugin, e.g. KINSOL, does not report them).
    continuation_steps : int
        Number of rootfinder solves (1 without continuation).
    verification : ModelCheck
        What the re-simulation under the model's own rules found (event-located
        liftoff, re-evaluated residuals, smallest interior force): the evidence
        behind "verified".
    solve_time : float
        Wall time of the solve and its verification (s).
    system_energy : float
        The system energy at touchdown (J): kinetic, potential above the ground and spring
        (:meth:`~hipslip_casadi.model.GaitModel.system_energy`); NaN for a gait loaded from a file written
        before it was recorded.
    energy : float or None
        The target energy (J) of a gait solved with the energy given (``equations.given == "energy"``; its
        ``speed`` is then the measured one); None for a gait solved at a target speed.
    apex_map_slope : float
        For a gait solved with the energy given whose stride conserves energy (the passive SLIP): the slope of
        the return map at fixed energy, the apex map's at its fixed point
        (:func:`~hipslip_casadi.gait.return_map.energy_map_slope`); self-stable where its modulus is below 1
        (``floquet_multipliers`` then hold it and the energy's neutral multiplier 1). None otherwise.
    """

    parameters: Parameters
    equations: GaitEquations
    speed: float
    torque: float
    touchdown_velocity: Tuple[float, float]
    touchdown_speed: float
    touchdown_angle: float
    stance_time: float
    flight_time: float
    stride_time: float
    step_length: float
    liftoff_state: Tuple[float, ...]
    liftoff_leg_length: float
    liftoff_leg_angle: float
    peak_vertical_force: float
    positive_work: float
    positive_work_per_second: float
    positive_work_per_metre: float
    net_work: float
    damper_dissipation: float
    spring_energy_at_liftoff: float
    floquet_multipliers: Tuple[Tuple[float, float], ...]
    stable: bool
    regulated_multipliers: Tuple[Tuple[float, float], ...]
    regulated_stable: bool
    residual: float
    residual_vector: Tuple[float, ...]
    solver: str
    status: str
    iterations: Optional[int]
    continuation_steps: int
    verification: ModelCheck
    solve_time: float = field(compare=False)
    system_energy: float = math.nan
    energy: Optional[float] = None
    apex_map_slope: Optional[float] = None

    @property
    def target(self) -> float:
        """The target of the gait's equation 3: its speed (m/s), or its energy (J) where the energy was given."""
        return self.speed if self.energy is None else self.energy

    @property
    def model(self) -> GaitModel:
        """The model of the gait (``equations.model``)."""
        return self.equations.model

    def unknowns(self) -> np.ndarray:
        """The solver's unknowns (tau, vx, vy, T_s) as an array."""
        return np.array([self.torque, *self.touchdown_velocity, self.stance_time], float)

    def guess(self) -> "GaitGuess":
        """This gait as a :class:`GaitGuess`."""
        return GaitGuess(self.torque, *self.touchdown_velocity, self.stance_time)

    @property
    def max_multiplier(self) -> float:
        """Largest modulus of the open-loop Floquet multipliers."""
        return math.hypot(*self.floquet_multipliers[0])

    @property
    def regulated_max_multiplier(self) -> float:
        """Largest modulus of the regulated-map multipliers."""
        return math.hypot(*self.regulated_multipliers[0])

    def _summary(self) -> list:
        """(label, value text) pairs of the gait's main quantities, for its repr and notebook display."""
        p = self.parameters
        return [("model", self.model.name), ("speed", f"{self.speed:.6g} m/s"), ("torque", f"{self.torque:.6g} N m"),
                ("mass, gravity", f"{p.mass:.6g} kg, {p.gravity:.6g} m/s^2"),
                ("stiffness (Krel)", f"{p.stiffness:.6g} N/m ({p.relative_stiffness:.4g})"),
                ("damping", f"{p.damping:.6g} ({self.equations.model.damping_model})"),
                ("landing angle", f"{math.degrees(p.landing_angle):.6g} deg"),
                ("stance, flight", f"{self.stance_time:.4g} s, {self.flight_time:.4g} s"),
                ("positive work", f"{self.positive_work:.6g} J ({self.positive_work_per_second:.5g} W)"),
                ("peak vertical force", f"{self.peak_vertical_force:.5g} N"),
                ("stable", f"{self.stable} (max multiplier {self.max_multiplier:.3g})"),
                ("verified", f"residual {self.residual:.1e}, re-simulated {self.verification.model_residual:.1e}")]

    def __repr__(self) -> str:
        """One line: the model, speed, torque, the main energetics and the verification."""
        return (f"GaitResult({self.model.name}, speed={self.speed:.6g} m/s, torque={self.torque:.6g} N m, "
                f"stance={self.stance_time:.4g} s, flight={self.flight_time:.4g} s, "
                f"positive_work={self.positive_work:.6g} J, stable={self.stable}, "
                f"verified: residual {self.residual:.1e})")

    def _repr_html_(self) -> str:
        """A small table for a notebook (Jupyter calls this to display the gait)."""
        rows = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                       for k, v in self._summary())
        return f"<table><caption>GaitResult (a verified periodic gait)</caption>{rows}</table>"

    def to_pandas(self) -> Any:
        """The gait as a one-row pandas DataFrame (:func:`gaits_to_pandas`; needs pandas)."""
        return gaits_to_pandas([self])

    def to_dict(self) -> Dict[str, object]:
        """The gait as a JSON-able dict: schema ``"gait"`` of :mod:`hipslip_casadi.schema` (the keys of
        ``hipslip solve --json``).

        Flat keys with the names of the CSV columns (``touchdown_vx``, ``multiplier_1_re``), angles in
        degrees (``touchdown_angle_deg``; those that cannot be recomputed also in rad, the exact values
        :meth:`from_dict` reads), ``parameters`` and ``verification`` nested. ``model`` (and a non-default
        speed measure or liftoff rule) appear only when the gait is not of the paper's model with the
        paper's gait equations.
        """
        x_rel, y, lvx, lvy = self.liftoff_state
        d = {"parameters": parameters_record(self.parameters, self.equations.model.damping_model),
             **_equations_dict(self.equations),
             **({} if self.energy is None else {"energy": self.energy}),
             "speed": self.speed, "torque": self.torque,
             "touchdown_vx": self.touchdown_velocity[0], "touchdown_vy": self.touchdown_velocity[1],
             "touchdown_speed": self.touchdown_speed, "touchdown_angle_deg": math.degrees(self.touchdown_angle),
             "stance_time": self.stance_time, "flight_time": self.flight_time, "stride_time": self.stride_time,
             "step_length": self.step_length, "liftoff_x": x_rel, "liftoff_y": y, "liftoff_vx": lvx,
             "liftoff_vy": lvy, "liftoff_leg_length": self.liftoff_leg_length,
             "liftoff_leg_angle_deg": math.degrees(self.liftoff_leg_angle),
             "liftoff_leg_angle_rad": self.liftoff_leg_angle}
        for name in ("peak_vertical_force", "positive_work", "positive_work_per_second", "positive_work_per_metre",
                     "net_work", "damper_dissipation", "spring_energy_at_liftoff", "system_energy"):
            d[name] = getattr(self, name)
        d.update(multiplier_record("", self.floquet_multipliers))
        d["stable"] = self.stable
        d.update(multiplier_record("regulated_", self.regulated_multipliers))
        d["regulated_stable"] = self.regulated_stable
        d["residual"] = self.residual
        d["residual_vector"] = list(self.residual_vector)
        d["solver"] = self.solver
        d["status"] = VERIFIED  # a GaitResult is verified (verify_gait builds it only then)
        d["solver_status"] = self.status  # the rootfinder's own word
        d["iterations"] = self.iterations
        d["continuation_steps"] = self.continuation_steps
        if self.apex_map_slope is not None:
            d["apex_map_slope"] = self.apex_map_slope
        d["verification"] = self.verification.to_dict()
        d["wall_time"] = self.solve_time
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, object], *, model: Optional[GaitModel] = None) -> "GaitResult":
        """The inverse of :meth:`to_dict` (loads a gait saved as JSON, e.g. by ``hipslip solve --json``).

        Every value comes back exactly (``kind`` and ``provenance``, which the command line adds, are
        ignored). Raises ParameterError naming what is wrong with a bad dict. A gait written by an earlier
        version loads too: its ``solve_time`` is the ``wall_time``, and its ``status`` (the solver's own word
        then) the ``solver_status``.

        Parameters
        ----------
        d : dict
            A dict of :meth:`to_dict` (schema ``"gait"``).
        model : GaitModel, optional
            Rebuilds a gait of a model that is not registered (:func:`hipslip_casadi.model.register_model`).

        Returns
        -------
        GaitResult
        """
        try:
            if not isinstance(d, dict):
                raise TypeError(f"a gait is a JSON object, got {type(d).__name__}")
            d = upgrade("gait", d)  # a gait of an earlier version in today's keys
            for hook in ("speed_measure", "liftoff_rule"):
                if hook in d:
                    raise ParameterError(f"a gait of a non-default {hook.replace('_', ' ')} ({d[hook]!r}) "
                                         "cannot be rebuilt from its dict")
            vx, vy = float(d["touchdown_vx"]), float(d["touchdown_vy"])
            values = {
                "parameters": parameters_from_record(d["parameters"]),
                "equations": GaitEquations(_stored_model(d, model), given=d.get("given", "speed")),
                "system_energy": float(d.get("system_energy", math.nan)),
                "energy": None if d.get("energy") is None else float(d["energy"]),
                "apex_map_slope": None if d.get("apex_map_slope") is None else float(d["apex_map_slope"]),
                "touchdown_velocity": (vx, vy),
                "touchdown_angle": math.atan2(vy, vx),  # as the solver computes it: exact
                "liftoff_state": tuple(float(d[k]) for k in ("liftoff_x", "liftoff_y", "liftoff_vx", "liftoff_vy")),
                "liftoff_leg_angle": float(d["liftoff_leg_angle_rad"]),
                "floquet_multipliers": _pairs(d, ""),
                "regulated_multipliers": _pairs(d, "regulated_"),
                "residual_vector": tuple(float(v) for v in d["residual_vector"]),
                "verification": ModelCheck.from_dict(d["verification"]),
                "status": d["solver_status"],
                "solve_time": d["wall_time"],
            }
            for name in _PLAIN_FIELDS:
                if name not in values:
                    values[name] = d[name]
            return cls(**values)
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, ParameterError):
                raise
            what = f"key {err} is missing" if isinstance(err, KeyError) else f"{type(err).__name__}: {err}"
            raise ParameterError(f"not a saved gait ({what})") from None


def gaits_to_pandas(gaits: Iterable[GaitResult]) -> Any:
    """Gaits as a pandas DataFrame: a row per gait, the columns of :meth:`GaitResult.to_dict` (schema
    ``"gait"``) flattened by :func:`hipslip_casadi.frames.records_frame` (the parameters as columns, the
    verification as ``verification_*``), typed (``stable`` is bool), the units in ``attrs["units"]``.

    Needs pandas (``pip install "hipslip-casadi[data]"``).

    Parameters
    ----------
    gaits : iterable of GaitResult
    """
    return records_frame((g.to_dict() for g in gaits), "gait")


#: GaitResult fields that to_dict writes under their own name (in order) or, for the multipliers, as pairs.
_PLAIN_FIELDS = ("speed", "torque", "touchdown_speed", "stance_time", "flight_time", "stride_time", "step_length",
                 "liftoff_leg_length", "peak_vertical_force", "positive_work", "positive_work_per_second",
                 "positive_work_per_metre", "net_work", "damper_dissipation", "spring_energy_at_liftoff",
                 "floquet_multipliers", "stable", "regulated_multipliers", "regulated_stable", "residual", "solver",
                 "status", "iterations", "continuation_steps", "solve_time")


def _pairs(d, prefix):
    """The (re, im) multiplier pairs stored as ``{prefix}multiplier_{i}_re/_im``, i from 1."""
    out, i = [], 1
    while f"{prefix}multiplier_{i}_re" in d:
        out.append((float(d[f"{prefix}multiplier_{i}_re"]), float(d[f"{prefix}multiplier_{i}_im"])))
        i += 1
    if not out:
        raise KeyError(f"{prefix}multiplier_1_re")
    return tuple(out)


def _stored_model(d, model):
    """The model of saved gait ``d``: ``model`` if given, else the one it records; its damping law the one
    its parameters record (files written before the law became a model option record it there only)."""
    law = d["parameters"].get("damping_model") if isinstance(d["parameters"], dict) else None
    if model is None:
        return model_from_dict(d.get("model"), damping_model=law)
    if law is not None and law != model.damping_model:
        raise ParameterError(f"the gait's parameters record damping_model {law!r}, not the given model's "
                             f"{model.damping_model!r}")
    return model


def _equations_dict(equations):
    """The non-default parts of a gait's equations, as stored with it."""
    d = {}
    record = stored_model(equations.model)
    if record is not None:
        d["model"] = record
    if equations.speed_measure != STRIDE_AVERAGE:
        d["speed_measure"] = equations.speed_measure.name
    if equations.liftoff_rule != VERTICAL_FORCE:
        d["liftoff_rule"] = equations.liftoff_rule.name
    if equations.given != "speed":
        d["given"] = equations.given
    return d
