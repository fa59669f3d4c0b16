"""The gait equations of a model, assembled once for every backend.

A periodic gait is the solution ``w = (tau, vx, vy, T_s)`` -- hip torque (N m),
touchdown velocity (m/s) and stance time (s) -- of four equations:

1. the horizontal touchdown velocity repeats after one stride (periodicity),
2. and so does the vertical one;
3. what is given (:attr:`GaitEquations.given`) equals its target: the stride's speed, by a
   :class:`SpeedMeasure` (default: step length over stride time, touchdown to touchdown, as the
   paper defines it), or the system energy at touchdown (:meth:`GaitModel.system_energy
   <hipslip_casadi.model.GaitModel.system_energy>`, in units of m g l0), the family parameter of a
   conservative model such as the passive SLIP (no damping: the torque then solves to zero);
4. the stride's :class:`LiftoffRule` holds at the end of the stance (default:
   the vertical ground force vanishes, eq 11), in body weights.

The mode sequence is fixed: the stance lasts ``T_s``, its time scaled to
``s = t / T_s`` in [0, 1] (:meth:`GaitEquations.stance_dae`); liftoff is
imposed as equation 4 and verified afterwards to be the *first* zero
(:mod:`hipslip_casadi.gait.verification`). A backend supplies only the
integration of the stance DAE from the touchdown state; everything else about
a stride -- the flight, the step, the residual and the named outputs of
:data:`STRIDE_OUTPUTS` -- is :meth:`GaitEquations.stride_outputs`, written here once.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Literal, Optional, Tuple, get_args

import casadi as ca

from ..model import GaitModel, SymbolicParameters, check_model, default_model
from ..parameters import check_range
from ..validation import check_choice, check_instance

__all__ = [
    "SpeedMeasure",
    "LiftoffRule",
    "STRIDE_AVERAGE",
    "VERTICAL_FORCE",
    "GaitEquations",
    "STRIDE_OUTPUTS",
    "QUADRATURES",
    "UNKNOWNS",
    "equations_for",
    "register_mode_sequence",
    "GIVEN",
    "Given",
]

#: The unknowns of a gait, in order (names and units).
UNKNOWNS = (("torque", "N m"), ("vx", "m/s"), ("vy", "m/s"), ("stance_time", "s"))
#: Stance quadratures, in order: positive torque work (eqs 14-16), net torque work, damper dissipation (J).
QUADRATURES = ("positive_work", "net_work", "damper_dissipation")
#: What a gait's third equation can fix (:attr:`GaitEquations.given`): its speed (m/s) or its system energy (J).
Given = Literal["speed", "energy"]
#: The names of :data:`Given`, in order.
GIVEN: Tuple[str, ...] = get_args(Given)
#: How equation 3 is named in messages where the energy is given.
ENERGY_RESIDUAL_NAME = "system energy at touchdown (m g l0)"
#: Named outputs of one stride (:meth:`GaitEquations.stride_outputs`), in order.
STRIDE_OUTPUTS = (
    "liftoff_state",
    "positive_work",
    "net_work",
    "damper_dissipation",
    "spring_energy",
    "liftoff_vertical_force",
    "liftoff_leg_length",
    "liftoff_leg_angle",
    "flight_time",
    "next_velocity",
    "step_length",
    "stride_time",
    "apex_height",
    "clearance",
    "system_energy",
    "average_speed",
    "residual",
)


def _step_over_stride_time(stride: Dict[str, Any], P: SymbolicParameters) -> Any:
    return stride["step_length"] / stride["stride_time"]


def _vertical_force(q: Dict[str, Any]) -> Any:
    return q["F_y"]


@dataclass(frozen=True)
class SpeedMeasure:
    """How the speed of a stride is measured (equation 3 of the gait).

    Parameters
    ----------
    name : str
        Short identifier.
    residual_name : str
        How equation 3 is named in messages (with its unit).
    value : callable
        ``value(stride, P) -> speed`` (m/s) from the symbolic stride quantities
        (``step_length``, ``stride_time``, ``stance_time``, ``touchdown_state``,
        ``liftoff_state``, ``touchdown_velocity``, ``flight`` (the model's flight
        dict) and, with ``stance_integrand``, ``speed_quadrature``) and the named
        parameters. Use module-level functions (results are pickled to workers).
    stance_integrand : callable or None
        ``integrand(z, tau, P, quantities)``: an extra quadrature over the stance,
        integrated with the work and offered to ``value`` as ``speed_quadrature``.
    """

    name: str
    residual_name: str
    value: Callable[[Dict[str, Any], SymbolicParameters], Any]
    stance_integrand: Optional[Callable[..., Any]] = None


@dataclass(frozen=True)
class LiftoffRule:
    """When the stance ends: the first zero of a force (equation 4 of the gait).

    Parameters
    ----------
    name : str
    residual_name : str
        How equation 4 is named in messages (with its unit).
    force : callable
        ``force(quantities) -> N``: positive through stance, zero at liftoff,
        from the model's stance quantities. Equation 4 is it divided by m g.
    """

    name: str
    residual_name: str
    force: Callable[[Dict[str, Any]], Any]


#: The paper's speed: step length over stride time, touchdown to touchdown.
STRIDE_AVERAGE = SpeedMeasure("stride", "average speed (m/s)", _step_over_stride_time)
#: The paper's liftoff: the vertical ground force vanishes (eq 11).
VERTICAL_FORCE = LiftoffRule("vertical_force", "vertical force at liftoff (body weights)", _vertical_force)


@dataclass(frozen=True)
class GaitEquations:
    """The four gait equations of a model, with the speed measure and the liftoff rule that studies vary.

    Parameters
    ----------
    model : GaitModel, optional
        Default the paper's model, :class:`hipslip_casadi.model.HipSlip`.
    speed_measure : SpeedMeasure
        Default :data:`STRIDE_AVERAGE`.
    liftoff_rule : LiftoffRule
        Default :data:`VERTICAL_FORCE` (eq 11).
    given : {"speed", "energy"}
        What equation 3 fixes (:data:`GIVEN`): the speed by the speed measure (default, the paper's), or the
        system energy at touchdown (the passive SLIP's parameterisation: the energy given, the speed measured).
    """

    model: GaitModel = field(default_factory=default_model)
    speed_measure: SpeedMeasure = STRIDE_AVERAGE
    liftoff_rule: LiftoffRule = VERTICAL_FORCE
    given: Given = "speed"

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", check_model(self.model))
        check_instance("speed_measure", self.speed_measure, SpeedMeasure)
        check_instance("liftoff_rule", self.liftoff_rule, LiftoffRule)
        check_choice("given", self.given, GIVEN)

    @property
    def unknowns(self) -> Tuple[Tuple[str, str], ...]:
        """The unknowns, in order (names and units): :data:`UNKNOWNS`."""
        return UNKNOWNS

    @property
    def duration_indices(self) -> Tuple[int, ...]:
        """The indices of the unknowns that are durations (positive at every gait): the stance time."""
        return (3,)

    @property
    def jump_scale(self) -> Any:
        """Per-unknown scales of a continuation's jump test (N m, m/s, m/s, s)."""
        import numpy as np

        return np.array([10.0, 0.1, 0.1, 0.01])

    @property
    def output_names(self) -> Tuple[str, ...]:
        """Named outputs of one stride: :data:`STRIDE_OUTPUTS`."""
        return STRIDE_OUTPUTS

    @property
    def residual_names(self) -> Tuple[str, str, str, str]:
        """Names (and units) of the four equations, in order."""
        third = self.speed_measure.residual_name if self.given == "speed" else ENERGY_RESIDUAL_NAME
        return ("vx periodicity (m/s)", "vy periodicity (m/s)", third, self.liftoff_rule.residual_name)

    def check_target(self, value: Any) -> float:
        """Validate the target of equation 3 (the speed in m/s, or the energy in J: :attr:`given`) and return it.

        Parameters
        ----------
        value : float
            In the range of the given quantity's :class:`~hipslip_casadi.vocabulary.ParameterSpec`
            (ParameterError naming it otherwise).
        """
        return check_range(self.given, value)

    def with_given(self, given: Given) -> "GaitEquations":
        """These equations with equation 3 fixing ``given`` (:data:`GIVEN`) instead.

        Parameters
        ----------
        given : {"speed", "energy"}
            What equation 3 fixes.
        """
        return dataclasses.replace(self, given=given)

    @property
    def quadrature_count(self) -> int:
        """Number of stance quadratures: the work integrals of :data:`QUADRATURES`, then the speed measure's, if any."""
        return len(QUADRATURES) + (self.speed_measure.stance_integrand is not None)

    def describe(self) -> str:
        parts = [self.model.describe()]
        if self.speed_measure != STRIDE_AVERAGE:
            parts.append(f"speed {self.speed_measure.name}")
        if self.liftoff_rule != VERTICAL_FORCE:
            parts.append(f"liftoff {self.liftoff_rule.name}")
        if self.given != "speed":
            parts.append(f"{self.given} given")
        return ", ".join(parts)

    # ------------------------------------------------------------------ symbolic pieces

    def stance_dae(self) -> Dict[str, Any]:
        """The stance in scaled time (SX): ``x`` = z (4), ``p`` = (tau, T_s, parameters), ``ode``, ``quad``.

        ``ode = T_s dz/dt`` and ``quad = T_s`` times the integrands of
        :data:`QUADRATURES` (and the speed measure's, if any): a CasADi
        integrator over s in [0, 1] gives the state and work at the stance time.

        Parameters
        ----------
        """
        z = ca.SX.sym("z", 4)
        tau, Ts = ca.SX.sym("tau"), ca.SX.sym("T_s")
        p = self.model.symbolic_vector(ca.SX)
        P = self.model.symbols(p)
        q = self.model.stance_quantities(z, tau, P)
        rhs, quad = self.model.stance_ode(z, tau, P)
        if self.speed_measure.stance_integrand is not None:
            quad = ca.vertcat(quad, self.speed_measure.stance_integrand(z, tau, P, q))
        return {"x": z, "p": ca.vertcat(tau, Ts, p), "ode": Ts * rhs, "quad": Ts * quad,
                "z": z, "tau": tau, "T_s": Ts, "params": p}

    @functools.lru_cache(maxsize=32)  # built once per equations (immutable, hashable): every user shares it
    def point_function(self) -> ca.Function:
        """``(z, tau, p) -> (liftoff force, its rate d/dt, dz/dt, dF_y/dt, F_x, F_y, ...)`` at one stance point (SX).

        Named outputs: ``liftoff_force`` (the rule's force, N), ``liftoff_force_rate`` (N/s), ``rhs``,
        ``F_y_rate`` (N/s), and the model's stance quantities ``F_x``, ``F_y``, ``F_L``, ``l``, ``ldot``,
        ``theta``, ``thetadot``, ``P_tau``, ``P_damper``, ``E_spring``.

        Parameters
        ----------
        """
        z = ca.SX.sym("z", 4)
        tau = ca.SX.sym("tau")
        p = self.model.symbolic_vector(ca.SX)
        P = self.model.symbols(p)
        q = self.model.stance_quantities(z, tau, P)
        rhs, _ = self.model.stance_ode(z, tau, P)
        H = self.liftoff_rule.force(q)
        names = ("F_x", "F_y", "F_L", "l", "ldot", "theta", "thetadot", "P_tau", "P_damper", "E_spring")
        return ca.Function("stance_point", [z, tau, p],
                           [H, ca.jtimes(H, z, rhs), rhs, ca.jtimes(q["F_y"], z, rhs)] + [q[n] for n in names],
                           ["z", "tau", "p"], ["liftoff_force", "liftoff_force_rate", "rhs", "F_y_rate", *names])

    def work_integrands(self, z: Any, tau: Any, p: Any) -> Any:
        """``(P, dP/dt, D, dD/dt)`` at a stance state (SX or MX, shape (4,)): the integrands (W) of the net work
        and of the damper dissipation (:data:`QUADRATURES` rows 1 and 2) and their rates along the stance.

        ``P`` is the hip power: the positive work's integrand is ``max(P, 0)``, smooth except where ``P``
        changes sign, which the verification locates from ``P`` and its rate.

        Parameters
        ----------
        z, tau, p
            The stance state (X, y, vx, vy) (m, m/s), the hip torque (N m) and the model's parameter vector.
        """
        rhs, quad = self.model.stance_ode(z, tau, self.model.symbols(p))
        P, D = quad[1], quad[2]
        return ca.vertcat(P, ca.jtimes(P, z, rhs), D, ca.jtimes(D, z, rhs))

    #: Output names of :meth:`point_function`, in order.
    POINT_OUTPUTS = ("liftoff_force", "liftoff_force_rate", "rhs", "F_y_rate", "F_x", "F_y", "F_L", "l", "ldot",
                     "theta", "thetadot", "P_tau", "P_damper", "E_spring")

    def touchdown(self, w: Any, p: Any) -> Any:
        """The stance state at touchdown for unknowns ``w`` and parameter vector ``p`` (symbolic or numeric)."""
        return self.model.touchdown_state(w[1], w[2], self.model.symbols(p))

    def stride_outputs(self, w: Any, p: Any, speed: Any, zf: Any, qf: Any) -> Dict[str, Any]:
        """Every quantity of one stride from the end of its stance (symbolic).

        Parameters
        ----------
        w : casadi expression
            The unknowns ``(tau, vx, vy, T_s)``: hip torque (N m), touchdown velocity (m/s), stance time (s).
        p : casadi expression
            The model's parameter vector, in :attr:`GaitModel.parameter_names` order, SI units (:meth:`GaitModel.vector`).
        speed : casadi expression
            The target of equation 3: the speed (m/s), or the system energy (J) where :attr:`given` is energy.
        zf, qf : casadi expression
            The stance state and quadratures at ``T_s`` (from the backend's integration of :meth:`stance_dae`
            from :meth:`touchdown`): ``zf`` = (X, y, vx, vy) (m, m/s); ``qf`` the :attr:`quadrature_count`
            integrals (J, then the speed measure's, if any).

        Returns
        -------
        dict
            The named quantities of :data:`STRIDE_OUTPUTS` (``residual`` is the four gait
            equations of :attr:`residual_names`), plus ``touchdown_state`` and ``flight``.
        """
        model = self.model
        P = model.symbols(p)
        tau, vx, vy, Ts = w[0], w[1], w[2], w[3]
        z0 = self.touchdown(w, p)
        lo = model.stance_quantities(zf, tau, P)
        fl = model.flight(zf, P)
        step = zf[0] - z0[0] + fl["dx"]
        stride_time = Ts + fl["flight_time"]
        stride = {
            "step_length": step,
            "stride_time": stride_time,
            "stance_time": Ts,
            "touchdown_state": z0,
            "liftoff_state": zf,
            "touchdown_velocity": (vx, vy),
            "flight": fl,
        }
        if self.speed_measure.stance_integrand is not None:
            stride["speed_quadrature"] = qf[len(QUADRATURES)]
        speed_value = self.speed_measure.value(stride, P)
        energy = model.system_energy(z0, tau, P)
        if self.given == "speed":
            third = speed_value - speed
        else:  # in units of m g l0, as equation 4 is in body weights
            third = (energy - speed) / (P.mass * P.gravity * P.leg_length)
        residual = ca.vertcat(
            fl["vx"] - vx,
            fl["vy"] - vy,
            third,
            self.liftoff_rule.force(lo) / (P.mass * P.gravity),
        )
        return {
            "liftoff_state": zf,
            "positive_work": qf[0],
            "net_work": qf[1],
            "damper_dissipation": qf[2],
            "spring_energy": lo["E_spring"],
            "liftoff_vertical_force": lo["F_y"],
            "liftoff_leg_length": lo["l"],
            "liftoff_leg_angle": lo["theta"],
            "flight_time": fl["flight_time"],
            "next_velocity": ca.vertcat(fl["vx"], fl["vy"]),
            "step_length": step,
            "stride_time": stride_time,
            "apex_height": fl["apex_height"],
            "clearance": fl["clearance"],
            "system_energy": energy,
            "average_speed": speed_value,
            "residual": residual,
            "touchdown_state": z0,
            "flight": fl,
        }

    @functools.lru_cache(maxsize=32)  # built once per equations, as point_function
    def completion_function(self) -> ca.Function:
        """``(z_lo, q_lo, w, p, speed) -> residual[4]``: the stride completed from any liftoff state (SX).

        The stance time in ``w`` is the time of that liftoff; used by the verification to
        re-evaluate periodicity and speed at the event-located liftoff.

        Parameters
        ----------
        """
        zl, ql = ca.SX.sym("z_lo", 4), ca.SX.sym("q_lo", self.quadrature_count)
        w = ca.SX.sym("w", 4)
        p = self.model.symbolic_vector(ca.SX)
        speed = ca.SX.sym("speed")
        out = self.stride_outputs(w, p, speed, zl, ql)
        flight = out["flight"]
        event = flight.get("event_residual", ca.SX(0))
        return ca.Function("stride_completion", [zl, ql, w, p, speed],
                           [out["residual"], out["clearance"], out["flight_time"], event],
                           ["z_lo", "q_lo", "w", "p", "speed"], ["residual", "clearance", "flight_time",
                                                                 "event_residual"])


def equations_for(model: Optional[GaitModel] = None, equations: Optional[GaitEquations] = None) -> GaitEquations:
    """The gait equations of an API call that takes ``model=`` and ``equations=`` (at most one needed).

    ``equations`` wins; ``model`` alone gives its default equations; neither gives the paper's.
    A model given with equations of another model is an error.
    """
    if equations is None:
        return _default_equations(check_model(model))
    check_instance("equations", equations, tuple(_EQUATIONS_OF_SEQUENCE.values()), "GaitEquations")
    if model is not None and check_model(model) != equations.model:
        from ..exceptions import ParameterError

        raise ParameterError(f"model {model!r} is not the model of the equations ({equations.model!r})")
    return equations


@functools.lru_cache(maxsize=64)
def _default_equations(model: GaitModel) -> Any:
    """A model's gait equations by its mode sequence: stance and flight (:class:`GaitEquations`), or walking
    (:class:`~hipslip_casadi.gait.WalkingEquations`, its phases chained)."""
    sequence = getattr(model, "mode_sequence", "stance-flight")
    if sequence not in _EQUATIONS_OF_SEQUENCE:
        from ..exceptions import ParameterError

        raise ParameterError(f"{model.name} has the mode sequence {sequence!r}; the gait layer knows "
                             f"{', '.join(map(repr, _EQUATIONS_OF_SEQUENCE))}")
    return _EQUATIONS_OF_SEQUENCE[sequence](model)


#: The gait equations of each mode sequence (:attr:`GaitModel.mode_sequence <hipslip_casadi.model.GaitModel>`):
#: the stance-flight ones here, the others registered by their module (:func:`register_mode_sequence`).
_EQUATIONS_OF_SEQUENCE: Dict[str, Any] = {"stance-flight": GaitEquations}


def register_mode_sequence(sequence: str, equations_class: Any) -> None:
    """Make ``equations_class(model)`` the default gait equations of the models whose mode sequence is ``sequence``.

    Parameters
    ----------
    sequence : str
        A :attr:`GaitModel.mode_sequence <hipslip_casadi.model.GaitModel>` (``"walking"``).
    equations_class : type
        Gait equations built from the model alone (:class:`~hipslip_casadi.gait.WalkingEquations`).
    """
    _EQUATIONS_OF_SEQUENCE[str(sequence)] = equations_class
    _default_equations.cache_clear()
