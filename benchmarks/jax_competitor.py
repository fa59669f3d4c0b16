"""The benchmark sweep's grid solved as a competent JAX user would: the competitor of issue 22 (a script and a module).

    python3 benchmarks/jax_competitor.py [--out FILE.npz] [--devices 2] [--steps 10] [--cache DIR] [--check]

Benchmark-only (needs JAX, the ``jax`` extra; JAX runs on the CPU here). Written from the model's
equations (Ackerman & Seipel 2016 with the package's conventions, ``hipslip_casadi/dynamics.py``), not
from the package's code, so it shares nothing with the package but the equations:

* stance in foot coordinates (X = x - x_f, y, vx, vy), eqs (1)-(9), in time scaled by the stance time
  ``T_s`` (an unknown), integrated by a fixed-step 8th-order Runge-Kutta method (Cooper & Verner's
  11-stage method) with :data:`STEPS` steps; touchdown at the landing angle (eq 10);
* liftoff as an equation: the vertical ground force F_y = F_L sin(theta) + F_T cos(theta) vanishes at
  the end of the stance (eq 11), in body weights;
* ballistic flight in closed form (eqs 12-13) to the descending crossing of y = l0 sin(beta);
* unknowns (tau, vx, vy, T_s) at touchdown and four equations: vx and vy periodicity, step length over
  stride time (touchdown to touchdown) = the target speed, and the liftoff equation; Newton's method
  with the Jacobian by forward-mode differentiation (``jax.jacfwd``), float64;
* the grid of ``benchmarks/bench_sweep.py`` (Krel 10-30 (25) x gravity 0.2-1.5 g0 (20) x mass 0.8-1.5 m0
  (20), k = m g Krel / l0, 3 m/s, c = 20,000 Ns/m^2 bilinear, Table 1 otherwise): the 500 lines of
  constant (Krel, mass) are the lanes (``jax.vmap``), split over the CPU devices (2 by default, with
  ``XLA_FLAGS=--xla_force_host_platform_device_count``, through ``jax.shard_map``, before JAX 0.6
  ``jax.experimental.shard_map``); each lane is
  reached from the paper's nominal gait by a short continuation at the first gravity, then walked
  along gravity (``jax.lax.scan``), each Newton solve warm-started from the last converged gravity;
* after the solve, one more integration per point for what the validity flag needs: the positive
  torque work (eqs 14-16, max(tau thetadot, 0) as a fifth state), the flight time, the liftoff
  clearance and the vertical force on the Runge-Kutta nodes inside the stance.

A point is *valid* (:func:`solve_grid`'s ``valid``) when Newton converged (every finite residual below
:data:`RESIDUAL_TOLERANCE`, the package's residual_tolerance), T_s > 0, the flight time is at least
:data:`MIN_FLIGHT_TIME`, the liftoff height is not below the touchdown height and the vertical force is
positive on every interior Runge-Kutta step node (the first-zero liftoff, checked on the nodes only:
nothing finer, no second discretisation, no multipliers; the package's verification does all of that).

As a script it prints one JSON line: the valid count, the compile and solve times (wall s, and the
process's CPU s: less sensitive to the machine's load) and the devices; ``--cache DIR`` uses JAX's
persistent compilation cache there (a second run then loads the compiled solve instead of compiling it);
``--out`` saves the per-point arrays (:func:`solve_grid`'s dict) as .npz; ``--check`` solves the
paper's nominal gait (Table 1, k = 10 kN/m, 3 m/s) and prints its torque and positive work instead.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import time

__all__ = ["GRID", "STEPS", "RESIDUAL_TOLERANCE", "MIN_FLIGHT_TIME", "NOMINAL", "import_jax", "grid_values",
           "solve_grid", "solve_point"]

#: The grid of benchmarks/bench_sweep.py: (Krel values), (gravity factors of g0), (mass factors of m0).
GRID = ((10.0, 30.0, 25), (0.2, 1.5, 20), (0.8, 1.5, 20))
G0, M0 = 9.81, 63.3  # Table 1's nominal gravity (m/s^2) and mass (kg)
DAMPING, LEG_LENGTH, LANDING_ANGLE, SPEED = 20_000.0, 1.0, math.radians(65.0), 3.0  # Ns/m^2, m, rad, m/s
#: The paper's nominal gait (m, g, k, speed) and a guess of its unknowns (tau N m, vx, vy m/s, T_s s).
NOMINAL = ((M0, G0, 10_000.0, SPEED), (210.0, 3.15, -0.73, 0.198))
#: Runge-Kutta steps over the stance.
STEPS = 10
#: Newton converged: every residual (m/s, m/s, m/s, body weights) below this (the package's residual_tolerance).
RESIDUAL_TOLERANCE = 1e-9
#: A running gait: flight time at least this (s).
MIN_FLIGHT_TIME = 1e-4
#: Newton iterations at most: a warm-started solve along gravity, a step of the start's continuation.
NEWTON_ITERATIONS = 12
#: Steps of the continuation from the nominal gait to each lane's first point (in log m, log g, log k).
START_STEPS = 6


def import_jax(devices: int = 2, cache=None):
    """JAX configured for this benchmark: float64, ``devices`` CPU devices; ImportError naming the extra.

    The device count is set through XLA_FLAGS before JAX is first imported (it has no effect after);
    ``cache``: a folder for JAX's persistent compilation cache (default None: none).
    """
    flag = f"--xla_force_host_platform_device_count={devices}"
    if "jax" not in sys.modules and flag not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flag).strip()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    try:
        import jax
    except ImportError as err:
        raise ImportError("the JAX competitor needs JAX: pip install 'hipslip-casadi[jax]' (or pip install jax)") \
            from err
    jax.config.update("jax_enable_x64", True)
    if cache is not None:
        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return jax


def grid_values():
    """``(Krel, gravity m/s^2, mass kg)`` of the grid as three lists (numpy.linspace, as the sweep's grid)."""
    import numpy as np

    (k0, k1, nk), (g0, g1, ng), (m0, m1, nm) = GRID
    return (np.linspace(k0, k1, nk), np.linspace(g0, g1, ng) * G0, np.linspace(m0, m1, nm) * M0)


# Cooper & Verner's 11-stage explicit Runge-Kutta method of order 8 (1972).
_S = math.sqrt(21.0)
_A = (
    (),
    (1 / 2,),
    (1 / 4, 1 / 4),
    (1 / 7, (-7 - 3 * _S) / 98, (21 + 5 * _S) / 49),
    ((11 + _S) / 84, 0.0, (18 + 4 * _S) / 63, (21 - _S) / 252),
    ((5 + _S) / 48, 0.0, (9 + _S) / 36, (-231 + 14 * _S) / 360, (63 - 7 * _S) / 80),
    ((10 - _S) / 42, 0.0, (-432 + 92 * _S) / 315, (633 - 145 * _S) / 90, (-504 + 115 * _S) / 70,
     (63 - 13 * _S) / 35),
    (1 / 14, 0.0, 0.0, 0.0, (14 - 3 * _S) / 126, (13 - 3 * _S) / 63, 1 / 9),
    (1 / 32, 0.0, 0.0, 0.0, (91 - 21 * _S) / 576, 11 / 72, (-385 - 75 * _S) / 1152, (63 + 13 * _S) / 128),
    (1 / 14, 0.0, 0.0, 0.0, 1 / 9, (-733 - 147 * _S) / 2205, (515 + 111 * _S) / 504, (-51 - 11 * _S) / 56,
     (132 + 28 * _S) / 245),
    (0.0, 0.0, 0.0, 0.0, (-42 + 7 * _S) / 18, (-18 + 28 * _S) / 45, (-273 - 53 * _S) / 72, (301 + 53 * _S) / 72,
     (28 - 28 * _S) / 45, (49 - 7 * _S) / 18),
)
_B = (9 / 180, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 49 / 180, 64 / 180, 49 / 180, 9 / 180)


def _rk8_step(f, y, h):
    """One step of Cooper & Verner's 8th-order method for the autonomous ``y' = f(y)``, y a tuple of arrays."""
    k = []
    for row in _A:
        k.append(f(tuple(yc + h * sum(a * kj[c] for a, kj in zip(row, k) if a != 0.0) if k else yc
                         for c, yc in enumerate(y))))
    return tuple(yc + h * sum(b * ki[c] for b, ki in zip(_B, k) if b != 0.0) for c, yc in enumerate(y))


def _model(jax, steps=STEPS):
    """The model's functions in JAX: ``residual(w, prm)`` and ``details(w, prm)``, prm = (m, g, k); ``steps``
    Runge-Kutta steps over the stance.

    The stance state is a tuple of scalars (X, y, vx, vy[, positive work]) rather than a stacked vector:
    XLA then sees only elementwise arithmetic (under vmap, on lanes), no slicing and stacking.
    """
    jnp = jax.numpy
    y_td = LEG_LENGTH * math.sin(LANDING_ANGLE)  # touchdown height (eq 10)

    def forces(z, tau, prm):
        """(F_x, F_y, hip power) at the stance state z = (X, y, vx, vy, ...) (eqs 1-9, 14-15)."""
        m, g, k = prm[0], prm[1], prm[2]
        X, y, vx, vy = z[:4]
        l = jnp.sqrt(X * X + y * y)  # eq 2
        ldot = (X * vx + y * vy) / l  # eq 3
        cos_t, sin_t = -X / l, y / l  # theta = atan2(y, x_f - x), eq 1
        F_L = k * (LEG_LENGTH - l) - DAMPING * ldot * (LEG_LENGTH - l)  # eq 4, bilinear damping
        F_T = tau / l  # eq 7
        thetadot = (y * vx - X * vy) / (l * l)  # eq 15
        return F_T * sin_t - F_L * cos_t, F_L * sin_t + F_T * cos_t, tau * thetadot

    def stance(w, prm, work=False):
        """The stance over s = t / T_s in [0, 1] from touchdown: the state at its end, or (with ``work``, the
        positive work as a fifth state) the states at the end of every step, each stacked (steps,)."""
        tau, vx, vy, Ts = w[0], w[1], w[2], w[3]
        m, g = prm[0], prm[1]

        def rhs(z):
            Fx, Fy, P = forces(z, tau, prm)
            d = (z[2], z[3], Fx / m, Fy / m - g) + ((jnp.maximum(P, 0.0),) if work else ())  # eqs 8-9, 16
            return tuple(Ts * di for di in d)

        zero = 0.0 * vx
        z0 = (zero - LEG_LENGTH * math.cos(LANDING_ANGLE), zero + y_td, vx, vy) + ((zero,) if work else ())  # eq 10
        if not work:
            return jax.lax.fori_loop(0, steps, lambda i, z: _rk8_step(rhs, z, 1.0 / steps), z0)

        def step(z, _):
            z = _rk8_step(rhs, z, 1.0 / steps)
            return z, z

        return jax.lax.scan(step, z0, None, length=steps)[1]

    def flight_time(zf, g):
        """Ballistic flight (eqs 12-13) from liftoff zf to the descending crossing of the touchdown height."""
        return (zf[3] + jnp.sqrt(zf[3] ** 2 + 2 * g * (zf[1] - y_td))) / g

    def residual(w, prm):
        """The four gait equations: vx, vy periodicity (m/s), speed - target (m/s), F_y at liftoff (body weights)."""
        tau, vx, vy, Ts = w[0], w[1], w[2], w[3]
        m, g = prm[0], prm[1]
        zf = stance(w, prm)
        t_f = flight_time(zf, g)
        step = zf[0] + LEG_LENGTH * math.cos(LANDING_ANGLE) + zf[2] * t_f
        Fy = forces(zf, tau, prm)[1]
        return jnp.stack([zf[2] - vx, zf[3] - g * t_f - vy, step / (Ts + t_f) - SPEED, Fy / (m * g)])

    def details(w, prm):
        """(positive work J, flight time s, liftoff clearance m, least F_y on the interior step nodes N)."""
        nodes = stance(w, prm, work=True)
        zf = tuple(n[-1] for n in nodes)
        Fy_inner = forces(tuple(n[:-1] for n in nodes), w[0], prm)[1]
        return zf[4], flight_time(zf, prm[1]), zf[1] - y_td, jnp.min(Fy_inner)

    return residual, details


def _newton(jax, residual):
    """Newton's method on ``residual(w, prm)``: ``newton(w0, prm) -> (w, max |r| at w, Newton steps taken)``.

    Each iteration evaluates the residual and its Jacobian together (``jax.jacfwd`` with the residual as
    its auxiliary output: one stance integration with four tangents), stops where every residual is
    below :data:`RESIDUAL_TOLERANCE` or one is not finite, and otherwise steps; at most
    :data:`NEWTON_ITERATIONS` evaluations. The residual returned is the one evaluated at the ``w`` returned.
    """
    jnp = jax.numpy
    jac = jax.jacfwd(lambda w, prm: (residual(w, prm),) * 2, has_aux=True)

    def newton(w0, prm):
        def cond(state):
            _, r, _, i = state
            going = ~(jnp.max(jnp.abs(r)) < RESIDUAL_TOLERANCE) & jnp.all(jnp.isfinite(r))
            return (i == 0) | ((i < NEWTON_ITERATIONS) & going)

        def body(state):
            _, _, w, i = state
            J, r = jac(w, prm)
            return w, r, w - jnp.linalg.solve(J, r), i + 1

        w, r, _, i = jax.lax.while_loop(cond, body, (w0, jnp.full(4, jnp.inf), w0, 0))
        return w, jnp.max(jnp.abs(r)), jnp.maximum(i - 1, 0)

    return newton


def _converged(jnp, w, rmax):
    return (rmax < RESIDUAL_TOLERANCE) & jnp.all(jnp.isfinite(w)) & (w[3] > 0)


def _lane_solver(jax, steps=STEPS):
    """``lane(krel, mass, gravities) -> (w (G, 4), max |r| (G,), iterations (G,), work, t_f, clearance, min F_y)``:
    one line of constant (Krel, mass) along the gravity values, from the nominal gait."""
    jnp = jax.numpy
    residual, details = _model(jax, steps)
    newton = _newton(jax, residual)
    (m_n, g_n, k_n, _), w_n = NOMINAL

    def lane(krel, mass, gravities):
        # the parameters (m, g, k) walked: the continuation from the nominal gait to the lane's first point
        # (in log m, log g, log k), then the gravity values; one scan, so one Newton solve is compiled
        log_start = jnp.log(jnp.array([m_n, g_n, k_n]))
        log_end = jnp.log(jnp.stack([mass, gravities[0], mass * gravities[0] * krel / LEG_LENGTH]))
        lam = jnp.linspace(0.0, 1.0, START_STEPS + 1)[1:-1, None]
        path = jnp.concatenate([jnp.exp(log_start + lam * (log_end - log_start)),
                                jnp.stack([jnp.full_like(gravities, mass), gravities,
                                           mass * gravities * krel / LEG_LENGTH], axis=1)])

        def walk(w_last, prm):  # each point warm-started from the last converged one
            w, rmax, its = newton(w_last, prm)
            return jnp.where(_converged(jnp, w, rmax), w, w_last), (w, rmax, its)

        _, (w, rmax, its) = jax.lax.scan(walk, jnp.array(w_n), path)
        w, rmax, its, prm = w[START_STEPS - 1:], rmax[START_STEPS - 1:], its[START_STEPS - 1:], path[START_STEPS - 1:]
        return (w, rmax, its, *jax.vmap(details)(w, prm))

    return lane


def solve_grid(devices: int = 2, *, steps: int = STEPS, start: str = "high", cache=None):
    """The benchmark's grid solved on ``devices`` CPU devices: per-point arrays and the timings.

    Parameters
    ----------
    devices : int
        CPU devices the lanes are split over (the process's first JAX import fixes the count).
    steps : int
        Runge-Kutta steps over the stance (default :data:`STEPS`).
    start : {"high", "low"}
        Which end of the gravity range each lane starts at (the walk goes to the other end).
    cache : str or path, optional
        A folder for JAX's persistent compilation cache (default None: compile).

    Returns
    -------
    dict
        Arrays indexed ``[i_relative_stiffness, i_gravity, i_mass]`` (the sweep's grid indices):
        ``krel``, ``gravity`` (m/s^2), ``mass`` (kg), ``unknowns`` (..., 4: tau N m, vx, vy m/s, T_s s),
        ``residual`` (max |r|), ``iterations``, ``positive_work`` (J), ``flight_time`` (s), ``clearance``
        (m), ``min_inner_vertical_force`` (N), ``converged`` and ``valid`` (bool, see the module's
        docstring); and the floats ``compile_s`` (tracing, lowering and XLA compilation) and
        ``solve_s`` (the compiled call, results ready), wall s, ``compile_cpu_s`` and ``solve_cpu_s``, the
        process's CPU s over the same, ``lower_s`` and ``lower_cpu_s`` the part of the compilation that
        traces and lowers to XLA (the rest is XLA's compiler, or a load from the persistent cache), the
        ints ``devices`` and ``steps``.
    """
    import numpy as np

    jax = import_jax(devices, cache)
    jnp = jax.numpy
    from jax.sharding import Mesh, PartitionSpec

    if len(jax.devices()) < devices:
        raise RuntimeError(f"JAX has {len(jax.devices())} CPU devices, {devices} asked for: import jax after "
                           "setting XLA_FLAGS=--xla_force_host_platform_device_count")
    krel, gravity, mass = grid_values()
    order = slice(None, None, -1) if start == "high" else slice(None)
    K, M = np.meshgrid(krel, mass, indexing="ij")  # lanes: (Krel, mass) lines of the grid
    lanes = K.size
    pad = (-lanes) % devices
    K_l = np.concatenate([K.ravel(), np.full(pad, K.ravel()[-1])])
    M_l = np.concatenate([M.ravel(), np.full(pad, M.ravel()[-1])])
    lane = _lane_solver(jax, steps)
    mesh = Mesh(np.array(jax.devices()[:devices]), ("lanes",))
    spec = PartitionSpec("lanes")

    if hasattr(jax, "shard_map"):  # JAX 0.6 on
        shard = functools.partial(jax.shard_map, check_vma=False)
    else:  # pragma: no cover - JAX 0.4-0.5: the experimental one
        from jax.experimental.shard_map import shard_map

        shard = functools.partial(shard_map, check_rep=False)

    @jax.jit
    def solve(k, m, g):
        batch = jax.vmap(lane, in_axes=(0, 0, None))
        return shard(lambda k, m: batch(k, m, g), mesh=mesh, in_specs=(spec, spec), out_specs=spec)(k, m)

    args = (jnp.asarray(K_l), jnp.asarray(M_l), jnp.asarray(gravity[order]))
    t, c = time.perf_counter(), time.process_time()
    lowered = solve.lower(*args)
    lower_s, lower_cpu_s = time.perf_counter() - t, time.process_time() - c
    compiled = lowered.compile()
    compile_s, compile_cpu_s = time.perf_counter() - t, time.process_time() - c
    t, c = time.perf_counter(), time.process_time()
    out = jax.block_until_ready(compiled(*args))
    solve_s, solve_cpu_s = time.perf_counter() - t, time.process_time() - c
    w, rmax, its, work, t_f, clearance, fy_min = (np.asarray(a)[:lanes] for a in out)

    def grid(a):  # (lanes, G, ...) in walk order -> [i_krel, i_gravity, i_mass, ...]
        a = a.reshape(len(krel), len(mass), len(gravity), *a.shape[2:])[:, :, order]
        return np.swapaxes(a, 1, 2)

    w, rmax, its, work, t_f, clearance, fy_min = map(grid, (w, rmax, its, work, t_f, clearance, fy_min))
    converged = (rmax < RESIDUAL_TOLERANCE) & np.isfinite(w).all(axis=-1) & (w[..., 3] > 0)
    valid = converged & (t_f >= MIN_FLIGHT_TIME) & (clearance >= 0) & (fy_min > 0)
    Kg, Gg, Mg = np.meshgrid(krel, gravity, mass, indexing="ij")
    return {"krel": Kg, "gravity": Gg, "mass": Mg, "unknowns": w, "residual": rmax, "iterations": its,
            "positive_work": work, "flight_time": t_f, "clearance": clearance, "min_inner_vertical_force": fy_min,
            "converged": converged, "valid": valid, "compile_s": compile_s, "solve_s": solve_s,
            "compile_cpu_s": compile_cpu_s, "solve_cpu_s": solve_cpu_s,
            "lower_s": lower_s, "lower_cpu_s": lower_cpu_s, "devices": devices, "steps": steps}


def solve_point(mass: float = M0, gravity: float = G0, stiffness: float = 10_000.0, guess=None, steps: int = STEPS):
    """One gait at 3 m/s (Table 1 otherwise) by the same Newton solve: ``(unknowns, max |r|, details)``.

    Parameters
    ----------
    mass, gravity, stiffness : float
        m (kg), g (m/s^2), k (N/m); default the paper's nominal gait.
    guess : sequence of 4 floats, optional
        Start (tau N m, vx, vy m/s, T_s s); default :data:`NOMINAL`'s.
    steps : int
        Runge-Kutta steps over the stance (default :data:`STEPS`).

    ``details`` is (positive work J, flight time s, clearance m, least interior F_y N).
    """
    import numpy as np

    jax = import_jax(1)
    jnp = jax.numpy
    residual, details = _model(jax, steps)
    prm = jnp.array([mass, gravity, stiffness])
    w, rmax, _ = jax.jit(_newton(jax, residual))(jnp.array(NOMINAL[1] if guess is None else guess, float), prm)
    return np.asarray(w), float(rmax), tuple(float(v) for v in jax.jit(details)(w, prm))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--devices", type=int, default=2, help="CPU devices (default 2)")
    ap.add_argument("--out", help="save the per-point arrays to this .npz file")
    ap.add_argument("--steps", type=int, default=STEPS, help=f"RK8 steps over the stance (default {STEPS})")
    ap.add_argument("--cache", help="JAX's persistent compilation cache in this folder (default: none)")
    ap.add_argument("--check", action="store_true", help="solve the nominal gait only and print it")
    a = ap.parse_args(argv)
    try:
        import_jax(a.devices, a.cache)
    except ImportError as err:
        print(f"jax_competitor: {err}", file=sys.stderr)
        return 2
    if a.check:
        w, rmax, (work, t_f, _, _) = solve_point(steps=a.steps)
        print(json.dumps({"torque": float(w[0]), "unknowns": [float(v) for v in w], "residual": rmax,
                          "positive_work": work, "flight_time": t_f}))
        return 0
    res = solve_grid(a.devices, steps=a.steps, cache=a.cache)
    if a.out:
        import numpy as np

        np.savez(a.out, **{k: v for k, v in res.items() if not isinstance(v, (int, float))})
    print(json.dumps({"points": int(res["valid"].size), "valid": int(res["valid"].sum()),
                      "converged": int(res["converged"].sum()),
                      **{k: v for k, v in res.items() if isinstance(v, (int, float))}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
