"""The compiled stance step on lanes of SIMD registers against one lane at a time (a script, not a test).

    python3 benchmarks/bench_simd_lanes.py [--steps 40] [--lanes 64] [--reps 200]

What would close the gap of issue 22 to a vectorised JAX batch? The package's compiled calls are scalar C:
a point's Newton step (``newton_step``, about 43 us) is mostly its stance, ``steps`` calls of the
Runge-Kutta step with its sensitivities (the SX function ``hipslip_rk6_lean_*`` inside the compiled
statement's ``newton`` function, found here with CasADi's ``Function.find_functions``, not restated). The
batched backend maps that same scalar code over lanes (``Function.map(k, "serial")``: a loop of scalar
calls), so a lane costs what a point costs. This script measures what lanes in SIMD registers would give:
the step's generated C, every ``casadi_real`` local turned into a GCC vector of 4 doubles (2 without
AVX2), the inputs and outputs laid out lane-innermost, compiled with the compiler flags of the compiled
backend (``-O2 -ffp-contract=off``, and ``-mavx2`` where the CPU has it: no FMA), and both run over
``--lanes`` lanes (the nominal gait's touchdown, the parameters perturbed by up to 0.5 % a lane) for the
``--steps`` steps of a stance. Prints the microseconds a lane of each, their ratio, and whether every lane's
final state (with its sensitivities) is the same bits in both (it must be: the same IEEE operations in the
same order, a lane per vector element).

Needs a C compiler (``gcc``); the generated code only uses + - * / and sqrt (checked: any other call stops
the script).

The package now builds this for the batched backend (:mod:`hipslip_casadi.backends.compiled.simd`: the
whole ``newton`` function of the statement, not the step alone, compiled as C++ with ``casadi_real`` a
vector of lanes); the last line measures it: ``--lanes`` lanes of ``newton`` in one call of that library
against as many calls of the compiled backend's ``newton_step``, and checks they are the same bits.
"""

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from hipslip_casadi import Parameters
from hipslip_casadi.backends.compiled.statement import symbolic_functions
from hipslip_casadi.gait.equations import equations_for

#: The vector helpers and lane-innermost loads and stores of the vector step (``W`` doubles a register).
VECTOR_HELPERS = r"""
typedef double vreal __attribute__((vector_size(8 * W)));
static const vreal ZERO = {0};
#define LD(p, k) (*(const vreal*)((p) + W * (k)))
#define ST(p, k, x) (*(vreal*)((p) + W * (k)) = (x))
static inline vreal vsqrt(vreal x) { vreal r; for (int i = 0; i < W; i++) r[i] = sqrt(x[i]); return r; }
static inline vreal vsq(vreal x) { return x * x; }
"""

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char** argv) {
  int reps = atoi(argv[1]);
  static double x0[L][NX], u[L][NU], xs[L][NX];
  static double X[L / W][NX][W] __attribute__((aligned(64))), U[L / W][NU][W] __attribute__((aligned(64)));
  static double Y[L / W][NX][W] __attribute__((aligned(64)));
  FILE* f = fopen(argv[2], "r");
  for (int l = 0; l < L; l++) {
    for (int k = 0; k < NX; k++) if (fscanf(f, "%lf", &x0[l][k]) != 1) return 2;
    for (int k = 0; k < NU; k++) if (fscanf(f, "%lf", &u[l][k]) != 1) return 2;
  }
  fclose(f);
  double t0 = now();
  for (int r = 0; r < reps; r++) for (int l = 0; l < L; l++) {  /* one lane at a time, as the compiled calls */
    double a[NX], b[NX]; memcpy(a, x0[l], sizeof a);
    for (int s = 0; s < STEPS; s++) {
      const double* arg[2] = {a, u[l]}; double* res[1] = {b};
      casadi_f0(arg, res, 0, 0, 0); memcpy(a, b, sizeof a);
    }
    memcpy(xs[l], a, sizeof a);
  }
  double t1 = now();
  for (int r = 0; r < reps; r++) for (int g = 0; g < L / W; g++) {  /* W lanes a register */
    for (int k = 0; k < NX; k++) for (int i = 0; i < W; i++) X[g][k][i] = x0[W * g + i][k];
    for (int k = 0; k < NU; k++) for (int i = 0; i < W; i++) U[g][k][i] = u[W * g + i][k];
    for (int s = 0; s < STEPS; s++) {
      const double* arg[2] = {&X[g][0][0], &U[g][0][0]}; double* res[1] = {&Y[g][0][0]};
      vstep(arg, res); memcpy(X[g], Y[g], sizeof X[g]);
    }
  }
  double t2 = now();
  int same = 1;
  for (int g = 0; g < L / W; g++) for (int k = 0; k < NX; k++) for (int i = 0; i < W; i++)
    if (memcmp(&X[g][k][i], &xs[W * g + i][k], sizeof(double))) same = 0;
  printf("%.3f %.3f %d\n", 1e6 * (t1 - t0) / ((double)reps * L), 1e6 * (t2 - t1) / ((double)reps * L), same);
  return 0;
}
"""


def step_function(steps):
    """The SX Runge-Kutta step with sensitivities inside the compiled statement's ``newton`` function."""
    newton = symbolic_functions(equations_for(None, None), steps)[0]
    found = [f for f in newton.find_functions() if re.fullmatch(r"hipslip_rk6_lean_.*_\d+", f.name())]
    if len(found) != 1:
        raise SystemExit(f"expected one lean RK step in the newton function, found {[f.name() for f in found]}")
    return found[0]


