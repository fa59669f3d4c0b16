"""Exact parameter sensitivities of a periodic gait (implicit function theorem through the CasADi solve).

A gait is the root ``w = (tau, vx, vy, T_s)`` of the four gait equations
``R(w, p, v) = 0`` (:attr:`~hipslip_casadi.gait.GaitEquations.residual_names`), with
``p = (m, g, k, c, l0, beta)`` and the target speed ``v``. Writing
``q = (p, v)`` for the seven parameters, the implicit function theorem gives

    dw/dq = -(dR/dw)^-1 dR/dq,

and the total derivative of any output ``y(w, q)`` of the stride is

    dy/dq = dy/dq|_w + dy/dw dw/dq.

Every partial derivative comes from CasADi's exact forward sensitivities of the
CVODES stance integration (derivative-grade settings, :data:`SENSITIVITY_SETTINGS`),
not from finite differences.

Floquet multipliers. For a simple eigenvalue ``mu`` of the return-map
Jacobian ``M(w, p)`` (open loop, or with the stride-to-stride torque
regulation; :func:`~hipslip_casadi.gait.return_map_jacobians`)
with right eigenvector ``v`` and left eigenvector ``u``,

    dmu/dq = (u^H (dM/dq) v) / (u^H v),

with ``dM/dq`` the total derivative of ``M`` (second-order sensitivities of the
stance integration: CasADi differentiates the CVODES forward sensitivities once
more). For a complex pair the modulus derivative is ``d|mu|/dq = Re(conj(mu)
dmu/dq) / |mu|``.

Where a derivative does not exist
---------------------------------
* A repeated eigenvalue (the two multipliers closer than
  :data:`MULTIPLIER_SEPARATION_TOL`, e.g. where a real pair turns into a complex
  pair): the eigenvalues are not differentiable there (square-root
  singularity). Their derivatives are NaN and ``multipliers_simple`` (or
  ``regulated_multipliers_simple``) is False; so is the derivative of the max
  modulus. The max modulus is also not differentiable when two *real*
  multipliers of equal modulus and opposite sign lead (``mu``, ``-mu``): NaN.
* A singular gait Jacobian ``dR/dw`` (the gait sits at a fold of its family):
  ``dw/dq`` does not exist and :class:`SingularGaitJacobianError` is raised.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Tuple

import casadi as ca
import numpy as np

from .backends import BackendSpec, backend_for
from .backends.cvodes import SolverOptions
from .exceptions import ParameterError, SensitivityError, SingularGaitJacobianError
from .gait import GaitResult, IntegratorSettings, return_map_jacobians
from .io import Row
from .model import CORE_PARAMETERS
from .parameters import PARAMETER_RANGES
from .quiet import captured_stderr

__all__ = [
    "PARAMETER_NAMES",
    "PARAMETER_UNITS",
    "OUTPUT_NAMES",
    "OUTPUT_UNITS",
    "DIRECTIONS",
    "SENSITIVITY_SETTINGS",
    "MULTIPLIER_SEPARATION_TOL",
    "Sensitivities",
    "SensitivityError",
    "SingularGaitJacobianError",
    "gait_sensitivities",
]

#: The seven parameters q of the paper's model: its parameter vector, then the target speed (a model with
#: parameters of its own has them before the speed, see :attr:`Sensitivities.parameter_names`).
PARAMETER_NAMES = tuple(s.name for s in CORE_PARAMETERS) + ("speed",)
#: SI units of the parameters (damping: Ns/m^2 for the bilinear model, Ns/m for the linear one).
PARAMETER_UNITS = {**{s.name: s.unit for s in CORE_PARAMETERS}, "speed": PARAMETER_RANGES["speed"][0]}
#: Scalar outputs whose derivatives are reported, in order.
OUTPUT_NAMES = (
    "torque",
    "touchdown_vx",
    "touchdown_vy",
    "stance_time",
    "flight_time",
    "stride_time",
    "step_length",
    "positive_work",
    "positive_work_per_second",
    "positive_work_per_metre",
    "max_multiplier",
    "regulated_max_multiplier",
)
#: SI units of the outputs.
OUTPUT_UNITS = {
    "torque": "N m",
    "touchdown_vx": "m/s",
    "touchdown_vy": "m/s",
    "stance_time": "s",
    "flight_time": "s",
    "stride_time": "s",
    "step_length": "m",
    "positive_work": "J",
    "positive_work_per_second": "W",
    "positive_work_per_metre": "J/m",
    "max_multiplier": "1",
    "regulated_max_multiplier": "1",
}
#: Combined directions in log-parameter space: {name: {parameter: d ln q / d ln s}}, where s is the
#: first parameter named. ``gravity_at_constant_Krel`` changes g with k = m g Krel / l0 following (eq 6),
#: ``mass_at_constant_Krel`` likewise for m; ``mass_at_constant_weight`` raises m with m g fixed (the
#: paper's "added mass alone"). The elasticity along a direction is the sum of a_j e_j.
DIRECTIONS = {
    "gravity_at_constant_Krel": {"gravity": 1.0, "stiffness": 1.0},
    "mass_at_constant_Krel": {"mass": 1.0, "stiffness": 1.0},
    "mass_at_constant_weight": {"mass": 1.0, "gravity": -1.0},
}
#: Derivative-grade CVODES settings: the forward sensitivities are error-controlled.
SENSITIVITY_SETTINGS = IntegratorSettings(reltol=1e-10, abstol=1e-10, sensitivity_error_control=True)
#: Multipliers closer than this (absolute, they are O(1)) count as a repeated eigenvalue.
MULTIPLIER_SEPARATION_TOL = 1e-6
#: Largest accepted condition number of the column-scaled gait Jacobian dR/dw.
JACOBIAN_CONDITION_LIMIT = 1e10
#: The gait must satisfy the gait equations to this max-norm (m/s, body weights) at SENSITIVITY_SETTINGS.
RESIDUAL_LIMIT = 1e-8







@functools.lru_cache(maxsize=None)
def _functions(backend):
    """The CasADi Functions of the sensitivities on one backend's differentiable stride (built once).

    ``first(w, p, speed) -> (R, dR/dw, dR/dq, Y, dY/dw, dY/dq)`` and
    ``second(w, p) -> (vec M, d vec M/dw, d vec M/dq)`` with ``vec M`` the
    column-major entries of (M_open, M_regulated) and q = (p, speed).
    """
    stride = backend.stride_function()
    w = ca.MX.sym("w", 4)
    p = backend.equations.model.symbolic_vector(ca.MX)
    speed = ca.MX.sym("speed")
    q = ca.vertcat(p, speed)
    out = dict(zip(stride.name_out(), stride(w, p, speed)))
    R = out["residual"]
    W, T, L = out["positive_work"], out["stride_time"], out["step_length"]
    Y = ca.vertcat(w[0], w[1], w[2], w[3], out["flight_time"], T, L, W, W / T, W / L)
    first = ca.Function(
        "gait_sensitivities_first",
        [w, p, speed],
        [R, ca.jacobian(R, w), ca.jacobian(R, q), Y, ca.jacobian(Y, w), ca.jacobian(Y, q)],
        ["w", "p", "speed"],
        ["R", "R_w", "R_q", "Y", "Y_w", "Y_q"],
    )
    M_open, M_reg = return_map_jacobians(ca.jacobian(R, w))
    vM = ca.vertcat(ca.vec(M_open), ca.vec(M_reg))
    second = ca.Function(
        "gait_sensitivities_second",
        [w, p, speed],
        [vM, ca.jacobian(vM, w), ca.jacobian(vM, q)],
        ["w", "p", "speed"],
        ["vM", "vM_w", "vM_q"],
    )
    return first, second


def _readonly(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


def _sorted_eig(M):
    """Eigenvalues and right eigenvectors, ordered as :func:`hipslip_casadi.gait_solver.multipliers_of`."""
    mu, V = np.linalg.eig(np.asarray(M, float))
    order = sorted(range(len(mu)), key=lambda i: (-abs(mu[i]), -mu[i].imag))
    return mu[order], V[:, order]


def _eigen_derivatives(M, dM, tol=MULTIPLIER_SEPARATION_TOL):
    """Derivatives of the eigenvalues of a 2x2 matrix.

    Parameters
    ----------
    M : array_like, shape (2, 2)
    dM : array_like, shape (2, 2, n)
        dM/dq for n parameters.

    Returns
    -------
    mu : complex ndarray (2,)
        Eigenvalues, largest modulus first.
    dmu : complex ndarray (2, n)
        dmu/dq = u^H dM v / (u^H v); NaN when the eigenvalues are repeated.
    dmod : ndarray (2, n)
        d|mu|/dq; NaN when repeated.
    dmax : ndarray (n,)
        Derivative of max |mu|; NaN where it does not exist.
    simple : bool
        The eigenvalues are distinct (separation >= ``tol``).
    """
    M = np.asarray(M, float)
    dM = np.asarray(dM, float)
    n = dM.shape[2]
    mu, V = _sorted_eig(M)
    simple = bool(abs(mu[0] - mu[1]) >= tol)
    if not simple:
        nan = np.full((2, n), np.nan)
        return mu, nan + 0j, nan, np.full(n, np.nan), False
    U = np.linalg.inv(V)  # rows are left eigenvectors u^H normalised so that u^H v = 1
    dmu = np.array([[U[i] @ dM[:, :, j] @ V[:, i] for j in range(n)] for i in range(2)])
    if np.all(np.abs(mu.imag) < tol):  # a real pair: the derivatives are real
        dmu = dmu.real + 0j
    dmod = np.array([(np.conj(mu[i]) * dmu[i]).real / abs(mu[i]) if abs(mu[i]) > 0 else np.full(n, np.nan)
                     for i in range(2)])
    complex_pair = abs(mu[0].imag) >= tol
    dmax = dmod[0] if complex_pair or abs(mu[0]) - abs(mu[1]) >= tol else np.full(n, np.nan)
    return mu, dmu, dmod, dmax, simple


def _scaled_condition(A, w):
    """Condition number of dR/dw with columns scaled by |w| and rows equilibrated."""
    As = np.asarray(A, float) * np.maximum(np.abs(w), 1e-3)[None, :]
    rows = np.abs(As).max(axis=1)
    if not np.all(rows > 0):
        return math.inf
    return float(np.linalg.cond(As / rows[:, None]))


def _ift(A, B, w):
    """dw/dq = -A^-1 B, or SingularGaitJacobianError when A is (numerically) singular."""
    cond = _scaled_condition(A, w)
    if not math.isfinite(cond) or cond > JACOBIAN_CONDITION_LIMIT:
        raise SingularGaitJacobianError(
            f"the gait Jacobian dR/dw is singular (scaled condition number {cond:.3g} > "
            f"{JACOBIAN_CONDITION_LIMIT:g}): the gait is at a fold of its family, where the derivatives "
            "with respect to the parameters do not exist"
        )
    return -np.linalg.solve(np.asarray(A, float), np.asarray(B, float)), cond


def _elasticity(value, derivative, pvalue):
    """(p / y) dy/dp: d ln|y| / d ln p; 0 when p = 0, NaN when y = 0."""
    if not math.isfinite(derivative) or value == 0 or not math.isfinite(value):
        return math.nan
    return derivative * pvalue / value


@dataclass(frozen=True, eq=False)
class Sensitivities:
    """Exact derivatives of a gait's outputs with respect to its seven parameters (SI units).

    Parameters are :data:`PARAMETER_NAMES` = (mass kg, gravity m/s^2,
    stiffness N/m, damping Ns/m^2 or Ns/m, leg_length m, landing_angle rad,
    speed m/s); outputs :data:`OUTPUT_NAMES` with :data:`OUTPUT_UNITS`.
    Derivatives are total: the gait (torque, touchdown velocity, stance time)
    moves with the parameter so that it stays periodic at the target speed.

    Attributes
    ----------
    gait : GaitResult
        The gait differentiated.
    parameter_names, output_names : tuple of str
        The names of the parameters (columns) and outputs (rows).
    parameter_values : ndarray (7,)
        q = (m, g, k, c, l0, beta, speed).
    output_values : ndarray (12,)
        The outputs at the gait (multiplier moduli recomputed at SENSITIVITY_SETTINGS).
    derivatives : ndarray (12, 7)
        dy_i/dq_j, in output unit per parameter unit; NaN where undefined.
    elasticities : ndarray (12, 7)
        (q_j / y_i) dy_i/dq_j = d ln|y_i| / d ln q_j (dimensionless). For the
        landing angle the same definition with beta in rad; 0 for c = 0.
    unknowns_derivatives : ndarray (4, 7)
        dw/dq for w = (tau, vx, vy, T_s).
    multipliers, regulated_multipliers : complex ndarray (2,)
        Open-loop and regulated Floquet multipliers, largest modulus first.
    multiplier_derivatives, regulated_multiplier_derivatives : complex ndarray (2, 7)
        dmu/dq; NaN if the multipliers are repeated.
    multiplier_modulus_derivatives, regulated_multiplier_modulus_derivatives : ndarray (2, 7)
        d|mu|/dq; NaN if repeated.
    multipliers_simple, regulated_multipliers_simple : bool
        The two multipliers are distinct, so their derivatives exist.
    map_jacobian_derivatives, regulated_map_jacobian_derivatives : ndarray (2, 2, 7)
        Total dM/dq of the return-map Jacobians.
    jacobian_condition : float
        Scaled condition number of dR/dw.
    residual : float
        Max-norm of the gait equations at SENSITIVITY_SETTINGS (m/s, body weights).
    compute_time : float
        Wall time (s).
    """

    gait: GaitResult
    parameter_values: np.ndarray
    output_values: np.ndarray
    derivatives: np.ndarray
    elasticities: np.ndarray
    unknowns_derivatives: np.ndarray
    multipliers: np.ndarray
    multiplier_derivatives: np.ndarray
    multiplier_modulus_derivatives: np.ndarray
    multipliers_simple: bool
    regulated_multipliers: np.ndarray
    regulated_multiplier_derivatives: np.ndarray
    regulated_multiplier_modulus_derivatives: np.ndarray
    regulated_multipliers_simple: bool
    map_jacobian_derivatives: np.ndarray
    regulated_map_jacobian_derivatives: np.ndarray
    jacobian_condition: float
    residual: float
    compute_time: float = field(compare=False)
    parameter_names: Tuple[str, ...] = PARAMETER_NAMES
    output_names: Tuple[str, ...] = OUTPUT_NAMES

    @staticmethod
    def _index(names, name, what):
        try:
            return names.index(name)
        except ValueError:
            raise ParameterError(f"{what} must be one of {', '.join(names)}, got {name!r}") from None

    def _direction(self, parameter):
        if parameter in DIRECTIONS:
            return DIRECTIONS[parameter]
        self._index(self.parameter_names + tuple(DIRECTIONS), parameter, "parameter")
        return {parameter: 1.0}

    def parameter_unit(self, name: str) -> str:
        """The SI unit of parameter ``name`` of the gait's model (or of the speed)."""
        return PARAMETER_UNITS["speed"] if name == "speed" else self.gait.model.spec(name).unit

    def value(self, output: str) -> float:
        """The output's value at the gait (SI units)."""
        return float(self.output_values[self._index(self.output_names, output, "output")])

    def elasticity(self, output: str, parameter: str) -> float:
        """d ln|y| / d ln q for one output and a parameter or a :data:`DIRECTIONS` name."""
        i = self._index(self.output_names, output, "output")
        return float(sum(a * self.elasticities[i, self.parameter_names.index(n)]
                         for n, a in self._direction(parameter).items()))

    def derivative(self, output: str, parameter: str) -> float:
        """d output / d parameter in SI units; for a direction, dy/ds with s its first parameter (the others
        follow it)."""
        i = self._index(self.output_names, output, "output")
        direction = self._direction(parameter)
        if len(direction) == 1:
            return float(self.derivatives[i, self.parameter_names.index(parameter)])
        lead = next(iter(direction))
        s = self.parameter_values[self.parameter_names.index(lead)]
        total = 0.0
        for n, a in direction.items():
            j = self.parameter_names.index(n)
            total += a * self.derivatives[i, j] * self.parameter_values[j] / s
        return float(total)

    def rows(self, directions: bool = True) -> List[Row]:
        """Tidy rows, one per output x parameter (and x direction if ``directions``).

        Keys: output, output_unit, output_value, parameter, parameter_unit,
        parameter_value, derivative, elasticity, defined.
        """
        names = list(self.parameter_names) + (list(DIRECTIONS) if directions else [])
        out: List[Row] = []
        for i, y in enumerate(self.output_names):
            for name in names:
                lead = next(iter(DIRECTIONS[name])) if name in DIRECTIONS else name
                d = self.derivative(y, name)
                out.append({
                    "output": y,
                    "output_unit": OUTPUT_UNITS[y],
                    "output_value": float(self.output_values[i]),
                    "parameter": name,
                    "parameter_unit": self.parameter_unit(lead),
                    "parameter_value": float(self.parameter_values[self.parameter_names.index(lead)]),
                    "derivative": d,
                    "elasticity": self.elasticity(y, name),
                    "defined": bool(math.isfinite(d)),
                })
        return out

    def to_dict(self) -> Dict[str, object]:
        """A JSON-able dict: {output: {parameter: {"derivative", "elasticity"}}} plus the flags."""
        table = {
            y: {q: {"derivative": _json_float(self.derivatives[i, j]), "elasticity": _json_float(self.elasticities[i, j])}
                for j, q in enumerate(self.parameter_names)}
            for i, y in enumerate(self.output_names)
        }
        return {
            "parameters": dict(zip(self.parameter_names, map(float, self.parameter_values))),
            "outputs": dict(zip(self.output_names, map(_json_float, self.output_values))),
            "sensitivities": table,
            "multipliers": [[float(z.real), float(z.imag)] for z in self.multipliers],
            "multipliers_simple": self.multipliers_simple,
            "regulated_multipliers": [[float(z.real), float(z.imag)] for z in self.regulated_multipliers],
            "regulated_multipliers_simple": self.regulated_multipliers_simple,
            "jacobian_condition": self.jacobian_condition,
            "residual": self.residual,
        }


