"""Generated CasADi functions on lanes of SIMD registers: the same C, every ``casadi_real`` a vector of lanes.

A CasADi function's generated C (:class:`casadi.CodeGenerator`, the code the compiled backend compiles) is
compiled a second time as C++ with ``casadi_real`` defined as :data:`VECTOR_PRELUDE`'s ``hipslip_vreal``: a
GCC vector of :func:`lane_width` doubles (4 with AVX2, else 2) whose ``+ - * /`` and ``sqrt`` are the
element-wise IEEE operations and whose every other operation (comparisons, logic, ``fabs``, ``sin``,
``fmax``, ...) is the C library's scalar function lane by lane. The code is not rewritten: the same
operations in the same order run on every lane, so a lane's outputs are the scalar function's, bit for bit,
as long as the code's control flow does not depend on values. That is checked by the compiler: a vector has
no conversion to ``bool`` (an ``if`` or ``?:`` on a value does not compile), so code that branches on a
value is refused at build time (a :class:`~hipslip_casadi.exceptions.CompilationError`), never run with the
wrong lanes. Helpers the code defines and never calls are left out (the QR solve brings its rank checks,
which branch on values); CasADi's value-dependent helpers in use (``casadi_if_else``: ``c != 0 ? x : y``,
``casadi_sign``) and an SX function's ``if_else_zero`` (``(c?x:0)``) are replaced by their lane-by-lane
selects; where a C compiler would use ``fmax`` (C99 and later) so does every lane.

Each function ``f`` gets a C entry point :func:`entry_name` of ``(const double* const* in, double* const*
out, long long n)``: ``in[i]`` the ``n`` lanes' values of input ``i`` as rows (``(n, nnz)``, C order),
``out[j]`` likewise for output ``j`` (NULL: not computed). The lanes are packed ``W`` at a time into
registers (the last block padded with copies of the last lane), ``f``'s code runs once a block, and the
lanes are unpacked. Compiled and cached by :func:`.build.load_library` (its checks; the flags those of
the compiled backend, ``-O2 -ffp-contract=off``: no fused multiply-add, plus ``-x c++``), loaded with
``ctypes``.

``benchmarks/bench_simd_lanes.py`` and ``benchmarks/bench_batched.py`` measure it;
``tests/test_simd.py`` holds the bits.
"""

from __future__ import annotations

import collections
import ctypes
import functools
import platform
import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import casadi as ca
import numpy as np

from ...exceptions import CompilationError, ParameterError
from ...gait import GaitEquations
from .build import load_library

__all__ = ["VECTOR_PRELUDE", "CXX_FLAGS", "lane_width", "entry_name", "vector_source", "SimdFunction",
           "simd_functions"]

#: The flags beyond the compiled backend's: the vector code is C++ (no C++ run time is used).
CXX_FLAGS = ("-x", "c++", "-fno-exceptions", "-fno-rtti")

