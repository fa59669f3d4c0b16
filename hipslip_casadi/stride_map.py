"""The touchdown-to-touchdown stride map as CasADi functions.

The mode sequence is fixed (stance, then flight): the stance duration ``T_s``
is an input, time is scaled by it (``t = T_s s``, ``s`` in [0, 1]) and CVODES
integrates the stance equations of :mod:`hipslip_casadi.dynamics` over ``s``.
Liftoff is not detected by an event: the gait solver imposes it as the
equation ``F_y(T_s) = 0`` (eq 11) and then verifies that it is the *first* zero.
Flight is closed form.

Inputs shared by every function here

* ``w = (tau, vx, vy, T_s)``: hip torque (N m), touchdown velocity (m/s) and
  stance duration (s);
* ``p = (m, g, k, c, l0, beta)``: :meth:`Parameters.vector`;
* ``speed``: target average forward speed (m/s) (residual only).

Functions are built once per damping model and integrator tolerance and cached.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .dynamics import flight_to_touchdown, stance_ode, stance_quantities

__all__ = ["IntegratorSettings", "StrideMap", "get_stride_map", "RESIDUAL_NAMES", "STRIDE_OUTPUTS"]

#: Names and units of the four gait equations, in order.
RESIDUAL_NAMES = (
    "vx periodicity (m/s)",
    "vy periodicity (m/s)",
    "average speed (m/s)",
    "vertical force at liftoff (body weights)",
)

#: Named outputs of StrideMap.stride, in order.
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
    "residual",
)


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
        from .exceptions import ParameterError
        from .parameters import _check_real

        for name in ("reltol", "abstol"):
            object.__setattr__(self, name, _check_real(name, getattr(self, name), "", low=0.0, high=1e-2))
        if isinstance(self.max_num_steps, bool) or not isinstance(self.max_num_steps, int) or not (
            100 <= self.max_num_steps <= 10**8
        ):
            raise ParameterError(f"max_num_steps must be an integer in [100, 1e8], got {self.max_num_steps!r}")
        if not isinstance(self.sensitivity_error_control, bool):
            raise ParameterError(
                f"sensitivity_error_control must be True or False, got {self.sensitivity_error_control!r}"
            )

    def options(self):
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


class StrideMap:
    """CasADi functions of one stride for one damping model.

    Attributes
    ----------
    residual : casadi.Function
        ``(w[4], p[6], speed) -> r[4]``, the gait equations (see RESIDUAL_NAMES).
    stride : casadi.Function
        ``(w[4], p[6], speed) -> (liftoff_state, positive_work, ...)``: every
        quantity of one stride, named as in ``STRIDE_OUTPUTS``.
    return_map_jacobians : casadi.Function
        ``(w[4], p[6]) -> (M_open[2x2], M_regulated[2x2])``: Jacobians of the
        touchdown-to-touchdown map in (vx, vy), by exact CVODES sensitivities.
        ``M_open`` holds the torque fixed; ``M_regulated`` re-solves the torque
        each stride so that the stride's average speed equals the target (the
        paper's stride-to-stride regulation). In both the stance time follows
        from the liftoff condition (eq 11) by the implicit function theorem.
    """

    def __init__(self, damping_model="bilinear", settings=IntegratorSettings()):
        self.damping_model = damping_model
        self.settings = settings
        z = ca.SX.sym("z", 4)
        tau = ca.SX.sym("tau")
        Ts = ca.SX.sym("T_s")
        p = ca.SX.sym("p", 6)
        pl = [p[i] for i in range(6)]
        rhs, quad = stance_ode(z, tau, pl, damping_model)
        dae = {"x": z, "p": ca.vertcat(tau, Ts, p), "ode": Ts * rhs, "quad": Ts * quad}
        self._dae = dae
        self._integrator = ca.integrator("stance", "cvodes", dae, 0.0, 1.0, settings.options())
        q = stance_quantities(z, tau, pl, damping_model)
        self._point_names = ("F_x", "F_y", "l", "ldot", "theta", "thetadot", "P_tau", "P_damper", "E_spring")
        self.point = ca.Function(
            "stance_point", [z, tau, p], [q[n] for n in self._point_names], ["z", "tau", "p"], list(self._point_names)
        )
        self.stride = self._build_stride()
        self.residual = ca.Function(
            "gait_residual",
            self.stride.mx_in(),
            [self.stride(*self.stride.mx_in())[-1]],
            ["w", "p", "speed"],
            ["r"],
        )
        self.return_map_jacobians = self._build_return_map_jacobians()
        self._grids = {}

    def _build_return_map_jacobians(self):
        w = ca.MX.sym("w", 4)
        p = ca.MX.sym("p", 6)
        out = dict(zip(STRIDE_OUTPUTS, self.stride(w, p, 0.0)))
        m, g = p[0], p[1]
        # next touchdown velocity P, liftoff condition H, stride average speed S
        F = ca.vertcat(out["next_velocity"], out["liftoff_vertical_force"] / (m * g),
                       out["step_length"] / out["stride_time"])
        J = ca.jacobian(F, w)  # columns: tau, vx, vy, T_s
        P_v, P_tau, P_T = J[0:2, 1:3], J[0:2, 0], J[0:2, 3]
        H_v, H_tau, H_T = J[2, 1:3], J[2, 0], J[2, 3]
        S_v, S_tau, S_T = J[3, 1:3], J[3, 0], J[3, 3]
        M_open = P_v - ca.mtimes(P_T, H_v) / H_T
        A = ca.vertcat(ca.horzcat(S_tau, S_T), ca.horzcat(H_tau, H_T))
        M_reg = P_v - ca.mtimes(ca.horzcat(P_tau, P_T), ca.solve(A, ca.vertcat(S_v, H_v)))
        return ca.Function("return_map_jacobians", [w, p], [M_open, M_reg], ["w", "p"], ["M_open", "M_regulated"])

    def _build_stride(self):
        w = ca.MX.sym("w", 4)
        p = ca.MX.sym("p", 6)
        speed = ca.MX.sym("speed")
        tau, vx, vy, Ts = w[0], w[1], w[2], w[3]
        m, g, l0, beta = p[0], p[1], p[4], p[5]
        z0 = ca.vertcat(-l0 * ca.cos(beta), l0 * ca.sin(beta), vx, vy)
        sol = self._integrator(x0=z0, p=ca.vertcat(tau, Ts, p))
        zf, qf = sol["xf"], sol["qf"]
        lo = self.point(zf, tau, p)
        lo = dict(zip(self._point_names, lo))
        fl = flight_to_touchdown(zf, g, l0 * ca.sin(beta))
        step = zf[0] - z0[0] + fl["dx"]
        stride_time = Ts + fl["flight_time"]
        residual = ca.vertcat(
            fl["vx"] - vx,
            fl["vy"] - vy,
            step / stride_time - speed,
            lo["F_y"] / (m * g),
        )
        outs = [
            zf,
            qf[0],
            qf[1],
            qf[2],
            lo["E_spring"],
            lo["F_y"],
            lo["l"],
            ca.atan2(zf[1], -zf[0]),
            fl["flight_time"],
            ca.vertcat(fl["vx"], fl["vy"]),
            step,
            stride_time,
            fl["apex_height"],
            residual,
        ]
        return ca.Function("stride", [w, p, speed], outs, ["w", "p", "speed"], list(STRIDE_OUTPUTS))

    def evaluate(self, w, p, speed):
        """Evaluate every stride quantity numerically.

        Returns
        -------
        dict of float or numpy.ndarray
            Keys as in ``STRIDE_OUTPUTS``; raises RuntimeError if CVODES fails.
        """
        out = self.stride(np.asarray(w, float), np.asarray(p, float), float(speed))
        res = {}
        for name, val in zip(STRIDE_OUTPUTS, out):
            arr = np.array(val, dtype=float).ravel()
            res[name] = arr if arr.size > 1 else float(arr[0])
        return res

    def stance_grid_function(self, n):
        """CasADi function ``(w, p) -> (t[n+1], z[4, n+1], F_y[n+1], ...)`` on a uniform grid.

        The grid spans the stance from touchdown (index 0) to liftoff (index n).
        """
        if n not in self._grids:
            grid = list(np.linspace(0.0, 1.0, n + 1)[1:])
            integ = ca.integrator("stance_grid", "cvodes", self._dae, 0.0, grid, self.settings.options())
            w = ca.MX.sym("w", 4)
            p = ca.MX.sym("p", 6)
            tau, vx, vy, Ts = w[0], w[1], w[2], w[3]
            l0, beta = p[4], p[5]
            z0 = ca.vertcat(-l0 * ca.cos(beta), l0 * ca.sin(beta), vx, vy)
            sol = integ(x0=z0, p=ca.vertcat(tau, Ts, p))
            Z = ca.horzcat(z0, sol["xf"])
            Q = ca.horzcat(ca.DM.zeros(3, 1), sol["qf"])
            pts = self.point.map(n + 1)(Z, tau, ca.repmat(p, 1, n + 1))
            t = Ts * ca.DM(np.linspace(0.0, 1.0, n + 1)).T
            self._grids[n] = ca.Function(
                f"stance_grid_{n}",
                [w, p],
                [t, Z, Q] + list(pts),
                ["w", "p"],
                ["t", "z", "quad"] + list(self._point_names),
            )
        return self._grids[n]

    def stance_trajectory(self, w, p, n=200):
        """Stance trajectory sampled at ``n + 1`` uniform times, as numpy arrays.

        Returns
        -------
        dict
            ``t`` (s), ``z`` (4 x n+1: X, y, vx, vy), ``quad`` (3 x n+1 running
            positive work, net work, damper dissipation, J) and the stance
            quantities ``F_x``, ``F_y``, ``l``, ``ldot``, ``theta``, ``thetadot``,
            ``P_tau``, ``P_damper``, ``E_spring``.
        """
        f = self.stance_grid_function(int(n))
        out = f(np.asarray(w, float), np.asarray(p, float))
        names = f.name_out()
        res = {}
        for name, val in zip(names, out):
            arr = np.array(val, dtype=float)
            res[name] = arr if name in ("z", "quad") else arr.ravel()
        return res


@functools.lru_cache(maxsize=None)
def get_stride_map(damping_model="bilinear", settings=IntegratorSettings()):
    """The cached :class:`StrideMap` for a damping model and integrator settings."""
    return StrideMap(damping_model, settings)
