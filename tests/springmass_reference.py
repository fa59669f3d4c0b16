"""Independent references for the classic spring-mass models (issue 23): numpy only, nothing from the package.

This helper module (no tests in it) is what the package's passive-SLIP and spring-mass walking gaits are checked
against. It shares no code with hipslip_casadi: the equations of motion are written here from the models'
definitions, integrated by a hand-written adaptive Dormand-Prince 5(4) scheme with its dense output, and every
event is the FIRST zero of its function after the function has been positive (found on the dense output sampled
inside each step, then polished by Newton's method on real Dormand-Prince steps of the exact length, so the event
state carries the integration error only, not the interpolation error). SciPy is not used (CI has none).

Conventions (those of Seyfarth et al. 2002, Geyer et al. 2006 and the HybridDynamics SLIP presets):

- ``angle_of_attack`` (alpha0) is the leg angle at touchdown measured from the ground, in front of the body
  (90 deg = vertical leg); the leg is at rest length l0 at touchdown, so touchdown is at ``y = l0 sin(alpha0)``
  while descending, the foot at ``x_com + l0 cos(alpha0)``.
- The system energy is ``E = m g y + m |v|^2 / 2 + sum over loaded legs of k (l0 - l)^2 / 2`` (spring energy
  included; y is the COM height above the ground, l a leg's length from foot to COM).
- A leg lifts off when its length returns to l0 (its spring force is then zero, so the vertical ground force
  reaches zero at the same time).
- Running (one leg): the apex map takes the apex height (vy = 0 in flight) to the next apex height at fixed E; a
  stride is apex to apex (one step: a runner alternates legs, so "step frequency" is 1 / this period).
- Walking (two legs): single support, touchdown of the swing leg at ``y = l0 sin(alpha0)`` descending, double
  support with both springs, liftoff of the trailing leg at l = l0, single support on the new leg. The Poincare
  section is the single-support instant with vy = 0 (either direction); the 2-D map is (x of the COM relative to
  the stance foot, y) -> the same after one step, vx following from E.

Foot-relative coordinates in stance: X = x_com - x_foot (negative at touchdown: the foot is ahead).

Accuracy: every function takes ``rtol`` (the integrator's relative and absolute tolerance on the state); the
tests show the results move by less than 1e-9 when it is lowered from 1e-10 to 1e-12 (the default); a
Dormand-Prince result's error scales about as rtol^(4/5), so the default's is ~1e-11, far below the 1e-7 the
package is to be compared to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

#: The integrator's default tolerance (relative and absolute, on the state in SI units).
RTOL = 1e-12

# --------------------------------------------------------------------------------------------------------------
# Dormand-Prince 5(4) with dense output (Dormand & Prince 1980; dense output of Shampine 1986 as in Hairer,
# Norsett & Wanner, Solving ODEs I, sec. II.6)
# --------------------------------------------------------------------------------------------------------------

_A = np.array([
    [0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
])
#: 5th-order weights (stage 7 is f at the new point, FSAL, weight 0)
_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
#: 5th minus embedded 4th order weights: the local error estimate
_E = np.array([71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])
#: dense output: y(t0 + theta h) = y0 + h K^T P (theta, theta^2, theta^3, theta^4)
_P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])

Rhs = Callable[[np.ndarray], np.ndarray]
EventFunction = Callable[[np.ndarray], float]


def dp_step(rhs: Rhs, y: np.ndarray, f0: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Dormand-Prince 5(4) step of length h from y (f0 = rhs(y)).

    Returns (y_new, error estimate, stage matrix K of shape (7, n), K[6] = rhs(y_new)).
    """
    K = np.empty((7, y.size))
    K[0] = f0
    for i in range(1, 6):
        K[i] = rhs(y + h * (_A[i, :i] @ K[:i]))
    y_new = y + h * (_B[:6] @ K[:6])
    K[6] = rhs(y_new)
    return y_new, h * (_E @ K), K


def dense(y: np.ndarray, h: float, K: np.ndarray, theta: float) -> np.ndarray:
    """The step's continuous extension at t0 + theta h (0 <= theta <= 1), 4th-order accurate."""
    return y + h * (K.T @ (_P @ np.array([theta, theta**2, theta**3, theta**4])))


@dataclass
class Crossing:
    """An event: the first zero of events[index] (crossing from > 0 to <= 0) at time t with state y."""

    index: int
    t: float
    y: np.ndarray


