"""The least-squares search: Levenberg-Marquardt on chi^2 / 2 in u = ln(theta) (the landing angle: u = beta in
rad) for one set of free parameters, the rest held, inside the search box of
:data:`~hipslip_casadi.calibration.free.FREE_PARAMETERS`.

The Hessian model is J^T J + S, S the second-order part sum r_i d^2 r_i built by the secant update of Dennis,
Gay and Welsch (NL2SOL, ACM TOMS 7, 1981) from the exact gradients of successive points: without it
Gauss-Newton converges only linearly on a fit whose residuals stay large. A best fit on the edge of the box or
of the gait family is out of reach (:class:`~hipslip_casadi.exceptions.TargetOutOfReachError`), not a fit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..exceptions import CalibrationError, GaitNotFoundError, TargetOutOfReachError
from ..gait import GaitResult
from .free import FREE_PARAMETERS, FreeParameter, describe_values
from .prediction import Predictor

__all__ = ["MAX_STEP", "LAMBDA_START", "LAMBDA_MAX", "STEP_IN_STANDARD_ERRORS", "Optimum", "LevenbergMarquardt"]

#: Levenberg-Marquardt: the largest step in u per iteration (ln units, rad), the damping's start and its limit.
MAX_STEP = 0.5
LAMBDA_START = 1e-3
LAMBDA_MAX = 1e10
#: Converged when a step is at most this many Gauss-Newton standard errors of every parameter.
STEP_IN_STANDARD_ERRORS = 1e-6

#: (gaits, predictions, J, weighted residuals, J in u) of one point of the search.
_Point = Tuple[Dict[str, GaitResult], np.ndarray, Optional[np.ndarray], np.ndarray, Optional[np.ndarray]]


@dataclass(frozen=True)
class Optimum:
    """Where :meth:`LevenbergMarquardt.run` converged.

    Attributes
    ----------
    u : ndarray (p,)
        The free parameters in u (ln units; rad for the landing angle).
    gaits : dict
        ``{condition: GaitResult}`` at ``u``.
    predictions : ndarray (n,)
        The points' predictions (% of the reference).
    jacobian : ndarray (n, p)
        d predictions / d free parameters (SI).
    residuals : ndarray (n,)
        (prediction - value) / uncertainty of every point.
    jacobian_u : ndarray (n, p)
        d residuals / d u.
    chi_square : float
        sum of the squared residuals.
    iterations : int
        Levenberg-Marquardt iterations taken.
    history : tuple of (int, float, dict)
        (iteration, chi_square, values) of every accepted point, the start first.
    """

    u: np.ndarray
    gaits: Dict[str, GaitResult] = field(repr=False)
    predictions: np.ndarray
    jacobian: np.ndarray
    residuals: np.ndarray
    jacobian_u: np.ndarray
    chi_square: float
    iterations: int
    history: tuple = field(repr=False)


@dataclass
class _State:
    """The search's current point and its Levenberg-Marquardt damping."""

    u: np.ndarray
    gaits: Dict[str, GaitResult]
    pred: np.ndarray
    J: np.ndarray
    r: np.ndarray
    Ju: np.ndarray
    f: float  # chi^2 / 2
    g: np.ndarray  # its gradient in u, Ju^T r
    S: np.ndarray  # the secant model of the second-order part of the Hessian
    lam: float = LAMBDA_START
    nu: float = 2.0


