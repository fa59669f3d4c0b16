"""The compiled backend of a model with its own phases (spring-mass walking): statement, code and solver.

The statement: every phase of :class:`~hipslip_casadi.gait.WalkingEquations` integrated over its scaled time by
``steps`` fixed steps of the 6th-order Runge-Kutta method of :func:`hipslip_casadi.gait.runge_kutta.rk6_step`
(one CasADi step function, ``mapaccum``'d: one loop in the generated C), chained by the equations' own
:meth:`~hipslip_casadi.gait.WalkingEquations.step_outputs` (the backend integrates, the equations say the rest);
Newton's Jacobian and the return map's by CasADi's forward derivatives of that discrete map (exact for it). The
code: generated once, compiled and cached on disk by :func:`.build.load_library` (the same checks as the
compiled backend's own library). The solve: the package's Newton
(:func:`~hipslip_casadi.backends.quasi_newton.broyden_newton`) on the compiled residual and Jacobian, through the
shared continuation. The check under the
model's rules is the equations' own (:func:`~hipslip_casadi.gait.check_walking_rules`: each phase re-simulated by
CVODES at 1e-12 with its event located), so a compiled walking gait is verified by another discretisation than
the one that solved it, as a compiled running gait is.
"""

from __future__ import annotations

import functools
import time
from typing import Any, Dict, Optional, Tuple

import casadi as ca
import numpy as np

from ...exceptions import CompilationError, ParameterError
from ...gait import WalkingEquations
from ...gait.backend import EvaluationMemo
from ...gait.runge_kutta import rk6_step
from ...parameters import Parameters
from ..quasi_newton import broyden_newton
from .build import cache_dir, load_library
from .options import FastOptions
from .statement import function_suffix

__all__ = ["CompiledPhaseBackend", "phase_functions"]


def _phase_step(equations: WalkingEquations, k: int, steps: int) -> ca.Function:
    """One RK6 step of phase ``k`` in its scaled time: ``(z, u = (T_k, d, p)) -> z_next`` (SX)."""
    dae = equations.phase_dae(k)
    f = ca.Function("phase", [dae["x"], dae["p"]], [dae["ode"]])
    z, u = ca.SX.sym("z", 4), ca.SX.sym("u", dae["p"].numel())
    z_next = rk6_step(lambda y, t: f(y, u), z, 0.0, 1.0 / steps)
    return ca.Function(f"hipslip_rk6_phase{k}_{function_suffix(equations, steps)}", [z, u], [z_next])


@functools.lru_cache(maxsize=16)
def phase_functions(equations: WalkingEquations, steps: int) -> Tuple[ca.Function, ca.Function]:
    """``(newton, details)``: ``(w, p, energy) -> (r, J)`` and ``-> (flat step outputs, J, map Jacobian)`` (MX).

    Parameters
    ----------
    equations : WalkingEquations
    steps : int
        Fixed Runge-Kutta steps a phase.
    """
    n = len(equations.unknowns)
    w = ca.MX.sym("w", n)
    p = equations.model.symbolic_vector(ca.MX)
    energy = ca.MX.sym("energy")
    stepped = [_phase_step(equations, k, steps).mapaccum(f"hipslip_phase{k}_{function_suffix(equations, steps)}",
                                                         steps)
               for k in range(len(equations.model.phases))]
    out = equations.step_outputs(w, p, energy, lambda k, z0, pk: stepped[k](z0, pk)[:, -1])
    r = out["residual"]
    J = ca.densify(ca.jacobian(r, w))
    M = ca.densify(ca.jacobian(out["map_rows"], w))
    flat = ca.vertcat(*[ca.vec(out[name]) for name in equations.output_names])
    suffix = function_suffix(equations, steps)
    newton = ca.Function(f"hipslip_walk_newton_{suffix}", [w, p, energy], [r, J], ["w", "p", "energy"], ["r", "J"])
    details = ca.Function(f"hipslip_walk_details_{suffix}", [w, p, energy], [flat, J, M], ["w", "p", "energy"],
                          ["flat", "J", "M"])
    return newton, details


@functools.lru_cache(maxsize=None)
def _library(equations: WalkingEquations, steps: int, folder: Any, compiler: str, optimization: str):
    newton, details = phase_functions(equations, steps)
    try:
        cg = ca.CodeGenerator(f"hipslip_walk_{function_suffix(equations, steps)}.c",
                              {"with_header": False, "verbose": False})
        cg.add(newton)
        cg.add(details)
        source = cg.dump()
    except RuntimeError as err:  # pragma: no cover - CasADi failure
        raise CompilationError(f"CasADi code generation of the phased step failed: {err}") from None
    _, built, functions = load_library(source, f"hipslip_walk_{function_suffix(equations, steps)}",
                                       [newton.name(), details.name()], equations, steps, folder, compiler,
                                       optimization)
    return functions


