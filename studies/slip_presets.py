"""The SLIP presets of HybridDynamics (MADaley/HybridDynamics, models/slip/slip_presets.csv), reproduced.

Each preset is the passive SLIP gait of an 80 kg runner with a 1 m leg, at a mean speed of 4 m/s and 3 steps/s,
for a leg stiffness of 8, 12 or 20 kN/m, the leg placed at a fixed angle of attack in flight (the presets' swing-leg
retraction, added afterwards for foot clearance, does not change the periodic gait). Here: the angle of attack
alpha0 (from the ground) and the system energy E are the two unknowns of a Newton iteration whose every
evaluation is a verified gait of given energy (:class:`hipslip_casadi.PassiveSlip`, its torque solving to
zero), until its speed is 4 m/s and its stride (one step, touchdown to touchdown) lasts 1/3 s; the presets are
reached one from the other by continuation in the stiffness. Reported: the touchdown angle, the apex state,
the contact time and the peak vertical force, beside the published ones.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from hipslip_casadi import GaitNotFoundError, Parameters, PassiveSlip, solve_gait
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.study import provenance, provenance_markdown
from hipslip_studies.seyfarth2002 import apex_of

NAME = "slip-presets"
MODEL = PassiveSlip()
MASS, LEG, GRAVITY = 80.0, 1.0, 9.81
SPEED, STEP_FREQUENCY = 4.0, 3.0  # m/s, steps/s
#: The published presets, slip_presets.csv at commit 48b6b13c1b91: k (N/m) -> (touchdown angle deg, apex height m,
#: apex speed m/s, contact time s, peak vertical force in body weights: the maximum of samples every 1e-4 s).
PUBLISHED = {
    8000.0: (58.5208436352711, 0.858785695685612, 4.14631964421355, 0.26364342472531, 2.04535148801347),
    12000.0: (64.0065624878927, 0.914065973548051, 4.09997094485603, 0.221918656974245, 2.40073180091957),
    20000.0: (69.5537489824534, 0.966940033581004, 4.0617934584961, 0.177078156037725, 2.9813542020067),
}
#: Agreement asked of each quantity (the published solver converged to ~1e-13 in speed; its peak force is sampled,
#: so at most |F''| (1e-4 s)^2 / 8 ~ 1e-6 body weights below the maximum).
TOLERANCES = {"touchdown_angle_deg": 1e-6, "apex_height": 1e-8, "apex_speed": 1e-8, "contact_time": 1e-9,
              "peak_vertical_force_bw": 1e-5}
QUANTITIES = tuple(TOLERANCES)
#: The stiffness steps of the continuation from one preset to the next (N/m).
STIFFNESS_STEP = 2000.0
#: Where the search starts: Seyfarth et al. (2002)'s self-stable gait (68 deg, the energy of 5 m/s at 1 m).
START = (20000.0, 68.0, MASS * (0.5 * 5.0**2 + GRAVITY * 1.0))

COLUMNS = ["stiffness", "energy", "apex_map_slope",
           *(f"{prefix}{q}" for q in QUANTITIES for prefix in ("", "published_", "difference_")), "agrees"]
define(
    Field("touchdown_angle_deg", "deg", "float", "Angle of attack at touchdown, from the ground."),
    Field("apex_speed", "m/s", "float", "Horizontal speed at the apex of the flight."),
    Field("contact_time", "s", "float", "Stance time, touchdown to liftoff."),
    Field("peak_vertical_force_bw", "BW", "float", "Largest vertical ground force in body weights."),
    Field("agrees", "", "bool", "Every quantity within its tolerance of the published one."),
    *(Field(f"{prefix}{q}", unit, "float", f"{what} {q.replace('_', ' ')}.")
      for q, unit in (("touchdown_angle_deg", "deg"), ("apex_height", "m"), ("apex_speed", "m/s"),
                      ("contact_time", "s"), ("peak_vertical_force_bw", "BW"))
      for prefix, what in (("published_", "The published"), ("difference_", "This study's minus the published"))),
)
study_table(NAME, "presets.csv", "The HybridDynamics SLIP presets reproduced.", *COLUMNS)


def params(stiffness, angle_deg):
    return Parameters(mass=MASS, gravity=GRAVITY, stiffness=stiffness, damping=0.0, leg_length=LEG,
                      landing_angle=math.radians(angle_deg))


def _gait(stiffness, x, warm):
    """The gait of given energy at (alpha0 deg, E J) = ``x`` and its misses: speed and step frequency."""
    gait = solve_gait(params(stiffness, x[0]), energy=x[1], model=MODEL, initial_guess=warm)
    return np.array([gait.speed - SPEED, 1.0 / gait.stride_time - STEP_FREQUENCY]), gait


def preset(stiffness, x, warm, tolerance=1e-12, max_iter=30):
    """Newton's method on (alpha0, E) from ``x``: ``(x, gait)`` at 4 m/s and 3 steps/s; each step limited to
    0.5 deg and 50 J and halved while the gait of the step cannot be reached (its Jacobian by differences)."""
    miss, gait = _gait(stiffness, x, warm)
    for _ in range(max_iter):
        if np.abs(miss).max() < tolerance:
            return x, gait
        h = np.array([1e-5, 1e-3])
        J = np.column_stack([(_gait(stiffness, x + h[j] * np.eye(2)[j], gait)[0] - miss) / h[j] for j in range(2)])
        dx = -np.linalg.solve(J, miss)
        step = min(1.0, *(np.array([0.5, 50.0]) / np.maximum(np.abs(dx), 1e-300)))
        while True:
            try:
                new_miss, new_gait = _gait(stiffness, x + step * dx, gait)
                break
            except GaitNotFoundError:
                step /= 2
                if step < 1e-3:
                    raise
        x, miss, gait = x + step * dx, new_miss, new_gait
    raise RuntimeError(f"no preset at k = {stiffness:g} N/m after {max_iter} Newton steps (miss {miss})")


def presets(progress=None):
    """The gait of each published preset's stiffness: k -> (alpha0 deg, E J, gait), from :data:`START` down in
    stiffness by :data:`STIFFNESS_STEP` (the secant of the last two points as the predictor)."""
    k, angle, energy = START
    x, gait = preset(k, np.array([angle, energy]), solve_gait(params(k, angle), energy=energy, model=MODEL))
    path, found = [(k, x)], {}
    for i, target in enumerate(sorted(PUBLISHED, reverse=True), 1):
        while k != target:
            k_new = max(k - STIFFNESS_STEP, target)
            (k1, x1), (k2, x2) = path[-2:] if len(path) > 1 else (path[-1], path[-1])
            guess = x2 if k1 == k2 else x2 + (x2 - x1) * (k_new - k2) / (k2 - k1)
            x, gait = preset(k_new, guess, gait)
            k = k_new
            path.append((k, x))
        found[target] = (float(x[0]), float(x[1]), gait)
        if progress is not None:
            progress(i, len(PUBLISHED), SimpleNamespace(key=("k", f"{target / 1000:g} kN/m")), gait)
    return found


def table_rows(found):
    rows = []
    for k in sorted(found):
        angle, energy, g = found[k]
        lo = g.liftoff_state
        ours = {"touchdown_angle_deg": angle, "apex_height": apex_of(g), "apex_speed": lo[2],
                "contact_time": g.stance_time, "peak_vertical_force_bw": g.peak_vertical_force / (MASS * GRAVITY)}
        row = {"stiffness": k, "energy": energy, "apex_map_slope": g.apex_map_slope}
        for q, published in zip(QUANTITIES, PUBLISHED[k]):
            row.update({q: ours[q], f"published_{q}": published, f"difference_{q}": ours[q] - published})
        row["agrees"] = all(abs(row[f"difference_{q}"]) <= TOLERANCES[q] for q in QUANTITIES)
        rows.append(row)
    return rows


def report(rows, prov):
    agree = sum(r["agrees"] for r in rows)
    lines = [
        "# The HybridDynamics SLIP presets, reproduced",
        "",
        f"Passive SLIP, m = {MASS:g} kg, l0 = {LEG:g} m, g = {GRAVITY:g} m/s², mean speed {SPEED:g} m/s, "
        f"{STEP_FREQUENCY:g} steps/s (a stride is one step, touchdown to touchdown), the leg at a fixed angle of "
        "attack in flight. The angle of attack (from the ground) and the system energy are solved by Newton's "
        "method; every gait is verified (residual and first-zero liftoff checks, its torque zero). Published: "
        "MADaley/HybridDynamics, models/slip/slip_presets.csv (commit 48b6b13c), whose peak force is the largest "
        "of samples every 1e-4 s.",
        "",
        "| k (kN/m) | α0 (°) | apex height (m) | apex speed (m/s) | contact (s) | peak force (BW) | E (J) | "
        "apex map slope |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['stiffness'] / 1000:g} | {r['touchdown_angle_deg']:.8f} | {r['apex_height']:.9f} | "
                     f"{r['apex_speed']:.9f} | {r['contact_time']:.10f} | {r['peak_vertical_force_bw']:.7f} | "
                     f"{r['energy']:.4f} | {r['apex_map_slope']:+.6f} |")
    lines += [
        "",
        "Differences from the published presets (this study's minus the published; tolerance in brackets):",
        "",
        "| k (kN/m) | " + " | ".join(f"{q} [{TOLERANCES[q]:g}]" for q in QUANTITIES) + " | verdict |",
        "|---|" + "---|" * (len(QUANTITIES) + 1),
    ]
    for r in rows:
        lines.append(f"| {r['stiffness'] / 1000:g} | " + " | ".join(f"{r[f'difference_{q}']:+.2e}" for q in QUANTITIES)
                     + f" | {'agrees' if r['agrees'] else 'disagrees'} |")
    lines += [
        "",
        f"**Verdict: {agree} of {len(rows)} presets agree** within the tolerances. The apex map slope is that of "
        "the fixed-angle gait at fixed energy (the presets' own stability column is with retraction).",
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
        "",
        "Files: `presets.csv`, `report.md`.",
    ]
    return "\n".join(lines) + "\n"


def run(out_dir=f"results/{NAME}", *, progress=None, command=None, figure_output=None):
    """Solve the three presets and write their table and report into ``out_dir`` (atomically, all or nothing).

    Parameters
    ----------
    out_dir : str or path
        The results folder.
    progress : callable, optional
        ``progress(i, n, case, gait)`` after each preset.
    command : str, optional
        The command line, for the provenance.
    figure_output : FigureOutput, optional
        Accepted as every study's (``hipslip study --format``); this study draws no figure.
    """
    rows = table_rows(presets(progress))
    return write_files(out_dir, {"presets.csv": csv_text(rows, COLUMNS), "report.md": report(rows, provenance(command))})