@dataclass
class Segment:
    """The end of an integration: the terminal crossing and the non-terminal ones recorded on the way."""

    end: Crossing
    recorded: list[Crossing] = field(default_factory=list)
    steps: int = 0


def _time_derivative(g: EventFunction, rhs: Rhs, y: np.ndarray) -> float:
    """d g(y(t)) / dt along the flow, by a central difference along f (eps = 1e-7 s)."""
    f = rhs(y)
    eps = 1e-7
    return (g(y + eps * f) - g(y - eps * f)) / (2 * eps)


def _locate(g: EventFunction, rhs: Rhs, y0: np.ndarray, h: float, K: np.ndarray, lo: float, hi: float,
            ) -> tuple[float, np.ndarray]:
    """The zero of g inside a step between theta = lo (g > 0) and hi (g <= 0).

    Bisection on the dense output first (to 1e-14 of the step), then Newton on dt with the state of a real
    Dormand-Prince step of length dt from the step's start (whose error is below the accepted step's).
    Returns (dt from the step's start, state there).
    """
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if g(dense(y0, h, K, mid)) > 0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-14:
            break
    dt = 0.5 * (lo + hi) * h
    f0 = K[0]
    for _ in range(8):
        y_ev = dp_step(rhs, y0, f0, dt)[0] if dt > 0 else y0.copy()
        value = g(y_ev)
        rate = _time_derivative(g, rhs, y_ev)
        if rate == 0.0:
            break
        delta = value / rate
        dt -= delta
        if abs(delta) <= 1e-15 + 1e-14 * abs(dt):
            break
    dt = min(max(dt, 0.0), h)
    y_ev = dp_step(rhs, y0, f0, dt)[0] if dt > 0 else y0.copy()
    return dt, y_ev


def integrate(rhs: Rhs, y0: Sequence[float], events: Sequence[EventFunction], *, rtol: float = RTOL,
              terminal: Sequence[bool] | None = None, t_max: float = 10.0, h0: float = 1e-4,
              samples: int = 8) -> Segment:
    """Integrate dy/dt = rhs(y) from y0 at t = 0 until the first terminal event.

    Each event function is armed once it is positive (at the start or later) and fires at its first zero after
    that (a crossing from > 0 to <= 0); the functions are checked on the dense output at ``samples`` points inside
    every accepted step, so two crossings inside one step are not missed unless closer than a step / samples.
    A non-terminal event (``terminal[i]`` False) is recorded and re-armed when positive again.

    Args:
        rhs: the right-hand side f(y) (autonomous).
        y0: the initial state.
        events: event functions g(y).
        rtol: relative and absolute tolerance of the local error (mixed test atol = rtol).
        terminal: per event, whether it ends the integration (default: all terminal).
        t_max: the integration fails (RuntimeError) when no terminal event occurred by then.
        h0: the first step length.
        samples: dense-output samples per step for the event check.

    Returns:
        the terminal crossing, the recorded non-terminal ones and the number of accepted steps.
    """
    y = np.array(y0, dtype=float)
    terminal = [True] * len(events) if terminal is None else list(terminal)
    armed = [g(y) > 0 for g in events]
    f = rhs(y)
    t, h = 0.0, h0
    recorded: list[Crossing] = []
    steps = 0
    while t < t_max:
        h = min(h, t_max - t)
        y_new, err, K = dp_step(rhs, y, f, h)
        scale = rtol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        norm = math.sqrt(float(np.mean((err / scale) ** 2)))
        if norm > 1.0:
            h *= max(0.2, 0.9 * norm ** -0.2)
            continue
        steps += 1
        # events: the first crossing (in time) among the armed functions inside this step
        previous = 0.0
        first: tuple[float, int, np.ndarray] | None = None
        for j in range(1, samples + 1):
            theta = j / samples
            state = y_new if j == samples else dense(y, h, K, theta)
            for i, g in enumerate(events):
                value = g(state)
                if armed[i] and value <= 0:
                    dt, y_ev = _locate(g, rhs, y, h, K, previous, theta)
                    if not terminal[i]:
                        recorded.append(Crossing(i, t + dt, y_ev))
                        armed[i] = False
                    elif first is None or dt < first[0]:
                        first = (dt, i, y_ev)
                elif value > 0:
                    armed[i] = True
            if first is not None:
                recorded = [c for c in recorded if c.t <= t + first[0]]
                return Segment(Crossing(first[1], t + first[0], first[2]), recorded, steps)
            previous = theta
        t += h
        y, f = y_new, K[6]
        h *= min(5.0, max(0.2, 0.9 * max(norm, 1e-10) ** -0.2))
    raise RuntimeError(f"no terminal event within t_max = {t_max} s")


