"""The gait equations of a model with its own mode sequence: bipedal spring-mass walking, phase by phase.

A walking step (:class:`~hipslip_casadi.model.SpringMassWalking`) runs from the leading leg's touchdown
through double support and single support to the next touchdown. Its unknowns (:data:`WALKING_UNKNOWNS`) are
the touchdown velocity ``(vx, vy)``, the foot spacing ``d`` and the two phases' durations; its five equations
(:attr:`WalkingEquations.residual_names`):

1. the horizontal touchdown velocity repeats after one step (m/s);
2. and so does the foot spacing (m);
3. the system energy at touchdown is the given one (in m g l0): the walker conserves it, so the vertical
   velocity's periodicity follows from rows 1-3 (up to its sign) and is checked, not imposed;
4. double support ends with the trailing leg at its rest length (its compression, leg lengths);
5. single support ends at the swing leg's touchdown height (leg lengths).

Each phase is integrated in its own scaled time ``s = t / T_k`` (:meth:`WalkingEquations.phase_dae`); a backend
supplies only the integration of phase ``k`` from a state (:meth:`WalkingEquations.step_outputs` takes it as a
callable), so the chaining, the foot placement and the residual are written here once. The verification
(:func:`check_walking_rules`) re-simulates every phase on a dense grid and checks each event is the first zero
of its value (the single support's after the mid-stance, where it is armed), that every leg stays loaded and
the body above the ground, and re-evaluates the step at the located events; :class:`WalkingGait` holds the
verified gait, with the eigenvalues of its 2-D return map on the energy surface (Geyer et al. 2006).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, Mapping, Optional, Tuple

import casadi as ca
import numpy as np

from ..exceptions import InvalidGaitError, ParameterError, ResidualNaNError, ResidualToleranceError
from ..model import PhasedModel, check_model
from ..parameters import Parameters, check_range
from ..schema import VERIFIED, Field, Schema, define, parameters_record, register, use
from ..validation import check_int, check_real
from .equations import register_mode_sequence
from .verification import (
    CHECK_INTEGRATOR,
    MODEL_TOLERANCE,
    TOUCHDOWN_FORCE_ROUNDOFF,
    LIFTOFF_TOLERANCE,
    dense_force_check,
    hermite_extrema,
    own_residual_check,
    safeguarded_newton,
)

__all__ = [
    "WALKING_UNKNOWNS",
    "WALKING_OUTPUTS",
    "WalkingEquations",
    "WalkingCheck",
    "WalkingGait",
    "WALKING_GAIT_COLUMNS",
    "WALKING_GAIT_FIELDS",
    "walking_gait_columns",
    "check_walking_rules",
    "walking_map_eigenvalues",
    "walking_step",
]

#: The unknowns of a walking step, in order (names and units).
WALKING_UNKNOWNS = (("vx", "m/s"), ("vy", "m/s"), ("foot_spacing", "m"), ("double_support_time", "s"),
                    ("single_support_time", "s"))
#: Named outputs of one step (:meth:`WalkingEquations.step_outputs`), in order.
WALKING_OUTPUTS = ("double_support_end", "single_support_end", "next_velocity", "next_foot_spacing",
                   "step_length", "step_time", "average_speed", "system_energy", "final_energy", "section",
                   "residual")
#: Rows of :meth:`WalkingEquations.map_rows`: the next section state (vx, vy, d) and the energy at touchdown.
_MAP_ROWS = 4


def _scaled(k: int) -> str:
    return f"T{k}"


@dataclass(frozen=True)
class WalkingEquations:
    """The five equations of a walking step of a model whose mode sequence is ``"walking"``.

    Parameters
    ----------
    model : PhasedModel
        A model stating its phases (:class:`~hipslip_casadi.model.SpringMassWalking`).
    given : {"energy"}
        What equation 3 fixes: the system energy at touchdown (the walker is conservative).
    """

    model: PhasedModel
    given: str = "energy"

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", check_model(self.model))
        if not isinstance(self.model, PhasedModel) or self.model.mode_sequence != "walking":
            raise ParameterError(f"WalkingEquations need a walking model (mode_sequence 'walking'); "
                                 f"{self.model.name} is a stance-flight model: use GaitEquations")
        if self.given != "energy":
            raise ParameterError(f"a walking step is solved with the system energy given, not the {self.given}: "
                                 "give energy=...")

    #: The unknowns, in order (names and units).
    unknowns: Tuple[Tuple[str, str], ...] = dataclasses.field(default=WALKING_UNKNOWNS, init=False, repr=False)
    #: The indices of the unknowns that are durations (positive at every gait).
    duration_indices: Tuple[int, ...] = dataclasses.field(default=(3, 4), init=False, repr=False)
    #: Named outputs of one step.
    output_names: Tuple[str, ...] = dataclasses.field(default=WALKING_OUTPUTS, init=False, repr=False)
    #: Quadratures integrated with the phases: none.
    quadrature_count: int = dataclasses.field(default=0, init=False, repr=False)

    @property
    def jump_scale(self) -> np.ndarray:
        """Per-unknown scales of a continuation's jump test (m/s, m/s, m, s, s)."""
        return np.array([0.1, 0.1, 0.01, 0.01, 0.01])

    @property
    def residual_names(self) -> Tuple[str, ...]:
        """Names (and units) of the five equations, in order."""
        p = self.model.phases
        return ("vx periodicity (m/s)", "foot spacing periodicity (m)", "system energy at touchdown (m g l0)",
                f"{p[0].name} end: {p[0].end}", f"{p[1].name} end: {p[1].end}")

    def check_target(self, value: Any) -> float:
        """Validate the system energy (J) and return it (ParameterError naming its range otherwise).

        Parameters
        ----------
        value : float
        """
        return check_range("energy", value)

    def with_given(self, given: str) -> "WalkingEquations":
        """These equations (the energy is the only quantity a walking step can be given; others raise).

        Parameters
        ----------
        given : {"energy"}
        """
        return dataclasses.replace(self, given=given)

    def describe(self) -> str:
        """One line: the model and what is given."""
        return f"{self.model.describe()}, energy given"

    # ------------------------------------------------------------------ symbolic pieces

    def phase_dae(self, k: int) -> Dict[str, Any]:
        """Phase ``k`` in its scaled time (SX): ``x`` = z (4), ``p`` = (T_k, d, parameters), ``ode`` = T_k dz/dt.

        Parameters
        ----------
        k : int
            The phase's index in the model's ``phases``.
        """
        z = ca.SX.sym("z", 4)
        T, d = ca.SX.sym(_scaled(k)), ca.SX.sym("d")
        p = self.model.symbolic_vector(ca.SX)
        q = self.model.phase_quantities(k, z, d, self.model.symbols(p))
        return {"x": z, "p": ca.vertcat(T, d, p), "ode": T * q["rhs"]}

    @functools.lru_cache(maxsize=32)  # built once per equations (immutable, hashable) and phase
    def phase_point_function(self, k: int) -> ca.Function:
        """``(z, d, p) -> (end, end rate, positive[...], their rates, rhs, F_y, energy)`` in phase ``k`` (SX),
        rates per second.

        Parameters
        ----------
        k : int
            The phase's index.
        """
        z, d = ca.SX.sym("z", 4), ca.SX.sym("d")
        p = self.model.symbolic_vector(ca.SX)
        q = self.model.phase_quantities(k, z, d, self.model.symbols(p))
        rhs = q["rhs"]
        positive = ca.vertcat(*q["positive"].values())
        return ca.Function(f"phase_point_{k}", [z, d, p],
                           [q["end"], ca.jtimes(q["end"], z, rhs), positive, ca.jtimes(positive, z, rhs), rhs,
                            q["F_y"], ca.jtimes(q["F_y"], z, rhs), q["energy"]],
                           ["z", "d", "p"], ["end", "end_rate", "positive", "positive_rate", "rhs", "F_y",
                                             "F_y_rate", "energy"])

    def section(self, w: Any, p: Any) -> Any:
        """The state at the leading leg's touchdown for unknowns ``w`` and parameter vector ``p``."""
        return self.model.section_state(w[0], w[1], self.model.symbols(p))

    def step_outputs(self, w: Any, p: Any, energy: Any, integrate: Callable[[int, Any, Any], Any]) -> Dict[str, Any]:
        """Every quantity of one step (symbolic), the phases integrated by ``integrate``.

        Parameters
        ----------
        w : casadi expression
            The unknowns (:data:`WALKING_UNKNOWNS`).
        p : casadi expression
            The model's parameter vector.
        energy : casadi expression
            The target system energy (J).
        integrate : callable
            ``integrate(k, z0, pk) -> z`` at the end of phase ``k`` (scaled time 1), ``pk`` its DAE parameters
            (:meth:`phase_dae`): the backend's integration.

        Returns
        -------
        dict
            The named quantities of :data:`WALKING_OUTPUTS` (``residual`` the five equations), plus
            ``map_rows`` (the next section state and the touchdown energy: the return map's rows).
        """
        model = self.model
        P = model.symbols(p)
        vx, vy, d, T_ds, T_ss = (w[i] for i in range(5))
        z0 = self.section(w, p)
        z1 = integrate(0, z0, ca.vertcat(T_ds, d, p))
        z2 = integrate(1, z1, ca.vertcat(T_ss, d, p))
        q0 = model.phase_quantities(0, z0, d, P)
        q1 = model.phase_quantities(0, z1, d, P)
        q2 = model.phase_quantities(1, z2, d, P)
        d_next = z2[0] + P.leg_length * ca.cos(P.landing_angle)  # the new foot ahead of the stance foot
        mgl = P.mass * P.gravity * P.leg_length
        residual = ca.vertcat(z2[2] - vx, d_next - d, (q0["energy"] - energy) / mgl, q1["end"], q2["end"])
        step_time = T_ds + T_ss
        return {
            "double_support_end": z1,
            "single_support_end": z2,
            "next_velocity": z2[2:4],
            "next_foot_spacing": d_next,
            "step_length": d_next,
            "step_time": step_time,
            "average_speed": d_next / step_time,
            "system_energy": q0["energy"],
            "final_energy": q2["energy"],
            "section": z0,
            "residual": residual,
            "map_rows": ca.vertcat(z2[2], z2[3], d_next, q0["energy"]),
        }

    def check_admissible(self, out: Mapping[str, Any], r: Any, w: Any = None) -> None:
        """Raise InvalidGaitError unless a solution of the equations is a walking step: both durations and the
        foot spacing positive, the next touchdown descending (used on every continuation step).

        Parameters
        ----------
        out : mapping
            The step quantities (``next_velocity``, ``next_foot_spacing``).
        r : array_like or None
            Its residual, reported as the best residual.
        w : array_like, optional
            The unknowns (their durations are checked when given).
        """
        best = float(np.abs(np.asarray(r, float)).max()) if r is not None else float("nan")
        if w is not None:
            for name, T in zip(("double support", "single support"), np.asarray(w, float)[3:5]):
                if not T > 0:
                    raise InvalidGaitError(f"the walking gait ends here: {name} time {T:.3g} s is not positive",
                                           best_residual=best)
        if not out["next_foot_spacing"] > 0:
            raise InvalidGaitError("the walking gait ends here: the new foot is not ahead of the stance foot",
                                   best_residual=best)
        if not np.asarray(out["next_velocity"], float)[1] < 0:
            raise InvalidGaitError("the walking gait ends here: the next touchdown is not descending",
                                   best_residual=best)

    def verify(self, backend: Any, params: Parameters, energy: float, w: np.ndarray, *, status: str = "unverified",
               iterations: Optional[int] = None, steps: int = 0, t_start: Optional[float] = None) -> "WalkingGait":
        """Verify a candidate step solved by ``backend`` and build its :class:`WalkingGait`.

        The backend's residual (all five rows, and the vertical velocity's periodicity) within its
        ``residual_tolerance``; its check under the model's rules (:meth:`backend.model_check
        <hipslip_casadi.gait.GaitBackend.model_check>`, :func:`check_walking_rules` for CVODES); the 2-D
        map's eigenvalues from the backend's Jacobian (:func:`walking_map_eigenvalues`).

        Parameters
        ----------
        backend : GaitBackend
            The backend that solved (its ``equations`` are these).
        params : Parameters
        energy : float
            The target system energy (J).
        w : array_like of 5 floats
            The candidate (:data:`WALKING_UNKNOWNS`).
        status, iterations, steps, t_start
            As in :func:`hipslip_casadi.gait.verify`.
        """
        t_start = time.perf_counter() if t_start is None else t_start
        w = np.asarray(w, float).ravel()
        if w.size != 5 or not np.isfinite(w).all():
            raise ResidualNaNError("the candidate walking step has non-finite unknowns (or not 5 of them)")
        if not (w[3] > 0 and w[4] > 0):
            raise InvalidGaitError(f"the phases' durations must be positive, got {w[3]:.3g} s and {w[4]:.3g} s")
        p = self.model.vector(params)
        out = backend.evaluate(w, p, energy, jacobian=True)
        # the five equations; the vertical velocity's periodicity follows from them by the energy's conservation, so
        # the solver's integration error shows in it (~1e-9 at 1e-10): the check under the model's rules holds it
        rmax = own_residual_check(out["residual"], backend.options.residual_tolerance, self.residual_names)
        self.check_admissible(out, rmax, w)
        check = backend.model_check(params, energy, w, out)
        eig = walking_map_eigenvalues(out["jacobian"], out["map_jacobian"])
        return WalkingGait(
            parameters=params, equations=self, energy=float(energy), speed=float(out["average_speed"]),
            touchdown_velocity=(float(w[0]), float(w[1])), foot_spacing=float(w[2]),
            double_support_time=float(w[3]), single_support_time=float(w[4]), step_time=float(out["step_time"]),
            step_length=float(out["step_length"]), apex_height=check.apex_height, apex_offset=check.apex_offset,
            peak_vertical_force=check.peak_vertical_force, eigenvalues=eig,
            stable=bool(max(math.hypot(*e) for e in eig) < 1.0),
            residual=rmax, residual_vector=tuple(float(v) for v in out["residual"]),
            solver=backend.solver_label, status=status, iterations=None if iterations is None else int(iterations),
            continuation_steps=int(steps), verification=check, solve_time=time.perf_counter() - t_start)

    def model_check(self, params: Parameters, energy: float, w: np.ndarray, options: Any) -> "WalkingCheck":
        """:func:`check_walking_rules` with ``options``' ``verify_points``, ``model_tolerance`` and
        ``liftoff_tolerance`` (the events' tolerance).

        Parameters
        ----------
        params, energy, w
            The step's parameters, its energy (J) and the candidate.
        options
            A :class:`~hipslip_casadi.gait.GaitOptions`.
        """
        return check_walking_rules(params, energy, w, equations=self, verify_points=options.verify_points,
                                   model_tolerance=options.model_tolerance, event_tolerance=options.liftoff_tolerance)