def vectorised(body):
    """The generated scalar ``casadi_f0`` turned into ``vstep``: the same operations on vectors of lanes."""
    v = body.replace("static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, "
                     "casadi_real* w, int mem) {", "static int vstep(const double** arg, double** res) {")
    v = re.sub(r"^  casadi_real ", "  vreal ", v, flags=re.M)
    v = re.sub(r"=arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0;", r"=LD(arg[\1], \2);", v)
    v = re.sub(r"^(  a\d+)=([-+0-9.eE]+);$", r"\1=ZERO+(\2);", v, flags=re.M)
    v = v.replace("sqrt(", "vsqrt(").replace("casadi_sq(", "vsq(")
    v = re.sub(r"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=(a\d+);", r"ST(res[\1], \2, \3);", v)
    calls = set(re.findall(r"\b([A-Za-z_]\w*)\(", v)) - {"vsqrt", "vsq", "LD", "ST", "vstep"}
    if calls or re.search(r"[<>?]", v.split("{", 1)[1]):
        raise SystemExit(f"the generated step uses more than + - * / sqrt ({sorted(calls)}): not vectorised here")
    return v


def lane_inputs(steps, lanes, path):
    """The lanes' inputs (touchdown state with dz0/dw, then (tau, T_s, p)), written to ``path``."""
    equations = equations_for(None, None)
    model = equations.model
    params, _, guess = model.reference_start()
    w = ca.SX.sym("w", 4)
    p = model.symbolic_vector(ca.SX)
    z0 = equations.touchdown(w, p)
    start = ca.Function("start", [w, p], [ca.vertcat(z0, ca.vec(ca.jacobian(z0, w)))])
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(lanes):
        wl = np.array(guess, float) * (1 + 0.005 * rng.uniform(-1, 1, 4))
        pl = model.vector(params) * (1 + 0.005 * rng.uniform(-1, 1, model.size))
        rows.append(np.concatenate([np.asarray(start(wl, pl)).ravel(), [wl[0], wl[3]], pl]))
    np.savetxt(path, np.array(rows), fmt="%.17g")
    return len(rows[0]) - 2 - model.size, 2 + model.size


def compiled_newton_step(steps):
    """Microseconds of the compiled backend's ``newton_step`` (its Python call included, a few us) at the reference
    start (best of 3 x 2000)."""
    import time

    from hipslip_casadi.backends.compiled import FastOptions, compiled_gait_functions

    funcs = compiled_gait_functions(FastOptions(steps=steps))
    model = funcs.equations.model
    params, speed, guess = model.reference_start()
    w, p = np.array(guess, float), model.vector(params)
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(2000):
            funcs.newton_step(w, p, speed)
        best = min(best, (time.perf_counter() - t) / 2000)
    return 1e6 * best


