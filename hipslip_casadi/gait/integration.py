"""Integrating the stance: the CVODES settings and the one builder of stance integrators.

Every CVODES integration of the stance in the package -- the reference stride
map, the event-located check, the simulation, the sensitivities, the optimal
control's re-simulation -- is :func:`stance_integrator` of a
:class:`~hipslip_casadi.gait.equations.GaitEquations` DAE, with the options of
an :class:`IntegratorSettings` (or the check's own).
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass, replace
from typing import Any, Dict, List, Optional, Sequence

import casadi as ca
import numpy as np

from ..validation import check_bool, check_int, check_real
from .equations import GaitEquations

__all__ = ["IntegratorSettings", "stance_integrator", "BufferedFunction"]


@dataclass(frozen=True)
class IntegratorSettings:
    """CVODES settings for the stance integration.

    Parameters
    ----------
    reltol, abstol : float
        Relative and absolute tolerances. The default 1e-10 gives
        derivative-grade Jacobians (CVODES defaults of 1e-6 give ~1e-6 errors).
    max_num_steps : int
        Step limit per stance.
    sensitivity_error_control : bool
        CVODES's ``fsens_err_con``: include the forward sensitivities in the
        error test. Off by default (faster). Measured here: the return-map
        Jacobians (Floquet multipliers) agree to ~1e-9 with it on or off, and
        with a 1e-12 integrator, and match central finite differences to 1e-5
        (tests/test_floquet.py).
    """

    reltol: float = 1e-10
    abstol: float = 1e-10
    max_num_steps: int = 20000
    sensitivity_error_control: bool = False

    def __post_init__(self):
        for name in ("reltol", "abstol"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), "", low=0.0, high=1e-2))
        check_int("max_num_steps", self.max_num_steps, 100, 10**8)
        check_bool("sensitivity_error_control", self.sensitivity_error_control)

    def tighter(self, factor: float = 100.0) -> "IntegratorSettings":
        """These settings with tolerances ``factor`` times tighter (and room for the extra steps)."""
        return replace(self, reltol=self.reltol / factor, abstol=self.abstol / factor,
                       max_num_steps=min(self.max_num_steps * 5, 10**8))

    def options(self) -> Dict[str, Any]:
        """The CVODES options of these settings."""
        return {
            "reltol": self.reltol,
            "abstol": self.abstol,
            "max_num_steps": self.max_num_steps,
            # sensitivities feed only the Newton Jacobian: not error-controlled (faster).
            # Error control on the work quadratures makes the step sequence, and so
            # the residual, noisy at the 1e-9 level: left off (the work integrals
            # still agree with an independent RK4 to ~1e-8, tests/test_independent_integration.py)
            "fsens_err_con": bool(self.sensitivity_error_control),
            "quad_err_con": False,
            # the stance ODE is not stiff: Adams with functional iteration is ~2x
            # faster than the BDF/Newton default at the same tolerance
            "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional",
            "disable_internal_warnings": True,
            "show_eval_warnings": False,
        }


def stance_integrator(equations: GaitEquations, options: Dict[str, Any],
                      grid: Optional[Sequence[float]] = None, *, quadratures: Optional[Sequence[int]] = None,
                      name: str = "stance", torque: str = "constant") -> ca.Function:
    """A CVODES integrator of the scaled stance DAE (:meth:`GaitEquations.stance_dae`), built once and cached.

    Parameters
    ----------
    equations
        Which stance.
    options : dict
        CVODES options (:meth:`IntegratorSettings.options` or the check's).
    grid : sequence of float, optional
        Output points in the scaled stance time s, after 0 (default: only s = 1).
    quadratures : sequence of int, optional
        Which rows of the DAE's quadratures to integrate (default all; ``()`` none).
        Error-controlled quadratures change the step sequence, so the check
        integrates only those it uses.
    name : str
        The CasADi function's name (part of the cache key); default ``"stance"``.
    torque : {"constant", "linear", "linear-split"}
        ``"constant"`` (default): the DAE's parameters ``p = (tau, T_s, model parameters)``.
        ``"linear"``: a torque linear in the scaled time, ``tau(s) = a + (b - a) s``, with
        ``p = (a, b, T_s, model parameters)`` (the optimal control's re-simulation).
        ``"linear-split"``: ``tau = tau+ - tau-``, both linear in s, ``p = (a+, b+, a-, b-, T_s, model
        parameters)``, and two more quadrature rows after the DAE's, ``int tau+ theta' dt`` and
        ``int tau- theta' dt`` (the smooth work of the optimal control's slack torques).
    """
    if torque not in ("constant", "linear", "linear-split"):
        raise ValueError(f"torque must be 'constant', 'linear' or 'linear-split', got {torque!r}")
    rows = None if quadratures is None else tuple(int(i) for i in quadratures)
    key = (equations, tuple(sorted((k, _hashable(v)) for k, v in options.items())),
           None if grid is None else tuple(float(s) for s in grid), rows, name, torque)
    return _cached_integrator(key)


def _hashable(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


@functools.lru_cache(maxsize=None)
def _cached_integrator(key: Any) -> ca.Function:
    equations, options, grid, rows, name, torque = key
    dae = equations.stance_dae()
    ode, quad = dae["ode"], dae["quad"]
    problem = {"x": dae["x"], "p": dae["p"]}
    if torque == "linear":  # tau(s) = a + (b - a) s in the scaled time s
        a, b, s = ca.SX.sym("a"), ca.SX.sym("b"), ca.SX.sym("s")
        ode, quad = (ca.substitute(e, dae["tau"], a + (b - a) * s) for e in (ode, quad))
        problem.update(t=s, p=ca.vertcat(a, b, dae["T_s"], dae["params"]))
    elif torque == "linear-split":  # tau(s) = tau+(s) - tau-(s), each a + (b - a) s
        q, s = ca.SX.sym("q", 4), ca.SX.sym("s")
        tp, tm = q[0] + (q[1] - q[0]) * s, q[2] + (q[3] - q[2]) * s
        model = equations.model
        thd = model.stance_quantities(dae["z"], dae["tau"], model.symbols(dae["params"]))["thetadot"]
        quad = ca.vertcat(quad, dae["T_s"] * tp * thd, dae["T_s"] * tm * thd)
        ode, quad = (ca.substitute(e, dae["tau"], tp - tm) for e in (ode, quad))
        problem.update(t=s, p=ca.vertcat(q, dae["T_s"], dae["params"]))
    problem["ode"] = ode
    if rows is None:
        problem["quad"] = quad
    elif rows:
        problem["quad"] = ca.vertcat(*[quad[i] for i in rows])
    opts = {k: (list(v) if isinstance(v, tuple) else v) for k, v in options}
    return ca.integrator(name, "cvodes", problem, 0.0, list(grid) if grid is not None else 1.0, opts)


class BufferedFunction:
    """A CasADi function with dense inputs and outputs, called through its buffer interface.

    The inputs are copied into arrays bound to the function's buffers instead of being converted
    to DM, and the outputs are read from bound arrays: it skips the conversions of ``f(...)`` and
    ``.full()``, a noticeable share of a lean residual's cost (``benchmarks/bench_gait.py``). The
    buffers are per thread. Calling returns new arrays (column-major, shaped as the outputs).
    """

    def __init__(self, f: ca.Function) -> None:
        # dense outputs: a buffer holds the nonzeros only (a Jacobian with structural zeros would be short)
        outs = f.call(f.mx_in())
        f = ca.Function(f.name(), f.mx_in(), [ca.densify(o) for o in outs], f.name_in(), f.name_out())
        self.f = f
        self._local = threading.local()
        self._shapes = [f.size_out(i) if f.size2_out(i) > 1 else None for i in range(f.n_out())]

    def __call__(self, *args: Any) -> List[np.ndarray]:
        b = getattr(self._local, "b", None)
        if b is None:
            buf: Any  # CasADi's FunctionBuffer: its stub asks for a size the Python binding does not take
            buf, ev = self.f.buffer()
            ins: List[Any] = [np.zeros(self.f.nnz_in(i)) for i in range(self.f.n_in())]
            outs: List[Any] = [np.zeros(self.f.nnz_out(i)) for i in range(self.f.n_out())]
            for i, a in enumerate(ins):
                buf.set_arg(i, memoryview(a))
            for i, a in enumerate(outs):
                buf.set_res(i, memoryview(a))
            b = self._local.b = (buf, ev, ins, outs)
        _, ev, ins, outs = b
        for a, v in zip(ins, args):
            a[:] = np.ravel(v) if np.ndim(v) else v
        ev()
        return [o.copy() if shape is None else o.reshape(shape, order="F").copy()
                for o, shape in zip(outs, self._shapes)]