def walking_map_eigenvalues(J: Any, M: Any) -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """The two eigenvalues ``(re, im)`` of a walking step's return map on the energy surface (Geyer et al. 2006).

    The map takes the section state ``s = (vx, vy, d)`` to the next one, the phases' durations ``T`` following
    from the event rows ``e(s, T) = 0`` (rows 4-5 of the residual): ``M_s = A_s - A_T e_T^-1 e_s`` by the implicit
    function theorem. The walker conserves the energy, so ``M_s`` keeps the energy's gradient (its left eigenvector
    of eigenvalue 1) and the tangent plane of the energy surface: the map there, ``N' M_s N`` with ``N`` an
    orthonormal basis of the plane, has the step's two eigenvalues (the same at any section of the orbit).
    Sorted by decreasing modulus; NaN pairs where the Jacobian is singular.

    Parameters
    ----------
    J : array_like, shape (5, 5)
        The residual's Jacobian in the unknowns.
    M : array_like, shape (4, 5)
        The Jacobian of the map rows (next vx, vy, d; the touchdown energy) in the unknowns.
    """
    J, M = np.asarray(J, float), np.asarray(M, float)
    nan = ((math.nan, math.nan), (math.nan, math.nan))
    try:
        dT = -np.linalg.solve(J[3:5, 3:5], J[3:5, 0:3])
    except np.linalg.LinAlgError:
        return nan
    Ms = M[0:3, 0:3] + M[0:3, 3:5] @ dT
    grad = M[3, 0:3]
    if not (np.isfinite(Ms).all() and np.isfinite(grad).all()) or not np.any(grad):
        return nan
    N = np.linalg.svd(grad.reshape(1, 3))[2][1:].T  # 3 x 2, orthonormal, orthogonal to the gradient
    ordered = sorted(np.linalg.eigvals(N.T @ Ms @ N), key=lambda v: (-abs(v), -v.imag))
    return (float(ordered[0].real), float(ordered[0].imag)), (float(ordered[1].real), float(ordered[1].imag))