class CompiledPhaseBackend:
    """The compiled backend of a phased model's equations and :class:`FastOptions` (see the module docstring).

    Parameters
    ----------
    equations : WalkingEquations
    options : FastOptions
        Its ``steps`` (a phase), compiler, cache folder, Newton iterations and acceptance thresholds.
    """

    name = "compiled"
    label = "the compiled Newton"
    solver_label = "compiled"
    #: its Newton solves every point to its own tolerance
    quick_intermediate = False
    #: a fast path: the CVODES backend is the reference
    reference = False

    def __init__(self, equations: WalkingEquations, options: FastOptions) -> None:
        self.equations = equations
        self.options = options
        self.last_matrix: Optional[np.ndarray] = None
        t0 = time.perf_counter()
        self._newton, self._details = _library(equations, options.steps, cache_dir(options), options.compiler,
                                               options.optimization)
        self.build_time = time.perf_counter() - t0
        self._symbolic = phase_functions(equations, options.steps)
        self._layout: Dict[str, Tuple[int, int]] = {}
        k = 0
        sizes = self._sizes()
        for name in equations.output_names:
            self._layout[name] = (k, sizes[name])
            k += sizes[name]
        self._memo = EvaluationMemo()

    def _sizes(self) -> Dict[str, int]:
        w = ca.MX.sym("w", len(self.equations.unknowns))
        p = self.equations.model.symbolic_vector(ca.MX)
        out = self.equations.step_outputs(w, p, ca.MX.sym("e"), lambda k, z0, pk: z0)
        return {name: int(out[name].numel()) for name in self.equations.output_names}

    def _evaluate(self, w: Any, p: Any, energy: float, details: bool) -> Dict[str, Any]:
        args = (np.asarray(w, float), np.asarray(p, float), float(energy))
        if not details:
            r, J = self._newton(*args)
            return {"residual": np.array(r, float).ravel(), "jacobian": np.array(J, float)}
        flat, J, M = (np.array(v, float) for v in self._details(*args))
        flat = flat.ravel()
        res: Dict[str, Any] = {name: float(flat[k]) if size == 1 else flat[k:k + size].copy()
                               for name, (k, size) in self._layout.items()}
        res["jacobian"], res["map_jacobian"] = J, M
        return res

    def solve(self, w0, p, speed, check=True, tolerance=None, matrix=None):
        """One Newton solve from ``w0`` on the compiled step: ``(w, residual, status, iterations)``.

        Parameters
        ----------
        w0, p, speed, check
            As in :meth:`hipslip_casadi.gait.GaitBackend.solve` (the unknowns of the walking equations, the
            parameter vector, the target energy in J, whether to check the solution walks).
        tolerance, matrix
            Ignored: this Newton solves to ``options.newton_tolerance`` from an exact Jacobian.
        """
        w, out, status, it = broyden_newton(lambda x, jac: self._evaluate(x, p, speed, details=False),
                                            w0, tolerance=self.options.newton_tolerance,
                                            residual_tolerance=self.options.residual_tolerance,
                                            max_iter=self.options.max_iter, what=self.label)
        r = np.asarray(out["residual"], float)
        if check:
            self.equations.check_admissible(self._evaluate(w, p, speed, details=True), r, w)
        return w, r, status, it

    def evaluate(self, w, p, speed, jacobian=False, residual_only=False):
        """Every step quantity with ``jacobian`` (memoised by the exact point), else the residual and Jacobian.

        Parameters
        ----------
        w, p, speed, jacobian, residual_only
            As in :meth:`hipslip_casadi.gait.GaitBackend.evaluate`.
        """
        if residual_only or not jacobian:
            return self._evaluate(w, p, speed, details=False)
        key = self._memo.key(w, p, speed)
        hit = self._memo.get(key)
        return hit if hit is not None else self._memo.put(key, self._evaluate(w, p, speed, details=True))

    def clear_cache(self) -> None:
        """Forget the memoised evaluations."""
        self._memo.clear()

    def polish(self, params: Parameters, speed: float, w: np.ndarray) -> None:
        """None: the compiled residual is its own discretisation's, solved to round-off (no polish).

        Parameters
        ----------
        params, speed, w
            As in :meth:`hipslip_casadi.gait.GaitBackend.polish`.
        """
        return None

    def model_check(self, params: Parameters, speed: float, w: np.ndarray, out: Dict[str, Any]) -> Any:
        """The equations' check under the model's rules (CVODES, each event located: another discretisation).

        Parameters
        ----------
        params, speed, w, out
            As in :meth:`hipslip_casadi.gait.GaitBackend.model_check`.
        """
        return self.equations.model_check(params, speed, w, self.options)

    def stance_trajectory(self, w: Any, p: Any, n: int = 200) -> Dict[str, np.ndarray]:
        """Not defined for a phased model (ParameterError).

        Parameters
        ----------
        w, p, n
            As in :meth:`hipslip_casadi.gait.GaitBackend.stance_trajectory`.
        """
        raise ParameterError(f"the stance trajectory is defined for stance-flight gaits, not "
                             f"{self.equations.model.name}'s phases")

    def locate_liftoff(self, tau: float, vx: float, vy: float, p: Any, search: Any) -> Tuple[float, Dict[str, Any]]:
        """Not defined for a phased model (ParameterError).

        Parameters
        ----------
        tau, vx, vy, p, search
            As in :meth:`hipslip_casadi.gait.GaitBackend.locate_liftoff`.
        """
        raise ParameterError(f"the first-zero liftoff of a free stance is defined for stance-flight gaits, not "
                             f"{self.equations.model.name}'s phases")

    def prepare(self) -> None:
        """Nothing: the library was built or loaded when the backend was made."""

    def residual_function(self) -> Any:
        """The residual ``(w, p, energy) -> r`` as the symbolic (MX) function of the same discrete step."""
        newton = self._symbolic[0]
        w, p, e = (ca.MX.sym(n, newton.size1_in(i)) for i, n in enumerate(("w", "p", "energy")))
        return ca.Function("walk_residual", [w, p, e], [newton(w, p, e)[0]], ["w", "p", "speed"], ["r"])

    def stride_function(self) -> Any:
        """The step's outputs as the symbolic function of the same discrete step (flat, then the Jacobians)."""
        return self._symbolic[1]
