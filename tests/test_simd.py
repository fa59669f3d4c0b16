"""CasADi's generated C on SIMD lanes (:mod:`hipslip_casadi.backends.compiled.simd`): every lane the scalar
compiled code's values bit for bit (NaN, inf and signed zeros included), any number of lanes, code that
branches on a value refused at build time.

The reference is the same functions' scalar C, compiled by the same build (:func:`load_library`) and called
through CasADi; the lanes are the vector library's. Needs a C compiler that compiles C++ (``-x c++``): skipped
with the reason where there is none.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hipslip_casadi import CompilationError, ParameterError
from hipslip_casadi.backends.compiled import FastOptions
from hipslip_casadi.backends.compiled.build import cache_dir, load_library
from hipslip_casadi.backends.compiled.simd import (
    _without_unused_helpers,
    entry_name,
    lane_width,
    simd_functions,
    vector_source,
)
from hipslip_casadi.gait.equations import equations_for

EQUATIONS = equations_for(None, None)


def _cxx_problem() -> str:
    """Why the default compiler cannot build the vector library's C++ here, or ``""``."""
    exe = shutil.which(FastOptions().compiler)
    if exe is None:
        return f"the C compiler {FastOptions().compiler!r} is not on PATH"
    with tempfile.TemporaryDirectory(prefix="hipslip-cxx-probe.") as folder:
        src = Path(folder) / "probe.c"
        src.write_text("struct A { double x; explicit operator bool() const = delete; };\n"
                       'extern "C" double hipslip_probe(double x) { A a{x}; return 2.0 * a.x; }\n')
        proc = subprocess.run([exe, "-x", "c++", "-fPIC", "-shared", "-o", str(Path(folder) / "probe.so"),
                               str(src)], capture_output=True, text=True, timeout=120)
        if proc.returncode:
            return f"{exe} does not compile C++ ({(proc.stderr or proc.stdout).strip().splitlines()[-1][:200]})"
    return ""


@pytest.fixture(scope="module")
def cxx():
    problem = _cxx_problem()
    if problem:
        pytest.skip(f"the vector library needs a C++ compiler: {problem}")


def _toy():
    """An SX function of every kind of operation CasADi writes (arithmetic, sqrt, libm calls, comparisons,
    logic, if_else, fmin/fmax, constants) and an MX one with a QR solve and a product (as the Newton step)."""
    x = ca.SX.sym("x", 6)
    y = ca.vertcat(x[0] * x[1] - x[2] / x[3], ca.sqrt(x[0]), ca.sin(x[1]) + ca.cos(x[2]), ca.fabs(x[3]),
                   ca.fmax(x[0], x[4]), ca.fmin(x[1], x[5]), x[0] < x[1], ca.logic_and(x[2] >= 0, x[3] != x[4]),
                   ca.logic_not(x[5]), ca.if_else(x[0] > x[2], x[1], -x[3]), ca.atan2(x[4], x[5]),
                   x[0] ** 3 + 0.1 * x[1] - 7.25, ca.exp(-x[2] ** 2), ca.tanh(x[4]) * -0.0)
    sx = ca.Function("hipslip_toy_sx", [x], [y, ca.jacobian(y[:6], x)])
    w = ca.MX.sym("w", 4)
    p = ca.MX.sym("p", 2)
    A = ca.vertcat(ca.horzcat(w[0], 1, p[0], 0), ca.horzcat(0.5, w[1], 0, 1), ca.horzcat(p[1], 0, w[2], 2),
                   ca.horzcat(1, 0, 0.25, w[3]))
    r = ca.sin(w) * p[0] + ca.vertcat(1, 2, 3, 4)
    mx = ca.Function("hipslip_toy_mx", [w, p], [r, ca.densify(A), -ca.solve(A, r), ca.mtimes(A, r)])
    return sx, mx


def _lanes(rng, n, m):
    """``n`` lanes of ``m`` values: ordinary numbers, then NaN, inf, -inf, -0.0 and 0.0 scattered."""
    X = rng.normal(size=(n, m)) * 2.0
    special = [np.nan, np.inf, -np.inf, -0.0, 0.0]
    for i in range(0, n, 3):
        X[i, rng.integers(m)] = special[i % len(special)]
    return X


def _scalar(functions, folder):
    """The functions' scalar C, compiled as the compiled backend compiles, called through CasADi."""
    cg = ca.CodeGenerator("hipslip_toy.c", {"with_header": False, "verbose": False})
    for f in functions:
        cg.add(f)
    _, _, loaded = load_library(cg.dump(), "hipslip_toy", [f.name() for f in functions], EQUATIONS, 0, folder,
                                FastOptions().compiler, "-O2")
    return dict(zip([f.name() for f in functions], loaded))