@dataclass(frozen=True)
class WalkingCheck:
    """What the event-located re-simulation of a walking step found (:func:`check_walking_rules`).

    Attributes
    ----------
    method : str
    event_times : tuple of float
        Each phase's located end, s after its start.
    event_shifts : tuple of float
        Located minus the candidate's durations (s).
    model_residual : float
        Max-norm of :attr:`model_residual_vector`.
    model_residual_vector : tuple of float
        At the located events: vx, vy and foot-spacing periodicity (m/s, m/s, m), the touchdown energy's
        error and the energy's drift over the step (m g l0).
    min_positive : float
        The smallest value, over both phases, of what must stay positive (the legs' forces in body weights, the
        height in leg lengths), from the dense check (the double support's leading-leg force from its first
        node on: it lands unloaded).
    error_bound : float
        Largest bound on the dense interpolation error of an event value.
    apex_height : float
        Highest point of the single support (m).
    apex_offset : float
        The centre of mass ahead of the stance foot there (m): 0 at a symmetric gait (the apex over the foot).
    peak_vertical_force : float
        Largest vertical ground force over the step (N), both legs.
    """

    method: str
    event_times: Tuple[float, ...]
    event_shifts: Tuple[float, ...]
    model_residual: float
    model_residual_vector: Tuple[float, ...]
    min_positive: float
    error_bound: float
    apex_height: float
    apex_offset: float
    peak_vertical_force: float

    def to_dict(self) -> Dict[str, object]:
        """A JSON-able dict."""
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


