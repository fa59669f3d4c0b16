"""The backend protocol, owned by the gait layer: what the shared solve and verification ask of a backend.

:class:`GaitBackend` is what a backend provides (one solve of the gait equations,
one evaluation of a stride with its Jacobian, its check under the model's rules,
the stance on a time grid, the first-zero liftoff from a touchdown state and a
differentiable stride); :func:`solve` and :func:`verify_candidate` run the
shared continuation (:func:`~hipslip_casadi.gait.find_unknowns`) and
verification (:func:`~hipslip_casadi.gait.verify`) on any of them. The
built-in backends and the one lookup that picks a backend by name, options or
object (:func:`hipslip_casadi.backends.backend_for`) live a floor above, in
:mod:`hipslip_casadi.backends`.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import Any, Dict, Optional, Protocol, Tuple, runtime_checkable

import numpy as np

from ..exceptions import ResidualToleranceError
from ..parameters import Parameters, check_speed
from ..validation import check_instance
from .equations import GaitEquations
from .homotopy import Call, Steps, drive, find_unknowns_steps
from .liftoff import LiftoffSearch
from .result import GaitResult, ModelCheck
from .verification import check_unknowns, verify

__all__ = ["GaitBackend", "solve", "solve_steps", "solve_inputs", "verify_candidate", "EVALUATION_CACHE_SIZE",
           "EvaluationMemo"]

#: Full evaluations (stride quantities and Jacobian) a backend memoises, keyed by the exact point: the
#: verification's evaluation of a gait is then the first Jacobian of a solve started from it.
EVALUATION_CACHE_SIZE = 256


class EvaluationMemo:
    """A backend's last :data:`EVALUATION_CACHE_SIZE` full evaluations, keyed by the exact point (w, p, speed).

    The stride is a deterministic function of the point. Stored arrays are made read-only and shared: a hit
    is a new dict of the same values, so no caller can change what the next one reads.
    """

    def __init__(self) -> None:
        self._cache: "OrderedDict[Tuple[bytes, bytes, float], Dict[str, Any]]" = OrderedDict()

    @staticmethod
    def key(w: Any, p: Any, speed: float) -> Tuple[bytes, bytes, float]:
        """The exact point as a key (the bytes of the float vectors and the speed).

        Parameters
        ----------
        w, p, speed
            The unknowns, the model's parameter vector and the target speed.
        """
        return np.asarray(w, float).ravel().tobytes(), np.asarray(p, float).ravel().tobytes(), float(speed)

    def get(self, key: Tuple[bytes, bytes, float]) -> Optional[Dict[str, Any]]:
        """The evaluation memoised at ``key`` (a new dict, its arrays read-only), or None.

        Parameters
        ----------
        key : tuple
            From :meth:`key`.
        """
        hit = self._cache.get(key)
        if hit is None:
            return None
        self._cache.move_to_end(key)
        return dict(hit)

    def put(self, key: Tuple[bytes, bytes, float], out: Dict[str, Any]) -> Dict[str, Any]:
        """Memoise ``out`` (arrays of its own: they are made read-only, not copied) and return it as :meth:`get`.

        Parameters
        ----------
        key : tuple
            From :meth:`key`.
        out : dict
            The evaluation's quantities (floats and arrays no one else holds).
        """
        for v in out.values():
            if isinstance(v, np.ndarray):
                v.flags.writeable = False
        self._cache[key] = out
        if len(self._cache) > EVALUATION_CACHE_SIZE:
            self._cache.popitem(last=False)
        return dict(out)

    def clear(self) -> None:
        """Forget every evaluation."""
        self._cache.clear()


@runtime_checkable
class GaitBackend(Protocol):
    """What a backend provides (see the module docstring).

    Attributes
    ----------
    name : str
        ``"cvodes"`` or ``"compiled"``.
    label : str
        What it is called in messages (``"kinsol"``, ``"the compiled Newton"``).
    solver_label : str
        What a :class:`GaitResult` records as its ``solver``.
    equations : GaitEquations
    options
        A :class:`~hipslip_casadi.gait.GaitOptions` subclass (tolerances and continuation steps).
    quick_intermediate : bool
        Whether :meth:`solve` honours a looser ``tolerance`` (the continuation's intermediate points are then
        solved loosely and, if that fails, again in full); False: it always solves to its own tolerance.
    reference : bool
        Whether it is a reference backend (its gaits are the published ones): a sweep walks its points finely
        after a failed neighbour; a fast backend's walk there is coarser.
    last_matrix : ndarray or None
        The last Newton matrix of :meth:`solve` (the continuation passes it back as ``solve``'s ``matrix``
        keyword, a first Newton matrix for the next point), or None (then no ``matrix`` is passed).

    Notes
    -----
    The unknowns ``w`` and the residual are those of :attr:`equations` (:data:`~hipslip_casadi.gait.UNKNOWNS`,
    :attr:`GaitEquations.residual_names`): a backend speaks of the equations' vectors, not of what each entry
    means, so gait equations with other unknowns or another mode sequence need no second protocol.
    """

    name: str
    label: str
    solver_label: str
    equations: GaitEquations
    options: Any
    quick_intermediate: bool
    reference: bool
    last_matrix: Optional[np.ndarray]

    def solve(self, w0: np.ndarray, p: np.ndarray, speed: float, check: bool = True,
              tolerance: Optional[float] = None) -> Tuple[np.ndarray, Optional[np.ndarray], str, Optional[int]]:
        """One solve of the gait equations from ``w0``: ``(w, residual or None, status, iterations)``.

        With ``check`` the solution is re-evaluated and checked to be a running gait
        (:func:`hipslip_casadi.gait.check_running`); raises GaitNotFoundError. ``tolerance``:
        a looser convergence threshold than the options' (the continuation's intermediate points), for a
        backend whose ``quick_intermediate`` is True (others solve to their own tolerance).

        Parameters
        ----------
        w0 : ndarray of 4 floats
            The start (tau N m, vx m/s, vy m/s, T_s s).
        p : ndarray
            The model's parameter vector (:meth:`~hipslip_casadi.model.GaitModel.vector`, SI units).
        speed : float
            The target speed (m/s).
        check, tolerance
            Above; defaults True and None (the options' tolerance).
        """
        ...

    def evaluate(self, w: np.ndarray, p: np.ndarray, speed: float, jacobian: bool = False,
                 residual_only: bool = False) -> Dict[str, Any]:
        """The stride quantities of :data:`~hipslip_casadi.gait.STRIDE_OUTPUTS` (and ``jacobian``, dR/dw).

        ``residual_only``: at least ``residual`` (the cheapest evaluation the backend has). The arrays may be
        read-only (a backend's memoised evaluation is shared by every later request for the same point).

        Parameters
        ----------
        w : ndarray of 4 floats
            The unknowns (tau N m, vx m/s, vy m/s, T_s s).
        p : ndarray
            The model's parameter vector (SI units).
        speed : float
            The target speed (m/s).
        jacobian, residual_only : bool
            Above; both default False.
        """
        ...

    def polish(self, params: Parameters, speed: float, w: np.ndarray
               ) -> Optional[Tuple["GaitBackend", np.ndarray, str, Optional[int]]]:
        """A second solve for a candidate whose residual the verification found above tolerance, when the
        backend's own noise may be the cause: ``(the backend to verify with, w, status, iterations)``, or None
        (no polish: the verification's error stands).

        Parameters
        ----------
        params : Parameters
            The gait's parameters.
        speed : float
            The target speed (m/s).
        w : ndarray of 4 floats
            The candidate (tau N m, vx m/s, vy m/s, T_s s).
        """
        ...

    def model_check(self, params: Parameters, speed: float, w: np.ndarray, out: Dict[str, Any]) -> ModelCheck:
        """The candidate's check under the model's own rules, by another discretisation than the solve's.

        It also compares the work quadratures of ``out`` with its own where their integrands are smooth
        (:func:`~hipslip_casadi.gait.works_agree`), raising (or handing over) on a disagreement.

        Parameters
        ----------
        params, speed, w
            As in :meth:`polish`: the gait's parameters, the target speed (m/s) and the candidate.
        out : dict
            The backend's own stride quantities at ``w`` (:meth:`evaluate` with the Jacobian).
        """
        ...

    def stance_trajectory(self, w: np.ndarray, p: np.ndarray, n: int = 200) -> Dict[str, np.ndarray]:
        """The stance from touchdown over the stance time ``w[3]``, sampled at ``n + 1`` uniform times.

        Parameters
        ----------
        w : ndarray
            The unknowns of the gait equations (the stance runs from their touchdown for their stance time).
        p : ndarray
            The model's parameter vector (SI units).
        n : int
            Intervals of the uniform grid; default 200.

        Returns
        -------
        dict
            ``t`` (s), ``z`` (the stance state, one column a time), ``quad`` (the running quadratures) and the
            stance quantities of :meth:`GaitEquations.point_function` (``F_x``, ``F_y``, ...), as arrays.
        """
        ...

    def locate_liftoff(self, tau: float, vx: float, vy: float, p: np.ndarray, search: LiftoffSearch
                       ) -> Tuple[float, Dict[str, Any]]:
        """The first zero of the liftoff force after a touchdown (a free stance, not a gait):
        ``(stance time s, the stride quantities there)`` (:func:`~hipslip_casadi.gait.first_liftoff`).

        Raises :class:`~hipslip_casadi.exceptions.BodyFellError` (stride 0; the caller names its own) when
        there is no stance, no liftoff within ``search.max_time`` or the centre of mass reaches the ground.

        Parameters
        ----------
        tau : float
            The hip torque of the stance (N m).
        vx, vy : float
            The touchdown velocity (m/s).
        p : ndarray
            The model's parameter vector (SI units).
        search : LiftoffSearch
            How far and how finely the search looks.
        """
        ...

    def prepare(self) -> None:
        """Build now what the backend would build on first use (e.g. compiled code), before work is farmed out
        to processes that would each build it; a backend with nothing to build does nothing."""
        ...

    def residual_function(self) -> Any:
        """The gait equations ``(w, p, speed) -> r`` as a CasADi Function that can be differentiated
        symbolically (a family's ``dR/dlambda``, :mod:`hipslip_casadi.continuation`), or None: then the
        derivatives come from :meth:`evaluate` (its Jacobian and differences of its residual)."""
        ...

    def stride_function(self) -> Any:
        """A CasADi Function ``(w, p, speed) -> STRIDE_OUTPUTS`` that can be differentiated symbolically
        (the exact sensitivities of :mod:`hipslip_casadi.sensitivities`)."""
        ...


def solve_inputs(params: Optional[Parameters], speed: Any,
                 equations: Optional[GaitEquations] = None) -> Tuple[Parameters, float]:
    """The parameters (default :class:`Parameters()`) and target of a solve, validated.

    Parameters
    ----------
    params : Parameters or None
        None: ``Parameters()``; anything else than a Parameters raises ParameterError.
    speed : float
        The target: a speed (m/s) in (0, 100), or what ``equations`` give (:meth:`GaitEquations.check_target`).
    equations : GaitEquations, optional
        The solve's equations; default None: the target is a speed.
    """
    params = Parameters() if params is None else check_instance("params", params, Parameters,
                                                                "hipslip_casadi.Parameters")
    return params, check_speed(speed) if equations is None else equations.check_target(speed)


def solve(backend: GaitBackend, params: Parameters, speed: float, initial_guess: Any = None) -> GaitResult:
    """Find and verify a gait with ``backend``: continuation to the target, then :func:`~hipslip_casadi.gait.verify`
    (after the backend's :meth:`~GaitBackend.polish` when the residual is above tolerance and it has one):
    :func:`solve_steps` with each call made when asked (:func:`~hipslip_casadi.gait.homotopy.drive`).

    Parameters
    ----------
    backend : GaitBackend
        The backend that solves.
    params : Parameters
        The target parameters (validated by the backend's model).
    speed : float
        The target speed (m/s), already validated (:func:`solve_inputs`).
    initial_guess : None, GaitResult or GaitGuess
        Where to start (:func:`hipslip_casadi.gait.find_unknowns`); default None: the model's reference gait.
    """
    return drive(solve_steps(backend, params, speed, initial_guess))


def solve_steps(backend: GaitBackend, params: Parameters, speed: float, initial_guess: Any = None) -> Steps:
    """The steps of :func:`solve`, each backend call and the verification asked for as a
    :class:`~hipslip_casadi.gait.homotopy.Call`: what :func:`hipslip_casadi.gait.lockstep.drive_lanes` runs for
    many gaits at once, each as :func:`solve` finds it alone.

    Parameters
    ----------
    backend, params, speed, initial_guess
        As in :func:`solve`.
    """
    t_start = time.perf_counter()
    backend.equations.model.check(params)
    w, status, it, steps = yield from find_unknowns_steps(backend, params, speed, initial_guess)
    try:
        return (yield Call("verify", backend, verify, (backend, params, speed, w),
                           {"status": status, "iterations": it, "steps": steps, "t_start": t_start}))
    except ResidualToleranceError:
        polished = backend.polish(params, speed, w)
        if polished is None:
            raise
        checker, w, status, it2 = polished
        it = None if it is None or it2 is None else it + int(it2)
        return verify(checker, params, speed, w, status=status, iterations=it, steps=steps + 1, t_start=t_start)


def verify_candidate(backend: GaitBackend, params: Parameters, speed: Any, unknowns: Any, **kw: Any) -> GaitResult:
    """Verify a candidate (tau, vx, vy, T_s) with ``backend`` (inputs validated); ``kw`` go to ``verify``.

    Parameters
    ----------
    backend : GaitBackend
        The backend whose evaluation and check are used.
    params : Parameters
        The gait's parameters.
    speed : float
        The target of equation 3 (:meth:`GaitEquations.check_target`): the speed (m/s), or the energy (J).
    unknowns : array_like of 4 floats
        The candidate: hip torque (N m), touchdown velocity vx, vy (m/s), stance time (s).
    """
    params = check_instance("params", params, Parameters, "hipslip_casadi.Parameters")
    backend.equations.model.check(params)
    return verify(backend, params, backend.equations.check_target(speed),
                  check_unknowns(unknowns, backend.equations.unknowns), **kw)
