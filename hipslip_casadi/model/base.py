"""What a hybrid gait model is: its parameters, its stance dynamics and its events.

A model of the SLIP family has a stance phase (the state ``z = (X, y, vx, vy)``
of the centre of mass relative to the foot, driven by a constant hip torque
``tau``), a liftoff condition, a flight phase and a touchdown condition. A
:class:`GaitModel` defines them once, symbolically (CasADi SX or MX), and every
backend and analysis builds its functions from it:

* :meth:`GaitModel.stance_quantities` -- leg geometry, forces and powers;
  :meth:`GaitModel.stance_ode` follows from it (eqs 8-9) with the energy
  quadratures;
* :meth:`GaitModel.touchdown_state` -- the stance state at touchdown from the
  touchdown velocity (eq 10 in the paper's model);
* the liftoff condition is a :class:`hipslip_casadi.gait.LiftoffRule` of the
  stance quantities (eq 11 by default);
* :meth:`GaitModel.flight` -- from the liftoff state to the next touchdown
  (eqs 12-13 and the touchdown condition).

Parameters are named: the six of :class:`hipslip_casadi.Parameters` (mass,
gravity, stiffness, damping, leg length, landing angle), then the model's own
(:attr:`GaitModel.extra_parameters`, given as ``Parameters(extra=...)``). Inside
the symbolic methods they are read by name from a :class:`SymbolicParameters`;
nothing outside this layer indexes the parameter vector.

To add a model, subclass :class:`GaitModel` (or :class:`hipslip_casadi.model.HipSlip`
to change only the leg law) and override what differs; see
``examples/progressive_spring.py``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Dict, Iterable, Optional, Tuple

import casadi as ca
import numpy as np

from ..dynamics import flight_to_touchdown, stance_ode, touchdown_state
from ..exceptions import ParameterError
from ..parameters import DAMPING_MODELS, Parameters
from ..validation import check_choice
from ..vocabulary import CORE_PARAMETERS, ParameterSpec

__all__ = ["ParameterSpec", "CORE_PARAMETERS", "SymbolicParameters", "GaitModel"]


#: How many params objects' vectors :meth:`GaitModel.vector` remembers (by identity).
_VECTOR_MEMO_SIZE = 4
#: The names of CORE_PARAMETERS: a name test, not the dataclass comparisons of ``spec in CORE_PARAMETERS``.
_CORE_NAMES = frozenset(s.name for s in CORE_PARAMETERS)


class SymbolicParameters:
    """The parameter vector of a model read by name: ``P.mass``, ``P.landing_angle``, ``P["retraction_rate"]``.

    ``P.vector`` is the whole vector (a CasADi column), ``P.values`` its entries in order.

    Parameters
    ----------
    names : tuple of str
        The parameter names in vector order (:attr:`GaitModel.parameter_names`).
    vector : casadi.SX, casadi.MX or casadi.DM
        The parameter vector, one entry per name.
    """

    def __init__(self, names: Tuple[str, ...], vector: Any) -> None:
        self.vector = vector
        self.names = names
        self.values = [vector[i] for i in range(len(names))]
        self._by_name = dict(zip(names, self.values))

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["_by_name"][name]
        except KeyError:
            raise AttributeError(f"no model parameter {name!r}") from None

    def __getitem__(self, name: str) -> Any:
        return self._by_name[name]


class GaitModel:
    """A hybrid stance/flight gait model (abstract: subclasses define the stance).

    Subclasses set :attr:`name` and :attr:`extra_parameters` and define
    :meth:`stance_quantities`; the defaults of :meth:`touchdown_state` and
    :meth:`flight` are the paper's (eq 10 and a ballistic flight to the height
    l0 sin(beta)). Instances compare equal, and hash, by :meth:`key`; the
    backends cache their functions per model on it, so a model must be
    immutable once built.
    """

    #: The model's name, as stored with its results.
    name: ClassVar[str] = "abstract"
    #: The mode sequence: ``"stance-flight"`` (an integrated stance, a closed-form flight: the gait equations are
    #: :class:`hipslip_casadi.gait.GaitEquations`) or ``"walking"`` (the model states its phases:
    #: :class:`~hipslip_casadi.model.walking.SpringMassWalking`).
    mode_sequence: ClassVar[str] = "stance-flight"
    #: A model without leg damping (the passive SLIP, the walker): :meth:`check` refuses a non-zero damping.
    undamped: ClassVar[bool] = False
    #: The model's own parameters beyond CORE_PARAMETERS, in vector order.
    extra_parameters: ClassVar[Tuple[ParameterSpec, ...]] = ()
    #: Where the model came from, as given (a registered name or ``path/to/file.py:Class``, set by
    #: :func:`hipslip_casadi.model.model_for`); None: built in Python. Stored with results, not part of
    #: :meth:`key`.
    source: Optional[str] = None

    #: The leg damping law (``"bilinear"``, eq 4, or ``"linear"``): a structural option of the model, set by
    #: the constructor, part of :meth:`options` and :meth:`key`.
    damping_model: str = "bilinear"

    def __init__(self, damping_model: str = "bilinear") -> None:
        """Build the model with its structural options.

        Parameters
        ----------
        damping_model : {"bilinear", "linear"}
            The leg damping law: ``"bilinear"`` is F_L = k(l0 - l) - c l' (l0 - l), eq (4);
            ``"linear"`` is F_L = k(l0 - l) - c l' (Shen & Seipel 2012). ParameterError otherwise.
        """
        self.damping_model = check_choice("damping_model", damping_model, DAMPING_MODELS)

    @property
    def damping_unit(self) -> str:
        """The unit of the damping coefficient c under this model's law: Ns/m^2 (bilinear) or Ns/m (linear)."""
        return "Ns/m^2" if self.damping_model == "bilinear" else "Ns/m"

    # ------------------------------------------------------------------ identity

    def options(self) -> Dict[str, Any]:
        """The constructor arguments of this instance (part of its key): the damping law by default."""
        return {"damping_model": self.damping_model}

    def key(self) -> Tuple:
        """What identifies the equations: the class and its options."""
        return (type(self).__module__, type(self).__qualname__, tuple(sorted(self.options().items())))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, GaitModel) and self.key() == other.key()

    def __hash__(self) -> int:
        return hash(self.key())

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.options().items())
        return f"{type(self).__name__}({args})"

    def to_dict(self) -> Dict[str, Any]:
        """The model as stored with results: its name, options and (when known) its ``source``.

        The damping law is left out when it is the default bilinear one (eq 4), as files have always been
        written; a model rebuilt from the dict without it has the default.
        """
        options = {k: v for k, v in self.options().items() if (k, v) != ("damping_model", "bilinear")}
        return {"name": self.name, **options, **({"source": self.source} if self.source else {})}

    # ------------------------------------------------------------------ parameters

    @property
    def parameter_specs(self) -> Tuple[ParameterSpec, ...]:
        """Every parameter of the model, in vector order."""
        return CORE_PARAMETERS + tuple(self.extra_parameters)

    @property
    def parameter_names(self) -> Tuple[str, ...]:
        """Names of the parameter vector's entries, in order: the six of :class:`Parameters`, then the model's own."""
        return tuple(s.name for s in self.parameter_specs)

    @property
    def size(self) -> int:
        """Length of the parameter vector."""
        return len(self.parameter_specs)

    def spec(self, name: str) -> ParameterSpec:
        """The :class:`ParameterSpec` of a parameter, or ParameterError listing the names.

        Parameters
        ----------
        name : str
            A name of :attr:`parameter_names`.
        """
        for s in self.parameter_specs:
            if s.name == name:
                return s
        raise ParameterError(f"{self.name} has no parameter {name!r}; its parameters: {', '.join(self.parameter_names)}")

    def index(self, name: str) -> int:
        """Position of a parameter in the vector (for this layer's callers that build CasADi vectors).

        Parameters
        ----------
        name : str
            A name of :attr:`parameter_names` (ParameterError otherwise).
        """
        return self.parameter_names.index(self.spec(name).name)

    def check(self, params: Parameters) -> Parameters:
        """Validate ``params`` for this model: its own parameters known and in range.

        Parameters
        ----------
        params : Parameters
            The parameters to check; returned unchanged when valid.
        """
        if not isinstance(params, Parameters):
            raise ParameterError(f"params must be a hipslip_casadi.Parameters, got {type(params).__name__}")
        known = {s.name for s in self.extra_parameters}
        unknown = sorted(set(params.extra_names) - known)
        if unknown:
            raise ParameterError(
                f"{self.name} has no parameter {unknown[0]!r}"
                + (f"; its own parameters: {', '.join(sorted(known))}" if known else " (it has no parameters beyond "
                   "the six of Parameters)"))
        for s in self.extra_parameters:
            if params.has_extra(s.name):
                s.check(params.extra_value(s.name))
        if self.undamped and params.damping != 0.0:
            raise ParameterError(f"{self.name} has no leg damping: damping must be 0, got {params.damping:g}")
        return params

    def value(self, params: Parameters, name: str) -> float:
        """A parameter's value for this model (a model's own parameter falls back on its default).

        Parameters
        ----------
        params : Parameters
        name : str
            A name of :attr:`parameter_names`; a model's own parameter without a value in ``params`` nor a
            default raises ParameterError.
        """
        if name in _CORE_NAMES:
            return float(getattr(params, name))
        spec = self.spec(name)
        if params.has_extra(name):
            return spec.check(params.extra_value(name))
        if spec.default is None:
            raise ParameterError(f"{self.name} needs the parameter {name!r} ({spec.unit}): give it as "
                                 f"Parameters(extra={{{name!r}: ...}})")
        return float(spec.default)

    def vector(self, params: Parameters) -> np.ndarray:
        """The numeric parameter vector of ``params`` (validated) for the CasADi functions.

        Parameters
        ----------
        params : Parameters
            Validated by :meth:`check`; the vector is in :attr:`parameter_names` order, SI units.
        """
        # the vectors of the last few params objects (Parameters is immutable): a warm solve asks for its target's
        # and its start's, a few times each
        memo = self.__dict__.setdefault("_vector_memo", [])
        for known, vec in memo:
            if known is params:
                return vec.copy()
        self.check(params)
        vec = np.array([self.value(params, s.name) for s in self.parameter_specs], float)
        memo.insert(0, (params, vec))
        del memo[_VECTOR_MEMO_SIZE:]
        return vec.copy()

    def __getstate__(self) -> Dict[str, Any]:
        """The instance's state without the memo of :meth:`vector` (it is a cache, not part of the model)."""
        state = dict(self.__dict__)
        state.pop("_vector_memo", None)
        return state

    def with_value(self, params: Parameters, name: str, value: float) -> Parameters:
        """``params`` with one named parameter (core or the model's own) changed, validated.

        Parameters
        ----------
        params : Parameters
        name : str
            A name of :attr:`parameter_names`.
        value : float
            The new value in the parameter's unit, within its :class:`ParameterSpec` range.
        """
        spec = self.spec(name)
        if name in _CORE_NAMES:
            return params.replace(**{name: value})
        return params.with_extra(name, spec.check(value))

    def symbols(self, vector: Any) -> SymbolicParameters:
        """A named view of a symbolic parameter vector of length :attr:`size`.

        Parameters
        ----------
        vector : casadi.SX, casadi.MX or casadi.DM
            The parameter vector, in :attr:`parameter_names` order.
        """
        return SymbolicParameters(self.parameter_names, vector)

    def symbolic_vector(self, kind: Any = ca.SX, name: str = "p") -> Any:
        """A fresh symbolic parameter vector of length :attr:`size`.

        Parameters
        ----------
        kind : {casadi.SX, casadi.MX}
            The symbol type; default SX.
        name : str
            The symbol's name; default ``"p"``.
        """
        return kind.sym(name, self.size)

    # ------------------------------------------------------------------ equations (symbolic)

    def stance_quantities(self, z: Any, tau: Any, P: SymbolicParameters) -> Dict[str, Any]:
        """Leg geometry, forces and powers in stance (see :func:`hipslip_casadi.dynamics.stance_quantities`).

        Must return at least ``F_x``, ``F_y``, ``F_L``, ``l``, ``ldot``, ``theta``,
        ``thetadot``, ``P_tau``, ``P_damper`` and ``E_spring``. The leg damping law is the model's
        :attr:`damping_model`.

        Parameters
        ----------
        z : casadi.SX or casadi.MX, shape (4,)
            Stance state ``(X, y, vx, vy)``: centre of mass relative to the foot (m; X < 0 before mid-stance)
            and its velocity (m/s).
        tau : casadi expression
            Constant hip torque (N m), positive pushes the body forward.
        P : SymbolicParameters
            The model's parameters by name (SI units, angles in rad).
        """
        raise NotImplementedError(f"{type(self).__name__} must define stance_quantities")

    def stance_ode(self, z: Any, tau: Any, P: SymbolicParameters) -> Tuple[Any, Any]:
        """``(dz/dt, quadrature integrands)``: eqs (8)-(9), and positive work, net work, damper dissipation.

        Parameters
        ----------
        z, tau, P
            As in :meth:`stance_quantities`: stance state ``(X, y, vx, vy)`` (m, m/s), hip torque (N m),
            the named parameters.

        Returns
        -------
        rhs : shape (4,)
            ``d(X, y, vx, vy)/dt``.
        quad : shape (3,)
            Integrands (W) of positive torque work, net torque work and damper dissipation.
        """
        return stance_ode(self.stance_quantities(z, tau, P), z, P.mass, P.gravity)

    def system_energy(self, z: Any, tau: Any, P: SymbolicParameters) -> Any:
        """The system energy at a stance state (J): kinetic, potential above the foot's ground and the spring's.

        ``m (vx^2 + vy^2) / 2 + m g y + E_spring`` (:meth:`stance_quantities`' ``E_spring``); conserved along a
        stance without torque and damping. The gait equations with the energy given
        (:attr:`hipslip_casadi.gait.GaitEquations.given`) impose it at touchdown.

        Parameters
        ----------
        z, tau, P
            As in :meth:`stance_quantities`: stance state ``(X, y, vx, vy)`` (m, m/s), hip torque (N m),
            the named parameters.
        """
        q = self.stance_quantities(z, tau, P)
        return 0.5 * P.mass * (z[2] ** 2 + z[3] ** 2) + P.mass * P.gravity * z[1] + q["E_spring"]

    def touchdown_state(self, vx: Any, vy: Any, P: SymbolicParameters) -> Any:
        """Stance state at touchdown with velocity ``(vx, vy)``: eq (10) at the landing angle.

        Parameters
        ----------
        vx, vy : casadi expressions
            Velocity of the centre of mass at touchdown (m/s; vy < 0 descending).
        P : SymbolicParameters
            The model's parameters by name (SI units, angles in rad).

        Returns
        -------
        casadi expression, shape (4,)
            ``(X, y, vx, vy)`` at the start of stance.
        """
        return touchdown_state(vx, vy, P.leg_length, P.landing_angle)

    def touchdown_gap(self, z_lo: Any, t: Any, P: SymbolicParameters) -> Any:
        """Height above the touchdown condition ``t`` seconds after liftoff (m): zero at the next touchdown.

        Flight is ballistic (eqs 12-13); the paper's touchdown is at y = l0 sin(beta) (eq 10).

        Parameters
        ----------
        z_lo : casadi expression, shape (4,)
            Stance state ``(X, y, vx, vy)`` at liftoff, relative to the stance foot (m, m/s).
        t : casadi expression or float
            Time since liftoff (s).
        P : SymbolicParameters
            The model's parameters by name (SI units, angles in rad).
        """
        y, vy = z_lo[1], z_lo[3]
        return y + vy * t - 0.5 * P.gravity * t**2 - P.leg_length * ca.sin(P.landing_angle)

    def liftoff_clearance(self, z_lo: Any, P: SymbolicParameters) -> Any:
        """Height of the liftoff state above the touchdown height of the swing leg at liftoff (m, >= 0).

        Parameters
        ----------
        z_lo, P
            As in :meth:`touchdown_gap`: the liftoff state ``(X, y, vx, vy)`` (m, m/s) and the parameters.
        """
        return self.touchdown_gap(z_lo, 0.0, P)

    def flight(self, z_lo: Any, P: SymbolicParameters) -> Dict[str, Any]:
        """From the liftoff state to the next touchdown (the first descending zero of :meth:`touchdown_gap`).

        Returns a dict with ``flight_time``, ``vx``, ``vy`` (at the next
        touchdown), ``dx`` (forward distance in flight), ``apex_height``,
        ``clearance`` (:meth:`liftoff_clearance`) and ``event_residual`` (the
        touchdown gap at the returned time, 0 up to round-off). NaN flight time
        when the body never comes down to the touchdown height.

        Parameters
        ----------
        z_lo : casadi expression, shape (4,)
            Stance state ``(X, y, vx, vy)`` at liftoff, relative to the stance foot (m, m/s).
        P : SymbolicParameters
            The model's parameters by name (SI units, angles in rad).
        """
        y_td = P.leg_length * ca.sin(P.landing_angle)  # eq (10)
        fl = flight_to_touchdown(z_lo, P.gravity, y_td)
        return {**fl, "clearance": self.liftoff_clearance(z_lo, P), "event_residual": 0.0 * fl["flight_time"]}

    # ------------------------------------------------------------------ where solves start

    def reference_start(self, given: str = "speed") -> Tuple[Parameters, float, Tuple[float, ...]]:
        """``(params, target, (tau, vx, vy, T_s))``: a gait from which the solvers converge directly.

        Other parameters are reached from it by continuation. The default is the
        paper's nominal gait (Table 1, k = 10 kN/m, 3 m/s; c = 1,000 Ns/m for linear
        damping, the model's :attr:`damping_model`); a model whose gaits are far from it overrides this.

        Parameters
        ----------
        given : {"speed", "energy"}
            What the target is (:attr:`hipslip_casadi.gait.GaitEquations.given`). For ``"energy"`` the default
            is the passive SLIP of Seyfarth et al. (2002): m 80 kg, l0 1 m, k 20 kN/m, no damping, landing
            angle 68 deg, the system energy of 5 m/s at an apex height of 1 m (1784.8 J at g = 9.81 m/s^2).
        """
        if given == "energy":
            passive = Parameters(mass=80.0, stiffness=20000.0, damping=0.0, leg_length=1.0,
                                 landing_angle=math.radians(68.0))
            return passive, 80.0 * (0.5 * 5.0**2 + passive.gravity * 1.0), (0.0, 5.116, -0.5066, 0.1492)
        if self.damping_model == "linear":
            return Parameters(damping=1000.0), 3.0, (210.0, 3.15, -0.73, 0.198)
        return Parameters(), 3.0, (210.0, 3.15, -0.73, 0.198)

    # ------------------------------------------------------------------ helpers for the numeric side

    def touchdown_state_value(self, vx: float, vy: float, vector: Iterable[float]) -> np.ndarray:
        """:meth:`touchdown_state` evaluated numerically (a float array of 4).

        Parameters
        ----------
        vx, vy : float
            Touchdown velocity (m/s).
        vector : iterable of float
            The numeric parameter vector (:meth:`vector`).
        """
        P = self.symbols(ca.DM(list(vector)))
        return np.array(ca.DM(self.touchdown_state(vx, vy, P)), float).ravel()

    def describe(self) -> str:
        """One line naming the model, its damping law when not the paper's bilinear one, and its own parameters."""
        extra = ", ".join(f"{s.name} ({s.unit})" for s in self.extra_parameters)
        law = "" if self.damping_model == "bilinear" else f" ({self.damping_model} damping)"
        return f"{self.name}{law}" + (f" with {extra}" if extra else "")
