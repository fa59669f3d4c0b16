"""Floquet multipliers from CasADi's sensitivities against central finite differences of the map."""

import json
import math

import numpy as np
import pytest

from hipslip_casadi.model import HipSlip
from hipslip_casadi import IntegratorSettings, ParameterError, Parameters, get_stride_map, solve_gait
from hipslip_casadi.cli import main

# Finite differences of a map evaluated with CVODES at 1e-13 and step 1e-4:
# truncation ~1e-8, integrator noise ~1e-9, far below the 1e-5 agreement asked for.
FD_SETTINGS = IntegratorSettings(reltol=1e-13, abstol=1e-13, max_num_steps=100000)
H = 1e-4


def _liftoff(sm, tau, vx, vy, Ts, p):
    """Stance time of the first zero of eq (11) near Ts, by secant iteration on F_y(T_s)."""
    def f(T):
        return sm.evaluate([tau, vx, vy, T], p, 3.0)["liftoff_vertical_force"]

    a, b = Ts * (1 - 1e-3), Ts * (1 + 1e-3)
    fa, fb = f(a), f(b)
    for _ in range(50):
        c = b - fb * (b - a) / (fb - fa)
        a, fa, b, fb = b, fb, c, f(c)
        if abs(b - a) < 1e-15:
            break
    return b


def _open_map(sm, tau, v, Ts, p):
    T = _liftoff(sm, tau, v[0], v[1], Ts, p)
    return np.asarray(sm.evaluate([tau, v[0], v[1], T], p, 3.0)["next_velocity"])


def _regulated_map(sm, v, tau0, Ts0, p, speed):
    """Re-solve (tau, T_s) so that this stride's average speed is the target and it lifts off (eq 11)."""
    x = np.array([tau0, Ts0])
    for _ in range(30):
        def F(x):
            o = sm.evaluate([x[0], v[0], v[1], x[1]], p, speed)
            return np.array([o["step_length"] / o["stride_time"] - speed, o["liftoff_vertical_force"] / p[0]])

        f0 = F(x)
        J = np.column_stack([(F(x + d) - f0) / d[i] for i, d in enumerate(np.diag([1e-6, 1e-9]))])
        dx = np.linalg.solve(J, -f0)
        x = x + dx
        if np.all(np.abs(dx) < [1e-11, 1e-14]):
            break
    return np.asarray(sm.evaluate([x[0], v[0], v[1], x[1]], p, speed)["next_velocity"])


def _fd_jacobian(fun, v):
    cols = []
    for i in range(2):
        e = np.zeros(2)
        e[i] = H
        cols.append((fun(v + e) - fun(v - e)) / (2 * H))
    return np.column_stack(cols)


def _eig(M):
    return np.array(sorted(np.linalg.eigvals(M), key=lambda z: (-abs(z), -z.imag)))


