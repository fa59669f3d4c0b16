"""The batched backend's generated functions: the compiled statement's gait equations mapped over lanes.

A lane is one point (unknowns, parameter vector, speed). Its gait equations are the compiled backend's
statement (:func:`~hipslip_casadi.backends.compiled.statement.symbolic_functions`): the ``newton`` function
``(w, p, speed) -> (r, J, dw = -J^-1 r)`` and the ``residual`` function ``(w, p, speed) -> r``. Each is
mapped here over ``k`` lanes by CasADi's ``Function.map(k, "serial")`` (a loop in the generated C over one
copy of the lane's code), for ``k`` every power of two up to :data:`WIDEST`: one library for any number of
lanes. The unknowns, the parameters (mass, gravity, stiffness, ...: a row of the model's parameter vector
each) and the speed are inputs per lane. The C source is compiled, cached and loaded by the compiled
backend's build (:func:`~hipslip_casadi.backends.compiled.build.load_library`), so there is one statement of
the stride and one build of its code. A call of ``n`` lanes is split into as many calls of the widest width
as it takes and the widths of the rest's binary digits: no lane is computed for nothing. A lane's values are
those of the compiled backend's own functions at that point (the same C of a lane, the same compiler flags).

Where the C compiler builds it, the lanes run in SIMD registers instead (:mod:`hipslip_casadi.backends.compiled.simd`): the
statement's ``newton`` and ``residual`` functions themselves, their generated C on 4 lanes a register (2
without AVX2), the same operations in the same order on every lane, so a lane's values are still those of
the compiled backend's functions, bit for bit (``tests/test_simd.py``), at about a quarter of the cost a
lane. If that library cannot be built (no C++ compiler behind ``FastOptions.compiler``, or generated code
that branches on values), a warning says why and the mapped scalar library above is used.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any, Dict, Iterator, List, Tuple

import casadi as ca
import numpy as np

from ...exceptions import CompilationError
from ...gait import GaitEquations
from ..compiled.build import cache_dir, load_library
from ..compiled.options import FastOptions
from ..compiled.simd import SimdFunction, simd_functions
from ..compiled.check import step_doubling_function
from ..compiled.statement import DETAIL_OUTPUTS, function_suffix, symbolic_functions

__all__ = ["MappedFunctions", "mapped_functions", "lane_widths", "generate_mapped_source", "WIDEST"]

_log = logging.getLogger("hipslip_casadi.fast_path")

#: The widest mapped call in the library (more lanes are split into calls of this width).
WIDEST = 64


def lane_widths(lanes: int) -> Tuple[int, ...]:
    """The mapped widths of a library for calls of up to ``lanes`` lanes: 1, 2, 4, ... up to ``lanes``.

    Parameters
    ----------
    lanes : int
        The widest call (at least 1); the widest width is the largest power of two not above it.
    """
    widths = [1]
    while 2 * widths[-1] <= lanes:
        widths.append(2 * widths[-1])
    return tuple(widths)


def generate_mapped_source(equations: GaitEquations, steps: int, widths: Tuple[int, ...]
                           ) -> Tuple[str, Dict[int, str], Dict[int, str]]:
    """``(C source, newton names, residual names)``: the statement's ``newton`` and ``residual`` mapped over each
    of ``widths`` lanes (names by width), deterministic for given inputs and CasADi.

    Parameters
    ----------
    equations : GaitEquations
        The gait equations (and model) of every lane.
    steps : int
        Runge-Kutta steps over the stance (:attr:`~hipslip_casadi.backends.compiled.FastOptions.steps`).
    widths : tuple of int
        The mapped widths (:func:`lane_widths`).
    """
    newton, _, residual, _ = symbolic_functions(equations, steps)
    suffix = function_suffix(equations, steps)
    cg = ca.CodeGenerator(f"hipslip_batched_{suffix}.c", {"with_header": False, "verbose": False})
    names: Tuple[Dict[int, str], Dict[int, str]] = ({}, {})
    for k in widths:
        for f, named in zip((newton, residual), names):
            mapped = f.map(f"{f.name()}_x{k}", "serial", k, [], [])
            cg.add(mapped)
            named[k] = mapped.name()
    return cg.dump(), names[0], names[1]


class MappedFunctions:
    """The loaded mapped functions of one set of gait equations, damping model, step count and lane count.

    The lanes' arrays are rows: ``W`` (n, 4) unknowns, ``P`` (n, model size) parameter vectors, ``S`` (n,) speeds.
    Made by :func:`mapped_functions`: the mapped scalar ``newton`` and ``residual`` by width, or with ``simd``
    (their vector library's functions by kind, :class:`~..compiled.simd.SimdFunction`) the lanes in SIMD
    registers.

    Attributes
    ----------
    equations : GaitEquations
    steps : int
    widths : tuple of int
        The mapped widths in the library (:func:`lane_widths`); empty for the vector library.
    lanes_a_register : int
        Lanes evaluated at once in SIMD registers (4 or 2: the vector library), or 1 (the mapped scalar one).
    library_path : pathlib.Path
        The shared library in the cache folder (beside it its C source and manifest).
    built : bool
        True if this process compiled the library, False if it was loaded from the disk cache.
    build_time : float
        Wall time (s) to generate, (compile) and load.
    calls : dict
        Mapped calls made (``"newton"``, ``"residual"``) and lanes evaluated (``"newton lanes"``,
        ``"residual lanes"``), for the benchmarks.
    """

    def __init__(self, equations: GaitEquations, steps: int, widths: Tuple[int, ...],
                 library_path: Path, built: bool, build_time: float, newton: Dict[int, Any],
                 residual: Dict[int, Any], simd: "Dict[str, SimdFunction] | None" = None) -> None:
        self.equations = equations
        self.steps = steps
        self.widths = widths
        self._simd = simd
        self.lanes_a_register = 1 if simd is None else next(iter(simd.values())).width
        self.library_path = library_path
        self.built = built
        self.build_time = build_time
        self._functions = {"newton": newton, "residual": residual}
        self.calls: "Counter[str]" = Counter()
        self._local = threading.local()

    def _buffers(self, kind: str, k: int) -> Dict[str, Any]:
        """The per-thread input and output arrays of the ``kind`` function of width ``k``, bound to its buffers."""
        every = self._local.__dict__.setdefault("buffers", {})
        b = every.get((kind, k))
        if b is None:
            outputs = ("r", "J", "dw") if kind == "newton" else ("r",)
            b = {"w": np.zeros((k, 4)), "p": np.zeros((k, self.equations.model.size)), "speed": np.zeros(k),
                 "r": np.zeros((k, 4)), "J": np.zeros((k, 16)), "dw": np.zeros((k, 4))}
            buf, ev = self._functions[kind][k].buffer()
            for i, key in enumerate(("w", "p", "speed")):  # a row of a C-ordered (k, m) array is a lane's column
                buf.set_arg(i, memoryview(b[key]))
            for i, key in enumerate(outputs):
                buf.set_res(i, memoryview(b[key]))
            b["buf"], b["ev"] = buf, ev
            every[(kind, k)] = b
        return b

    def _split(self, n: int) -> Iterator[Tuple[int, int]]:
        """``(first lane, width)`` of the calls that evaluate ``n`` lanes: widest first, no lane padded."""
        start = 0
        for k in reversed(self.widths):
            while n - start >= k:
                yield start, k
                start += k

    def _run(self, kind: str, W: np.ndarray, P: np.ndarray, S: np.ndarray, outputs: Tuple[str, ...]
             ) -> List[np.ndarray]:
        n = len(W)
        res = [np.empty((n, 4)) for _ in outputs]
        if self._simd is not None:  # every lane in one call of the vector code
            wanted = {"newton": ("r", "J", "dw"), "residual": ("r",)}[kind]
            arrays = dict(zip(outputs, res))
            self._simd[kind]([np.ascontiguousarray(W, float), np.ascontiguousarray(P, float),
                              np.ascontiguousarray(S, float).reshape(n, 1)], [arrays.get(k) for k in wanted])
            self.calls[kind] += 1
            self.calls[kind + " lanes"] += n
            return res
        for start, k in self._split(n):
            b = self._buffers(kind, k)
            lanes = slice(start, start + k)
            b["w"][:] = W[lanes]
            b["p"][:] = P[lanes]
            b["speed"][:] = S[lanes]
            b["ev"]()
            for arr, key in zip(res, outputs):
                arr[lanes] = b[key]
            self.calls[kind] += 1
        self.calls[kind + " lanes"] += n
        return res

    @property
    def verifies(self) -> bool:
        """Whether the lanes' verification runs here too (:meth:`details`, :meth:`step_doubling`): with the
        vector library of an even step count; else the verification evaluates the compiled backend lane by lane."""
        return self._simd is not None and "step_doubling" in self._simd

    def details(self, W: np.ndarray, P: np.ndarray, S: np.ndarray) -> Dict[str, np.ndarray]:
        """Every stride quantity of :data:`~..compiled.statement.DETAIL_OUTPUTS` of ``n`` lanes, by name: (n, size)
        arrays (the Jacobian's rows its 16 entries in column order), each lane's the compiled backend's
        ``evaluate`` bit for bit; only where :attr:`verifies`.

        Parameters
        ----------
        W, P, S : ndarray
            As in :meth:`newton_step`.
        """
        f = self._lanes("details")
        outputs = [np.empty((len(W), m)) for m in f.nnz_out]
        f([np.ascontiguousarray(W, float), np.ascontiguousarray(P, float),
           np.ascontiguousarray(S, float).reshape(-1, 1)], outputs)
        return dict(zip(DETAIL_OUTPUTS, outputs))

    def step_doubling(self, W: np.ndarray, P: np.ndarray, S: np.ndarray, R1: np.ndarray, F1: np.ndarray,
                      weights: np.ndarray) -> np.ndarray:
        """The step-doubling comparison (:func:`~..compiled.check.step_doubling_function`, twice the steps) of
        ``n`` lanes: (n, 17), a row each (:func:`~..compiled.check.step_doubling_of` reads it), each lane's the
        compiled backend's bit for bit; only where :attr:`verifies`.

        Parameters
        ----------
        W, P, S : ndarray
            As in :meth:`newton_step`.
        R1 : ndarray
            (n, 3): each lane's residual at these steps (periodicity and speed rows).
        F1 : ndarray
            (n, steps + 1): its ``node_liftoff_force`` (N).
        weights : ndarray
            (n,): m g (N).
        """
        f = self._lanes("step_doubling")
        out = np.empty((len(W), f.nnz_out[0]))
        f([np.ascontiguousarray(a, float).reshape(len(W), -1) for a in (W, P, S, R1, F1, weights)], [out])
        return out

    def _lanes(self, kind: str) -> "SimdFunction":
        if self._simd is None or kind not in self._simd:
            raise CompilationError(f"the batched backend's {kind} lanes need its vector library of an even step "
                                   "count (MappedFunctions.verifies)")
        self.calls[kind] += 1
        return self._simd[kind]

    def newton_step(self, W: np.ndarray, P: np.ndarray, S: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Residuals (n, 4) and Newton steps ``dw = -J^-1 r`` (n, 4) of ``n`` lanes (new arrays; a lane's step is
        NaN or inf where its Jacobian is singular).

        Parameters
        ----------
        W, P, S : ndarray
            The lanes' unknowns (n, 4: tau N m, vx m/s, vy m/s, T_s s), parameter vectors (n, model size; SI
            units) and speeds (n,; m/s).
        """
        r, dw = self._run("newton", W, P, S, ("r", "dw"))
        return r, dw

    def residual(self, W: np.ndarray, P: np.ndarray, S: np.ndarray) -> np.ndarray:
        """The residuals (n, 4) of ``n`` lanes, without the Jacobian (the stance without sensitivities).

        Parameters
        ----------
        W, P, S : ndarray
            As in :meth:`newton_step`.
        """
        return self._run("residual", W, P, S, ("r",))[0]


@functools.lru_cache(maxsize=None)
def _mapped(equations, steps, folder, compiler, optimization, simd):
    t0 = time.perf_counter()
    if simd:
        newton, details, residual, _ = symbolic_functions(equations, steps)
        functions = {"newton": newton, "residual": residual, "details": details}
        if steps % 2 == 0:  # the verification's step doubling against twice the steps (the compiled backend's)
            functions["step_doubling"] = step_doubling_function(symbolic_functions(equations, 2 * steps)[3],
                                                                2 * steps)
        try:
            library, built, vector = simd_functions(
                list(functions.values()), f"hipslip_simd_{function_suffix(equations, steps)}", equations, steps,
                folder, compiler, optimization)
        except CompilationError as err:
            _log.warning("hipslip-casadi: the batched backend's lanes in SIMD registers are not available (%s); "
                         "using the scalar mapped code", str(err).splitlines()[0][:300])
        else:
            return MappedFunctions(equations, steps, (), library, built, time.perf_counter() - t0, {}, {},
                                   {kind: vector[f.name()] for kind, f in functions.items()})
    widths = lane_widths(WIDEST)
    try:
        source, newton_names, residual_names = generate_mapped_source(equations, steps, widths)
    except RuntimeError as err:  # pragma: no cover - CasADi failure
        raise CompilationError(f"CasADi code generation of the batched backend failed: {err}") from None
    names = [newton_names[k] for k in widths] + [residual_names[k] for k in widths]
    library, built, functions = load_library(
        source, f"hipslip_batched_{function_suffix(equations, steps)}", names,
        equations, steps, folder, compiler, optimization, identity={"lanes": list(widths)})
    newton = dict(zip(widths, functions[:len(widths)]))
    residual = dict(zip(widths, functions[len(widths):]))
    return MappedFunctions(equations, steps, widths, library, built, time.perf_counter() - t0, newton,
                           residual)


def mapped_functions(equations: GaitEquations, options: FastOptions, simd: bool = True) -> MappedFunctions:
    """The mapped functions of gait equations (the damping law is the model's) and options: built once, cached on disk.

    Parameters
    ----------
    equations
        As in :func:`generate_mapped_source`.
    options : FastOptions
        Its ``steps``, ``cache_dir``, ``compiler`` and ``optimization`` select the library (as the compiled
        backend's).
    simd : bool
        Default True: the lanes in SIMD registers where that library builds (else a warning and the mapped
        scalar code); False: the mapped scalar code.

    Raises
    ------
    CompilationError
        As :func:`~hipslip_casadi.backends.compiled.compiled_gait_functions`.
    """
    return _mapped(equations, options.steps, cache_dir(options), options.compiler,
                   options.optimization, bool(simd))
