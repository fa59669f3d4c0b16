"""The batched backend: Newton on arrays (each lane on its own, the one-gait Newton's iterates), a batch of one
is the compiled gait, a line in lock step agrees with point-by-point solves, a point without a gait fails alone.

The array Newton is tested first on a small analytic system (no compiler): each lane's iterates, status and
iteration count are those of the compiled backend's one-gait Newton (:func:`~hipslip_casadi.backends.compiled.
newton.newton`) from the same start, and lanes that fail or converge leave the rounds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hipslip_casadi.model import HipSlip
from hipslip_casadi import (
    GaitNotFoundError,
    InvalidGaitError,
    NonConvergenceError,
    ParameterError,
    Parameters,
    ResidualNaNError,
    backend_for,
    solve_gait,
)
from hipslip_casadi.backends.batched import BatchedBackend, BatchedOptions, newton_lanes, solve_line
from hipslip_casadi.backends.batched.line import line_predictor
from hipslip_casadi.backends.batched.mapped import lane_widths
from hipslip_casadi.backends.compiled import FastOptions
from hipslip_casadi.backends.compiled.newton import newton

OPTIONS = FastOptions()


class Tanh:
    """``r = tanh(A (w - p[:4]))`` lane by lane, ``A`` a fixed well-conditioned matrix; ``p[4]`` scales the
    Jacobian (0: singular). Full Newton steps overshoot from far (the line search then halves them). Counts the
    lanes each call evaluates."""

    A = np.array([[1.0, 0.2, 0.0, 0.1], [0.0, 1.0, 0.3, 0.0], [0.1, 0.0, 1.0, 0.2], [0.0, 0.1, 0.0, 1.0]])

    def __init__(self):
        self.lanes = []

    def _r(self, W, P):  # lane by lane: a lane's values do not depend on the others (as in the mapped C)
        return np.array([np.tanh(self.A @ (w - p[:4])) for w, p in zip(W, P)]).reshape(-1, 4)

    def newton_step(self, W, P, S):
        self.lanes.append(len(W))
        r = self._r(W, P)
        dw = np.empty_like(r)
        for i in range(len(W)):
            J = P[i, 4] * (1.0 - r[i] ** 2)[:, None] * self.A
            with np.errstate(all="ignore"):
                dw[i] = -np.linalg.solve(J, r[i]) if P[i, 4] else np.full(4, np.inf)
        return r, dw

    def residual(self, W, P, S):
        self.lanes.append(len(W))
        return self._r(W, P)


class OneLane:
    """The analytic system of one lane, as the one-gait Newton calls it."""

    def __init__(self, system):
        self.system = system

    def newton_step(self, w, p, speed):
        r, dw = self.system.newton_step(w[None], p[None], [speed])
        return r[0], dw[0]

    def residual(self, w, p, speed):
        return self.system.residual(w[None], p[None], [speed])[0]


TARGET = np.array([1.0, 3.0, -0.5, 0.2])
#: lanes: near, far (the line search halves), at the solution, NaN at the start, singular, T_s <= 0 trial
STARTS = np.array([[1.2, 3.1, -0.4, 0.25], [4.0, 0.0, 2.0, 0.2], TARGET, [np.nan, 3.0, -0.5, 0.2],
                   [1.2, 3.1, -0.4, 0.25], [1.0, 3.0, -0.5, 0.01]])
PARAMS = np.array([[*TARGET, 1.0]] * 6)
PARAMS[4, 4] = 0.0  # singular Jacobian
PARAMS[5, 3] = 0.05  # its stance time is approached through trials below zero


def test_each_lane_takes_the_one_gait_newtons_iterates():
    system = Tanh()
    sol = newton_lanes(system, STARTS, PARAMS, np.full(6, 3.0), OPTIONS)
    for i in range(6):
        try:
            w, r, status, it = newton(OneLane(Tanh()), STARTS[i], PARAMS[i], 3.0, OPTIONS)
        except GaitNotFoundError as err:
            assert type(sol.errors[i]) is type(err) and sol.status[i] == "failed"
            assert str(err).split(";")[0] == str(sol.errors[i]).split(";")[0]
            assert sol.errors[i].remedy == err.remedy  # the same advice, as data (the command line words it)
            continue
        assert sol.errors[i] is None and sol.status[i] == status and sol.iterations[i] == it
        assert np.array_equal(sol.w[i], w) and np.array_equal(sol.r[i], r)  # the same iterates, bit for bit
    assert sol.converged.tolist() == [True, True, True, False, False, True]
    assert sol.iterations[1] > sol.iterations[0] and sol.iterations[2] == 0
    assert np.array_equal(sol.w[2], TARGET)  # converged at the start: it never moved
    assert isinstance(sol.errors[3], ResidualNaNError) and "batched Newton from (tau" in str(sol.errors[3])
    assert isinstance(sol.errors[4], NonConvergenceError) and "singular" in str(sol.errors[4])
    # lock step: the first call evaluates every lane, later ones only the lanes still going (the far one last)
    assert system.lanes[0] == 6 and max(system.lanes[1:]) <= 4 and system.lanes[-1] == 1
    assert sol.rounds >= max(sol.iterations)


def test_a_lane_that_runs_out_of_iterations_fails_alone():
    opts = FastOptions(max_iter=2)
    sol = newton_lanes(Tanh(), STARTS[:3], PARAMS[:3], np.full(3, 3.0), opts)
    assert sol.converged.tolist() == [False, False, True]  # the near lane needs 3 steps
    assert all("did not converge in 2 iterations" in str(e) for e in sol.errors[:2])
    assert all(e.best_residual < 1 for e in sol.errors[:2])
    assert all(e.remedy is not None and e.remedy.kind == "raise_max_iter" for e in sol.errors[:2])


def test_the_predictor_is_the_secant_along_the_line():
    xa, xb = np.array([10.0, 9.81, 3.0]), np.array([11.0, 9.81, 3.0])
    wa, wb = np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 2.5, 3.0, 3.0])
    X = np.array([[12.0, 9.81, 3.0], [14.0, 9.81, 3.0], [11.0, 9.81, 3.0]])
    assert np.allclose(line_predictor(xa, wa, xb, wb, X), [wb + (wb - wa), wb + 3 * (wb - wa), wb])
    assert np.array_equal(line_predictor(None, None, xb, wb, X), np.tile(wb, (3, 1)))


def test_options_and_widths():
    assert lane_widths(1) == (1,) and lane_widths(20) == (1, 2, 4, 8, 16)
    assert BatchedOptions().lanes == 16 and BatchedOptions(lanes=3).compiled_options() == FastOptions()
    with pytest.raises(ParameterError, match="lanes"):
        BatchedOptions(lanes=0)


# ------------------------------------------------------------------ the compiled code

def _line(krels, **kw):
    return [Parameters.from_relative_stiffness(k, damping=20_000.0, **kw) for k in krels]


@pytest.fixture(scope="module")
def batched(c_compiler):
    return backend_for(BatchedOptions(lanes=4))


def test_a_batch_of_one_is_the_compiled_gait(c_compiler):
    gb = solve_gait(Parameters(), 3.0, backend="batched")
    gc = solve_gait(Parameters(), 3.0, backend="compiled")
    assert isinstance(backend_for("batched"), BatchedBackend) and gb.solver == "batched"
    assert gb.torque == gc.torque and np.array_equal(gb.unknowns(), gc.unknowns())  # the same iterates, bit for bit
    # the batched backend's single solve is the compiled Newton because a lane takes its iterates: one lane of the
    # lanes' Newton from a neighbour's gait is the compiled Newton's solve, bit for bit
    b = backend_for("batched")
    p = b.equations.model.vector(Parameters.from_relative_stiffness(21.0, damping=20_000.0))
    w, r, status, it = newton(b.compiled.funcs, gc.unknowns(), p, 3.0, b.options)
    lane = newton_lanes(b.mapped, np.asarray(gc.unknowns())[None], p[None], [3.0], b.options)
    assert it >= 2 and lane.iterations[0] == it and lane.status[0] == status
    assert np.array_equal(lane.w[0], w) and np.array_equal(lane.r[0], r)
    assert gb.verification.method == gc.verification.method  # the compiled backend's verification
    assert gb.positive_work == pytest.approx(gc.positive_work, rel=1e-10, abs=0)


def test_a_line_agrees_with_point_by_point_solves(batched):
    line = _line(np.linspace(18.0, 21.0, 8))
    seed = solve_gait(line[0], 3.0, backend="compiled")
    calls = dict(batched.mapped.calls)
    sol = batched.solve_line(line, 3.0, seed)
    assert sol.failures == () and sol.chunks == 2  # the first point, then chunks of 4 and 3
    new = {k: v - calls.get(k, 0) for k, v in batched.mapped.calls.items()}
    assert new["newton lanes"] > new["newton"]  # several lanes a mapped call
    prev = seed
    for pt in sol:
        prev = solve_gait(pt.params, 3.0, initial_guess=prev, backend="compiled")
        assert pt.gait.solver == "batched" and pt.gait.verification is not None
        assert pt.gait.torque == pytest.approx(prev.torque, rel=1e-8, abs=0)
        assert pt.gait.stance_time == pytest.approx(prev.stance_time, rel=1e-8, abs=0)


def test_a_line_continued_from_a_gait_before_it_is_the_line_that_gait_leads(batched):
    """``before``: a line continued from a verified gait (a sweep's last gait on its chain) has, bit for bit, the
    gaits of the line led by that gait's own point (solved again from itself); anything else is refused."""
    line = _line(np.linspace(18.0, 21.0, 8))
    led = batched.solve_line(line, 3.0, solve_gait(line[0], 3.0, backend="compiled"))
    after = batched.solve_line(line[1:], 3.0, before=led[0].gait)
    assert after.failures == () and len(after) == 7
    assert np.array_equal([g.unknowns() for g in after.gaits], [g.unknowns() for g in led.gaits[1:]])
    with pytest.raises(ParameterError, match="before must be a verified GaitResult of hipslip"):
        batched.solve_line(line[1:], 3.0, before=led[0].gait.unknowns())


def test_a_point_without_a_gait_fails_alone(batched):
    """A point whose Newton has no start (g = 200 m/s^2: the predicted stride never returns to touchdown height)
    and one whose Newton converges to a stride the verification rejects (c = 2e6 Ns/m^2: the liftoff force has
    its first zero before the imposed liftoff) fail on their own; the others are verified."""
    line = (_line([19.0, 19.5, 20.0]) + _line([20.5], gravity=200.0) + _line([21.0])
            + [Parameters.from_relative_stiffness(21.25, damping=2e6)] + _line([21.5]))
    sol = solve_line(line, 3.0, solve_gait(line[0], 3.0, backend="compiled"), options=BatchedOptions(lanes=4))
    assert [pt.index for pt in sol.failures] == [3, 5]
    err = sol[3].error
    assert isinstance(err, ResidualNaNError) and "batched Newton from (tau" in str(err)
    assert sol[3].params.gravity == 200.0 and sol[3].gait is None
    assert isinstance(sol[5].error, InvalidGaitError) and "under the model's rule liftoff" in str(sol[5].error)
    for pt in sol:
        if pt.index not in (3, 5):
            ref = solve_gait(pt.params, 3.0, initial_guess=sol[2].gait, backend="compiled")
            assert pt.gait.torque == pytest.approx(ref.torque, rel=1e-8, abs=0)


def test_bad_lines_are_refused(batched):
    with pytest.raises(ParameterError, match="at least one point"):
        solve_line([])
    with pytest.raises(ParameterError, match="one for each of the 2 points"):
        batched.solve_line(_line([19.0, 20.0]), [3.0, 3.1, 3.2])
    with pytest.raises(ParameterError, match=r"backend is built for hipslip, not hipslip \(linear damping\)"):  # a backend is of one model and law
        backend_for(batched, model=HipSlip(damping_model="linear"))


def test_lines_in_lock_step_are_the_lines_alone(batched):
    """Two lines solved together (each round one batch of both lines' chunks) give the gaits each gives alone:
    the lanes do not see each other."""
    lines = [_line([19.0, 19.5, 20.0, 20.5, 21.0, 21.5]), _line([19.0, 20.0, 21.0], gravity=8.0)]
    seed = solve_gait(lines[0][0], 3.0, backend="compiled")
    together = batched.solve_lines(lines, 3.0, seed)
    for line, sol in zip(lines, together):
        alone = batched.solve_line(line, 3.0, seed)
        assert sol.failures == () and len(sol) == len(line)
        assert np.array_equal([g.unknowns() for g in sol.gaits], [g.unknowns() for g in alone.gaits])  # bit for bit


# ------------------------------------------------------------------ the lanes in SIMD registers

def _gait_lanes(n, seed):
    """``n`` lanes of real gaits: the converged unknowns of a line of gaits (Krel 18-21), some perturbed by up
    to 1 % (Newton iterates), with their parameter vectors and speeds."""
    line = _line(np.linspace(18.0, 21.0, 5))
    prev, gaits = None, []
    for p in line:
        prev = solve_gait(p, 3.0, initial_guess=prev, backend="compiled")
        gaits.append(prev)
    rng = np.random.default_rng(seed)
    pick = rng.integers(len(gaits), size=n)
    W = np.array([gaits[i].unknowns() for i in pick], float)
    W[1::2] *= 1 + 0.01 * rng.uniform(-1, 1, (len(W[1::2]), 4))
    P = np.array([HipSlip().vector(line[i]) for i in pick])
    return W, P, np.full(n, 3.0)


@pytest.mark.parametrize("n", [1, 4, 7, 13])
def test_the_vectorised_lanes_are_the_compiled_gaits_calls_bit_for_bit(batched, n):
    """The batched backend's Newton steps and residuals of ``n`` lanes (one register, several, a partial last
    one) are the single-point compiled backend's, lane by lane, bit for bit."""
    if batched.mapped.lanes_a_register == 1:
        pytest.skip("the lanes in SIMD registers did not build here (a warning said why): the mapped scalar code")
    W, P, S = _gait_lanes(n, n)
    r, dw = batched.mapped.newton_step(W, P, S)
    r_only = batched.mapped.residual(W, P, S)
    funcs = batched.compiled.funcs
    for i in range(n):
        ref_r, ref_dw = funcs.newton_step(W[i], P[i], S[i])
        assert np.array_equal(r[i], ref_r) and np.array_equal(dw[i], ref_dw)
        assert np.array_equal(r_only[i], funcs.residual(W[i], P[i], S[i]))


def test_a_line_on_simd_lanes_is_the_line_on_scalar_lanes_bit_for_bit(batched, monkeypatch, caplog):
    """Where the vector library cannot be built (here: made to fail) a warning says so and the mapped scalar code
    is used; a line's gaits on either are the same bits, and a batch of one is the compiled gait's unknowns."""
    from hipslip_casadi import CompilationError
    from hipslip_casadi.backends.batched import mapped

    def refuse(*args, **kwargs):
        raise CompilationError("no C++ here (a test)")

    monkeypatch.setattr(mapped, "simd_functions", refuse)
    options = batched.options
    with caplog.at_level("WARNING", logger="hipslip_casadi.fast_path"):
        fallback = mapped._mapped.__wrapped__(batched.equations, options.steps, mapped.cache_dir(options),
                                              options.compiler, options.optimization, True)
    assert fallback.lanes_a_register == 1 and fallback.widths == lane_widths(64)
    assert "not available (no C++ here (a test))" in caplog.text
    monkeypatch.undo()
    scalar = BatchedBackend(batched.equations, BatchedOptions(lanes=4, simd=False))
    assert scalar.mapped.library_path == fallback.library_path  # the same scalar library
    vector = batched
    line = _line(np.linspace(18.0, 21.0, 7))
    seed = solve_gait(line[0], 3.0, backend="compiled")
    a, b = vector.solve_line(line, 3.0, seed), scalar.solve_line(line, 3.0, seed)
    assert a.failures == () and b.failures == ()
    assert np.array_equal([g.unknowns() for g in a.gaits], [g.unknowns() for g in b.gaits])  # bit for bit
    w0, p = np.array(seed.unknowns()) * 1.002, HipSlip().vector(line[3])
    one = vector.solve(w0, p, 3.0)
    assert np.array_equal(one[0], batched.compiled.solve(w0, p, 3.0)[0])  # a batch of one: the compiled Newton


# ------------------------------------------------------------------ the verification in array form

def _same_result(a, b):
    """Two verifications' outcomes alike: the same error (type and message), or gaits equal in every field but
    the wall time."""
    if isinstance(a, Exception) or isinstance(b, Exception):
        return type(a) is type(b) and str(a) == str(b)
    return all(repr(getattr(a, f.name)) == repr(getattr(b, f.name))
               for f in dataclasses.fields(a) if f.name != "solve_time")


def test_the_array_form_verification_is_each_lanes_own_bit_for_bit(batched):
    """verify_lanes on a batch of candidates (converged gaits, Newton iterates 1 % off, a stance time <= 0, a NaN)
    gives each lane what verify gives it alone, bit for bit: on the batched backend (the stride quantities and the
    step doubling of every lane in one vector call each) and on the compiled one (lane by lane)."""
    from hipslip_casadi.gait import verify, verify_lanes

    line = _line(np.linspace(18.0, 21.0, 5))
    prev, gaits = None, []
    for p in line:
        prev = solve_gait(p, 3.0, initial_guess=prev, backend="compiled")
        gaits.append(prev)
    rng = np.random.default_rng(5)
    pick = rng.integers(len(gaits), size=11)
    W = np.array([gaits[i].unknowns() for i in pick], float)
    W[1::3] *= 1 + 0.01 * rng.uniform(-1, 1, (len(W[1::3]), 4))
    W[9, 3], W[10, 0] = -0.1, np.nan
    params, speeds = [line[i] for i in pick], [3.0] * len(pick)
    calls = dict(batched.mapped.calls)
    for backend in (batched, batched.compiled):
        lanes = verify_lanes(backend, params, speeds, W, statuses=["converged"] * len(W))
        alone = []
        for p, w in zip(params, W):
            try:
                alone.append(verify(backend, p, 3.0, w, status="converged"))
            except GaitNotFoundError as err:
                alone.append(err)
        assert [type(r).__name__ for r in lanes] == [type(r).__name__ for r in alone]
        assert all(_same_result(a, b) for a, b in zip(lanes, alone))
        kinds = {type(r).__name__ for r in lanes}
        assert {"GaitResult", "ResidualToleranceError", "InvalidGaitError", "ResidualNaNError"} <= kinds
    if batched.mapped.verifies:
        assert batched.mapped.calls["details"] == calls.get("details", 0) + 1  # one vector call for the batch
        assert batched.mapped.calls["step_doubling"] == calls.get("step_doubling", 0) + 1
