"""Floquet multipliers: the Jacobians of the touchdown-to-touchdown map, from the Jacobian of the gait equations.

One reduction for every backend, the simulation's regulators and the symbolic
second-order sensitivities. It starts from the 4 x 4 Jacobian ``J = dR/dw`` of
the gait residual (rows: vx, vy periodicity, speed S, liftoff H; columns: tau,
vx, vy, T_s), as numbers or as a CasADi matrix:

* :func:`reduced_stride_jacobian` eliminates the stance time by the liftoff
  equation (implicit function theorem): the stride's Jacobian from (tau, vx, vy)
  to (next vx, next vy, S);
* :func:`return_map_jacobians` gives the 2 x 2 Jacobians in (vx, vy) of the
  touchdown-to-touchdown map: ``M_open`` with the torque held fixed, and
  ``M_regulated`` with the torque re-solved every stride so that the stride's
  speed equals the target (the paper's regulation).

The residual rows are P - v (P the next touchdown velocity), so ``P_v = J_v + I``;
the scaling of S and H cancels. Where a denominator vanishes the numeric result is NaN.
"""

from __future__ import annotations

import math
from typing import Any, List, Tuple

import casadi as ca
import numpy as np

from ..exceptions import ParameterError

__all__ = ["reduced_stride_jacobian", "return_map_jacobians", "return_map_jacobians_lanes", "return_map_multipliers",
           "return_map_multipliers_lanes", "multipliers_of", "multipliers_of_maps", "max_modulus", "energy_map_slope"]


def reduced_stride_jacobian(J: Any) -> Any:
    """The stride's Jacobian at a fixed liftoff rule: rows (next vx, next vy, speed S), columns (tau, vx, vy).

    The stance time is eliminated by the liftoff equation (the implicit function
    theorem on row H of ``J``): ``A = F_x - F_T H_x / H_T`` with ``F`` the next
    touchdown velocity and the speed. ``J`` is the 4 x 4 Jacobian of the gait
    residual (numeric or CasADi); numeric NaN where ``H_T`` vanishes.
    """
    if not isinstance(J, (ca.SX, ca.MX)):
        return np.array(_reduced_rows(_numeric(J)), float)
    rows = _reduced_rows([[J[i, j] for j in range(4)] for i in range(4)], symbolic=True)
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def _numeric(J: Any) -> List[List[float]]:
    """A numeric gait Jacobian as nested lists of floats; ParameterError unless it is 4 x 4."""
    A = np.asarray(J, float)
    if A.shape != (4, 4):
        raise ParameterError(f"J must be the 4 x 4 Jacobian of the gait residual, got an array of shape {A.shape}")
    return A.tolist()


def _reduced_rows(J: List[List[Any]], symbolic: bool = False) -> List[List[Any]]:
    """:func:`reduced_stride_jacobian` on the entries of ``J`` as nested lists (floats, CasADi scalars, or
    arrays of lanes: :func:`return_map_jacobians_lanes`).

    Numeric entries are computed in float arithmetic, the same operations in the same order as NumPy's
    elementwise arithmetic did (the same bits) without its per-element overhead (it runs in every
    verification); all NaN where ``H_T`` is zero (for arrays of lanes, that is left to the caller).
    """
    H_T = J[3][3]
    if not symbolic and not isinstance(H_T, np.ndarray) and H_T == 0.0:
        return [[math.nan] * 3 for _ in range(3)]
    rows = []
    for i in range(3):
        row = []
        for j in range(3):
            a = J[i][j] + (1.0 if i < 2 and j == i + 1 else 0.0)  # residual rows are P - v: P_v = J_v + I
            row.append(a - J[i][3] * J[3][j] / H_T)
        rows.append(row)
    return rows


