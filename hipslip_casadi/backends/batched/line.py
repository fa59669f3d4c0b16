"""A line of gaits solved in lock step: consecutive points are neighbours, each chunk of the line one batch.

The first point of the line is solved by the shared one-gait solve
(:func:`~hipslip_casadi.gait.backend.solve`: the continuation from the start guess, then the verification);
should it fail, the next point is, and so on; given a verified gait ``before`` the line, every point is a lane
from the start. The rest of the line is cut into chunks of ``lanes`` consecutive
points, each chunk solved by :func:`~.lanes.newton_lanes` with a lane per point, started from the predictor:
the secant through the two verified points nearest before the chunk (one: that gait), extrapolated lane-wise
to each point's place along the line (its projection on the secant, in the parameters and speed relative to
their size). A chunk's converged lanes are verified together, each exactly as a single gait
(:func:`~hipslip_casadi.gait.verify_lanes`, the verification of :func:`~hipslip_casadi.gait.verify` in array
form, with the backend's evaluation and model check on lanes: the compiled stride quantities and step
doubling, its dense first-zero check, the CVODES hand-over lane by lane) before they count as neighbours of
the next chunk; a lane that does not converge, or whose gait fails the verification, is a failure of its own point
(:class:`LinePoint`), and the line goes on from the verified points.

A sweep can hand a whole grid line to :func:`solve_line`, or many to :func:`solve_lines` (each round one
batch of every line's next chunk): it needs nothing but the points in order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from ...exceptions import GaitNotFoundError, ParameterError
from ...gait import GaitResult, check_running, verify_lanes
from ...gait.backend import solve, solve_inputs
from .lanes import newton_lanes

__all__ = ["LinePoint", "LineSolution", "solve_line", "solve_lines", "line_predictor"]


@dataclass(frozen=True)
class LinePoint:
    """One point of a line: its parameters and speed, and its verified gait or why it has none.

    Parameters
    ----------
    index : int
        Its place on the line (0 first).
    params : Parameters
        Its parameters.
    speed : float
        Its target speed (m/s).
    gait : GaitResult or None
        Its verified gait, or None.
    error : GaitNotFoundError or None
        Why it has no gait (the Newton's failure of its lane, with the start tried and the best residual, or
        the verification's), or None.
    """

    index: int
    params: Any
    speed: float
    gait: Optional[GaitResult]
    error: Optional[GaitNotFoundError]


@dataclass(frozen=True)
class LineSolution:
    """The points of a line solved by :func:`solve_line`, in the line's order.

    Parameters
    ----------
    points : tuple of LinePoint
        Every point, with its gait or its error.
    chunks : int
        The lock-step batches after the first point.
    rounds : int
        Lock-step Newton rounds over all chunks (each at most two mapped calls).
    """

    points: Tuple[LinePoint, ...]
    chunks: int
    rounds: int

    def __len__(self) -> int:
        return len(self.points)

    def __iter__(self) -> Iterator[LinePoint]:
        return iter(self.points)

    def __getitem__(self, i: int) -> LinePoint:
        return self.points[i]

    @property
    def gaits(self) -> Tuple[Optional[GaitResult], ...]:
        """The verified gait of each point, None where it has none."""
        return tuple(pt.gait for pt in self.points)

    @property
    def failures(self) -> Tuple[LinePoint, ...]:
        """The points without a gait (each with its error)."""
        return tuple(pt for pt in self.points if pt.gait is None)


def line_predictor(xa: Optional[np.ndarray], wa: Optional[np.ndarray], xb: np.ndarray, wb: np.ndarray,
                   X: np.ndarray) -> np.ndarray:
    """The predicted unknowns (n, 4) at the line places ``X`` (n, m) from the verified points ``a`` and ``b``.

    The secant from ``a`` to ``b`` (``b`` the nearer), extrapolated to each row of ``X`` by its projection on
    the secant, each coordinate relative to its size at ``a`` and ``b`` (coordinates equal at both do not
    count); without ``a``, ``wb`` everywhere.

    Parameters
    ----------
    xa, wa : ndarray or None
        The line place (parameter vector and speed) and unknowns of the farther verified point, or None.
    xb, wb : ndarray
        Those of the nearer one.
    X : ndarray
        (n, m): the places to predict at.
    """
    if xa is None or wa is None:
        return np.tile(wb, (len(X), 1))
    scale = np.maximum(np.abs(xa), np.abs(xb))
    scale[scale == 0] = 1.0
    d = (xb - xa) / scale
    dd = float(d.dot(d))
    if not dd > 0:
        return np.tile(wb, (len(X), 1))
    t = ((X - xb) / scale).dot(d) / dd
    return wb + t[:, None] * (wb - wa)


def _points(backend: Any, params_list: Sequence[Any], speed: Any) -> Tuple[List[Any], np.ndarray]:
    """The line's parameters (validated by the model) and speeds (one each)."""
    params_list = list(params_list)
    if not params_list:
        raise ParameterError("params_list must hold at least one point of the line, got none")
    speeds = [speed] * len(params_list) if np.ndim(speed) == 0 else list(speed)
    if len(speeds) != len(params_list):
        raise ParameterError(f"speed must be one speed or one for each of the {len(params_list)} points, got "
                             f"{len(speeds)}")
    checked = [solve_inputs(p, v, backend.equations) for p, v in zip(params_list, speeds)]
    for p, _ in checked:
        backend.equations.model.check(p)
    return [p for p, _ in checked], np.array([v for _, v in checked], float)


class _Walk:
    """One line's walk: its points, what is known of them, and the next chunk."""

    def __init__(self, backend: Any, params_list: Sequence[Any], speed: Any, before: Optional[GaitResult] = None
                 ) -> None:
        self.params, self.speeds = _points(backend, params_list, speed)
        model = backend.equations.model
        self.X = np.array([np.append(model.vector(p), v) for p, v in zip(self.params, self.speeds)])
        n = len(self.params)
        self.gaits: List[Optional[GaitResult]] = [None] * n
        self.errors: List[Optional[GaitNotFoundError]] = [None] * n
        self.verified: List[Tuple[int, np.ndarray]] = []  # (point, its unknowns) of the points with a gait, in order
        self.before_x: Optional[np.ndarray] = None  # the place of ``before`` (point -1)
        if before is not None:
            if not isinstance(before, GaitResult) or before.equations != backend.equations:
                raise ParameterError(f"before must be a verified GaitResult of {backend.equations.describe()}, got "
                                     f"{type(before).__name__}")
            self.before_x = np.append(model.vector(before.parameters), before.target)
            self.verified.append((-1, np.asarray(before.unknowns(), float)))
        self.next = 0
        self.chunks = self.rounds = 0

    def place(self, i: int) -> np.ndarray:
        """The line place of point ``i`` (-1: the gait before the line)."""
        return self.X[i] if i >= 0 else self.before_x  # type: ignore[return-value]

    def seed(self, backend: Any, start_guess: Any) -> None:
        """Solve the first points one by one (the shared solve from ``start_guess``) until one has a gait."""
        while self.next < len(self.params) and not self.verified:
            i = self.next
            try:
                g = self.gaits[i] = solve(backend, self.params[i], float(self.speeds[i]), start_guess)
                self.verified.append((i, np.asarray(g.unknowns(), float)))
            except GaitNotFoundError as err:
                self.errors[i] = err
            self.next += 1

    def chunk(self, lanes: int) -> Tuple[np.ndarray, np.ndarray]:
        """The next chunk's points and their predicted unknowns (:func:`line_predictor`)."""
        chunk = np.arange(self.next, min(self.next + lanes, len(self.params)))
        self.next = int(chunk[-1]) + 1
        b, wb = self.verified[-1]
        a, wa = self.verified[-2] if len(self.verified) > 1 else (None, None)
        return chunk, line_predictor(None if a is None else self.place(a), wa, self.place(b), wb, self.X[chunk])

    def record(self, backend: Any, chunk: np.ndarray, sol: Any, rows: slice, share: float) -> None:
        """Verify the chunk's converged lanes (rows ``rows`` of ``sol``) as single gaits, in one array-form
        verification (:func:`~hipslip_casadi.gait.verify_lanes`); record the failures. A lane's solve time is
        ``share`` (its part of the Newton rounds) and its part of the verification."""
        t_start = time.perf_counter() - share
        self.chunks, self.rounds = self.chunks + 1, self.rounds + sol.rounds
        lanes = []
        for j, i in zip(range(rows.start, rows.stop), chunk):
            self.errors[i] = sol.errors[j]
            if self.errors[i] is None:
                lanes.append((j, int(i)))
        if not lanes:
            return
        # as the one-gait solve checks its solution (a running gait: check_running) and then verifies it (its
        # polish is the compiled backend's: none), on the same evaluations
        X = self.X[[i for _, i in lanes]]
        outs = backend.evaluate_lanes(sol.w[[j for j, _ in lanes]], X[:, :-1], X[:, -1])
        running = []
        for (j, i), x, out in zip(lanes, X, outs):
            try:
                check_running(out, sol.r[j])
                running.append((j, i, x, out))
            except GaitNotFoundError as err:
                self.errors[i] = err
        if not running:
            return
        lanes = [(j, i) for j, i, _, _ in running]
        js = [j for j, _ in lanes]
        results = verify_lanes(backend, [self.params[i] for _, i in lanes], [float(self.speeds[i]) for _, i in lanes],
                               sol.w[js], statuses=[sol.status[j] for j in js],
                               iterations=[int(sol.iterations[j]) for j in js], steps=[1] * len(js),
                               t_starts=[t_start] * len(js), vectors=np.array([x[:-1] for _, _, x, _ in running]),
                               evaluations=[out for _, _, _, out in running])
        for (j, i), result in zip(lanes, results):
            if isinstance(result, GaitNotFoundError):
                self.errors[i] = result
            else:
                self.gaits[i] = result
                self.verified.append((i, sol.w[j].copy()))

    def solution(self) -> LineSolution:
        points = tuple(LinePoint(i, self.params[i], float(self.speeds[i]), self.gaits[i], self.errors[i])
                       for i in range(len(self.params)))
        return LineSolution(points=points, chunks=self.chunks, rounds=self.rounds)


def solve_lines(backend: Any, lines: Sequence[Sequence[Any]], speed: Any = 3.0, start_guess: Any = None,
                before: Optional[Sequence[Optional[GaitResult]]] = None,
                speeds: Optional[Sequence[Any]] = None) -> Tuple[LineSolution, ...]:
    """Solve several lines of gaits in lock step: each round of chunks is one batch of every line's next chunk.

    Each line is walked as :func:`solve_line` walks it (its own first point, predictor and failures); the
    lines' chunks of a round share one :func:`~.lanes.newton_lanes` call, whose lanes do not see each other,
    so a line's gaits are those it has solved alone.

    Parameters
    ----------
    backend : BatchedBackend
        As in :func:`solve_line`.
    lines : sequence
        The lines, each a sequence of Parameters in its order (neighbours next to each other).
    speed : float or sequence of float
        The target speed (m/s, in (0, 100)) of every point, or one for each point of every line (the same
        length as each line); default 3.
    start_guess : None, GaitResult or GaitGuess
        Where each line's first solve starts; default None: the model's reference gait.
    before : sequence of GaitResult or None, optional
        For each line, the verified gait just before its first point, or None (as ``before`` of
        :func:`solve_line`); default None: none.
    speeds : sequence, optional
        For each line, its ``speed`` (one, or one for each of its points) instead of ``speed`` for all: lines of
        different lengths or targets; default None.

    Raises
    ------
    ParameterError, CompilationError
        As :func:`solve_line` (every line is checked before any is solved).
    """
    befores = [None] * len(lines) if before is None else list(before)
    if len(befores) != len(lines):
        raise ParameterError(f"before must hold one gait or None for each of the {len(lines)} lines, got "
                             f"{len(befores)}")
    targets = [speed] * len(lines) if speeds is None else list(speeds)
    if len(targets) != len(lines):
        raise ParameterError(f"speeds must hold one speed (or one for each point) for each of the {len(lines)} "
                             f"lines, got {len(targets)}")
    walks = [_Walk(backend, line, v, b) for line, v, b in zip(lines, targets, befores)]
    for walk in walks:
        walk.seed(backend, start_guess)
    lanes = backend.options.lanes
    while True:
        going = [w for w in walks if w.verified and w.next < len(w.params)]
        if not going:
            break
        chunks = [w.chunk(lanes) for w in going]
        rows = np.cumsum([0] + [len(c) for c, _ in chunks])
        t0 = time.perf_counter()
        points = np.concatenate([c for c, _ in chunks])
        X = np.concatenate([w.X[c] for w, (c, _) in zip(going, chunks)])
        sol = newton_lanes(backend.mapped, np.concatenate([W0 for _, W0 in chunks]), X[:, :-1], X[:, -1],
                           backend.options)
        share = (time.perf_counter() - t0) / len(points)  # a lane's share of the round's Newton
        for k, (walk, (chunk, _)) in enumerate(zip(going, chunks)):
            walk.record(backend, chunk, sol, slice(int(rows[k]), int(rows[k + 1])), share)
    return tuple(w.solution() for w in walks)


def solve_line(backend: Any, params_list: Sequence[Any], speed: Any = 3.0, start_guess: Any = None,
               before: Optional[GaitResult] = None) -> LineSolution:
    """Solve a line of gaits in lock step (see the module docstring): :func:`solve_lines` of one line.

    Parameters
    ----------
    backend : BatchedBackend
        The backend: its mapped functions (``backend.mapped``), its options' ``lanes`` (the chunk
        length) and Newton settings, its evaluation and model check (the verification).
    params_list : sequence of Parameters
        The points in the line's order, neighbours next to each other (the damping law is the backend's model's).
    speed : float or sequence of float
        The target speed (m/s, in (0, 100)) of every point, or one for each; default 3.
    start_guess : None, GaitResult or GaitGuess
        Where the first point's solve starts (as ``initial_guess`` of :func:`hipslip_casadi.solve_gait`);
        default None: the model's reference gait.
    before : GaitResult, optional
        A verified gait of these equations just before the line (a sweep's last gait on its chain): the line
        continues from it, every point a lane from the predictor, and no point is solved alone first
        (``start_guess`` is then not used); it is not one of the line's points. Default None.

    Raises
    ------
    ParameterError
        An invalid point or speed, or a ``before`` that is not a GaitResult of these equations (nothing is
        solved then).
    CompilationError
        The generated code could not be built or loaded.
    """
    return solve_lines(backend, [params_list], speed, start_guess, None if before is None else [before])[0]