def package_newton(steps, lanes):
    """``(us a lane in one call of the package's vector newton, us a compiled newton_step call, same bits)`` at
    ``lanes`` lanes around the reference start (best of 5)."""
    import timeit

    from hipslip_casadi.backends.compiled import FastOptions, compiled_gait_functions
    from hipslip_casadi.backends.compiled.build import cache_dir
    from hipslip_casadi.backends.compiled.simd import simd_functions
    from hipslip_casadi.backends.compiled.statement import function_suffix

    options = FastOptions(steps=steps)
    equations = equations_for(None, None)
    newton = symbolic_functions(equations, steps)[0]
    _, _, vector = simd_functions([newton], f"hipslip_bench_simd_{function_suffix(equations, steps)}", equations,
                                  steps, cache_dir(options), options.compiler, options.optimization)
    funcs = compiled_gait_functions(options)
    model = equations.model
    params, speed, guess = model.reference_start()
    rng = np.random.default_rng(1)
    W = np.array(guess, float) * (1 + 0.005 * rng.uniform(-1, 1, (lanes, 4)))
    P = model.vector(params) * (1 + 0.005 * rng.uniform(-1, 1, (lanes, model.size)))
    S = np.full((lanes, 1), speed)
    r, J, dw = np.empty((lanes, 4)), np.empty((lanes, 16)), np.empty((lanes, 4))
    f = vector[newton.name()]
    t_vec = min(timeit.repeat(lambda: f([W, P, S], [r, J, dw]), number=20, repeat=5)) / 20 / lanes
    t_one = min(timeit.repeat(lambda: [funcs.newton_step(W[i], P[i], speed) for i in range(lanes)], number=20,
                              repeat=5)) / 20 / lanes
    f([W, P, S], [r, J, dw])
    same = all(np.array_equal(funcs.newton_step(W[i], P[i], speed)[1], dw[i]) and
               np.array_equal(funcs.residual_jacobian(W[i], P[i], speed)[1].ravel(order="F"), J[i])
               for i in range(lanes))
    return 1e6 * t_vec, 1e6 * t_one, same


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40, help="Runge-Kutta steps of the stance (default 40)")
    ap.add_argument("--lanes", type=int, default=64, help="lanes, a multiple of 4 (default 64)")
    ap.add_argument("--reps", type=int, default=200, help="repetitions of the whole run (default 200)")
    a = ap.parse_args()
    if a.lanes % 4:
        raise SystemExit("--lanes must be a multiple of 4")
    avx2 = "avx2" in Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else False
    width, arch = (4, ["-mavx2"]) if avx2 else (2, [])
    f = step_function(a.steps)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cg = ca.CodeGenerator("step.c", {"with_header": False, "verbose": False})
        cg.add(f)
        src = cg.dump()
        found = re.search(r"static int casadi_f0\(.*?\n\}\n", src, re.S)
        if found is None:
            raise SystemExit("the generated C has no casadi_f0 (another CasADi code layout): not vectorised here")
        body = found.group(0)
        nx, nu = lane_inputs(a.steps, a.lanes, tmp / "lanes.txt")
        defs = f"#define W {width}\n#define L {a.lanes}\n#define NX {nx}\n#define NU {nu}\n#define STEPS {a.steps}\n"
        head = src[:src.index("static int casadi_f0")]
        (tmp / "simd.c").write_text(defs + head + VECTOR_HELPERS + body + vectorised(body) + HARNESS)
        cmd = ["gcc", "-O2", "-ffp-contract=off", *arch, "-o", str(tmp / "simd"), str(tmp / "simd.c"), "-lm"]
        built = subprocess.run(cmd, capture_output=True, text=True)
        if built.returncode:
            raise SystemExit(f"gcc failed: {built.stderr.strip().splitlines()[-1] if built.stderr else ''}")
        runs = []
        for _ in range(3):
            out = subprocess.run([str(tmp / "simd"), str(a.reps), str(tmp / "lanes.txt")], capture_output=True,
                                 text=True, check=True).stdout.split()
            runs.append((float(out[0]), float(out[1]), out[2] == "1"))
    scalar, vector, same = min(r[0] for r in runs), min(r[1] for r in runs), all(r[2] for r in runs)
    newton = compiled_newton_step(a.steps)
    print(f"{f.name()}: {f.n_instructions()} SX instructions a step, {a.steps} steps a stance, {a.lanes} lanes, "
          f"{' '.join(cmd[1:3 + len(arch)])}")
    print(f"  one lane at a time (the compiled calls): {scalar:8.2f} us a lane's stance")
    print(f"  {width} lanes a SIMD register:            {vector:8.2f} us a lane's stance")
    print(f"  (the compiled backend's whole newton_step, one point: stance, flight, Jacobian and step: {newton:.2f} us)")
    print(f"  ratio {scalar / vector:.2f} (best of 3 runs each); every lane's state and sensitivities the same bits: "
          f"{'yes' if same else 'NO'}")
    vec, one, same_newton = package_newton(a.steps, a.lanes)
    print(f"  the package's vector newton (backends/compiled/simd.py), {a.lanes} lanes a call: {vec:.2f} us a lane "
          f"against {one:.2f} us a compiled newton_step call: ratio {one / vec:.2f}; the same bits: "
          f"{'yes' if same_newton else 'NO'}")
    if not (same and same_newton):
        sys.exit(1)


if __name__ == "__main__":
    main()