#: The vector type of ``W`` lanes (``HIPSLIP_W`` is defined before it): what ``casadi_real`` becomes.
VECTOR_PRELUDE = r"""
#include <math.h>
#include <stdlib.h>
#ifndef __STDC_VERSION__
#define __STDC_VERSION__ 201710L /* CasADi's helpers choose C99's fmax, as the C compile does */
#endif
typedef double hipslip_vd __attribute__((vector_size(8 * HIPSLIP_W)));
struct hipslip_vreal {
  hipslip_vd v;
  hipslip_vreal() = default;
  hipslip_vreal(double x) { for (int i = 0; i < HIPSLIP_W; i++) v[i] = x; }
  explicit hipslip_vreal(hipslip_vd x) : v(x) {}
  explicit operator bool() const = delete; /* a branch on a value must not compile */
  hipslip_vreal& operator+=(hipslip_vreal b) { v += b.v; return *this; }
  hipslip_vreal& operator-=(hipslip_vreal b) { v -= b.v; return *this; }
  hipslip_vreal& operator*=(hipslip_vreal b) { v *= b.v; return *this; }
  hipslip_vreal& operator/=(hipslip_vreal b) { v /= b.v; return *this; }
};
typedef hipslip_vreal V_;
static inline V_ operator+(V_ a, V_ b) { return V_(a.v + b.v); }
static inline V_ operator-(V_ a, V_ b) { return V_(a.v - b.v); }
static inline V_ operator*(V_ a, V_ b) { return V_(a.v * b.v); }
static inline V_ operator/(V_ a, V_ b) { return V_(a.v / b.v); }
static inline V_ operator-(V_ a) { return V_(-a.v); }
static inline V_ operator+(V_ a) { return a; }
#define HIPSLIP_LANES(expr) V_ r; for (int i = 0; i < HIPSLIP_W; i++) r.v[i] = (expr); return r;
#define HIPSLIP_BIN(op) static inline V_ operator op(V_ a, V_ b) { HIPSLIP_LANES(a.v[i] op b.v[i]) }
HIPSLIP_BIN(<) HIPSLIP_BIN(<=) HIPSLIP_BIN(>) HIPSLIP_BIN(>=) HIPSLIP_BIN(==) HIPSLIP_BIN(!=)
HIPSLIP_BIN(&&) HIPSLIP_BIN(||)
static inline V_ operator!(V_ a) { HIPSLIP_LANES(!a.v[i]) }
#define HIPSLIP_F1(f) static inline V_ f(V_ a) { HIPSLIP_LANES(::f(a.v[i])) }
#define HIPSLIP_F2(f) static inline V_ f(V_ a, V_ b) { HIPSLIP_LANES(::f(a.v[i], b.v[i])) }
static inline V_ sqrt(V_ a) { HIPSLIP_LANES(__builtin_sqrt(a.v[i])) }
HIPSLIP_F1(fabs) HIPSLIP_F1(sin) HIPSLIP_F1(cos) HIPSLIP_F1(tan) HIPSLIP_F1(asin) HIPSLIP_F1(acos)
HIPSLIP_F1(atan) HIPSLIP_F1(exp) HIPSLIP_F1(log) HIPSLIP_F1(log10) HIPSLIP_F1(sinh) HIPSLIP_F1(cosh)
HIPSLIP_F1(tanh) HIPSLIP_F1(asinh) HIPSLIP_F1(acosh) HIPSLIP_F1(atanh) HIPSLIP_F1(floor) HIPSLIP_F1(ceil)
HIPSLIP_F1(erf) HIPSLIP_F1(expm1) HIPSLIP_F1(log1p) HIPSLIP_F1(cbrt)
HIPSLIP_F2(pow) HIPSLIP_F2(atan2) HIPSLIP_F2(fmin) HIPSLIP_F2(fmax) HIPSLIP_F2(fmod) HIPSLIP_F2(copysign)
HIPSLIP_F2(hypot)
#define casadi_real hipslip_vreal
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("hidden")))
"""

#: CasADi's value-dependent helpers and their lane-by-lane replacements.
_LANE_BY_LANE = (
    ("casadi_real casadi_if_else(casadi_real c, casadi_real x, casadi_real y) { return c!=0 ? x : y;}",
     "casadi_real casadi_if_else(casadi_real c, casadi_real x, casadi_real y) "
     "{ HIPSLIP_LANES(c.v[i] != 0 ? x.v[i] : y.v[i]) }"),
    ("casadi_real casadi_sign(casadi_real x) { return x<0 ? -1 : x>0 ? 1 : x;}",
     "casadi_real casadi_sign(casadi_real x) { HIPSLIP_LANES(x.v[i]<0 ? -1 : x.v[i]>0 ? 1 : x.v[i]) }"),
)
#: ``if_else_zero`` (``(c?x:0)``, C's truth of a double; ``a`` an SX function's variable, ``w`` an MX
#: function's work element) and its lane-by-lane replacement.
_IF_ELSE_ZERO = (re.compile(r"\(([aw]\d+)\?([^():?;]+):0\)"), r"hipslip_if_else_zero(\1,\2)")
_IF_ELSE_ZERO_HELPER = """
static inline V_ hipslip_if_else_zero(V_ c, V_ x) { HIPSLIP_LANES(c.v[i] ? x.v[i] : 0) }
"""