@dataclass(frozen=True)
class WalkingGait:
    """A verified walking step (the symmetric or an asymmetric fixed point of the step map).

    Attributes
    ----------
    parameters : Parameters
    equations : WalkingEquations
    energy : float
        The system energy (J).
    speed : float
        Mean speed: step length over step time (m/s).
    touchdown_velocity : (float, float)
        At the leading leg's touchdown (m/s).
    foot_spacing : float
        Between the feet at touchdown (m): the step length.
    double_support_time, single_support_time, step_time : float
        (s).
    step_length : float
        (m).
    apex_height : float
        Highest point of single support (m).
    apex_offset : float
        The centre of mass ahead of the stance foot at that point (m): 0 at a symmetric gait.
    peak_vertical_force : float
        (N).
    eigenvalues : tuple of (float, float)
        The 2-D return map's eigenvalues (re, im) on the energy surface, largest modulus first.
    stable : bool
        Both inside the unit circle (self-stable walking).
    residual : float
        Max-norm of :attr:`residual_vector`.
    residual_vector : tuple of float
        The five equations (:attr:`WalkingEquations.residual_names`); the vertical velocity's periodicity, which
        follows from them, is in the check's :attr:`WalkingCheck.model_residual_vector`.
    solver, status : str
    iterations : int or None
    continuation_steps : int
    verification : WalkingCheck
    solve_time : float
        Wall time of the solve and its verification (s).
    """

    parameters: Parameters
    equations: WalkingEquations
    energy: float
    speed: float
    touchdown_velocity: Tuple[float, float]
    foot_spacing: float
    double_support_time: float
    single_support_time: float
    step_time: float
    step_length: float
    apex_height: float
    apex_offset: float
    peak_vertical_force: float
    eigenvalues: Tuple[Tuple[float, float], ...]
    stable: bool
    residual: float
    residual_vector: Tuple[float, ...]
    solver: str
    status: str
    iterations: Optional[int]
    continuation_steps: int
    verification: WalkingCheck
    solve_time: float

    @property
    def target(self) -> float:
        """What the gait was solved for: its system energy (J)."""
        return self.energy

    def unknowns(self) -> np.ndarray:
        """The unknowns (:data:`WALKING_UNKNOWNS`) as an array."""
        return np.array([*self.touchdown_velocity, self.foot_spacing, self.double_support_time,
                         self.single_support_time], float)

    @property
    def max_eigenvalue_modulus(self) -> float:
        """The largest modulus of :attr:`eigenvalues`."""
        return max(math.hypot(*e) for e in self.eigenvalues)

    def to_dict(self) -> Dict[str, Any]:
        """The gait as a JSON-able dict: schema ``"walking_gait"`` (the keys of ``hipslip solve --json`` for a
        walking model; ``hipslip check`` re-solves it from its parameters, model and energy)."""
        return {
            "parameters": parameters_record(self.parameters, self.equations.model.damping_model),
            "model": self.equations.model.to_dict(), "given": "energy", "energy": self.energy, "speed": self.speed,
            "touchdown_vx": self.touchdown_velocity[0], "touchdown_vy": self.touchdown_velocity[1],
            "foot_spacing": self.foot_spacing, "double_support_time": self.double_support_time,
            "single_support_time": self.single_support_time, "step_time": self.step_time,
            "step_length": self.step_length, "apex_height": self.apex_height, "apex_offset": self.apex_offset,
            "peak_vertical_force": self.peak_vertical_force, "max_eigenvalue_modulus": self.max_eigenvalue_modulus,
            **{f"eigenvalue_{i}_{part}": v for i, pair in enumerate(self.eigenvalues, 1)
               for part, v in zip(("re", "im"), pair)},
            "stable": self.stable, "residual": self.residual, "residual_vector": list(self.residual_vector),
            "solver": self.solver, "status": VERIFIED, "solver_status": self.status, "iterations": self.iterations,
            "continuation_steps": self.continuation_steps, "verification": self.verification.to_dict(),
            "wall_time": self.solve_time,
        }


