"""The batched backend: the compiled backend's gait equations on many points at once, each gait verified as one.

A batch of points (a chunk of a line, :func:`solve_line`) is solved by Newton's method on arrays
(:mod:`.lanes`) over the compiled statement mapped over lanes (:mod:`.mapped`), and verified in array form
(:meth:`BatchedBackend.evaluate_lanes`, :meth:`BatchedBackend.model_check_lanes`); a single gait is a batch of
one, whose iterates are the compiled Newton's (:meth:`BatchedBackend.solve` runs that), so
``solve_gait(p, 3.0, backend="batched")`` runs the shared continuation and verification on the compiled gait. Everything else is the compiled backend's, of the same options
(:class:`~hipslip_casadi.backends.compiled.CompiledBackend`): the stride quantities of the verification, its
check under the model's own rules (step doubling in compiled code, the dense first-zero check, the CVODES
re-simulation for thin margins), the stance trajectory and the free liftoff. Every gait it returns is
verified as a compiled gait is; its results record ``solver == "batched"``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ...gait import GaitEquations, GaitResult, ModelCheck, check_running
from ...gait.equations import equations_for
from ...gait.liftoff import LiftoffSearch
from ...model import GaitModel
from ...parameters import Parameters
from ...validation import check_instance, check_int
from ...exceptions import GaitNotFoundError
from ..compiled.backend import CompiledBackend, compiled_backend
from ..compiled.check import step_doubling_of
from ..compiled.options import FastOptions
from .lanes import newton_lanes
from .line import LineSolution
from .line import solve_line as _solve_line
from .line import solve_lines as _solve_lines
from .mapped import MappedFunctions, mapped_functions

__all__ = ["BatchedOptions", "BatchedBackend", "batched_backend", "solve_line"]


def _fast_fields(options: FastOptions) -> Dict[str, Any]:
    """The fields of FastOptions of ``options``, by name."""
    return {f.name: getattr(options, f.name) for f in fields(FastOptions)}


@dataclass(frozen=True)
class BatchedOptions(FastOptions):
    """The batched backend's options: those of :class:`~hipslip_casadi.backends.compiled.FastOptions` (the
    compiled code, its Newton and the acceptance thresholds) and the lanes of a batch.

    Parameters
    ----------
    lanes : int
        Points solved at once, in [1, 1024]: the chunk length of a line (its lanes are evaluated in mapped
        calls of up to :data:`~.mapped.WIDEST`); default 16.
    simd : bool
        Default True: the lanes' Newton and residual functions in SIMD registers (:mod:`hipslip_casadi.backends.compiled.simd`: the
        compiled backend's values bit for bit, about a quarter of the cost a lane) where the compiler builds
        them, else (a warning) the mapped scalar code; False: the mapped scalar code.
    steps, newton_tolerance, max_iter, cache_dir, compiler, optimization, residual_tolerance, model_tolerance, liftoff_tolerance, verify_points, continuation_step, min_continuation_step, max_continuation_steps
        As in :class:`~hipslip_casadi.backends.compiled.FastOptions` (meaning, ranges and defaults there).

    Raises
    ------
    ParameterError
        A value outside its range (the message names it).
    """

    backend_name: ClassVar[Optional[str]] = "batched"

    lanes: int = 16
    simd: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("lanes", self.lanes, 1, 1024)
        check_instance("simd", self.simd, bool)

    def compiled_options(self) -> FastOptions:
        """The same options without the lanes: those of the compiled backend this one verifies with."""
        return FastOptions(**_fast_fields(self))


class BatchedBackend:
    """The batched backend of one set of gait equations (their model's damping law included) and :class:`BatchedOptions`.

    Made (and cached) by :func:`batched_backend`; building it compiles or loads the mapped library and the
    compiled backend's.

    Parameters
    ----------
    equations : GaitEquations
        The gait equations (and so the model) it solves (as the compiled backend's).
    options : BatchedOptions
        The compiled code and Newton settings, the acceptance thresholds, continuation steps and lanes.
    """

    name = "batched"
    label = "the batched Newton"
    solver_label = "batched"
    #: its Newton always converges to its own tolerance, as the compiled one
    quick_intermediate = False
    #: a fast path: the CVODES backend is the reference
    reference = False
    #: no Newton matrix is handed on between solves
    last_matrix = None

    def __init__(self, equations: GaitEquations, options: BatchedOptions) -> None:
        self.equations = equations
        self.options = options
        #: the compiled backend of the same code and thresholds: the verification's evaluation and model check
        self.compiled: CompiledBackend = compiled_backend(options.compiled_options(),
                                                          equations=equations)
        self.mapped: MappedFunctions = mapped_functions(equations, options, simd=options.simd)

    def solve(self, w0: Any, p: Any, speed: float, check: bool = True, tolerance: Optional[float] = None
              ) -> Tuple[np.ndarray, np.ndarray, str, int]:
        """One solve from ``w0``: the compiled backend's Newton, ``(w, residual, status, iterations)``.

        A lane of :func:`~.lanes.newton_lanes` takes the compiled Newton's iterates from the same start, bit for
        bit (``tests/test_batched_backend.py``), so a batch of one is the compiled Newton's solve; that is run
        here because one lane through the lanes' loop costs about three times as much (its array bookkeeping, a
        SIMD register of four lanes for one).

        Raises NonConvergenceError or ResidualNaNError and, with ``check``, InvalidGaitError.

        Parameters
        ----------
        w0, p, speed, check
            As in :meth:`hipslip_casadi.gait.GaitBackend.solve`: the start (tau N m, vx m/s, vy m/s, T_s s),
            the model's parameter vector (SI units), the target speed (m/s), and whether to check the solution
            is a running gait (default True).
        tolerance : float, optional
            Ignored, as by the compiled backend (its Newton converges to ``options.newton_tolerance``).
        """
        return self.compiled.solve(w0, p, speed, check=check, tolerance=tolerance)

    def solve_line(self, params_list: Sequence[Parameters], speed: Any = 3.0, start_guess: Any = None,
                   before: Optional[GaitResult] = None) -> LineSolution:
        """A line of gaits in lock step, each verified (:func:`~.line.solve_line`).

        Parameters
        ----------
        params_list : sequence of Parameters
            The points in the line's order (neighbours next to each other).
        speed : float or sequence of float
            The target speed (m/s) of every point, or one for each; default 3.
        start_guess : None, GaitResult or GaitGuess
            Where the first point's solve starts; default None: the model's reference gait.
        before : GaitResult, optional
            A verified gait just before the line, continued from (:func:`~.line.solve_line`); default None.
        """
        return _solve_line(self, params_list, speed, start_guess, before)

    def solve_lines(self, lines: Sequence[Sequence[Parameters]], speed: Any = 3.0, start_guess: Any = None,
                    before: Optional[Sequence[Optional[GaitResult]]] = None,
                    speeds: Optional[Sequence[Any]] = None) -> Tuple[LineSolution, ...]:
        """Several lines of gaits in lock step, each round one batch of every line's next chunk
        (:func:`~.line.solve_lines`).

        Parameters
        ----------
        lines : sequence
            The lines (each a sequence of Parameters), each in its order.
        speed : float or sequence of float
            The target speed (m/s) of every point, or one for each point of a line; default 3.
        start_guess : None, GaitResult or GaitGuess
            Where each line's first solve starts; default None: the model's reference gait.
        before : sequence of GaitResult or None, optional
            Each line's verified gait just before it, or None (:func:`~.line.solve_lines`); default None.
        speeds : sequence, optional
            Each line's speed (one, or one for each of its points) instead of ``speed`` (:func:`~.line.solve_lines`);
            default None.
        """
        return _solve_lines(self, lines, speed, start_guess, before, speeds)

    def evaluate(self, w: Any, p: Any, speed: float, jacobian: bool = False, residual_only: bool = False
                 ) -> Dict[str, Any]:
        """The compiled backend's evaluation (:meth:`~hipslip_casadi.backends.compiled.CompiledBackend.evaluate`).

        Parameters
        ----------
        w, p, speed, jacobian, residual_only
            As in :meth:`hipslip_casadi.gait.GaitBackend.evaluate`.
        """
        return self.compiled.evaluate(w, p, speed, jacobian=jacobian, residual_only=residual_only)

    def solve_lanes(self, W0: np.ndarray, P: np.ndarray, S: np.ndarray, check: bool = True,
                    tolerance: Optional[float] = None) -> List[Any]:
        """:meth:`solve` from ``n`` starts in lock step (:func:`~.lanes.newton_lanes`: each lane the compiled
        Newton's iterates from its start, and its errors word for word; with ``check`` the converged lanes'
        running-gait check on one mapped evaluation): a lane's ``(w, residual, status, iterations)`` or its
        GaitNotFoundError, each what :meth:`solve` gives it alone.

        Parameters
        ----------
        W0, P, S : ndarray
            The lanes' starts (n, 4), parameter vectors (n, model size) and speeds (n,).
        check, tolerance
            As in :meth:`solve`.
        """
        P = np.asarray(P, float)
        S = np.asarray(S, float)
        sol = newton_lanes(self.mapped, W0, P, S, self.compiled.options, tried=False)
        out: List[Any] = [err if err is not None else (sol.w[i].copy(), sol.r[i].copy(), sol.status[i],
                                                       int(sol.iterations[i]))
                          for i, err in enumerate(sol.errors)]
        done = [i for i, err in enumerate(sol.errors) if err is None]
        if check and done:
            for i, ev in zip(done, self.evaluate_lanes(sol.w[done], P[done], S[done])):
                try:
                    check_running(ev, sol.r[i])
                except GaitNotFoundError as err:
                    out[i] = err
        return out

    def residual_lanes(self, W: np.ndarray, P: np.ndarray, S: np.ndarray) -> np.ndarray:
        """The residuals (n, 4) of :meth:`evaluate` with ``residual_only`` at ``n`` lanes: one mapped call.

        Parameters
        ----------
        W, P, S : ndarray
            The lanes' unknowns (n, 4), parameter vectors (n, model size) and speeds (n,).
        """
        return self.mapped.residual(np.asarray(W, float), np.asarray(P, float), np.asarray(S, float))

    def evaluate_lanes(self, W: np.ndarray, P: np.ndarray, S: np.ndarray) -> List[Dict[str, Any]]:
        """:meth:`evaluate` with the Jacobian of ``n`` lanes (the verification's, :func:`~hipslip_casadi.gait.verify_lanes`):
        every lane's stride quantities by one call of the mapped details (:meth:`~.mapped.MappedFunctions.details`),
        each lane's dict that of the compiled backend's evaluation bit for bit (floats, new arrays, the Jacobian
        4 x 4); lane by lane by the compiled backend where the lanes' verification is not built.

        Parameters
        ----------
        W, P, S : ndarray
            The lanes' unknowns (n, 4), parameter vectors (n, model size) and speeds (n,).
        """
        if not self.mapped.verifies:
            return [self.evaluate(w, p, s, jacobian=True) for w, p, s in zip(W, P, np.asarray(S).tolist())]
        arrays = self.mapped.details(W, P, S)
        scalars = [name for name, a in arrays.items() if a.shape[1] == 1 and name != "jacobian"]
        lists = {name: arrays[name][:, 0].tolist() for name in scalars}
        jacobians = arrays["jacobian"].reshape(-1, 4, 4).transpose(0, 2, 1)  # column order, as the compiled one
        vectors = [name for name in arrays if name not in scalars and name != "jacobian"]
        return [{**{name: arrays[name][i].copy() for name in vectors}, **{name: lists[name][i] for name in scalars},
                 "jacobian": jacobians[i].copy()} for i in range(len(W))]

    def model_check_lanes(self, params_list: Sequence[Parameters], speeds: np.ndarray, W: np.ndarray,
                          outs: Sequence[Dict[str, Any]], P: np.ndarray) -> List[Any]:
        """:meth:`model_check` of ``n`` lanes (the verification's, :func:`~hipslip_casadi.gait.verify_lanes`): the
        step doubling of every lane by one call of the mapped comparison
        (:meth:`~.mapped.MappedFunctions.step_doubling`), then each lane decided as the compiled backend decides
        it (:meth:`~hipslip_casadi.backends.compiled.CompiledBackend.model_check_from`: the comparison's
        verdict, else the CVODES re-simulation); lane by lane by the compiled backend where the lanes'
        verification is not built. A lane's ModelCheck, or the GaitNotFoundError that rejects it.

        Parameters
        ----------
        params_list, speeds, W, outs, P
            Each lane's parameters, target speed (m/s), candidate (n, 4), :meth:`evaluate_lanes` quantities and
            parameter vector (n, model size).
        """
        doublings: List[Any] = [None] * len(W)  # None: the compiled backend's own step doubling, lane by lane
        if self.mapped.verifies:
            D = self.mapped.step_doubling(
                W, P, np.asarray(speeds, float), np.array([out["residual"][:3] for out in outs]),
                np.array([out["node_liftoff_force"] for out in outs]),
                np.array([p.mass * p.gravity for p in params_list]))
            doublings = [step_doubling_of(row) for row in D]
        checks: List[Any] = []
        for params, speed, w, out, doubling in zip(params_list, speeds, W, outs, doublings):
            try:
                checks.append(self.compiled.model_check(params, speed, w, out) if doubling is None
                              else self.compiled.model_check_from(params, speed, w, out, doubling))
            except GaitNotFoundError as err:
                checks.append(err)
        return checks

    def polish(self, params: Parameters, speed: float, w: np.ndarray) -> Any:
        """The compiled backend's (None: a fixed-step stance has no integrator noise to polish away).

        Parameters
        ----------
        params, speed, w
            As in :meth:`hipslip_casadi.gait.GaitBackend.polish`.
        """
        return self.compiled.polish(params, speed, w)

    def model_check(self, params: Parameters, speed: float, w: np.ndarray, out: Dict[str, Any]) -> ModelCheck:
        """The compiled backend's check under the model's own rules (step doubling, else the CVODES re-simulation).

        Parameters
        ----------
        params, speed, w, out
            As in :meth:`hipslip_casadi.gait.GaitBackend.model_check`.
        """
        return self.compiled.model_check(params, speed, w, out)

    def stance_trajectory(self, w: Any, p: Any, n: int = 200) -> Dict[str, np.ndarray]:
        """The compiled backend's (the continuous stance of the reference).

        Parameters
        ----------
        w, p, n
            As in :meth:`hipslip_casadi.gait.GaitBackend.stance_trajectory`.
        """
        return self.compiled.stance_trajectory(w, p, n)

    def locate_liftoff(self, tau: float, vx: float, vy: float, p: Any, search: LiftoffSearch
                       ) -> Tuple[float, Dict[str, Any]]:
        """The compiled backend's (the free stance of the reference).

        Parameters
        ----------
        tau, vx, vy, p, search
            As in :meth:`hipslip_casadi.gait.GaitBackend.locate_liftoff`.
        """
        return self.compiled.locate_liftoff(tau, vx, vy, p, search)

    def prepare(self) -> None:
        """Build (or load) the compiled backend's step-doubling library too (the mapped one is built already)."""
        self.compiled.prepare()

    def residual_function(self) -> None:
        """None, as the compiled backend's (the generated code has no symbolic derivatives)."""
        return None

    def stride_function(self) -> Any:
        """The compiled backend's (the CVODES reference's differentiable stride)."""
        return self.compiled.stride_function()


_BACKENDS: Dict[Any, BatchedBackend] = {}
_DEFAULT_OPTIONS = BatchedOptions()


def _options(options: Any) -> BatchedOptions:
    """BatchedOptions of ``options``: None the defaults, FastOptions with the default lanes."""
    if options is None:
        return _DEFAULT_OPTIONS
    if isinstance(options, BatchedOptions):
        return options
    options = check_instance("options", options, FastOptions, "BatchedOptions or FastOptions")
    return BatchedOptions(**_fast_fields(options))


def batched_backend(options: Optional[FastOptions] = None, *,
                    model: Optional[GaitModel] = None, equations: Optional[GaitEquations] = None) -> BatchedBackend:
    """The cached batched backend of a model (default the paper's) or gait equations (the damping law is the model's) and options.

    Parameters
    ----------
    model, equations
        As in :func:`hipslip_casadi.backends.compiled.compiled_backend` (default ``"bilinear"``, the paper's
        model); give at most one of ``model`` and ``equations``.
    options : BatchedOptions or FastOptions, optional
        Default ``BatchedOptions()``; FastOptions are taken with the default ``lanes``.

    Raises
    ------
    ParameterError
        Options of another type.
    CompilationError
        The C code could not be compiled or loaded.
    """
    options = _options(options)
    equations = equations_for(model, equations)
    key = (equations, options)
    if key not in _BACKENDS:
        _BACKENDS[key] = BatchedBackend(equations, options)
    return _BACKENDS[key]


def solve_line(params_list: Sequence[Parameters], speed: Any = 3.0, start_guess: Any = None, *,
               options: Optional[FastOptions] = None, model: Optional[GaitModel] = None,
               equations: Optional[GaitEquations] = None) -> LineSolution:
    """Solve a line of gaits in lock step with the batched backend, each gait verified (:func:`~.line.solve_line`).

    Parameters
    ----------
    params_list : sequence of Parameters
        The points in the line's order (neighbours next to each other); the damping law is the model's.
    speed : float or sequence of float
        The target speed (m/s, in (0, 100)) of every point, or one for each; default 3.
    start_guess : None, GaitResult or GaitGuess
        Where the first point's solve starts (as ``initial_guess`` of :func:`hipslip_casadi.solve_gait`);
        default None: the model's reference gait.
    options : BatchedOptions or FastOptions, optional
        As in :func:`batched_backend`.
    model, equations : optional
        The model, or its gait equations (as in :func:`hipslip_casadi.solve_gait`).

    Raises
    ------
    ParameterError
        An empty line, an invalid point or speed.
    CompilationError
        The C code could not be compiled or loaded.
    """
    params_list = list(params_list)
    # the points themselves (and an empty line) are checked by the line's solve
    return batched_backend(options, model=model, equations=equations).solve_line(
        params_list, speed, start_guess)