def return_map_jacobians(J: Any) -> Tuple[Any, Any]:
    """``(M_open, M_regulated)`` from the gait-residual Jacobian ``J`` (numpy 4x4 or CasADi).

    From :func:`reduced_stride_jacobian` ``A``: ``M_open = A[0:2, 1:3]`` (torque
    held); ``M_regulated`` also eliminates the torque by the speed row,
    ``A[0:2, 1:3] - A[0:2, 0] A[2, 1:3] / A[2, 0]``. Numeric input gives numpy
    arrays (NaN where a denominator vanishes); symbolic input CasADi matrices.
    """
    if isinstance(J, (ca.SX, ca.MX)):
        A = reduced_stride_jacobian(J)
        M_open = A[0:2, 1:3]
        return M_open, M_open - ca.mtimes(A[0:2, 0], A[2, 1:3]) / A[2, 0]  # type: ignore[arg-type,operator]
    M_open, M_reg = _map_rows(J)
    return np.array(M_open, float), np.array(M_reg, float)


def _map_rows(J: Any) -> Tuple[List[List[float]], List[List[float]]]:
    """The numeric ``(M_open, M_regulated)`` of :func:`return_map_jacobians` as nested lists of floats."""
    a = _reduced_rows(_numeric(J))
    M_open = [a[0][1:3], a[1][1:3]]
    c = a[2][0]
    if c != 0.0:  # as M_open - np.outer(A[0:2, 0], A[2, 1:3]) / A[2, 0], element by element
        M_reg = [[M_open[i][j] - a[i][0] * a[2][j + 1] / c for j in range(2)] for i in range(2)]
    else:
        M_reg = [[math.nan, math.nan], [math.nan, math.nan]]
    return M_open, M_reg


def return_map_jacobians_lanes(J: Any) -> Tuple[np.ndarray, np.ndarray]:
    """:func:`return_map_jacobians` of ``n`` numeric gait Jacobians: ``(M_open, M_regulated)``, (n, 2, 2) each.

    The entries of one Jacobian are here arrays of the lanes' entries, and the reduction is that of
    :func:`return_map_jacobians` on them: the same operations in the same order as on
    one Jacobian's floats, so each lane's maps are those of :func:`return_map_jacobians` bit for bit; NaN
    where a lane's denominator is zero.

    Parameters
    ----------
    J : array_like, shape (n, 4, 4)
        The Jacobians of the gait residual in (tau, vx, vy, T_s), one a lane.
    """
    J = np.asarray(J, float)
    if J.ndim != 3 or J.shape[1:] != (4, 4):
        raise ParameterError(f"J must be n 4 x 4 Jacobians of the gait residual, got an array of shape {J.shape}")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a = _reduced_rows([[J[:, i, j] for j in range(4)] for i in range(4)])
        c = a[2][0]
        M_open = np.array([a[0][1:3], a[1][1:3]]).transpose(2, 0, 1)
        M_reg = np.array([[M_open[:, i, j] - a[i][0] * a[2][j + 1] / c for j in range(2)]
                          for i in range(2)]).transpose(2, 0, 1)
    M_open[J[:, 3, 3] == 0.0] = math.nan
    M_reg[(J[:, 3, 3] == 0.0) | (c == 0.0)] = math.nan
    return M_open, M_reg


def energy_map_slope(J: Any) -> float:
    """The slope of the return map at fixed system energy, from the Jacobian of gait equations with the energy given.

    Where a stride conserves the system energy (the passive SLIP), the touchdown-to-touchdown map keeps the
    energy surface, and on it the map is one-dimensional: in the touchdown ``vy`` with ``vx`` following from
    the energy, its slope is ``M_yy + M_yx dvx/dvy`` with ``dvx/dvy = -E_vy / E_vx`` (row 3 of ``J`` is
    the energy's gradient; ``M`` is ``M_open`` of :func:`return_map_jacobians`). The apex height is a
    monotonic function of the touchdown ``vy`` at fixed energy, so this is also the slope of the apex return
    map at a fixed point (Seyfarth et al. 2002): self-stable where its modulus is below 1, a period doubling
    where it passes -1 and a fold (the fixed points merging) where it passes +1. NaN where ``E_vx`` is 0.

    Parameters
    ----------
    J : array_like, shape (4, 4)
        The Jacobian of the gait residual of equations with the energy given, in (tau, vx, vy, T_s), at a
        conservative stride.
    """
    rows = _numeric(J)
    E_vx, E_vy = rows[2][1], rows[2][2]
    if E_vx == 0.0:
        return math.nan
    M_open, _ = _map_rows(J)
    return float(M_open[1][1] - M_open[1][0] * E_vy / E_vx)


