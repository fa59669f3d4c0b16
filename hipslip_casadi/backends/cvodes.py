"""The reference backend: CVODES integrates the stance; Newton's method (or KINSOL, or IPOPT) solves the gait equations.

The stance DAE of :class:`~hipslip_casadi.gait.GaitEquations` is integrated by
CVODES (Adams, 1e-10: :class:`~hipslip_casadi.gait.IntegratorSettings`) over
the scaled stance time; :class:`StrideMap` wraps the stride of
:meth:`~hipslip_casadi.gait.GaitEquations.stride_outputs` around it as CasADi
functions (built once per equations (the damping law is their model's) and settings). The
solver is the package's Newton with Broyden updates (:mod:`.quasi_newton`, default),
CasADi's KINSOL or IPOPT (:mod:`.ipopt`): :class:`SolverOptions`. Every gait is verified
by :func:`hipslip_casadi.gait.verify`, with the CVODES re-simulation at 1e-12 of
:func:`hipslip_casadi.gait.check_model_rules` as its check under the model's rules.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Dict, Optional, Tuple

import casadi as ca
import numpy as np

from ..exceptions import GaitNotFoundError, NonConvergenceError, ParameterError, Remedy, ResidualNaNError
from ..gait import (
    QUADRATURES,
    BufferedFunction,
    STRIDE_OUTPUTS,
    GaitEquations,
    GaitOptions,
    GaitResult,
    IntegratorSettings,
    ModelCheck,
    check_model_rules,
    check_running,
    stance_integrator,
)
from ..gait.equations import equations_for
from ..model import GaitModel
from ..parameters import Parameters
from ..quiet import captured_stderr
from ..validation import check_choice, check_instance, check_int
from ..gait.backend import EvaluationMemo
from ..gait.liftoff import LiftoffSearch, first_liftoff
from .ipopt import ipopt_solve, ipopt_solver
from .quasi_newton import broyden_newton

__all__ = [
    "SolverOptions",
    "StrideMap",
    "PhaseMap",
    "get_stride_map",
    "CvodesBackend",
    "cvodes_backend",
    "solve_gait",
    "verify_gait",
    "METHODS",
]

_log = logging.getLogger(__name__)

#: How the gait equations are solved: the package's Newton (Broyden updates between exact CVODES Jacobians),
#: CasADi's KINSOL rootfinder, or IPOPT (the equations as a bounded feasibility problem).
METHODS = ("newton", "kinsol", "ipopt")
#: Integrator tolerance of the intermediate points of a continuation (solved to a residual of 1e-6 at most,
#: :data:`hipslip_casadi.gait.homotopy.INTERMEDIATE_TOLERANCE`): their residual error is then ~1e-8, and a
#: Jacobian is cheaper than at the final tolerance.
INTERMEDIATE_INTEGRATOR_TOLERANCE = 1e-8
#: Where the residual (max-norm) is above this, Newton's exact Jacobian is taken from that coarser integration:
#: its error (~1e-8) is then far below the step's own, and the residual of the next iterate is this
#: integration's again (the convergence is judged on it alone).
COARSE_JACOBIAN_ABOVE = 1e-6


@dataclass(frozen=True)
class SolverOptions(GaitOptions):
    """How the CVODES backend solves and verifies gaits (and the options of :class:`GaitOptions`).

    Parameters
    ----------
    method : {"newton", "kinsol", "ipopt"}
        ``"newton"`` (default): Newton's method on the CVODES residual, started from
        the Jacobian of the neighbouring gait where there is one, with Broyden updates
        and an exact (forward-sensitivity) Jacobian wherever progress is poor
        (:mod:`hipslip_casadi.backends.quasi_newton`); ``"kinsol"``: CasADi's KINSOL
        rootfinder; ``"ipopt"``: IPOPT on the four equations as constraints of a
        feasibility problem with the torque and stance time bounded to the physical
        range (:mod:`hipslip_casadi.backends.ipopt`). Every method's gait is verified alike.
    rootfinder_tolerance : float
        Convergence threshold on the max-norm of the residual (KINSOL's ``abstol``,
        IPOPT's constraint tolerance); keep it above the integrator noise and at most
        ``residual_tolerance``. Default 1e-11.
    max_iter : int
        Iteration limit per solve, in [10, 100000]; default 100.
    integrator : IntegratorSettings
        CVODES tolerances (default 1e-10, derivative grade).
    residual_tolerance, model_tolerance, liftoff_tolerance, verify_points, continuation_step, min_continuation_step, max_continuation_steps
        The acceptance thresholds and continuation steps of :class:`~hipslip_casadi.gait.GaitOptions` (meaning,
        ranges and defaults there).
    """

    backend_name: ClassVar[Optional[str]] = "cvodes"

    method: str = "newton"
    rootfinder_tolerance: float = 1e-11
    max_iter: int = 100
    integrator: IntegratorSettings = IntegratorSettings()

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("method", self.method, METHODS)
        self.check_below_residual_tolerance("rootfinder_tolerance")
        check_instance("integrator", self.integrator, IntegratorSettings)
        check_int("max_iter", self.max_iter, 10, 100000)


class StrideMap:
    """CasADi functions of one stride by CVODES, for one set of gait equations (their model's damping law included) and settings.

    Attributes
    ----------
    stride : casadi.Function
        ``(w[4], p, speed) -> STRIDE_OUTPUTS``: every quantity of one stride.
    residual : casadi.Function
        ``(w, p, speed) -> r[4]``, the gait equations.
    jacobian : casadi.Function
        ``(w, p, speed) -> (r, dr/dw)`` by CVODES forward sensitivities.
    point : casadi.Function
        The stance quantities at one state (:meth:`GaitEquations.point_function`).

    Notes
    -----
    The residual and the Jacobian integrate the stance without the work quadratures
    (only a speed measure's own integral, if it has one): the quadratures are not
    error-controlled, so the step sequence and the state -- and so the residual --
    are the same bit for bit (``tests/test_speed.py``), at less cost, with the Jacobian most
    (``benchmarks/bench_gait.py``).

    Parameters
    ----------
    equations : GaitEquations
        The gait equations (and so the model) of the stride.
    settings : IntegratorSettings
        CVODES tolerances; default ``IntegratorSettings()`` (1e-10).
    """

    def __init__(self, equations: GaitEquations, settings: IntegratorSettings = IntegratorSettings()) -> None:
        self.equations = equations
        self.settings = settings
        self.integrator = stance_integrator(equations, settings.options())
        n_work = len(QUADRATURES)
        self._lean_rows = tuple(range(n_work, equations.quadrature_count))
        self.lean_integrator = stance_integrator(equations, settings.options(),
                                                 quadratures=self._lean_rows, name="stance_lean")
        self.point = equations.point_function()
        w = ca.MX.sym("w", 4)
        p = equations.model.symbolic_vector(ca.MX)
        speed = ca.MX.sym("speed")
        out = self.stride_expressions(w, p, speed)
        lean = self.stride_expressions(w, p, speed, lean=True)
        self.stride = ca.Function("stride", [w, p, speed], [out[n] for n in STRIDE_OUTPUTS], ["w", "p", "speed"],
                                  list(STRIDE_OUTPUTS))
        self.residual = ca.Function("gait_residual", [w, p, speed], [lean["residual"]], ["w", "p", "speed"], ["r"])
        J = ca.jacobian(lean["residual"], w)
        self.jacobian = ca.Function("gait_jacobian", [w, p, speed], [lean["residual"], J], ["w", "p", "speed"],
                                    ["r", "J"])
        # numeric evaluations return one flat vector (one conversion instead of fifteen)
        self._layout: Dict[str, Any] = {}
        k = 0
        for n in STRIDE_OUTPUTS + ("jacobian",):
            size = J.numel() if n == "jacobian" else out[n].numel()
            self._layout[n] = (k, size)
            k += size
        flat = ca.vertcat(*[ca.vec(out[n]) for n in STRIDE_OUTPUTS])
        self._flat = BufferedFunction(ca.Function("stride_flat", [w, p, speed], [flat]))
        self._flat_details = BufferedFunction(ca.Function("stride_details", [w, p, speed],
                                                          [ca.vertcat(flat, ca.vec(J))]))
        # what Newton's method needs: the residual, and whether the stride is a running one
        short = ca.vertcat(lean["residual"], lean["flight_time"], lean["clearance"])
        self._short = BufferedFunction(ca.Function("stride_short", [w, p, speed], [short]))
        self._short_jacobian = BufferedFunction(ca.Function("stride_short_jacobian", [w, p, speed],
                                                            [ca.vertcat(short, ca.vec(J))]))
        self._grids: Dict[Any, ca.Function] = {}

    def stride_expressions(self, w: Any, p: Any, speed: Any, lean: bool = False) -> Dict[str, Any]:
        """The stride's named quantities as CasADi MX expressions of ``w``, ``p`` and ``speed``.

        ``lean``: without the work quadratures (NaN): the residual, flight and clearance only.
        ``w`` is (tau, vx, vy, T_s), ``p`` the model's parameter vector, ``speed`` the target speed (m/s).
        """
        z0 = self.equations.touchdown(w, p)
        if not lean:
            sol = self.integrator(x0=z0, p=ca.vertcat(w[0], w[3], p))
            return self.equations.stride_outputs(w, p, speed, sol["xf"], sol["qf"])
        sol = self.lean_integrator(x0=z0, p=ca.vertcat(w[0], w[3], p))
        qf = ca.vertcat(ca.DM.nan(len(QUADRATURES), 1), sol["qf"]) if self._lean_rows else \
            ca.DM.nan(len(QUADRATURES), 1)
        return self.equations.stride_outputs(w, p, speed, sol["xf"], qf)

    def newton_evaluate(self, w: Any, p: Any, speed: float, jacobian: bool = False) -> Dict[str, Any]:
        """``residual``, ``flight_time``, ``clearance`` (and ``jacobian``) of a stride, the lean way.

        Raises RuntimeError if CVODES fails.

        Parameters
        ----------
        w : array_like of 4 floats
            The unknowns (tau N m, vx m/s, vy m/s, T_s s).
        p : array_like
            The model's parameter vector (:meth:`GaitModel.vector`, SI units).
        speed : float
            The target speed (m/s) of the speed equation.
        jacobian : bool
            Also ``jacobian``, dR/dw (4 x 4) by forward sensitivities; default False.
        """
        f = self._short_jacobian if jacobian else self._short
        v = f(w, p, float(speed))[0]
        res = {"residual": v[:4], "flight_time": float(v[4]), "clearance": float(v[5])}
        if jacobian:
            res["jacobian"] = v[6:22].reshape(4, 4, order="F")
        return res

    def evaluate(self, w: Any, p: Any, speed: float, jacobian: bool = False) -> Dict[str, Any]:
        """Every stride quantity numerically (``STRIDE_OUTPUTS``, and ``jacobian`` dR/dw if asked).

        Raises RuntimeError if CVODES fails.

        Parameters
        ----------
        w, p, speed, jacobian
            As in :meth:`newton_evaluate`.
        """
        f = self._flat_details if jacobian else self._flat
        v = f(w, p, float(speed))[0]
        res: Dict[str, Any] = {}
        for name, (k, size) in self._layout.items():
            if name == "jacobian":
                if jacobian:
                    res[name] = v[k:k + size].reshape(4, 4, order="F")
            elif size == 1:
                res[name] = float(v[k])
            else:
                res[name] = v[k:k + size].copy()
        return res

    def stance_grid_function(self, n: int) -> ca.Function:
        """CasADi function ``(w, p) -> (t[n+1], z[4, n+1], quad, point quantities...)`` on a uniform grid.

        The grid spans the stance from touchdown (index 0) to the stance time (index n).
        """
        if n not in self._grids:
            eq = self.equations
            grid = list(np.linspace(0.0, 1.0, n + 1)[1:])
            integ = stance_integrator(eq, self.settings.options(), grid, name="stance_grid")
            w = ca.MX.sym("w", 4)
            p = eq.model.symbolic_vector(ca.MX)
            z0 = eq.touchdown(w, p)
            sol = integ(x0=z0, p=ca.vertcat(w[0], w[3], p))
            Z = ca.horzcat(z0, sol["xf"])
            Q = ca.horzcat(ca.DM.zeros(eq.quadrature_count, 1), sol["qf"])
            pts = self.point.map(n + 1)(Z, w[0], ca.repmat(p, 1, n + 1))
            t = w[3] * ca.DM(np.linspace(0.0, 1.0, n + 1)).T
            self._grids[n] = ca.Function(f"stance_grid_{n}", [w, p], [t, Z, Q] + list(pts), ["w", "p"],
                                         ["t", "z", "quad"] + list(self.point.name_out()))
        return self._grids[n]

    def chunk_function(self, points: int) -> ca.Function:
        """CasADi function ``(z0, tau, duration, p) -> (Z[4, points], F[points])``: the stance from a state over
        ``duration`` at ``points`` uniform times after it, and the liftoff force there (point output 0)."""
        key = ("chunk", int(points))
        if key not in self._grids:
            eq = self.equations
            grid = list(np.linspace(0.0, 1.0, points + 1)[1:])
            integ = stance_integrator(eq, self.settings.options(), grid, quadratures=(),
                                      name="stance_chunk")
            Z0 = ca.MX.sym("z0", 4)
            TAU = ca.MX.sym("tau")
            DT = ca.MX.sym("dt")
            P = eq.model.symbolic_vector(ca.MX)
            Z = integ(x0=Z0, p=ca.vertcat(TAU, DT, P))["xf"]
            F = self.point.map(points)(Z, TAU, ca.repmat(P, 1, points))[0]
            self._grids[key] = ca.Function("stance_chunk", [Z0, TAU, DT, P], [Z, F])
        return self._grids[key]

    def stance_trajectory(self, w: Any, p: Any, n: int = 200) -> Dict[str, np.ndarray]:
        """Stance trajectory sampled at ``n + 1`` uniform times, as numpy arrays.

        Parameters
        ----------
        w : array_like of 4 floats
            The unknowns (tau N m, vx m/s, vy m/s, T_s s); the stance runs from touchdown for T_s.
        p : array_like
            The model's parameter vector (:meth:`GaitModel.vector`, SI units).
        n : int
            Intervals of the uniform grid; default 200.

        Returns
        -------
        dict
            ``t`` (s), ``z`` (4 x n+1: X, y, vx, vy), ``quad`` (running positive work,
            net work, damper dissipation, J), ``rhs`` (4 x n+1) and the stance quantities
            of :meth:`GaitEquations.point_function` (``F_x``, ``F_y``, ``l``, ``theta``, ...).
        """
        f = self.stance_grid_function(int(n))
        out = f(np.asarray(w, float), np.asarray(p, float))
        res = {}
        for name, val in zip(f.name_out(), out):
            arr = np.array(val, dtype=float)
            res[name] = arr if name in ("z", "quad", "rhs") else arr.ravel()
        return res


class PhaseMap:
    """CasADi functions of one step of a phased model (:class:`~hipslip_casadi.gait.WalkingEquations`) by CVODES,
    one integrator a phase chained in one MX graph; what :class:`StrideMap` is to the stance-flight equations.

    Attributes
    ----------
    stride : casadi.Function
        ``(w, p, energy) -> WALKING_OUTPUTS``.
    residual : casadi.Function
        ``(w, p, energy) -> r[5]``.
    jacobian : casadi.Function
        ``(w, p, energy) -> (r, dr/dw, d map_rows/dw)`` by CVODES forward sensitivities.

    Parameters
    ----------
    equations : WalkingEquations
    settings : IntegratorSettings
    """

    def __init__(self, equations: Any, settings: IntegratorSettings = IntegratorSettings()) -> None:
        self.equations = equations
        self.settings = settings
        self.integrators = [ca.integrator(f"phase_{k}", "cvodes", {key: dae[key] for key in ("x", "p", "ode")},
                                          0.0, 1.0, settings.options())
                            for k, dae in enumerate(equations.phase_dae(k) for k in range(len(equations.model.phases)))]
        n = len(equations.unknowns)
        w = ca.MX.sym("w", n)
        p = equations.model.symbolic_vector(ca.MX)
        energy = ca.MX.sym("energy")
        out = equations.step_outputs(w, p, energy, lambda k, z0, pk: self.integrators[k](x0=z0, p=pk)["xf"])
        self.output_names = tuple(equations.output_names)
        self.stride = ca.Function("step", [w, p, energy], [out[k] for k in self.output_names], ["w", "p", "energy"],
                                  list(self.output_names))
        self.residual = ca.Function("step_residual", [w, p, energy], [out["residual"]], ["w", "p", "energy"], ["r"])
        J = ca.jacobian(out["residual"], w)
        M = ca.jacobian(out["map_rows"], w)
        self._layout: Dict[str, Any] = {}
        k = 0
        for name in self.output_names:
            size = out[name].numel()
            self._layout[name] = (k, size)
            k += size
        flat = ca.vertcat(*[ca.vec(out[name]) for name in self.output_names])
        self._flat = BufferedFunction(ca.Function("step_flat", [w, p, energy], [flat]))
        self._flat_jacobian = BufferedFunction(ca.Function("step_flat_jacobian", [w, p, energy],
                                                           [ca.vertcat(flat, ca.vec(J), ca.vec(M))]))
        self._n, self._m = n, out["map_rows"].numel()

    def evaluate(self, w: Any, p: Any, energy: float, jacobian: bool = False) -> Dict[str, Any]:
        """Every step quantity numerically (and ``jacobian`` dR/dw, ``map_jacobian`` of the map rows, if asked).

        Raises RuntimeError if CVODES fails.

        Parameters
        ----------
        w, p, energy, jacobian
            The unknowns, the parameter vector, the target energy (J), and whether to add the Jacobians.
        """
        f = self._flat_jacobian if jacobian else self._flat
        v = f(np.asarray(w, float), np.asarray(p, float), float(energy))[0]
        res: Dict[str, Any] = {}
        for name, (k, size) in self._layout.items():
            res[name] = float(v[k]) if size == 1 else v[k:k + size].copy()
        if jacobian:
            k = sum(size for _, size in self._layout.values())
            n, m = self._n, self._m
            res["jacobian"] = v[k:k + n * n].reshape(n, n, order="F")
            res["map_jacobian"] = v[k + n * n:k + n * n + m * n].reshape(m, n, order="F")
        return res

    newton_evaluate = evaluate


@functools.lru_cache(maxsize=None)
def _stride_map(equations: GaitEquations, settings: IntegratorSettings) -> Any:
    """The stride functions of the equations: a :class:`StrideMap` (stance and flight) or, for a model with its
    own phases, a :class:`PhaseMap`."""
    return StrideMap(equations, settings) if isinstance(equations, GaitEquations) else PhaseMap(equations, settings)


def get_stride_map(settings: IntegratorSettings = IntegratorSettings(), *,
                   model: Optional[GaitModel] = None, equations: Optional[GaitEquations] = None) -> StrideMap:
    """The cached :class:`StrideMap` of a model (default the paper's; the damping law is the model's) and integrator settings.

    Parameters
    ----------
    settings : IntegratorSettings
        CVODES tolerances; default ``IntegratorSettings()`` (1e-10).
    model : GaitModel, optional
        The model; default the paper's (:class:`hipslip_casadi.model.HipSlip`).
    equations : GaitEquations, optional
        Gait equations with a non-default speed measure or liftoff rule (it names its model); give at most
        one of ``model`` and ``equations``.
    """
    return _stride_map(equations_for(model, equations), settings)


class CvodesBackend:
    """The CVODES backend of one set of gait equations (their model's damping law included) and :class:`SolverOptions`.

    Parameters
    ----------
    equations : GaitEquations
        The gait equations (and so the model) it solves.
    options : SolverOptions
        The method, tolerances and continuation steps.
    """

    name = "cvodes"

    def __init__(self, equations: GaitEquations, options: SolverOptions) -> None:
        self.equations = equations
        self.options = options
        self.label = options.method
        self.solver_label = options.method
        #: Newton solves a looser ``tolerance`` (a walk's intermediate points) on a coarser integration
        self.quick_intermediate = options.method == "newton"
        #: the reference backend: its gaits are the published ones
        self.reference = True
        self.stride_map = _stride_map(equations, options.integrator)
        coarse = options.integrator
        if coarse.reltol < INTERMEDIATE_INTEGRATOR_TOLERANCE:
            coarse = replace(coarse, reltol=INTERMEDIATE_INTEGRATOR_TOLERANCE,
                             abstol=max(coarse.abstol, INTERMEDIATE_INTEGRATOR_TOLERANCE))
        self._coarse_map = _stride_map(equations, coarse)
        self._memo = EvaluationMemo()
        self._rootfinder: Optional[ca.Function] = None
        self.last_matrix: Optional[np.ndarray] = None
        self._ipopt: Any = None

    @property
    def rootfinder(self) -> ca.Function:
        """The CasADi KINSOL rootfinder ``(w0, (p, speed)) -> w`` (built on first use)."""
        if self._rootfinder is None:
            G = self.stride_map.residual
            n = self.equations.model.size
            w = ca.MX.sym("w", len(self.equations.unknowns))
            pv = ca.MX.sym("pv", n + 1)  # the rootfinder's parameter: (model parameters, speed)
            g = ca.Function("g", [w, pv], [G(w, pv[:n], pv[n])])
            o = self.options
            self._rootfinder = ca.rootfinder("gait", "kinsol", g, {
                "abstol": o.rootfinder_tolerance, "max_iter": o.max_iter, "show_eval_warnings": False,
                "disable_internal_warnings": True})
        return self._rootfinder

    def _check_admissible(self, out: Dict[str, Any], r: Any, w: Any) -> None:
        """InvalidGaitError unless a solution is a gait of its kind: a running one
        (:func:`~hipslip_casadi.gait.check_running`) or, for a phased model, its equations' own check."""
        if isinstance(self.equations, GaitEquations):
            check_running(out, r)
        else:
            self.equations.check_admissible(out, r, w)

    def _stance_flight_only(self, what: str) -> None:
        """ParameterError where the equations are a phased model's: ``what`` is defined for a stance and flight."""
        if not isinstance(self.equations, GaitEquations):
            raise ParameterError(f"{what} is defined for stance-flight gaits; {self.equations.model.name} has "
                                 f"the phases {', '.join(ph.name for ph in self.equations.model.phases)}")

    def _more_iterations(self) -> Remedy:
        """The remedy of a solve that ran out of iterations."""
        return Remedy("raise_max_iter", "SolverOptions.max_iter", self.options.max_iter)

    @property
    def ipopt(self) -> ca.Function:
        """The IPOPT feasibility problem of the gait equations (:func:`.ipopt.ipopt_solver`, built on first use)."""
        if self._ipopt is None:
            self._stance_flight_only("the ipopt method")
            self._ipopt = ipopt_solver(self)
        return self._ipopt

    def solve(self, w0, p, speed, check=True, tolerance=None, matrix=None):
        """One solve from ``w0``; returns (w, residual, status, iterations) or raises GaitNotFoundError.

        With ``check=False`` the running-gait check is left to the verification that follows;
        ``tolerance`` (Newton only) loosens the convergence threshold; ``matrix`` is a first Newton
        matrix (Newton only; the last one is left in :attr:`~hipslip_casadi.gait.backend.GaitBackend.last_matrix`).

        Parameters
        ----------
        w0, p, speed
            The start (tau N m, vx m/s, vy m/s, T_s s), the model's parameter vector (SI units), the target
            speed (m/s).
        check : bool
            Check that the solution is a running gait (default True).
        tolerance : float, optional
            Convergence threshold on the residual's max-norm; None: ``options.rootfinder_tolerance``.
        matrix : ndarray (4, 4), optional
            A first Newton matrix; None: the exact Jacobian at ``w0``.
        """
        try:
            w, r, status, it = self._solve(w0, p, speed, check, tolerance, matrix)
        except GaitNotFoundError as err:
            _log.debug("%s solve failed: %s (best residual %.3g)", self.label, getattr(err, "summary", err),
                       getattr(err, "best_residual", float("nan")))
            raise
        if _log.isEnabledFor(logging.DEBUG):
            _log.debug("%s solve: %s in %s iterations, residual %.3g", self.label, status, it,
                       float(np.abs(r).max()) if r is not None else float("nan"))
        return w, r, status, it

    def _solve(self, w0, p, speed, check, tolerance, matrix):
        """:meth:`solve`'s work (without its debug line)."""
        self.last_matrix = None
        p = np.asarray(p, float)
        if self.options.method == "kinsol":
            return self._solve_kinsol(w0, p, speed, check)
        # one capture of CasADi's diagnostics around the whole solve (not one per evaluation)
        with captured_stderr():
            if self.options.method == "ipopt":
                w, status, it = ipopt_solve(self.ipopt, w0, p, speed)
                out = self._evaluate(w, p, speed)
            else:
                # an intermediate point of a walk (a looser tolerance): on the coarser integration first
                loose = tolerance is not None and tolerance >= 100 * INTERMEDIATE_INTEGRATOR_TOLERANCE
                tol = max(self.options.rootfinder_tolerance, tolerance or 0.0)
                for coarse in ((True, False) if loose else (False,)):
                    try:
                        w, out, status, it = broyden_newton(self._newton_evaluate(p, speed, coarse), w0,
                                                            tolerance=tol,
                                                            residual_tolerance=max(self.options.residual_tolerance,
                                                                                   tol),
                                                            max_iter=self.options.max_iter,
                                                            B0=matrix if coarse or not loose else None)
                        break
                    except NonConvergenceError:
                        if not coarse:
                            raise
                self.last_matrix = out.get("broyden_matrix")
        r = np.asarray(out["residual"], float)
        if not np.all(np.isfinite(r)):
            raise ResidualNaNError(f"the residual is NaN at the {self.label} solution (status {status})")
        if check:
            # a continuation must not wander onto non-physical solutions of the equations
            self._check_admissible(out, r, w)
        return w, r, status, it

    def _solve_kinsol(self, w0, p, speed, check):
        try:
            with captured_stderr() as captured:
                w = np.array(self.rootfinder(np.asarray(w0, float), np.r_[p, speed]), float).ravel()
        except RuntimeError as err:
            raise NonConvergenceError(
                f"the kinsol rootfinder failed: {failure_reason(str(err), ''.join(captured))}"
            ) from None
        stats = self.rootfinder.stats()
        status = str(stats.get("return_status", "unknown"))
        it = stats.get("iter_count")
        if not np.all(np.isfinite(w)):
            raise ResidualNaNError(f"the kinsol rootfinder returned a non-finite point (status {status})")
        if not check:
            if not stats.get("success", False):
                raise NonConvergenceError(f"the kinsol rootfinder did not converge (status {status})",
                                          remedy=self._more_iterations())
            return w, None, status, it
        try:
            out = self.evaluate(w, p, speed)
        except ResidualNaNError:
            raise NonConvergenceError("the stance integration failed at the rootfinder's solution") from None
        r = np.asarray(out["residual"], float)
        if not np.all(np.isfinite(r)):
            raise ResidualNaNError(f"the residual is NaN at the rootfinder's solution (status {status})")
        # a continuation must not wander onto non-physical solutions of the equations
        self._check_admissible(out, r, w)
        if not stats.get("success", False):
            raise NonConvergenceError(
                f"the kinsol rootfinder did not converge (status {status})", remedy=self._more_iterations(),
                best_residual=float(np.abs(r).max()),
            )
        return w, r, status, it

    def evaluate(self, w, p, speed, jacobian=False, residual_only=False):
        """The stride quantities at ``w`` (and ``jacobian``), memoised by the exact point.

        ``residual_only``: the lean evaluation (``residual``, ``flight_time``, ``clearance``, and
        ``jacobian`` if asked), not memoised.

        The stride is a deterministic function of (w, p, speed): the last full evaluations
        (with the Jacobian) are kept by an :class:`~hipslip_casadi.backends.EvaluationMemo`
        (their arrays read-only), so the verification and the next warm start reuse what a
        solve computed.

        ``w`` is (tau N m, vx m/s, vy m/s, T_s s), ``p`` the model's parameter vector (SI units),
        ``speed`` the target speed (m/s); ``jacobian`` (default False) adds dR/dw.
        """
        if jacobian and not residual_only:
            hit = self._memo.get(self._memo.key(w, p, speed))
            if hit is not None:
                return hit
        with captured_stderr():
            if residual_only:
                return self._newton_evaluate(np.asarray(p, float), speed)(np.asarray(w, float), jacobian)
            return self._evaluate(w, p, speed, jacobian)

    def _newton_evaluate(self, p, speed, coarse=False):
        """``(w, jacobian) -> dict``: the lean evaluation Newton's method iterates on (see :class:`StrideMap`)."""
        stride_map = self._coarse_map if coarse else self.stride_map

        def evaluate(w, jacobian):
            try:
                if jacobian and stride_map is not self._coarse_map:
                    # far from convergence a Newton matrix from the coarser integration serves as well
                    # (and costs less); near it, the residual must be this integration's
                    out = self._coarse_map.newton_evaluate(w, p, speed, True)
                    r = out["residual"]
                    if np.all(np.isfinite(r)) and np.abs(r).max() > COARSE_JACOBIAN_ABOVE:
                        return out
                return stride_map.newton_evaluate(w, p, speed, jacobian)
            except RuntimeError:
                raise ResidualNaNError("the stance integration failed at a trial point (stance time or velocity "
                                       "far from a gait)") from None
        return evaluate

    def _evaluate(self, w, p, speed, jacobian=False):
        """:meth:`evaluate` without capturing CasADi's diagnostics (the caller does)."""
        key = self._memo.key(w, p, speed)
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        try:
            out = self.stride_map.evaluate(np.asarray(w, float).ravel(), np.asarray(p, float).ravel(), speed,
                                           jacobian=jacobian)
        except RuntimeError:
            raise ResidualNaNError("the stance integration failed at the candidate gait") from None
        if jacobian:  # copies: the stride map's arrays may be its buffers
            return self._memo.put(key, {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in out.items()})
        return out

    def clear_cache(self) -> None:
        """Forget the memoised evaluations (a benchmark that repeats a sequence times it afresh)."""
        self._memo.clear()

    def polish(self, params: Parameters, speed: float, w: np.ndarray
               ) -> Tuple["CvodesBackend", np.ndarray, str, Optional[int]]:
        """The residual is limited by CVODES's noise (the rootfinder stagnated a few 1e-9 away): one solve with a
        100x tighter integrator, which also verifies the result.

        Parameters
        ----------
        params, speed, w
            As in :meth:`hipslip_casadi.backends.GaitBackend.polish`.
        """
        tight = _backend(self.equations,
                         replace(self.options, integrator=self.options.integrator.tighter()))
        w, _, status, it = tight.solve(w, self.equations.model.vector(params), speed, check=False)
        return tight, w, f"{status} (polished with integrator reltol {tight.options.integrator.reltol:g})", it

    def model_check(self, params: Parameters, speed: float, w: np.ndarray, out: Dict[str, Any]) -> ModelCheck:
        """The check under the model's rules: :func:`~hipslip_casadi.gait.check_model_rules` (CVODES at 1e-12).

        Parameters
        ----------
        params, speed, w, out
            As in :meth:`hipslip_casadi.backends.GaitBackend.model_check`; the check integrates anew, and
            compares the work quadratures of ``out`` with its own (``stride`` of the check).
        """
        o = self.options
        if not isinstance(self.equations, GaitEquations):  # a model with its own phases checks them itself
            return self.equations.model_check(params, speed, w, o)
        return check_model_rules(params, speed, w, equations=self.equations, verify_points=o.verify_points,
                                 model_tolerance=o.model_tolerance, liftoff_tolerance=o.liftoff_tolerance,
                                 stride=out)


    def stance_trajectory(self, w: Any, p: Any, n: int = 200) -> Dict[str, np.ndarray]:
        """The stance on ``n + 1`` uniform times (:meth:`StrideMap.stance_trajectory` of this integration).

        Parameters
        ----------
        w, p, n
            As in :meth:`hipslip_casadi.gait.GaitBackend.stance_trajectory`.
        """
        self._stance_flight_only("the stance trajectory")
        with captured_stderr():
            return self.stride_map.stance_trajectory(w, p, n)

    def locate_liftoff(self, tau: float, vx: float, vy: float, p: Any, search: LiftoffSearch
                       ) -> Tuple[float, Dict[str, Any]]:
        """The first-zero liftoff of a free stance (:func:`~hipslip_casadi.gait.liftoff.first_liftoff`),
        the stance integrated by CVODES in chunks of ``search.points`` grid times.

        Parameters
        ----------
        tau, vx, vy, p, search
            As in :meth:`hipslip_casadi.gait.GaitBackend.locate_liftoff`.
        """
        self._stance_flight_only("the first-zero liftoff of a free stance")
        chunk = self.stride_map.chunk_function(search.points)
        point = self.stride_map.point

        def run(z, tau, duration, p):
            with captured_stderr():
                Z, F = chunk(z, tau, duration, p)
            return np.array(Z, float), np.array(F, float).ravel()

        def evaluate(w):
            with captured_stderr():
                return self.stride_map.evaluate(w, p, 0.0)

        def force(z, tau, p):
            out = point(z, tau, p)
            return float(out[0]), float(out[1])

        return first_liftoff(self.equations, run, evaluate, force, tau, vx, vy, p, search)

    def prepare(self) -> None:
        """Nothing to build ahead: the CasADi functions are built with the backend."""

    def residual_function(self) -> ca.Function:
        """The CVODES gait equations ``(w, p, speed) -> r`` (:attr:`StrideMap.residual`), differentiable."""
        return self.stride_map.residual

    def stride_function(self) -> ca.Function:
        """The CVODES stride ``(w, p, speed) -> STRIDE_OUTPUTS`` (:attr:`StrideMap.stride`), differentiable."""
        return self.stride_map.stride


def failure_reason(message: str, captured: str) -> str:
    """A one-line reason from CasADi's exception text and the captured C-level diagnostics."""
    text = message + "\n" + captured
    if "not-a-number" in text or "NaN detected" in text:
        return "the residual became NaN during the iterations (a trial stride never returned to touchdown height)"
    if "CV_TOO_MUCH_WORK" in text or "CV_CONV_FAILURE" in text or "CV_ERR_FAILURE" in text:
        return "the stance integration failed at a trial point (stance time or velocity far from a gait)"
    for flag in ("KIN_LINESEARCH_NONCONV", "KIN_MAXITER_REACHED", "KIN_MXNEWT_5X_EXCEEDED", "KIN_LSETUP_FAIL",
                 "KIN_LSOLVE_FAIL", "KIN_SYSFUNC_FAIL", "KIN_LINESEARCH_BCFAIL"):
        if flag in text:
            return f"KINSOL stopped with {flag}"
    last = [ln.strip() for ln in message.strip().splitlines() if ln.strip()]
    return (last[-1] if last else "unknown error")[:200]


@functools.lru_cache(maxsize=None)
def _backend(equations: GaitEquations, options: SolverOptions) -> CvodesBackend:
    return CvodesBackend(equations, options)


def cvodes_backend(options: Optional[SolverOptions] = None, *,
                   model: Optional[GaitModel] = None, equations: Optional[GaitEquations] = None) -> CvodesBackend:
    """The cached CVODES backend of a model (default the paper's) or gait equations (the damping law is the model's) and options.

    Parameters
    ----------
    options : SolverOptions, optional
        Default ``SolverOptions()``.
    model : GaitModel, optional
        The model; default the paper's (:class:`hipslip_casadi.model.HipSlip`).
    equations : GaitEquations, optional
        Gait equations with a non-default speed measure or liftoff rule; give at most one of ``model`` and
        ``equations``.
    """
    options = SolverOptions() if options is None else check_instance("options", options, SolverOptions)
    return _backend(equations_for(model, equations), options)


def solve_gait(params: Optional[Parameters] = None, speed: float = 3.0, *, initial_guess: Any = None,
               options: Optional[SolverOptions] = None, model: Optional[GaitModel] = None,
               equations: Optional[GaitEquations] = None) -> GaitResult:
    """:func:`hipslip_casadi.solve_gait` on the CVODES backend (kept for its callers; the one door is that).

    Parameters
    ----------
    params, speed, initial_guess, options, model, equations
        As in :func:`hipslip_casadi.solve_gait` (``options`` a :class:`SolverOptions`).
    """
    from . import solve_gait as solve_any

    return solve_any(params, speed, initial_guess=initial_guess, options=options, model=model, equations=equations,
                     backend="cvodes")


def verify_gait(params: Parameters, speed: float, unknowns: Any, *, options: Optional[SolverOptions] = None,
                model: Optional[GaitModel] = None, equations: Optional[GaitEquations] = None,
                status: str = "unverified", iterations: Optional[int] = None, steps: int = 0,
                t_start: Optional[float] = None) -> GaitResult:
    """:func:`hipslip_casadi.verify_gait` on the CVODES backend (kept for its callers; the one door is that).

    Parameters
    ----------
    params, speed, unknowns, options, model, equations, status, iterations, steps, t_start
        As in :func:`hipslip_casadi.verify_gait` (``options`` a :class:`SolverOptions`).
    """
    from . import verify_gait as verify_any

    return verify_any(params, speed, unknowns, options=options, model=model, equations=equations, status=status,
                      iterations=iterations, steps=steps, t_start=t_start, backend="cvodes")