class LevenbergMarquardt:
    """Levenberg-Marquardt in u for one set of free parameters, the rest held.

    Parameters
    ----------
    predictor : Predictor
        Solves the target's conditions and predicts its points.
    free : tuple of str
        The parameters searched over (names of :data:`~hipslip_casadi.calibration.free.FREE_PARAMETERS`).
    fixed : dict
        The values of the parameters held (SI).
    """

    def __init__(self, predictor: Predictor, free: Tuple[str, ...], fixed: Dict[str, float]):
        self.model = predictor
        self.free = free
        self.fixed = fixed
        self.specs = [FREE_PARAMETERS[n] for n in free]
        self.lo = np.array([self.to_u(s, s.low) for s in self.specs])
        self.hi = np.array([self.to_u(s, s.high) for s in self.specs])
        self.y = predictor.target.values
        self.sigma = predictor.target.uncertainties
        self.evaluations = 0

    @staticmethod
    def to_u(spec: FreeParameter, v: float) -> float:
        """The search coordinate of value ``v`` of parameter ``spec``: ln(v), or v itself.

        Parameters
        ----------
        spec : FreeParameter
        v : float
            The value (SI).
        """
        return math.log(v) if spec.log else v

    def u_of(self, values: Mapping[str, float]) -> np.ndarray:
        """The search coordinates of the free parameters' ``values``.

        Parameters
        ----------
        values : mapping
            At least the free parameters' values (SI).
        """
        return np.array([self.to_u(s, values[s.name]) for s in self.specs])

    def values(self, u: np.ndarray) -> Dict[str, float]:
        """Every parameter's value at ``u``: the held ones and the free ones, clipped to the search box (SI).

        Parameters
        ----------
        u : ndarray
            The free parameters' search coordinates.
        """
        out = dict(self.fixed)
        for s, x in zip(self.specs, u):
            out[s.name] = min(max(math.exp(x) if s.log else float(x), s.low), s.high)
        return out

    def dtheta_du(self, u: np.ndarray) -> np.ndarray:
        """d theta / d u of every free parameter at ``u``.

        Parameters
        ----------
        u : ndarray
            The free parameters' search coordinates.
        """
        return np.array([math.exp(x) if s.log else 1.0 for s, x in zip(self.specs, u)])

    def point(self, u: np.ndarray, previous: Optional[Mapping[str, GaitResult]], jacobian: bool) -> _Point:
        """Solve every condition at u (from ``previous``): gaits, predictions, J, weighted residuals, J in u.

        Parameters
        ----------
        u : ndarray
            The free parameters' search coordinates.
        previous : mapping or None
            ``{condition: GaitResult}`` to continue from.
        jacobian : bool
            Also J and J in u (None otherwise).
        """
        self.evaluations += 1
        return self.at(u, self.model.solve(self.values(u), previous), jacobian)

    def at(self, u: np.ndarray, gaits: Dict[str, GaitResult], jacobian: bool) -> _Point:
        """Predictions, J, weighted residuals and J in u of gaits solved at u.

        Parameters
        ----------
        u : ndarray
            The free parameters' search coordinates.
        gaits : dict
            ``{condition: GaitResult}`` solved at ``u``.
        jacobian : bool
            Also J and J in u (None otherwise).
        """
        pred, J = self.model.predict(gaits, self.values(u), self.free, jacobian)
        r = (pred - self.y) / self.sigma
        Ju = None if J is None else J * self.dtheta_du(u)[None, :] / self.sigma[:, None]
        return gaits, pred, J, r, Ju

    def tried(self, u0: np.ndarray, iterations: int) -> str:
        """What a search from ``u0`` tried, for an error's ``tried``.

        Parameters
        ----------
        u0 : ndarray
            Where the search started (search coordinates).
        iterations : int
            Iterations taken.
        """
        return (f"free {', '.join(self.free)} from {describe_values(self.values(u0))}"
                + (f", held {describe_values(self.fixed)}" if self.fixed else "") + f", {iterations} iteration(s)")

    def out_of_reach(self, err: GaitNotFoundError, step: float, u_new: np.ndarray, u0: np.ndarray, it: int,
                     chi2: float, u: np.ndarray) -> TargetOutOfReachError:
        """The error of a search that runs into the end of the gait family.

        Parameters
        ----------
        err : GaitNotFoundError
            The failed solve of the step's point (``err.condition`` names its condition).
        step : float
            The step's length in u (the largest component).
        u_new : ndarray
            The step's point.
        u0 : ndarray
            Where the search started.
        it : int
            Iterations taken.
        chi2 : float
            The chi^2 of the best point, ``u``.
        u : ndarray
            The best point.
        """
        return TargetOutOfReachError(
            f"the fit runs into the end of the gait family: condition {err.condition or '?'} has no "
            f"periodic gait a step of {step:.2g} further towards a lower chi-square (at "
            f"{describe_values(self.values(u_new))}: {err.summary}); the best fit within "
            "reach is on that edge", tried=self.tried(u0, it), best_chi_square=chi2, best_values=self.values(u))

    def run(self, u0: np.ndarray, *, gaits: Optional[Mapping[str, GaitResult]] = None, max_iterations: int,
            step_tolerance: float) -> Optimum:
        """Levenberg-Marquardt on f = chi^2 / 2 with the structured Hessian model J^T J + S.

        S is sized at every step by the secant update (the module's docstring). Converged when a step is at most
        ``step_tolerance`` in u or :data:`STEP_IN_STANDARD_ERRORS` of the parameter's Gauss-Newton standard
        error, or when no step lowers chi^2 (the optimum, to the precision of the gaits).

        Parameters
        ----------
        u0 : ndarray
            The start (search coordinates), clipped to the box.
        gaits : mapping, optional
            ``{condition: GaitResult}`` to continue the start's solves from.
        max_iterations : int
            Iterations at most.
        step_tolerance : float
            The step in u that counts as converged.

        Raises
        ------
        CalibrationError
            No gait at the start, or no convergence in ``max_iterations``.
        TargetOutOfReachError
            The best point is on the edge of the search box or of the gait family.
        """
        state = self._start(u0, gaits)
        history = [(0, 2.0 * state.f, self.values(state.u))]
        converged = False
        it = 0
        while it < max_iterations and not converged:
            it += 1
            converged = self._iterate(state, u0, it, step_tolerance, history)
        chi2 = 2.0 * state.f
        if not converged:
            raise CalibrationError(f"the fit did not converge in {max_iterations} iterations",
                                   tried=self.tried(u0, it), best_chi_square=chi2, best_values=self.values(state.u))
        self._check_inside_box(state.u, u0, it, chi2)
        return Optimum(state.u, state.gaits, state.pred, state.J, state.r, state.Ju, chi2, it, tuple(history))

    def _start(self, u0: np.ndarray, gaits: Optional[Mapping[str, GaitResult]]) -> _State:
        u = np.clip(np.asarray(u0, float), self.lo, self.hi)
        try:
            solved, pred, J, r, Ju = self.point(u, gaits, True)
        except GaitNotFoundError as err:
            raise CalibrationError(f"no gait at the start (condition {err.condition or '?'}: {err.summary})",
                                   tried=self.tried(u0, 0)) from None
        assert J is not None and Ju is not None  # asked for
        return _State(u, solved, pred, J, r, Ju, f=0.5 * float(r @ r), g=Ju.T @ r, S=np.zeros((len(u), len(u))))

    def _iterate(self, s: _State, u0: np.ndarray, it: int, step_tolerance: float, history: List[tuple]) -> bool:
        """One iteration: damped steps until one lowers chi^2 (accepted into ``s``, False) or the search has
        converged (True)."""
        A = s.Ju.T @ s.Ju
        H = A + s.S
        scale = np.diag(np.maximum(np.diag(A), 1e-12 * max(float(np.max(np.diag(A))), 1e-300)))
        try:
            se = np.sqrt(np.abs(np.diag(np.linalg.inv(A))))
        except np.linalg.LinAlgError:
            se = np.full(len(s.u), np.inf)
        while True:
            M = H + s.lam * scale
            try:
                np.linalg.cholesky(M)
            except np.linalg.LinAlgError:  # the model is not convex here: damp more
                s.lam, s.nu = max(s.lam * s.nu, 1e-8), 2.0 * s.nu
                continue
            u_new = self._trial(s, M)
            step_vec = u_new - s.u
            step = float(np.max(np.abs(step_vec)))
            if step <= step_tolerance or float(np.max(np.abs(step_vec) / se)) <= STEP_IN_STANDARD_ERRORS:
                return True
            predicted = -(float(s.g @ step_vec) + 0.5 * float(step_vec @ H @ step_vec))
            try:
                new = self.point(u_new, s.gaits, False)
            except GaitNotFoundError as err:
                s.lam, s.nu = s.lam * s.nu, 2.0 * s.nu
                if s.lam > LAMBDA_MAX:
                    raise self.out_of_reach(err, step, u_new, u0, it, 2.0 * s.f, s.u) from None
                continue
            f_new = 0.5 * float(new[3] @ new[3])
            if f_new < s.f:
                self._accept(s, u_new, new[0], f_new, step_vec, predicted)
                history.append((it, 2.0 * s.f, self.values(s.u)))
                return False
            s.lam, s.nu = s.lam * s.nu, 2.0 * s.nu
            if s.lam > LAMBDA_MAX:  # no step lowers chi^2: the optimum, to the precision of the gaits
                return True

    def _trial(self, s: _State, M: np.ndarray) -> np.ndarray:
        """The damped step's point: at most :data:`MAX_STEP` long, inside the box; a parameter on an edge of the
        box whose descent points out of it is held there (active set)."""
        held = ((s.u <= self.lo + 1e-12) & (s.g > 0)) | ((s.u >= self.hi - 1e-12) & (s.g < 0))
        delta = np.zeros_like(s.u)
        moving = ~held
        if np.any(moving):
            delta[moving] = np.linalg.solve(M[np.ix_(moving, moving)], -s.g[moving])
        delta /= max(1.0, float(np.max(np.abs(delta))) / MAX_STEP)
        return np.clip(s.u + delta, self.lo, self.hi)

    def _accept(self, s: _State, u_new: np.ndarray, gaits: Dict[str, GaitResult], f_new: float,
                step_vec: np.ndarray, predicted: float) -> None:
        """Move ``s`` to the step's point: its Jacobian, the secant update of S and the damping by the gain ratio."""
        s.gaits, s.pred, J, s.r, Ju_new = self.at(u_new, gaits, True)
        assert J is not None and Ju_new is not None  # asked for
        g_new = Ju_new.T @ s.r
        s.S = _secant_update(s.S, step_vec, g_new - s.g, (Ju_new - s.Ju).T @ s.r)
        rho = (s.f - f_new) / predicted if predicted > 0 else 0.0
        s.lam = max(s.lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-12)
        s.nu = 2.0
        s.J = J
        s.u, s.f, s.g, s.Ju = u_new, f_new, g_new, Ju_new

    def _check_inside_box(self, u: np.ndarray, u0: np.ndarray, it: int, chi2: float) -> None:
        """TargetOutOfReachError if the converged point is on an edge of the search box."""
        for spec, x, lo, hi in zip(self.specs, u, self.lo, self.hi):
            if x <= lo + 1e-12 or x >= hi - 1e-12:
                edge, bound = ("lower", spec.low) if x <= lo + 1e-12 else ("upper", spec.high)
                shown = (f"{math.degrees(bound):g} deg" if spec.name == "landing_angle" else
                         f"{bound:g}" + ("" if spec.unit.startswith("(") else f" {spec.unit.split(' ')[0]}"))
                raise TargetOutOfReachError(
                    f"the best fit sits on the {edge} edge of the search box, {spec.name} = {shown}: the target "
                    "asks for parameters beyond what the model is searched over",
                    tried=self.tried(u0, it), best_chi_square=chi2, best_values=self.values(u))


def _secant_update(S, s, y, y_sharp):
    """The Dennis-Gay-Welsch update of the second-order part S of the Hessian of chi^2 / 2.

    ``s`` is the step, ``y`` the change of the gradient J^T r and ``y_sharp = (J_new - J_old)^T r_new``,
    what S s should equal. S is first sized by min(1, |s.y_sharp| / |s.S.s|); the update is skipped
    when y.s <= 0 (no curvature information along s).
    """
    ys = float(y @ s)
    if ys <= 1e-300:
        return S
    sSs = float(s @ S @ s)
    if sSs != 0.0:
        S = S * min(1.0, abs(float(s @ y_sharp)) / abs(sSs))
    v = y_sharp - S @ s
    return S + (np.outer(v, y) + np.outer(y, v)) / ys - float(v @ s) * np.outer(y, y) / ys ** 2