def _json_float(v):
    v = float(v)
    return v if math.isfinite(v) else None


def gait_sensitivities(gait: GaitResult, *, backend: BackendSpec = None) -> "Sensitivities":
    """Exact derivatives and elasticities of a gait with respect to its seven parameters.

    Parameters
    ----------
    gait : GaitResult
        A verified gait from :func:`hipslip_casadi.solve_gait`.
    backend : str, SolverOptions, GaitBackend or callable, optional
        Whose differentiable stride (:meth:`~hipslip_casadi.gait.GaitBackend.stride_function`) is differentiated
        (:func:`hipslip_casadi.backend_for`); default CVODES at :data:`SENSITIVITY_SETTINGS`.

    Returns
    -------
    Sensitivities

    Raises
    ------
    ParameterError
        ``gait`` is not a GaitResult, or it does not solve the gait equations
        (max residual above :data:`RESIDUAL_LIMIT` at SENSITIVITY_SETTINGS).
    SingularGaitJacobianError
        dR/dw is singular (a fold): dw/dq does not exist.
    SensitivityError
        The stance integration failed or returned non-finite derivatives.

    Notes
    -----
    Multiplier derivatives are NaN (flagged by ``multipliers_simple`` /
    ``regulated_multipliers_simple`` = False) at a repeated eigenvalue, where
    they do not exist; see the module docstring.
    """
    t0 = time.perf_counter()
    if not isinstance(gait, GaitResult):
        raise ParameterError(f"gait must be a hipslip_casadi.GaitResult, got {type(gait).__name__}")
    if backend is None:  # derivative-grade CVODES
        backend = SolverOptions(integrator=SENSITIVITY_SETTINGS)
    chosen: Any = backend_for(backend, equations=gait.equations)
    w = gait.unknowns()
    p = gait.model.vector(gait.parameters)
    speed = float(gait.target)
    R, R_w, R_q, Y, Y_w, Y_q, vM, vM_w, vM_q = _stride_derivatives(chosen, w, p, speed)
    residual = float(np.abs(R).max())
    if residual > RESIDUAL_LIMIT:
        raise ParameterError(
            f"gait does not solve the gait equations: residual {residual:.3g} > {RESIDUAL_LIMIT:g}; "
            "pass a GaitResult returned by solve_gait"
        )
    dw, cond = _ift(R_w, R_q, w)
    dY = Y_q + Y_w @ dw
    dvM = vM_q + vM_w @ dw  # (8, 7)
    (dM_o, mu_o, dmu_o, dmod_o, dmax_o, simple_o), (dM_r, mu_r, dmu_r, dmod_r, dmax_r, simple_r) = (
        _map_derivatives(vM, dvM, k) for k in (0, 1))
    values = np.r_[Y, abs(mu_o[0]), abs(mu_r[0])]
    derivs = np.vstack([dY, dmax_o, dmax_r])
    q = np.r_[p, speed]
    elast = np.array([[_elasticity(values[i], derivs[i, j], q[j]) for j in range(len(q))]
                      for i in range(len(values))])
    return Sensitivities(
        gait=gait,
        parameter_names=gait.model.parameter_names + ("speed",),
        parameter_values=_readonly(q),
        output_values=_readonly(values),
        derivatives=_readonly(derivs),
        elasticities=_readonly(elast),
        unknowns_derivatives=_readonly(dw),
        multipliers=_readonly(mu_o),
        multiplier_derivatives=_readonly(dmu_o),
        multiplier_modulus_derivatives=_readonly(dmod_o),
        multipliers_simple=simple_o,
        regulated_multipliers=_readonly(mu_r),
        regulated_multiplier_derivatives=_readonly(dmu_r),
        regulated_multiplier_modulus_derivatives=_readonly(dmod_r),
        regulated_multipliers_simple=simple_r,
        map_jacobian_derivatives=_readonly(dM_o),
        regulated_map_jacobian_derivatives=_readonly(dM_r),
        jacobian_condition=cond,
        residual=residual,
        compute_time=time.perf_counter() - t0,
    )