_ENTRY = r"""
extern "C" __attribute__((visibility("default")))
int {entry}(const double* const* in, double* const* out, long long n) {{
  static const int nin[{n_in}] = {{{nnz_in}}}, nout[{n_out}] = {{{nnz_out}}};
  V_* mem = 0;
  if (posix_memalign((void**)&mem, 64, sizeof(V_) * ({sz_w} + {tot_in} + {tot_out}))) return 2;
  V_* w = mem; V_* xin = mem + {sz_w}; V_* xout = xin + {tot_in};
  casadi_int iw[{sz_iw} + 1];
  const V_* arg[{sz_arg}]; V_* res[{sz_res}];
  for (long long b = 0; b < n; b += HIPSLIP_W) {{
    V_* x = xin;
    for (int j = 0; j < {n_in}; j++) {{
      for (int i = 0; i < HIPSLIP_W; i++) {{
        const double* row = in[j] + nin[j] * (b + i < n ? b + i : n - 1);
        for (int k = 0; k < nin[j]; k++) x[k].v[i] = row[k];
      }}
      arg[j] = x; x += nin[j];
    }}
    x = xout;
    for (int j = 0; j < {n_out}; j++) {{ res[j] = out[j] ? x : 0; x += nout[j]; }}
    if ({name}(arg, res, iw, w, 0)) {{ free(mem); return 1; }}
    for (int j = 0; j < {n_out}; j++) {{
      if (!out[j]) continue;
      for (int i = 0; i < HIPSLIP_W && b + i < n; i++)
        for (int k = 0; k < nout[j]; k++) out[j][nout[j] * (b + i) + k] = res[j][k].v[i];
    }}
  }}
  free(mem);
  return 0;
}}
"""


def lane_width() -> int:
    """Lanes a register on this machine: 4 where the CPU has AVX2 (x86-64 Linux, read from ``/proc/cpuinfo``),
    else 2 (SSE2 on x86-64, NEON on aarch64: two doubles)."""
    return 4 if _has_avx2() else 2


@functools.lru_cache(maxsize=1)
def _has_avx2() -> bool:
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        flags = re.search(r"^flags\s*:(.*)$", Path("/proc/cpuinfo").read_text(), re.M)
    except OSError:
        return False
    return flags is not None and "avx2" in flags.group(1).split()


def _without_unused_helpers(source: str) -> str:
    """``source`` without the CasADi helpers it defines and never calls (the QR's rank checks, which branch on
    values, come with its solve)."""
    calls = collections.Counter(_CALL.findall(source))  # each helper's name followed by "(": its definition too
    for m in list(re.finditer(r"^(?:void|int|casadi_int|casadi_real) (casadi_\w+)\(.*?^\}\n", source, re.M | re.S)):
        if calls[m.group(1)] == 1:  # its definition alone
            source = source.replace(m.group(0), f"/* {m.group(1)}: not called, left out */\n")
            calls.subtract(_CALL.findall(m.group(0)))  # the calls of the body left out are gone with it
    return source


#: A call (or the definition) of a CasADi helper: its name followed by "(".
_CALL = re.compile(r"\b(casadi_\w+)\(")


def entry_name(function: Any) -> str:
    """The C entry point of ``function``'s lanes in the vector library: ``hipslip_simd_`` and its name."""
    return f"hipslip_simd_{function.name()}"


def vector_source(functions: Sequence[Any], width: int) -> str:
    """The C++ source of ``functions`` (CasADi Functions) on ``width`` lanes a register (see the module docstring).

    Parameters
    ----------
    functions : sequence of casadi.Function
        Generated together by one CodeGenerator (as the compiled backend generates them).
    width : int
        Lanes a register (:func:`lane_width`): 4 adds ``#pragma GCC target("avx2")``.
    """
    cg = ca.CodeGenerator("hipslip_simd.c", {"with_header": False, "verbose": False})
    for f in functions:
        cg.add(f)
    body = cg.dump()
    for scalar, lanes in _LANE_BY_LANE:
        body = body.replace(scalar, lanes)
    body = _without_unused_helpers(_IF_ELSE_ZERO[0].sub(_IF_ELSE_ZERO[1], body))
    head = (f"/* {len(functions)} CasADi functions on {width} lanes a register: hipslip_casadi.backends.compiled.simd */\n"
            + ('#pragma GCC target("avx2")\n' if width == 4 else "") + f"#define HIPSLIP_W {width}\n")
    entries = []
    for f in functions:
        entries.append(_ENTRY.format(
            entry=entry_name(f), name=f.name(), n_in=f.n_in(), n_out=f.n_out(),
            nnz_in=", ".join(str(f.nnz_in(i)) for i in range(f.n_in())),
            nnz_out=", ".join(str(f.nnz_out(i)) for i in range(f.n_out())),
            tot_in=sum(f.nnz_in(i) for i in range(f.n_in())), tot_out=sum(f.nnz_out(i) for i in range(f.n_out())),
            sz_w=f.sz_w(), sz_iw=f.sz_iw(), sz_arg=max(f.sz_arg(), f.n_in()), sz_res=max(f.sz_res(), f.n_out())))
    return head + VECTOR_PRELUDE + _IF_ELSE_ZERO_HELPER + body + "".join(entries)