#: The columns of a walking step in a table, in order (a family's ``continuation.csv``, a sweep's ``sweep.csv``): its
#: unknowns, its mean speed, step time and length, its return map's eigenvalues, the apex offset (0: a symmetric
#: gait) and the residual (:func:`walking_gait_columns`).
WALKING_GAIT_COLUMNS = (
    "touchdown_vx", "touchdown_vy", "foot_spacing", "double_support_time", "single_support_time", "speed",
    "step_time", "step_length", "max_eigenvalue_modulus", "eigenvalue_1_re", "eigenvalue_1_im", "eigenvalue_2_re",
    "eigenvalue_2_im", "stable", "apex_offset", "residual",
)
#: :data:`WALKING_GAIT_COLUMNS` as the fields of a schema (``eigenvalue_{i}_re`` for ``eigenvalue_1_re``, ...).
WALKING_GAIT_FIELDS = tuple(dict.fromkeys(re.sub(r"_\d+_", "_{i}_", c) for c in WALKING_GAIT_COLUMNS))


def walking_gait_columns(gait: WalkingGait) -> Dict[str, Any]:
    """The values of :data:`WALKING_GAIT_COLUMNS` of ``gait``, in order.

    Parameters
    ----------
    gait : WalkingGait
        A verified walking step.
    """
    d = gait.to_dict()
    return {c: d[c] for c in WALKING_GAIT_COLUMNS}


define(
    Field("foot_spacing", "m", "float", "Distance between the feet at the leading leg's touchdown (the step length)."),
    Field("double_support_time", "s", "float?", "Duration of double support."),
    Field("single_support_time", "s", "float", "Duration of single support."),
    Field("step_time", "s", "float", "Duration of a walking step, touchdown to touchdown."),
    Field("apex_offset", "m", "float?", "Centre of mass ahead of the stance foot at the apex (0: symmetric gait)."),
    Field("max_eigenvalue_modulus", "1", "float", "Largest |eigenvalue| of the walking step's 2-D return map on the "
                                                  "energy surface; < 1: self-stable."),
    Field("eigenvalue_{i}_re", "1", "float", "Real part of the i-th eigenvalue of the return map (largest modulus "
                                             "first)."),
    Field("eigenvalue_{i}_im", "1", "float", "Imaginary part of the i-th eigenvalue of the return map."),
    Field("event_times", "s", "list", "Each phase's located end, s after its start."),
    Field("event_shifts", "s", "list", "Located minus the candidate's phase durations."),
    Field("min_positive", "", "float", "Smallest value, over the phases, of what must stay positive (leg forces in "
                                       "body weights, the height in leg lengths)."),
)
register(Schema(
    "walking_verification", "walking_gait.verification",
    "What the phase-by-phase, event-located re-simulation of a walking step found (WalkingGait.verification).",
    use("method", "event_times", "event_shifts", "model_residual", "model_residual_vector", "min_positive",
        "error_bound", "apex_height", "apex_offset", "peak_vertical_force")))
register(Schema(
    "walking_gait", "hipslip solve --json of a walking model, WalkingGait.to_dict()",
    "One verified periodic walking step; `hipslip check` re-solves it.",
    use("kind", "parameters", "model", "given", "energy", "speed", "touchdown_vx", "touchdown_vy", "foot_spacing",
        "double_support_time", "single_support_time", "step_time", "step_length", "apex_height", "apex_offset",
        "peak_vertical_force", "max_eigenvalue_modulus", "eigenvalue_{i}_re", "eigenvalue_{i}_im", "stable",
        "residual", "residual_vector", "solver", "status", "solver_status", "iterations", "continuation_steps",
        Field("verification", "", "object", "What the phase-by-phase re-simulation found.",
              schema="walking_verification"),
        "wall_time", "provenance", optional=("kind", "provenance"))))


# ---------------------------------------------------------------------------------------------------- the check


def _phase_integrator(equations: WalkingEquations, k: int, grid: Optional[Tuple[float, ...]]) -> ca.Function:
    return _integrator_cache(equations, k, grid)


_INTEGRATORS: Dict[Any, ca.Function] = {}