def _bits(a, b):
    """Equal bit for bit (the sign of zero included), a NaN where the other has a NaN (its payload and sign are
    the hardware's choice of operand order, which no C compiler promises for a commutative operation)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    nan = np.isnan(a)
    return (a.shape == b.shape and np.array_equal(nan, np.isnan(b))
            and np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)))


def test_unused_helpers_are_left_out_and_if_else_is_lane_by_lane():
    src = ("void casadi_a(casadi_real* x) {\n  if (x[0] < 0) x[0] = 0;\n}\n"
           "casadi_real casadi_b(casadi_real x) {\n  return x;\n}\n"
           "static int casadi_f0(const casadi_real** arg) {\n  return casadi_b(arg[0][0]) > 0;\n}\n")
    out = _without_unused_helpers(src)
    assert "if (x[0] < 0)" not in out and "casadi_a: not called, left out" in out
    assert "casadi_real casadi_b(casadi_real x) {\n  return x;\n}" in out  # called: kept
    sx, mx = _toy()
    source = vector_source([sx, mx], 2)
    assert "c!=0 ? x : y" not in source and "HIPSLIP_LANES(c.v[i] != 0 ? x.v[i] : y.v[i])" in source
    assert "#define HIPSLIP_W 2" in source and "avx2" not in source.split("#define HIPSLIP_W")[0]
    assert '#pragma GCC target("avx2")' in vector_source([sx], 4)
    assert f"int {entry_name(sx)}(" in source and lane_width() in (2, 4)
    with pytest.raises(ParameterError, match="width must be 2 or 4"):
        simd_functions([sx], "hipslip_toy", EQUATIONS, 0, Path("."), "gcc", "-O2", width=8)


@pytest.mark.parametrize("width", [2, 4])
def test_every_lane_is_the_scalar_code_bit_for_bit(cxx, width, tmp_path):
    if width > lane_width():
        pytest.skip(f"this CPU has {lane_width()} lanes a register (no AVX2)")
    tmp_path.chmod(0o700)
    sx, mx = _toy()
    scalar = _scalar([sx, mx], tmp_path)
    _, built, vector = simd_functions([sx, mx], "hipslip_toy_simd", EQUATIONS, 0, tmp_path,
                                      FastOptions().compiler, "-O2", width=width)
    assert built
    rng = np.random.default_rng(width)
    for n in (1, 3, width, 2 * width + 1, 13):  # a partial last register, one lane, several registers
        X = _lanes(rng, n, 6)
        Y, JX = np.empty((n, 14)), np.empty((n, sx.nnz_out(1)))
        vector[sx.name()]([X], [Y, JX])
        W, P = _lanes(rng, n, 4), rng.normal(size=(n, 2))
        outs = [np.empty((n, mx.nnz_out(j))) for j in range(4)]
        vector[mx.name()]([W, P], [outs[0], None, outs[2], outs[3]])  # an output not asked for is not written
        for i in range(n):
            y, j = scalar[sx.name()](X[i])
            assert _bits(Y[i], np.asarray(y).ravel()) and _bits(JX[i], np.asarray(j.nonzeros()))
            ref = scalar[mx.name()](W[i], P[i])
            for k in (0, 2, 3):
                assert _bits(outs[k][i], np.asarray(ref[k]).ravel(order="F")), (n, i, k)
    with pytest.raises(ValueError, match="C-ordered float64"):
        vector[sx.name()]([np.zeros((3, 5))], [np.empty((3, 14)), None])


def test_code_that_branches_on_a_value_is_refused(cxx, tmp_path):
    tmp_path.chmod(0o700)
    x = ca.MX.sym("x")
    branchy = ca.Function("hipslip_toy_branch", [x], [ca.if_else(x > 0, ca.sin(x), ca.cos(x), True)])
    with pytest.raises(CompilationError, match="compiling"):
        simd_functions([branchy], "hipslip_toy_branch", EQUATIONS, 0, tmp_path, FastOptions().compiler, "-O2",
                       width=2)
    assert not list(tmp_path.glob("*.so"))  # nothing built, nothing to load


def test_the_statements_newton_and_residual_on_lanes_of_real_gaits(cxx):
    """The compiled statement's ``newton`` and ``residual`` (40 steps) on lanes around the nominal gait: r, J and
    dw of every lane those of the compiled backend's own calls, bit for bit."""
    from hipslip_casadi.backends.compiled import compiled_gait_functions
    from hipslip_casadi.backends.compiled.statement import function_suffix, symbolic_functions

    options = FastOptions()
    newton, _, residual, _ = symbolic_functions(EQUATIONS, options.steps)
    _, _, vector = simd_functions([newton, residual], f"hipslip_simd_{function_suffix(EQUATIONS, options.steps)}",
                                  EQUATIONS, options.steps, cache_dir(options), options.compiler,
                                  options.optimization)
    funcs = compiled_gait_functions(options)
    model = EQUATIONS.model
    params, speed, guess = model.reference_start()
    rng = np.random.default_rng(22)
    n = 7
    W = np.array(guess, float) * (1 + 0.02 * rng.uniform(-1, 1, (n, 4)))
    P = model.vector(params) * (1 + 0.02 * rng.uniform(-1, 1, (n, model.size)))
    S = np.full((n, 1), speed)
    r, J, dw, r_only = np.empty((n, 4)), np.empty((n, 16)), np.empty((n, 4)), np.empty((n, 4))
    vector[newton.name()]([W, P, S], [r, J, dw])
    vector[residual.name()]([W, P, S], [r_only])
    for i in range(n):
        ref_r, ref_J = funcs.residual_jacobian(W[i], P[i], speed)
        assert _bits(r[i], ref_r) and _bits(J[i], ref_J.ravel(order="F"))
        assert _bits(dw[i], funcs.newton_step(W[i], P[i], speed)[1])
        assert _bits(r_only[i], funcs.residual(W[i], P[i], speed))