# --------------------------------------------------------------------------------------------------------------
# small numerical tools
# --------------------------------------------------------------------------------------------------------------


def brent(fun: Callable[[float], float], a: float, b: float, *, xtol: float = 1e-13, maxiter: int = 100) -> float:
    """A root of fun in [a, b] (fun(a), fun(b) of opposite signs): Brent's method (Brent 1973, zeroin)."""
    fa, fb = fun(a), fun(b)
    if fa == 0:
        return a
    if fb == 0:
        return b
    if fa * fb > 0:
        raise ValueError(f"no sign change in [{a}, {b}]: f = {fa}, {fb}")
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        if fb * fc > 0:
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2e-16 * abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:
                p, q = 2 * m * s, 1 - s
            else:
                q, r = fa / fc, fb / fc
                p = s * (2 * m * q * (q - r) - (b - a) * (r - 1))
                q = (q - 1) * (r - 1) * (s - 1)
            if p > 0:
                q = -q
            p = abs(p)
            if 2 * p < min(3 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = m
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = fun(b)
    raise RuntimeError("Brent's method did not converge")


def derivative(fun: Callable[[float], float], x: float, h: float) -> tuple[float, float]:
    """Central difference of fun at x with steps h and h/2, Richardson-combined.

    Returns (derivative, error estimate): the estimate is the difference between the combined value and the h/2
    central difference, i.e. the h/2 difference's error; the combined value's is smaller (a conservative check).
    """
    d1 = (fun(x + h) - fun(x - h)) / (2 * h)
    d2 = (fun(x + h / 2) - fun(x - h / 2)) / h
    combined = (4 * d2 - d1) / 3
    return float(combined), float(abs(combined - d2))


# --------------------------------------------------------------------------------------------------------------
# passive SLIP running (Seyfarth et al. 2002)
# --------------------------------------------------------------------------------------------------------------


class MapUndefined(ValueError):
    """The return map has no value at this state (the model's stride does not reach the next section)."""


@dataclass(frozen=True)
class SpringMass:
    """The parameters of a conservative spring-mass model: a point mass on massless linear spring legs.

    Args:
        mass: body mass m (kg).
        leg_length: leg rest length l0 (m).
        stiffness: stiffness k of a leg (N/m).
        gravity: g (m/s^2).
        angle_of_attack: alpha0 (rad), a leg's touchdown angle from the ground in front of the body.
        energy: the system energy E (J), m g y + m v^2 / 2 + the loaded springs' k (l0 - l)^2 / 2.
    """

    mass: float
    leg_length: float
    stiffness: float
    gravity: float
    angle_of_attack: float
    energy: float

    def __post_init__(self) -> None:
        for name in ("mass", "leg_length", "stiffness", "gravity", "energy"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.angle_of_attack < math.pi / 2:
            raise ValueError(f"angle_of_attack must be in (0, pi/2) rad, got {self.angle_of_attack}")

    @property
    def touchdown_height(self) -> float:
        """l0 sin(alpha0): the COM height at a leg's touchdown (m)."""
        return self.leg_length * math.sin(self.angle_of_attack)


@dataclass(frozen=True)
class Slip(SpringMass):
    """The passive spring-mass runner (one leg, no damping, no actuation); the defaults are Seyfarth et al.'s
    set-up: 80 kg, 1 m, 20 kN/m, 9.81 m/s^2, 68 deg, the energy of vx = 5 m/s at apex height 1 m (1784.8 J)."""

    mass: float = 80.0
    leg_length: float = 1.0
    stiffness: float = 20000.0
    gravity: float = 9.81
    angle_of_attack: float = math.radians(68.0)
    energy: float = 80.0 * 9.81 * 1.0 + 0.5 * 80.0 * 5.0**2

    def apex_speed(self, y_apex: float) -> float:
        """The forward speed at an apex of height y_apex (m/s), from the energy (leg unloaded in flight)."""
        v2 = 2 * (self.energy / self.mass - self.gravity * y_apex)
        if v2 <= 0:
            raise MapUndefined(f"apex height {y_apex} m is above the energy's reach (E = {self.energy} J)")
        return math.sqrt(v2)

    def stance_rhs(self, s: np.ndarray) -> np.ndarray:
        """d/dt of the foot-relative stance state (X, y, vx, vy): the spring pushes along the leg."""
        X, y = s[0], s[1]
        l = math.hypot(X, y)
        a = self.stiffness * (self.leg_length - l) / (self.mass * l)
        return np.array([s[2], s[3], a * X, a * y - self.gravity])

    def leg_force(self, s: np.ndarray) -> tuple[float, float]:
        """(F_x, F_y) of the ground on the body at a stance state (N)."""
        l = math.hypot(s[0], s[1])
        F = self.stiffness * (self.leg_length - l)
        return F * s[0] / l, F * s[1] / l

    def vertical_force_rate(self, s: np.ndarray) -> float:
        """dF_y/dt at a stance state (N/s), analytic: zero at the extrema of the vertical force."""
        X, y, vx, vy = s
        l = math.hypot(X, y)
        ldot = (X * vx + y * vy) / l
        k, l0 = self.stiffness, self.leg_length
        return k * (-ldot * y / l + (l0 - l) * (vy * l - y * ldot) / (l * l))

    def stance_energy(self, s: np.ndarray) -> float:
        """The system energy at a stance state (J)."""
        l = math.hypot(s[0], s[1])
        return (self.mass * self.gravity * s[1] + 0.5 * self.mass * (s[2] ** 2 + s[3] ** 2)
                + 0.5 * self.stiffness * (self.leg_length - l) ** 2)


@dataclass(frozen=True)
class SlipStride:
    """One apex-to-apex stride of the passive SLIP (times in s, lengths in m, speeds in m/s, forces in N).

    touchdown_state and liftoff_state are foot-relative (X, y, vx, vy). peak_vertical_force is the maximum of
    F_y in stance (located where dF_y/dt = 0, not sampled). max_energy_error is the largest |E(t) - E| at
    touchdown, the force extrema and liftoff (J).
    """

    apex_height: float
    apex_speed: float
    touchdown_state: np.ndarray
    liftoff_state: np.ndarray
    descent_time: float
    stance_time: float
    ascent_time: float
    next_apex_height: float
    next_apex_speed: float
    peak_vertical_force: float
    max_energy_error: float
    steps: int

    @property
    def period(self) -> float:
        """Apex to apex (s)."""
        return self.descent_time + self.stance_time + self.ascent_time

    @property
    def step_length(self) -> float:
        """COM travel apex to apex (m)."""
        return (self.apex_speed * self.descent_time + self.liftoff_state[0] - self.touchdown_state[0]
                + self.liftoff_state[2] * self.ascent_time)

    @property
    def mean_speed(self) -> float:
        """Step length / period (m/s)."""
        return self.step_length / self.period


def slip_stride(model: Slip, y_apex: float, *, rtol: float = RTOL) -> SlipStride:
    """The passive SLIP's stride from an apex of height y_apex (m) at the model's energy.

    Flight and the ballistic parts are closed form; the stance is integrated from touchdown (y = l0 sin alpha0,
    descending) to the first return of the leg length to l0. Raises MapUndefined when there is no next apex:
    the apex below the touchdown height (the foot would start under the ground), the energy too low, the body
    reaching the ground or moving backwards in stance, or a liftoff while descending.
    """
    m, g, l0, alpha = model.mass, model.gravity, model.leg_length, model.angle_of_attack
    y_td = model.touchdown_height
    if y_apex <= y_td:
        raise MapUndefined(f"apex height {y_apex} m is not above the touchdown height {y_td} m")
    vx = model.apex_speed(y_apex)
    t_down = math.sqrt(2 * (y_apex - y_td) / g)
    touchdown = np.array([-l0 * math.cos(alpha), y_td, vx, -g * t_down])

    def leg_extension(s: np.ndarray) -> float:  # l0 - l: > 0 loaded, first zero = liftoff
        return l0 - math.hypot(s[0], s[1])

    def height(s: np.ndarray) -> float:
        return s[1]

    def forward_speed(s: np.ndarray) -> float:
        return s[2]

    segment = integrate(model.stance_rhs, touchdown, [leg_extension, height, forward_speed,
                                                      model.vertical_force_rate],
                        terminal=[True, True, True, False], rtol=rtol, t_max=5.0)
    if segment.end.index == 1:
        raise MapUndefined("the body reached the ground in stance")
    if segment.end.index == 2:
        raise MapUndefined("the body stopped moving forward in stance")
    lo = segment.end.y
    if lo[3] <= 0:
        raise MapUndefined(f"liftoff while descending (vy = {lo[3]} m/s): no next apex")
    t_up = lo[3] / g
    states = [touchdown, lo] + [c.y for c in segment.recorded]
    peak = max(model.leg_force(s)[1] for s in states)
    return SlipStride(
        apex_height=y_apex, apex_speed=vx, touchdown_state=touchdown, liftoff_state=lo.copy(),
        descent_time=t_down, stance_time=segment.end.t, ascent_time=float(t_up),
        next_apex_height=float(lo[1] + lo[3] ** 2 / (2 * g)), next_apex_speed=float(lo[2]),
        peak_vertical_force=float(peak),
        max_energy_error=max(abs(model.stance_energy(s) - model.energy) for s in states), steps=segment.steps)


def apex_map(model: Slip, y_apex: float, *, rtol: float = RTOL) -> float:
    """The apex return map y_apex -> y_apex_next (m) at the model's energy (MapUndefined where it has none)."""
    return slip_stride(model, y_apex, rtol=rtol).next_apex_height


def apex_map_domain(model: Slip) -> tuple[float, float]:
    """The open interval of apex heights (m) the map can start from: above touchdown, below E / (m g)."""
    return model.touchdown_height, model.energy / (model.mass * model.gravity)


def slip_fixed_points(model: Slip, *, n: int = 60, rtol: float = RTOL, xtol: float = 1e-12) -> list[float]:
    """The apex map's fixed points y* (m): sign changes of P(y) - y on n points across the domain, refined by
    Brent's method (points where the map is undefined are skipped; a fixed point closer than a grid spacing to
    another may be missed: raise n)."""
    lo, hi = apex_map_domain(model)
    grid = lo + (hi - lo) * (np.arange(1, n + 1) / (n + 1)) ** 2  # denser just above touchdown

    def residual(y: float) -> float:
        return apex_map(model, y, rtol=rtol) - y

    values: list[float | None] = []
    for y in grid:
        try:
            values.append(residual(float(y)))
        except MapUndefined:
            values.append(None)
    roots = []
    for i in range(n - 1):
        a, b = values[i], values[i + 1]
        if a is not None and b is not None and a * b <= 0:
            roots.append(brent(residual, float(grid[i]), float(grid[i + 1]), xtol=xtol))
    return roots


def slip_fixed_point_near(model: Slip, y_a: float, y_b: float, *, rtol: float = RTOL,
                          xtol: float = 1e-12) -> float:
    """The fixed point of the apex map in the bracket [y_a, y_b] (m) (P(y) - y changes sign there)."""
    return brent(lambda y: apex_map(model, y, rtol=rtol) - y, y_a, y_b, xtol=xtol)


def slip_map_slope(model: Slip, y: float, *, h: float = 1e-4, rtol: float = RTOL) -> tuple[float, float]:
    """dP/dy at y by central differences with steps h and h/2 (Richardson); returns (slope, error estimate)."""
    return derivative(lambda z: apex_map(model, z, rtol=rtol), y, h)


def golden_minimum(fun: Callable[[float], float], a: float, b: float, *, xtol: float = 1e-7,
                   ) -> tuple[float, float]:
    """(x, fun(x)) at the minimum of a unimodal fun on [a, b], by golden-section search to xtol."""
    invphi = (math.sqrt(5) - 1) / 2
    c, d = b - invphi * (b - a), a + invphi * (b - a)
    fc, fd = fun(c), fun(d)
    while b - a > xtol:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - invphi * (b - a)
            fc = fun(c)
        else:
            a, c, fc = c, d, fd
            d = a + invphi * (b - a)
            fd = fun(d)
    return (c, fc) if fc < fd else (d, fd)


def slip_residual_minimum(model: Slip, *, upper: float | None = None, rtol: float = RTOL) -> tuple[float, float]:
    """(y, P(y) - y) at the minimum of the apex map's residual between the touchdown height and ``upper``
    (default: halfway to E / (m g)). Between the two fixed points of a fold pair the residual is negative; the
    fold (saddle-node) is where this minimum reaches 0."""
    lo, hi = apex_map_domain(model)
    upper = 0.5 * (lo + hi) if upper is None else upper
    return golden_minimum(lambda y: apex_map(model, y, rtol=rtol) - y, lo + 1e-9, upper, xtol=1e-7)


def slip_lower_fixed_point(model: Slip, *, rtol: float = RTOL) -> float:
    """The lower fixed point of the fold pair (the candidate for self-stability), bracketed between the touchdown
    height and the residual's minimum. Raises MapUndefined when the pair does not exist at this angle."""
    lo = apex_map_domain(model)[0]
    y_min, r_min = slip_residual_minimum(model, rtol=rtol)
    if r_min >= 0:
        raise MapUndefined(f"no fixed points: the residual's minimum is {r_min} m at y = {y_min} m")
    return slip_fixed_point_near(model, lo + 1e-9, y_min, rtol=rtol)


@dataclass(frozen=True)
class StabilityWindow:
    """The angles of attack (rad) with a self-stable passive SLIP gait, and how the window ends.

    fold_angle: below it the two fixed points do not exist (they merge: saddle-node, slope +1 there);
    fold_height: their apex height at the fold (m); fold_slope: the map's slope there (close to +1, a check);
    flip_angle: the lower fixed point's slope reaches -1 (period doubling); flip_height its apex height (m).
    """

    fold_angle: float
    fold_height: float
    fold_slope: float
    flip_angle: float
    flip_height: float


def slip_stability_window(base: Slip, fold_bracket: tuple[float, float], flip_bracket: tuple[float, float], *,
                          rtol: float = RTOL, atol_angle: float = 1e-9) -> StabilityWindow:
    """Locate both ends of the window of self-stable angles of attack at base's m, l0, k, g and energy.

    fold_bracket: angles (rad) with no fixed point at the first and a fold pair at the second;
    flip_bracket: angles (rad) with the lower fixed point's slope above -1 at the first and below at the second.
    Both ends by Brent's method on the angle to atol_angle (rad).
    """
    def model(angle: float) -> Slip:
        return _with(base, angle, base.energy)

    fold = brent(lambda a: slip_residual_minimum(model(a), rtol=rtol)[1], *fold_bracket, xtol=atol_angle)
    y_fold = slip_residual_minimum(model(fold), rtol=rtol)[0]
    slope_fold = slip_map_slope(model(fold), y_fold, h=1e-4, rtol=rtol)[0]

    def flip(angle: float) -> float:
        m = model(angle)
        return slip_map_slope(m, slip_lower_fixed_point(m, rtol=rtol), h=2e-5, rtol=rtol)[0] + 1

    angle = brent(flip, *flip_bracket, xtol=atol_angle)
    return StabilityWindow(fold_angle=fold, fold_height=y_fold, fold_slope=slope_fold, flip_angle=angle,
                           flip_height=slip_lower_fixed_point(model(angle), rtol=rtol))


# --------------------------------------------------------------------------------------------------------------
# bipedal spring-mass walking (Geyer, Seyfarth & Blickhan 2006)
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Walker(SpringMass):
    """The bipedal spring-mass walker (two legs, no damping); the defaults are Geyer et al. 2006's Fig. 3A as
    the issue states it: 80 kg, 1 m, 14 kN/m per leg, 9.81 m/s^2, 69 deg, 816 J."""

    mass: float = 80.0
    leg_length: float = 1.0
    stiffness: float = 14000.0
    gravity: float = 9.81
    angle_of_attack: float = math.radians(69.0)
    energy: float = 816.0

    def rhs(self, s: np.ndarray, feet: Sequence[float]) -> np.ndarray:
        """d/dt of the global state (x, y, vx, vy) with the legs on the ground at x = feet (each pushes along
        itself with k (l0 - l))."""
        ax, ay = 0.0, -self.gravity
        for xf in feet:
            dx = s[0] - xf
            l = math.hypot(dx, s[1])
            a = self.stiffness * (self.leg_length - l) / (self.mass * l)
            ax += a * dx
            ay += a * s[1]
        return np.array([s[2], s[3], ax, ay])

    def vertical_force(self, s: np.ndarray, feet: Sequence[float]) -> float:
        """The total vertical ground force (N)."""
        total = 0.0
        for xf in feet:
            l = math.hypot(s[0] - xf, s[1])
            total += self.stiffness * (self.leg_length - l) * s[1] / l
        return total

    def energy_of(self, s: np.ndarray, feet: Sequence[float]) -> float:
        """The system energy at a state with the legs on the ground at x = feet (J)."""
        spring = sum(0.5 * self.stiffness * (self.leg_length - math.hypot(s[0] - xf, s[1])) ** 2 for xf in feet)
        return self.mass * self.gravity * s[1] + 0.5 * self.mass * (s[2] ** 2 + s[3] ** 2) + spring

    def section_speed(self, x_rel: float, y: float) -> float:
        """vx (m/s) at the section state (x_rel, y, vy = 0) in single support, from the energy."""
        l = math.hypot(x_rel, y)
        if l >= self.leg_length:
            raise MapUndefined(f"the stance leg is not loaded at (x_rel, y) = ({x_rel}, {y}) m")
        v2 = 2 / self.mass * (self.energy - self.mass * self.gravity * y
                              - 0.5 * self.stiffness * (self.leg_length - l) ** 2)
        if v2 <= 0:
            raise MapUndefined(f"the energy does not reach the section state ({x_rel}, {y}) m")
        return math.sqrt(v2)


@dataclass(frozen=True)
class WalkingStep:
    """One step of the walker from a single-support section state to the next (s, m, m/s, N).

    start/end are the section states (x_rel, y, vx, vy) relative to the stance foot; touchdown_state and
    liftoff_state are global (the first stance foot at x = 0); next_foot the new foot's x.
    max_energy_error is the largest |E(t) - E| at the events (J).
    """

    start: np.ndarray
    end: np.ndarray
    touchdown_state: np.ndarray
    liftoff_state: np.ndarray
    next_foot: float
    touchdown_time: float
    double_support_time: float
    step_time: float
    max_energy_error: float

    @property
    def step_length(self) -> float:
        """COM travel section to section (m)."""
        return self.end[0] + self.next_foot - self.start[0]

    @property
    def mean_speed(self) -> float:
        """COM travel / step time (m/s)."""
        return self.step_length / self.step_time


def walking_step(model: Walker, x_rel: float, y: float, *, rtol: float = RTOL) -> WalkingStep:
    """The walker's step from the single-support section (vy = 0) at (x_rel, y) (m) to the next section.

    Raises MapUndefined when the step does not reach the next section as a walking step: the section reached
    again before touchdown, the stance leg unloaded in single support (flight: running), the leading leg
    unloaded in double support before the trailing one, or the body reaching the ground.
    """
    l0 = model.leg_length
    y_td = model.touchdown_height
    if y <= y_td:
        raise MapUndefined(f"section height {y} m is not above the touchdown height {y_td} m")
    s0 = np.array([x_rel, y, model.section_speed(x_rel, y), 0.0])
    errors = []

    def leg(xf: float) -> EventFunction:
        return lambda s: l0 - math.hypot(s[0] - xf, s[1])

    def height(s: np.ndarray) -> float:
        return s[1]

    def above_touchdown(s: np.ndarray) -> float:
        return s[1] - y_td

    def rising(s: np.ndarray) -> float:
        return s[3]

    def falling(s: np.ndarray) -> float:
        return -s[3]

    # single support on the foot at 0 until the swing leg's touchdown
    seg = integrate(lambda s: model.rhs(s, (0.0,)), s0, [above_touchdown, leg(0.0), height, rising, falling],
                    rtol=rtol)
    if seg.end.index != 0:
        raise MapUndefined(["", "the stance leg unloaded before touchdown (flight)", "the body reached the ground",
                            "vy = 0 again before touchdown", "vy = 0 again before touchdown"][seg.end.index])
    td, t_td = seg.end.y, seg.end.t
    foot = td[0] + l0 * math.cos(model.angle_of_attack)
    errors.append(abs(model.energy_of(td, (0.0,)) - model.energy))
    # double support until the trailing leg's liftoff
    seg = integrate(lambda s: model.rhs(s, (0.0, foot)), td, [leg(0.0), leg(foot), height], rtol=rtol)
    if seg.end.index != 0:
        raise MapUndefined(["", "the leading leg unloaded in double support", "the body reached the ground"]
                           [seg.end.index])
    lo, t_ds = seg.end.y, seg.end.t
    errors.append(abs(model.energy_of(lo, (foot,)) - model.energy))
    # single support on the new foot until vy = 0
    seg = integrate(lambda s: model.rhs(s, (foot,)), lo, [rising, falling, above_touchdown, leg(foot), height],
                    rtol=rtol)
    if seg.end.index > 1:
        raise MapUndefined(["", "", "touchdown again before vy = 0", "the stance leg unloaded (flight)",
                            "the body reached the ground"][seg.end.index])
    end = seg.end.y.copy()
    errors.append(abs(model.energy_of(end, (foot,)) - model.energy))
    end[0] -= foot
    return WalkingStep(start=s0, end=end, touchdown_state=td.copy(), liftoff_state=lo.copy(), next_foot=foot,
                       touchdown_time=t_td, double_support_time=t_ds, step_time=t_td + t_ds + seg.end.t,
                       max_energy_error=max(errors))


def walking_map(model: Walker, state: Sequence[float], *, rtol: float = RTOL) -> np.ndarray:
    """The 2-D section map (x_rel, y) -> (x_rel, y) after one step (m)."""
    step = walking_step(model, float(state[0]), float(state[1]), rtol=rtol)
    return step.end[:2].copy()


def walking_symmetric_fixed_point(model: Walker, y_a: float, y_b: float, *, rtol: float = RTOL,
                                  xtol: float = 1e-12) -> float:
    """The height y* (m) of the symmetric fixed point (section state (0, y*): vy = 0 with the COM over the foot)
    in the bracket [y_a, y_b]: the root of the next section's x_rel. By the time-reversal symmetry of the
    conservative model the next height then equals y* (the caller checks it)."""
    return brent(lambda y: walking_step(model, 0.0, y, rtol=rtol).end[0], y_a, y_b, xtol=xtol)


def walking_jacobian(model: Walker, state: Sequence[float], *, h: float = 1e-5, rtol: float = RTOL,
                     ) -> tuple[np.ndarray, float]:
    """The 2-D map's Jacobian at state by central differences (h and h/2, Richardson); returns
    (Jacobian, largest error estimate of an entry)."""
    J = np.empty((2, 2))
    err = 0.0
    for j in range(2):
        for i in range(2):
            def component(z: float, i: int = i, j: int = j) -> float:
                point = np.array(state, dtype=float)
                point[j] = z
                return float(walking_map(model, point, rtol=rtol)[i])
            J[i, j], e = derivative(component, float(state[j]), h)
            err = max(err, e)
    return J, err


# --------------------------------------------------------------------------------------------------------------
# HybridDynamics SLIP presets (MADaley/HybridDynamics, models/slip/slip_presets.csv)
# --------------------------------------------------------------------------------------------------------------


def slip_gait_residual(model: Slip, y_apex: float, mean_speed: float, step_frequency: float, *,
                       rtol: float = RTOL) -> np.ndarray:
    """(P(y) - y, mean speed - target, step frequency - target) of the stride from y_apex at the model's energy."""
    stride = slip_stride(model, y_apex, rtol=rtol)
    return np.array([stride.next_apex_height - y_apex, stride.mean_speed - mean_speed,
                     1 / stride.period - step_frequency])


def slip_gait_of_speed_and_frequency(base: Slip, mean_speed: float, step_frequency: float, guess: Sequence[float],
                                     *, rtol: float = RTOL, tol: float = 1e-11, maxiter: int = 20,
                                     ) -> tuple[Slip, SlipStride]:
    """The passive SLIP gait with the given mean speed (m/s) and step frequency (1/s) at base's m, l0, k, g.

    Unknowns (angle of attack rad, apex height m, apex speed m/s), solved by Newton's method with a forward-
    difference Jacobian from guess; the energy follows from the apex state. Returns (the model with the found
    angle and energy, its stride). Raises RuntimeError when the residual does not fall below tol.
    """
    z = np.array(guess, dtype=float)

    def residual(z: np.ndarray) -> np.ndarray:
        model = _with(base, z[0], base.mass * (base.gravity * z[1] + 0.5 * z[2] ** 2))
        return slip_gait_residual(model, z[1], mean_speed, step_frequency, rtol=rtol)

    r = residual(z)
    for _ in range(maxiter):
        if np.max(np.abs(r)) < tol:
            model = _with(base, z[0], base.mass * (base.gravity * z[1] + 0.5 * z[2] ** 2))
            return model, slip_stride(model, z[1], rtol=rtol)
        J = np.empty((3, 3))
        for j in range(3):
            dz = np.zeros(3)
            dz[j] = 1e-7
            J[:, j] = (residual(z + dz) - r) / 1e-7
        z = z - np.linalg.solve(J, r)
        r = residual(z)
    raise RuntimeError(f"no gait of speed {mean_speed} m/s and frequency {step_frequency}/s: residual "
                       f"{np.max(np.abs(r))} after {maxiter} Newton steps from {list(guess)}")


def _with(base: Slip, angle: float, energy: float) -> Slip:
    return replace(base, angle_of_attack=angle, energy=energy)