def _integrator_cache(equations: WalkingEquations, k: int, grid: Optional[Tuple[float, ...]]) -> ca.Function:
    key = (equations, k, grid)
    if key not in _INTEGRATORS:
        dae = equations.phase_dae(k)
        options: Dict[str, Any] = dict(CHECK_INTEGRATOR)
        end: Any = list(grid) if grid is not None else 1.0
        _INTEGRATORS[key] = ca.integrator(f"walking_check_{k}", "cvodes", {"x": dae["x"], "p": dae["p"],
                                                                           "ode": dae["ode"]}, 0.0, end, options)
    return _INTEGRATORS[key]


class _Phase:
    """One phase of the check on its dense grid: nodes ``Z``, the end value ``f`` and its rate ``df`` along the
    scaled time, what must stay positive ``G`` (rows) and its rates, the vertical force and the height."""

    def __init__(self, equations: WalkingEquations, k: int, z0: np.ndarray, T: float, d: float, p: np.ndarray,
                 n: int) -> None:
        self.k, self.z0, self.T, self.d, self.p, self.n = k, z0, T, d, p, n
        self.point = equations.phase_point_function(k)
        self.equations = equations
        grid = tuple(float(s) for s in np.linspace(0.0, 1.0, n + 1)[1:])
        try:
            xf = np.array(_phase_integrator(equations, k, grid)(x0=z0, p=np.r_[T, d, p])["xf"], float)
        except RuntimeError:
            raise ResidualNaNError(f"the check's integration of {self.name} failed") from None
        self.Z = np.hstack([z0.reshape(4, 1), xf])
        if not np.isfinite(self.Z).all():
            raise ResidualNaNError(f"the check's integration of {self.name} is not finite")
        pts = self.point.map(n + 1)(self.Z, d, np.repeat(p.reshape(-1, 1), n + 1, axis=1))
        self.f = np.array(pts[0], float).ravel()
        self.df = T * np.array(pts[1], float).ravel()
        self.G = np.array(pts[2], float)
        self.dG = T * np.array(pts[3], float)
        self.Fy = np.array(pts[5], float).ravel()
        self.dFy = T * np.array(pts[6], float).ravel()
        self.energy = np.array(pts[7], float).ravel()

    @property
    def name(self) -> str:
        return self.equations.model.phases[self.k].name.replace("_", " ")

    def state_at(self, s: float) -> np.ndarray:
        """The state at scaled time ``s`` (an integration from the phase's start)."""
        f = _phase_integrator(self.equations, self.k, None)
        return np.array(f(x0=self.z0, p=np.r_[s * self.T, self.d, self.p])["xf"], float).ravel()

    def locate(self, s_from: int) -> Tuple[float, np.ndarray, Any]:
        """The first zero of the end value from node ``s_from`` on: ``(s, z there, the dense check)``.

        InvalidGaitError where it reaches zero before the candidate's end (a shorter phase) or does not reach
        it there."""
        dense = dense_force_check(self.f[s_from:], self.df[s_from:])
        if not self.f[s_from] > 0:
            raise InvalidGaitError(f"{self.name}: its end value is not positive where its event is armed "
                                   f"({self.f[s_from]:.3g})")
        if dense.suspects.size:
            i = s_from + int(dense.suspects[0])
            raise InvalidGaitError(f"{self.name} ends earlier: its end value reaches zero at about "
                                   f"{(i + float(dense.lo_at[dense.suspects[0]])) / self.n * self.T:.6g} s, before "
                                   f"the candidate's {self.T:.6g} s (the event is not its first zero)")

        def phi(s: float) -> Tuple[float, float, Any]:
            z = self.state_at(s)
            out = self.point(z, self.d, self.p)
            return float(out[0]), self.T * float(out[1]), z

        s, z = safeguarded_newton(phi, 1.0, (self.n - 1) / self.n, None, xtol=1e-14 / self.T)
        return s, z, dense


def _apex_node(ph: _Phase) -> int:
    """The node from which the single support's event is armed: the first at which the body descends (vy <= 0;
    the start if it descends from the start), after which it must not rise again (one highest point)."""
    vy = ph.Z[3]
    down = np.nonzero(vy <= 0)[0]
    if down.size == 0 or int(down[0]) >= ph.n - 1:
        raise InvalidGaitError(f"{ph.name}: the body does not come down to the touchdown (no highest point)")
    i = int(down[0])
    if np.any(vy[i:] > 0):
        raise InvalidGaitError(f"{ph.name}: the vertical velocity changes sign more than once (two highest points)")
    return i


def _apex(ph: _Phase, i: int) -> np.ndarray:
    """The state at the single support's highest point (vy = 0), located by Newton between nodes i - 1 and i
    (the start if the body descends from it)."""
    if i == 0:
        return ph.Z[:, 0]

    def phi(s: float) -> Tuple[float, float, Any]:
        z = ph.state_at(s)
        rhs = np.array(ph.point(z, ph.d, ph.p)[4], float).ravel()
        return float(z[3]), ph.T * float(rhs[3]), z

    _, z = safeguarded_newton(phi, (i - 0.5) / ph.n, (i - 1) / ph.n, i / ph.n, xtol=1e-14)
    return np.asarray(z, float)


