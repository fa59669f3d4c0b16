"""Backends: how the gait equations are solved. Two behind one interface, :class:`GaitBackend`.

* :mod:`.cvodes` -- the reference: CVODES (adaptive, 1e-10) and Newton's method (or KINSOL, or IPOPT);
* :mod:`.compiled` -- the fast path: a fixed-step Runge-Kutta stance in generated C and Newton's method.

A backend is built for one :class:`~hipslip_casadi.gait.GaitEquations`, damping
model and option set. What it provides is small -- one solve of the equations,
one evaluation of a stride (with its Jacobian), and its check under the model's
rules -- and everything else is shared: the continuation to a target
(:func:`hipslip_casadi.gait.find_unknowns`), the verification
(:func:`hipslip_casadi.gait.verify`), the Floquet multipliers
(:func:`hipslip_casadi.gait.return_map_jacobians`). :func:`solve` runs them.

A new backend implements :class:`GaitBackend` in a module of its own here and
touches nothing above or beside it.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import Any, Dict, Optional, Protocol, Tuple, runtime_checkable

import numpy as np

from ..exceptions import ResidualToleranceError
from ..gait import GaitEquations, GaitResult, ModelCheck, find_unknowns, verify
from ..gait.verification import check_unknowns
from ..parameters import Parameters, check_speed
from ..validation import check_instance

__all__ = ["GaitBackend", "solve", "solve_inputs", "verify_candidate", "BACKENDS", "EVALUATION_CACHE_SIZE",
           "EvaluationMemo"]

#: The backends' names, as the command line takes them.
BACKENDS = ("cvodes", "compiled")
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
    damping_model : str
    options
        A :class:`~hipslip_casadi.gait.GaitOptions` subclass (tolerances and continuation steps).
    """

    name: str
    label: str
    solver_label: str
    equations: GaitEquations
    damping_model: str
    options: Any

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
        params : Parameters
            The gait's parameters.
        speed : float
            The target speed (m/s).
        w : ndarray of 4 floats
            The candidate (tau N m, vx m/s, vy m/s, T_s s).
        out : dict
            The backend's own stride quantities at ``w`` (:meth:`evaluate` with the Jacobian).
        """
        ...


def solve_inputs(params: Optional[Parameters], speed: Any) -> Tuple[Parameters, float]:
    """The parameters (default :class:`Parameters()`) and target speed of a solve, validated.

    Parameters
    ----------
    params : Parameters or None
        None: ``Parameters()``; anything else than a Parameters raises ParameterError.
    speed : float
        Target speed (m/s), in (0, 100).
    """
    params = Parameters() if params is None else check_instance("params", params, Parameters,
                                                                "hipslip_casadi.Parameters")
    return params, check_speed(speed)


def solve(backend: GaitBackend, params: Parameters, speed: float, initial_guess: Any = None) -> GaitResult:
    """Find and verify a gait with ``backend``: continuation to the target, then :func:`~hipslip_casadi.gait.verify`
    (after the backend's :meth:`~GaitBackend.polish` when the residual is above tolerance and it has one).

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
    t_start = time.perf_counter()
    backend.equations.model.check(params)
    w, status, it, steps = find_unknowns(backend, params, speed, initial_guess)
    try:
        return verify(backend, params, speed, w, status=status, iterations=it, steps=steps, t_start=t_start)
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
        The target speed (m/s), in (0, 100).
    unknowns : array_like of 4 floats
        The candidate: hip torque (N m), touchdown velocity vx, vy (m/s), stance time (s).
    """
    params = check_instance("params", params, Parameters, "hipslip_casadi.Parameters")
    backend.equations.model.check(params)
    return verify(backend, params, check_speed(speed), check_unknowns(unknowns), **kw)