CASES = {
    "nominal": Parameters(),
    "Krel=25 100/25": Parameters.from_relative_stiffness(25, gravity=0.25 * 9.81),
    "k=15kN/m 130/130": Parameters(stiffness=15000.0, mass=1.3 * 63.3),
    "linear c=1000": (Parameters(damping=1000.0), HipSlip(damping_model="linear")),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    params, model = CASES[request.param] if isinstance(CASES[request.param], tuple) else (CASES[request.param], None)
    return params, solve_gait(params, model=model)


def test_open_loop_multipliers_match_finite_differences(case):
    params, g = case
    sm = get_stride_map(FD_SETTINGS, model=g.model)
    p = params.vector()
    v = np.array(g.touchdown_velocity)
    M = _fd_jacobian(lambda u: _open_map(sm, g.torque, u, g.stance_time, p), v)
    # the map's fixed point: the FD map at v returns v
    assert np.allclose(_open_map(sm, g.torque, v, g.stance_time, p), v, atol=1e-8)
    ours = np.array([complex(*z) for z in g.floquet_multipliers])
    assert np.max(np.abs(_eig(M) - ours)) <= 1e-5
    assert g.stable == bool(np.all(np.abs(_eig(M)) < 1))


def test_regulated_multipliers_match_finite_differences(case):
    params, g = case
    sm = get_stride_map(FD_SETTINGS, model=g.model)
    p = params.vector()
    v = np.array(g.touchdown_velocity)
    M = _fd_jacobian(lambda u: _regulated_map(sm, u, g.torque, g.stance_time, p, g.speed), v)
    ours = np.array([complex(*z) for z in g.regulated_multipliers])
    assert np.max(np.abs(_eig(M) - ours)) <= 1e-5


def test_multipliers_in_cli_json(capsys):
    assert main(["solve", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert isinstance(d["stable"], bool) and d["stable"]
    mus = [complex(d[f"multiplier_{i}_re"], d[f"multiplier_{i}_im"]) for i in (1, 2)]
    assert "multiplier_3_re" not in d
    mods = [abs(z) for z in mus]
    assert mods == sorted(mods, reverse=True) and mods[0] < 1 and d["max_multiplier"] == mods[0]


def test_low_damping_destabilises_nominal():
    """With little damping the open-loop gait loses stability (the paper: c >= 14,000 kept all stable)."""
    nominal = solve_gait(Parameters())
    low = solve_gait(Parameters(damping=4000.0), initial_guess=nominal)
    assert nominal.stable and nominal.max_multiplier < 0.6
    assert not low.stable and low.max_multiplier > 1.1
    assert low.regulated_stable  # the stride-to-stride torque regulation stabilises it


def _numpy_maps(J):
    """The return maps as first written in NumPy (elementwise, in the same order): the statement the float-
    arithmetic reduction of hipslip_casadi.gait.return_map is held to."""
    J = np.asarray(J, float)
    shift = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        A = (J[:3, :3] + shift) - np.outer(J[:3, 3], J[3, :3]) / J[3, 3] if J[3, 3] != 0.0 else np.full((3, 3), np.nan)
        M_open = A[0:2, 1:3]
        M_reg = M_open - np.outer(A[0:2, 0], A[2, 1:3]) / A[2, 0] if A[2, 0] != 0.0 else np.full((2, 2), np.nan)
    return M_open, M_reg


def _numpy_multipliers(M):
    if not np.all(np.isfinite(M)):
        return ((math.nan, math.nan),) * 2
    ev = sorted(np.linalg.eigvals(M), key=lambda z: (-abs(z), -z.imag))
    return tuple((float(z.real), float(z.imag)) for z in ev)


def test_return_maps_and_multipliers_are_their_numpy_statement():
    """gait.return_map_jacobians / return_map_multipliers (float arithmetic, both maps' eigenvalues in one LAPACK
    call) are the NumPy statement bit for bit, NaN where a map does not exist; a J of another shape is refused."""
    from hipslip_casadi.gait import return_map_jacobians, return_map_multipliers

    rng = np.random.default_rng(7)
    cases = [rng.normal(size=(4, 4)) * 10.0 ** rng.uniform(-6, 6) for _ in range(2000)]
    for edit in ({(3, 3): 0.0}, {(3, 3): -0.0}, {(2, 0): 0.0, (2, 3): 0.0}, {(1, 2): math.nan}, {(0, 0): math.inf}):
        J = rng.normal(size=(4, 4))
        for ij, v in edit.items():
            J[ij] = v
        cases.append(J)
    cases.append(np.eye(4))  # repeated eigenvalues
    nan_regulated = 0
    for J in cases:
        want_open, want_reg = _numpy_maps(J)
        got_open, got_reg = return_map_jacobians(J)
        assert np.array_equal(got_open, want_open, equal_nan=True) and np.array_equal(got_reg, want_reg, equal_nan=True)
        got = return_map_multipliers(J)
        want = (_numpy_multipliers(want_open), _numpy_multipliers(want_reg))
        assert repr(got) == repr(want)
        nan_regulated += math.isnan(got[1][0][0]) and not math.isnan(got[0][0][0])
    assert nan_regulated >= 1  # the regulated map's NaN path was compared
    with pytest.raises(ParameterError, match=r"J must be the 4 x 4 Jacobian .* shape \(4,\)"):
        return_map_multipliers(np.zeros(4))
    # the lanes' statement (the verification in array form): every lane's the one-Jacobian values, bit for bit
    from hipslip_casadi.gait import return_map_jacobians_lanes, return_map_multipliers_lanes

    stack = np.array(cases)
    lanes_open, lanes_reg = return_map_jacobians_lanes(stack)
    for J, got, o, r in zip(cases, return_map_multipliers_lanes(stack), lanes_open, lanes_reg):
        want_open, want_reg = return_map_jacobians(J)
        assert np.array_equal(o, want_open, equal_nan=True) and np.array_equal(r, want_reg, equal_nan=True)
        assert repr(got) == repr(return_map_multipliers(J))
    with pytest.raises(ParameterError, match=r"J must be n 4 x 4 Jacobians .* shape \(4, 4\)"):
        return_map_multipliers_lanes(np.zeros((4, 4)))