def _free_phase(equations: WalkingEquations, k: int, z0: np.ndarray, d: float, p: np.ndarray, span: float,
                n: int, max_span: float) -> Tuple[_Phase, float, np.ndarray]:
    """Phase ``k`` from ``z0`` until the first zero of its end value (the single support's after its highest
    point), not knowing its duration: integrated on a grid over ``span`` (doubled up to ``max_span`` until the
    zero is inside), the zero bracketed on the dense Hermite interpolant and located by Newton on the exact value.
    Returns (the phase on its grid, the located duration in s, the state there)."""
    armed = equations.model.phases[k].armed_after_apex
    while True:
        ph = _Phase(equations, k, z0, span, d, p, n)
        start: Optional[int] = 0
        if armed:  # from the first node at which the body descends, if it is inside the span yet
            down = np.nonzero(ph.Z[3] <= 0)[0]
            start = int(down[0]) if down.size and down[0] < n - 1 else None
            if start is not None and np.any(ph.Z[3][start:] > 0):
                raise InvalidGaitError(f"{ph.name}: the vertical velocity changes sign more than once (two highest "
                                       "points)")
        if start is not None:
            if not ph.f[start] > 0:
                raise InvalidGaitError(f"{ph.name}: its end value is not positive where its event is armed "
                                       f"({ph.f[start]:.3g})")
            lo, _, _, _ = hermite_extrema(ph.f[start:], ph.df[start:], 1.0 / n)
            below = np.nonzero(lo <= 0)[0]
            if below.size:
                i = start + int(below[0])  # the zero is in the interval [i, i + 1]

                def phi(s: float) -> Tuple[float, float, Any]:
                    z = ph.state_at(s)
                    out = ph.point(z, d, p)
                    return float(out[0]), ph.T * float(out[1]), z

                s_zero, z = safeguarded_newton(phi, (i + 1) / n, i / n, (i + 1) / n, xtol=1e-14 / ph.T)
                return ph, float(s_zero * ph.T), np.asarray(z, float).ravel()
        if span >= max_span:
            raise InvalidGaitError(f"{ph.name} does not end within {max_span:g} s (no event: the body does not "
                                   "come down to the touchdown, or the trailing leg never lifts off)")
        span = min(2.0 * span, max_span)


def walking_step(params: Parameters, section: Any, *, equations: WalkingEquations, points: int = 400,
                 max_duration: float = 5.0) -> Dict[str, Any]:
    """One free step of the walker from a section state, each phase ended at the first zero of its value.

    The step map the gait equations impose at a fixed point, run from any state: double support from the
    leading leg's touchdown with velocity ``(vx, vy)`` and the trailing foot ``d`` behind, until the trailing leg
    is back at rest length; single support until the swing leg's touchdown after the highest point; each event
    bracketed on a dense grid (CVODES at 1e-12, the check's integration) and located by Newton. Every leg must
    stay loaded and the body above the ground (InvalidGaitError otherwise: the walker fell or ran).

    Parameters
    ----------
    params : Parameters
    section : array_like of 3 floats
        ``(vx, vy, d)`` at the leading leg's touchdown (m/s, m/s, m).
    equations : WalkingEquations
    points : int
        Grid intervals a phase's span, in [10, 100000].
    max_duration : float
        A phase that has not ended after this long is a failure (s), in (0, 100].

    Returns
    -------
    dict
        ``next_section`` (vx, vy, d) at the next touchdown, ``double_support_time``, ``single_support_time``
        (s), ``apex`` (the single support's highest state, (X, y, vx, vy) relative to the stance foot),
        ``energy`` (J, at the touchdown) and ``energy_drift`` (J, over the step).
    """
    check_int("points", points, 10, 100000)
    check_real("max_duration", max_duration, "s", low=0.0, high=100.0)
    model = equations.model
    vx, vy, d = (float(v) for v in np.asarray(section, float).ravel())
    p = model.vector(params)
    P = model.symbols(ca.DM(p))
    z0 = np.asarray(ca.DM(model.section_state(vx, vy, P)).full(), dtype=float).ravel()
    span = 0.5 * math.sqrt(params.leg_length / params.gravity)
    ds, T1, z1 = _free_phase(equations, 0, z0, d, p, span, points, max_duration)
    ss, T2, z2 = _free_phase(equations, 1, z1, d, p, span, points, max_duration)
    for ph, T in ((ds, T1), (ss, T2)):  # what must stay positive, up to the located end
        m = int(math.ceil(T / ph.T * points))
        low = min(float(hermite_extrema(ph.G[i, :m + 1], ph.dG[i, :m + 1], 1.0 / points, open_start=ph.k == 0)[0]
                        .min()) for i in range(ph.G.shape[0]))
        if low <= -TOUCHDOWN_FORCE_ROUNDOFF:
            raise InvalidGaitError(f"{ph.name}: a leg unloads or the body reaches the ground (minimum {low:.3g})")
    a = _apex_node(ss)
    apex = _apex(ss, a)
    e0 = float(ds.energy[0])
    e1 = float(ss.point(z2, d, p)[7])
    return {"next_section": np.array([z2[2], z2[3], z2[0] + params.leg_length * math.cos(params.landing_angle)]),
            "double_support_time": T1, "single_support_time": T2, "apex": apex, "energy": e0,
            "energy_drift": e1 - e0}