class SimdFunction:
    """One function's lanes in the loaded vector library: ``f(inputs, outputs)`` fills the requested outputs.

    Made by :func:`simd_functions` from the library's C ``entry`` point (a ``ctypes`` function, see the
    module docstring) of the function ``name``.

    Attributes
    ----------
    name : str
        The CasADi function's name.
    nnz_in, nnz_out : tuple of int
        Values a lane of each input and output.
    width : int
        Lanes a register.
    """

    def __init__(self, name: str, entry: Any, nnz_in: Tuple[int, ...], nnz_out: Tuple[int, ...], width: int) -> None:
        self.name = name
        self._entry = entry
        self.nnz_in = nnz_in
        self.nnz_out = nnz_out
        self.width = width

    def __call__(self, inputs: Sequence[np.ndarray], outputs: Sequence[Optional[np.ndarray]]) -> None:
        """Evaluate ``n`` lanes: ``inputs[i]`` C-ordered float64 ``(n, nnz_in[i])``, ``outputs[j]`` the same of
        ``nnz_out[j]`` (written) or None (not computed).

        Raises
        ------
        ValueError
            Arrays of another shape, type or order.
        CompilationError
            The generated code failed (no memory).
        """
        n = len(inputs[0])
        ptr_in = (ctypes.c_void_p * len(inputs))()
        ptr_out = (ctypes.c_void_p * len(outputs))()
        for ptrs, arrays, sizes in ((ptr_in, inputs, self.nnz_in), (ptr_out, outputs, self.nnz_out)):
            if len(arrays) != len(sizes):
                raise ValueError(f"{self.name} has {len(sizes)} such arrays, not {len(arrays)}")
            for i, (a, m) in enumerate(zip(arrays, sizes)):
                if a is None:
                    if ptrs is ptr_in:
                        raise ValueError(f"input {i} of {self.name} is None")
                    continue
                if a.dtype != np.float64 or not a.flags.c_contiguous or a.size != n * m:
                    raise ValueError(f"array {i} of {self.name} is not C-ordered float64 of {n} x {m}")
                ptrs[i] = a.ctypes.data
        if self._entry(ptr_in, ptr_out, ctypes.c_longlong(n)):
            raise CompilationError(f"the vector code of {self.name} failed (out of memory)")


def _load(library: Path, functions: Sequence[Any], width: int) -> Dict[str, SimdFunction]:
    try:
        lib = ctypes.CDLL(str(library))
        loaded = {}
        for f in functions:
            entry = getattr(lib, entry_name(f))
            entry.restype = ctypes.c_int
            entry.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_longlong]
            loaded[f.name()] = SimdFunction(f.name(), entry, tuple(f.nnz_in(i) for i in range(f.n_in())),
                                            tuple(f.nnz_out(i) for i in range(f.n_out())), width)
    except (OSError, AttributeError) as err:
        raise CompilationError(f"loading the vector library {library} failed ({err}); delete it to rebuild") from None
    return loaded


def simd_functions(functions: Sequence[Any], stem: str, equations: GaitEquations, steps: int, folder: Path,
                   compiler: str, optimization: str, width: Optional[int] = None
                   ) -> Tuple[Path, bool, Dict[str, SimdFunction]]:
    """Build (or find in the disk cache) and load the vector library of ``functions``: ``(library path, built
    here, the lanes of each function by name)``.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The functions (their generated C must not branch on values: see the module docstring).
    stem : str
        The library's file name before the hash.
    equations, steps, folder, compiler, optimization
        As in :func:`.build.load_library`.
    width : int, optional
        Lanes a register; default :func:`lane_width`.

    Raises
    ------
    ParameterError
        A width other than 2 or 4.
    CompilationError
        No compiler (or no C++ compiler behind it), the code does not compile (a branch on a value), or the
        library cannot be loaded.
    """
    width = lane_width() if width is None else width
    if width not in (2, 4):
        raise ParameterError(f"width must be 2 or 4 (lanes a register), not {width!r}")
    source = vector_source(functions, width)
    library, built, _ = load_library(source, stem, [], equations, steps, folder, compiler, optimization,
                                     identity={"lanes_a_register": width}, extra_flags=CXX_FLAGS)
    return library, built, _load(library, functions, width)