def return_map_multipliers(J: Any) -> Tuple[Tuple[Tuple[float, float], ...], Tuple[Tuple[float, float], ...]]:
    """The Floquet multipliers of both return maps of a numeric gait Jacobian ``J`` (4x4).

    ``(open, regulated)``: :func:`multipliers_of` of each map of :func:`return_map_jacobians`, both by one
    call (:func:`multipliers_of_maps`); a map with a non-finite entry gets two ``(nan, nan)`` pairs (the
    regulated map does not exist where the torque does not move the speed measure).

    Parameters
    ----------
    J : array_like, shape (4, 4)
        The Jacobian of the gait residual in (tau, vx, vy, T_s).
    """
    maps = _map_rows(J)
    finite = [all(math.isfinite(v) for row in M for v in row) for M in maps]
    nan = ((math.nan, math.nan),) * 2
    if all(finite):
        return multipliers_of_maps(*maps)  # type: ignore[return-value]
    return tuple(multipliers_of(M) if ok else nan for M, ok in zip(maps, finite))  # type: ignore[return-value]


def return_map_multipliers_lanes(J: Any) -> List[Tuple[Tuple[Tuple[float, float], ...], Tuple[Tuple[float, float], ...]]]:
    """:func:`return_map_multipliers` of ``n`` gait Jacobians (the same values, bit for bit): the maps of
    :func:`return_map_jacobians_lanes`, every finite one of every lane in one LAPACK call.

    Parameters
    ----------
    J : array_like, shape (n, 4, 4)
        The Jacobians of the gait residual, one a lane.
    """
    M_open, M_reg = return_map_jacobians_lanes(J)
    n = len(M_open)
    maps = np.empty((2 * n, 2, 2))
    maps[0::2], maps[1::2] = M_open, M_reg  # lane i's open map at 2 i, its regulated at 2 i + 1
    finite = np.isfinite(maps.reshape(2 * n, 4)).all(axis=1)
    nan = ((math.nan, math.nan),) * 2
    pairs: List[Any] = [nan] * (2 * n)
    for k, m in zip(np.flatnonzero(finite).tolist(), _eigen_pairs(maps[finite])):
        pairs[k] = m
    return [(pairs[2 * i], pairs[2 * i + 1]) for i in range(n)]


def multipliers_of(M: Any) -> Tuple[Tuple[float, float], ...]:
    """Eigenvalues of a 2x2 map Jacobian as (re, im) pairs, largest modulus first.

    Parameters
    ----------
    M : array_like, shape (2, 2)
        A return-map Jacobian (:func:`return_map_jacobians`) on the touchdown velocity (vx, vy).
    """
    return multipliers_of_maps(M)[0]


def multipliers_of_maps(*maps: Any) -> Tuple[Tuple[Tuple[float, float], ...], ...]:
    """:func:`multipliers_of` of each of several 2x2 maps, by one LAPACK call on their stack.

    The stacked call runs the same ``geev`` on each matrix as separate calls would (bit-identical,
    checked on 20,000 random pairs); one call costs less than two (a verification needs the open and the
    regulated map's).

    Parameters
    ----------
    *maps : array_like, shape (2, 2)
        Return-map Jacobians, finite (LinAlgError otherwise).
    """
    return tuple(_eigen_pairs(np.array(maps, float)))


def _eigen_pairs(maps: np.ndarray) -> List[Tuple[Tuple[float, float], ...]]:
    """The (re, im) eigenvalue pairs of each of a stack of finite 2x2 maps (k, 2, 2), largest modulus first: one
    LAPACK call on the stack."""
    if not len(maps):
        return []
    ev = np.linalg.eigvals(maps)
    return list(tuple((z.real, z.imag) for z in sorted(row.tolist(), key=lambda z: (-abs(z), -z.imag)))
                 for row in ev)


def max_modulus(multipliers: Tuple[Tuple[float, float], ...]) -> float:
    """Largest modulus of (re, im) multiplier pairs.

    Parameters
    ----------
    multipliers : tuple of (float, float)
        (re, im) pairs as :func:`multipliers_of` returns them; at least one.
    """
    return max(math.hypot(*z) for z in multipliers)