def check_walking_rules(params: Parameters, energy: float, unknowns: Any, *, equations: WalkingEquations,
                        verify_points: int = 400, model_tolerance: float = MODEL_TOLERANCE,
                        event_tolerance: float = LIFTOFF_TOLERANCE) -> WalkingCheck:
    """Re-simulate a candidate walking step phase by phase with each event located; accept it or raise.

    CVODES at 1e-12 (:data:`~hipslip_casadi.gait.verification.CHECK_INTEGRATOR`) on ``verify_points`` intervals a
    phase. Double support: the trailing leg's force positive until its first zero, located by Newton within
    ``event_tolerance`` of the candidate's duration (the dense Hermite check of
    :func:`~hipslip_casadi.gait.verification.dense_force_check` between the nodes); the leading leg's force
    (zero at touchdown, rising) and the height positive after. Single support, from the located double-support
    end: one highest point, the touchdown gap positive from it until its first zero, located likewise; the stance
    leg loaded throughout (no flight). The step re-evaluated at the located events within ``model_tolerance``.

    Parameters
    ----------
    params : Parameters
    energy : float
        The target system energy (J).
    unknowns : array_like of 5 floats
        The candidate (:data:`WALKING_UNKNOWNS`).
    equations : WalkingEquations
    verify_points : int
        Intervals a phase, in [10, 100000].
    model_tolerance : float
        Bound on the re-evaluated residual (m/s, m, m g l0), in (0, 1).
    event_tolerance : float
        Bound on |located event - candidate's| per phase (s), in (0, 1).

    Raises
    ------
    InvalidGaitError, ResidualToleranceError, ResidualNaNError
    """
    check_int("verify_points", verify_points, 10, 100000)
    check_real("model_tolerance", model_tolerance, low=0.0, high=1.0)
    check_real("event_tolerance", event_tolerance, "s", low=0.0, high=1.0)
    model = equations.model
    w = np.asarray(unknowns, float).ravel()
    p = model.vector(params)
    P = model.symbols(ca.DM(p))
    z0 = np.asarray(ca.DM(model.section_state(w[0], w[1], P)).full(), dtype=float).ravel()
    d, n = float(w[2]), int(verify_points)
    mgl = params.mass * params.gravity * params.leg_length
    # double support
    ds = _Phase(equations, 0, z0, float(w[3]), d, p, n)
    lead0, lead_rate0 = ds.G[0, 0], ds.dG[0, 0]
    if not (lead0 >= -TOUCHDOWN_FORCE_ROUNDOFF and (lead0 > TOUCHDOWN_FORCE_ROUNDOFF or lead_rate0 > 0)):
        raise InvalidGaitError("double support: the leading leg does not load at touchdown")
    s1, z1, dense1 = ds.locate(0)
    min_ds = float(min(hermite_extrema(ds.G[i], ds.dG[i], 1.0 / n, open_start=True)[0].min()
                       for i in range(ds.G.shape[0])))
    # single support, from the located end of double support
    T1 = s1 * ds.T
    ss = _Phase(equations, 1, z1, float(w[4]), d, p, n)
    min_ss = float(min(hermite_extrema(ss.G[i], ss.dG[i], 1.0 / n)[0].min() for i in range(ss.G.shape[0])))
    a = _apex_node(ss)
    s2, z2, dense2 = ss.locate(a)
    T2 = s2 * ss.T
    if min(min_ds, min_ss) <= -TOUCHDOWN_FORCE_ROUNDOFF:
        which = "double" if min_ds <= min_ss else "single"
        raise InvalidGaitError(f"{which} support: a leg unloads or the body reaches the ground "
                               f"(minimum {min(min_ds, min_ss):.3g})")
    shifts = (T1 - float(w[3]), T2 - float(w[4]))
    for name, shift in zip(("double support", "single support"), shifts):
        if abs(shift) > event_tolerance:
            raise InvalidGaitError(f"{name}'s located end is {shift:.3g} s from the candidate's")
    # the step at the located events
    d_next = z2[0] + params.leg_length * math.cos(params.landing_angle)
    e0 = float(ds.energy[0])
    e_end = float(ss.point(z2, d, p)[7])
    r = np.array([z2[2] - w[0], z2[3] - w[1], d_next - d, (e0 - energy) / mgl, (e_end - e0) / mgl])
    rmax = float(np.abs(r).max())
    if not math.isfinite(rmax):
        raise ResidualNaNError("the re-simulated step is not finite")
    if rmax > model_tolerance:
        names = ("vx periodicity", "vy periodicity", "foot spacing periodicity", "touchdown energy",
                 "energy drift over the step")
        worst = int(np.argmax(np.abs(r)))
        raise ResidualToleranceError(f"the re-simulated step misses the model's rules: {names[worst]} "
                                     f"{r[worst]:.3g} above the tolerance {model_tolerance:g}", best_residual=rmax)
    peak = max(hermite_extrema(ph.Fy, ph.dFy, 1.0 / n)[2].max() for ph in (ds, ss))
    apex = _apex(ss, a)
    return WalkingCheck(
        method=f"CVODES Adams 1e-12, {n}-interval dense Hermite check a phase, Newton-located events",
        event_times=(float(T1), float(T2)), event_shifts=tuple(float(s) for s in shifts), model_residual=rmax,
        model_residual_vector=tuple(float(v) for v in r), min_positive=min(min_ds, min_ss),
        error_bound=max(dense1.error_bound, dense2.error_bound), apex_height=float(apex[1]),
        apex_offset=float(apex[0]), peak_vertical_force=float(peak))


register_mode_sequence("walking", WalkingEquations)