def _stride_derivatives(backend: Any, w: np.ndarray, p: np.ndarray, speed: float) -> Tuple[np.ndarray, ...]:
    """The residual, outputs and return-map Jacobians with their first derivatives in (w, q), at the gait:
    (R, R_w, R_q, Y, Y_w, Y_q, vec M, its w and q derivatives); SensitivityError if not finite."""
    first, second = _functions(backend)
    try:
        with captured_stderr():
            R, R_w, R_q, Y, Y_w, Y_q = (np.array(x, float) for x in first(w, p, speed))
            vM, vM_w, vM_q = (np.array(x, float) for x in second(w, p, speed))
    except RuntimeError:
        raise SensitivityError("the stance integration failed while computing the sensitivities") from None
    R, Y, vM = R.ravel(), Y.ravel(), vM.ravel()
    if not all(np.all(np.isfinite(x)) for x in (R, R_w, R_q, Y, Y_w, Y_q, vM, vM_w, vM_q)):
        raise SensitivityError("the sensitivities are not finite (the stride integration returned NaN)")
    return R, R_w, R_q, Y, Y_w, Y_q, vM, vM_w, vM_q


def _map_derivatives(vM: np.ndarray, dvM: np.ndarray, k: int) -> Tuple[Any, ...]:
    """The return map ``k`` (0 open loop, 1 regulated) from its vec and its derivatives: (dM, then
    :func:`_eigen_derivatives`' multipliers, their derivatives, the moduli's, the largest modulus's, simple)."""
    M = vM[4 * k:4 * k + 4].reshape(2, 2, order="F")
    dM = dvM[4 * k:4 * k + 4].reshape(2, 2, -1, order="F")
    return (dM, *_eigen_derivatives(M, dM))
