"""Self-stable walking of the bipedal spring-mass model (Geyer, Seyfarth & Blickhan 2006, Proc R Soc B 273).

The set-up of that paper's Fig. 3A as public reimplementations use it: m 80 kg, l0 1 m, k 14 kN/m per leg, angle of
attack alpha0 69 deg, g 9.81 m/s^2, system energy 816 J. Conventions: alpha0 from the ground (the package's landing
angle); the system energy includes both springs'; a step runs from the leading leg's touchdown through double
support (until the trailing leg is back at its rest length) and single support (until the swing leg, placed at
alpha0, touches down) (:class:`hipslip_casadi.model.SpringMassWalking`).

1. The symmetric fixed point (the apex over the stance foot): its state, mean speed, step and double-support
   times, and the eigenvalues of its 2-D return map on the energy surface (exact: the implicit function theorem on
   the walking equations' Jacobian).
2. The region of walking over (k, alpha0) at 816 J: at each grid point the symmetric gait reached from its
   nearest solved neighbour, stable where both eigenvalues are inside the unit circle; where none is found, the
   reason.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from matplotlib.figure import Figure

from hipslip_casadi import Parameters, solve_gait
from hipslip_casadi.exceptions import GaitNotFoundError
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.loaders import read_table
from hipslip_casadi.model import SpringMassWalking
from hipslip_casadi.presentation import PRINT_WIDTH, SIMULATION_COLOR, figure_files, styled
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.study import provenance, provenance_markdown

NAME = "geyer2006"
MODEL = SpringMassWalking()
MASS, LEG, STIFFNESS, GRAVITY, ANGLE_DEG, ENERGY = 80.0, 1.0, 14000.0, 9.81, 69.0, 816.0
#: The region's grid: leg stiffness (N/m) and angle of attack (deg).
STIFFNESSES = tuple(float(k) for k in range(8000, 22001, 1000))
ANGLES_DEG = tuple(float(a) for a in np.arange(64.0, 74.01, 0.5))
#: A gait whose apex is this close to over the stance foot (m) is symmetric (verified ones: ~1e-9 m).
SYMMETRY_TOLERANCE = 1e-6
#: How many symmetric neighbours a grid point is tried from, nearest first.
NEIGHBOURS = 4

FIXED_COLUMNS = ["apex_height", "apex_offset", "touchdown_vx", "touchdown_vy", "foot_spacing",
                 "double_support_time", "single_support_time", "step_time", "average_speed", "peak_vertical_force",
                 "eigenvalue_re", "eigenvalue_im", "eigenvalue_modulus", "stable"]
REGION_COLUMNS = ["stiffness", "landing_angle_deg", "status", "symmetry", "apex_height", "apex_offset", "average_speed",
                  "double_support_time", "eigenvalue_modulus", "stability", "failure_reason"]
define(
    Field("apex_height", "m", "float", "Apex height of a stride (the map's argument)."),
    Field("apex_offset", "m", "float?", "Centre of mass ahead of the stance foot at the apex (0: symmetric gait)."),
    Field("touchdown_vx", "m/s", "float", "Horizontal velocity at the leading leg's touchdown."),
    Field("touchdown_vy", "m/s", "float", "Vertical velocity at the leading leg's touchdown."),
    Field("foot_spacing", "m", "float", "Distance between the feet at touchdown (the step length)."),
    Field("double_support_time", "s", "float?", "Duration of double support."),
    Field("single_support_time", "s", "float", "Duration of single support."),
    Field("step_time", "s", "float", "Duration of a step (touchdown to touchdown)."),
    Field("average_speed", "m/s", "float?", "Mean speed: step length over step time."),
    Field("peak_vertical_force", "N", "float", "Largest vertical ground force over the step, both legs."),
    Field("eigenvalue_re", "", "float", "Real part of the return map's leading eigenvalue."),
    Field("eigenvalue_im", "", "float", "Imaginary part of the return map's leading eigenvalue (+)."),
    Field("eigenvalue_modulus", "", "float?", "Largest eigenvalue modulus of the 2-D return map."),
    Field("stable", "", "bool", "Every open-loop multiplier has modulus < 1."),
    Field("stability", "", "str?", "stable (both eigenvalues of the return map inside the unit circle) or unstable; "
          "empty without a gait."),
    Field("stiffness", "N/m", "float", "Leg stiffness."),
    Field("landing_angle_deg", "deg", "float", "Angle of attack from the ground."),
    Field("symmetry", "", "str?", "symmetric (the apex over the stance foot) or asymmetric; empty without a gait."),
    Field("failure_reason", "", "str?", "Why no walking gait was verified there (empty where one was)."),
)
study_table(NAME, "fixed_point.csv", "The symmetric walking gait at Geyer et al.'s Fig. 3A set-up.", *FIXED_COLUMNS)
study_table(NAME, "region.csv", "Walking over leg stiffness and angle of attack at 816 J.", *REGION_COLUMNS)


def params(stiffness=STIFFNESS, angle_deg=ANGLE_DEG):
    return Parameters(mass=MASS, gravity=GRAVITY, stiffness=stiffness, damping=0.0, leg_length=LEG,
                      landing_angle=math.radians(angle_deg))


def fixed_point_row(gait):
    (re, im), _ = gait.eigenvalues
    return {"apex_height": gait.apex_height, "apex_offset": gait.apex_offset,
            "touchdown_vx": gait.touchdown_velocity[0], "touchdown_vy": gait.touchdown_velocity[1],
            "foot_spacing": gait.foot_spacing, "double_support_time": gait.double_support_time,
            "single_support_time": gait.single_support_time, "step_time": gait.step_time,
            "average_speed": gait.speed, "peak_vertical_force": gait.peak_vertical_force, "eigenvalue_re": re,
            "eigenvalue_im": abs(im), "eigenvalue_modulus": gait.max_eigenvalue_modulus, "stable": gait.stable}


def symmetric(gait):
    """Whether a walking gait is symmetric: its apex over the stance foot (within :data:`SYMMETRY_TOLERANCE`)."""
    return abs(gait.apex_offset) <= SYMMETRY_TOLERANCE


def region(start, stiffnesses=None, angles=None, progress=None):
    """Rows of :data:`REGION_COLUMNS`: the grid walked outwards from ``start``'s point.

    Each point is solved from its nearest symmetric neighbours (grid distance), nearest first, until a symmetric
    gait is found: near a pitchfork a step from one neighbour can land on an asymmetric fixed point (the apex
    ahead of or behind the foot), recorded only where no neighbour gives the symmetric one. A point without a
    gait records the last failure. The grid: ``stiffnesses`` (N/m) x ``angles`` (deg), default
    :data:`STIFFNESSES` x :data:`ANGLES_DEG`."""
    stiffnesses = STIFFNESSES if stiffnesses is None else stiffnesses
    angles = ANGLES_DEG if angles is None else angles
    k0 = min(range(len(stiffnesses)), key=lambda i: abs(stiffnesses[i] - start.parameters.stiffness))
    a0 = min(range(len(angles)), key=lambda j: abs(angles[j] - math.degrees(start.parameters.landing_angle)))
    order = sorted(((i, j) for i in range(len(stiffnesses)) for j in range(len(angles))),
                   key=lambda ij: (abs(ij[0] - k0) + abs(ij[1] - a0), ij))
    found, rows = {}, {}
    for n, (i, j) in enumerate(order, 1):
        near = sorted((ij for ij in found if symmetric(found[ij])), key=lambda ij: abs(ij[0] - i) + abs(ij[1] - j))
        gait, error = None, None
        for warm in [found[ij] for ij in near[:NEIGHBOURS]] or [start]:
            try:
                trial = solve_gait(params(stiffnesses[i], angles[j]), energy=ENERGY, model=MODEL, initial_guess=warm)
            except GaitNotFoundError as err:
                error = err
                continue
            if gait is None or symmetric(trial):
                gait = trial
            if symmetric(gait):
                break
        row = {"stiffness": stiffnesses[i], "landing_angle_deg": angles[j]}
        if gait is not None:
            found[(i, j)] = gait
            row.update(status="verified", symmetry="symmetric" if symmetric(gait) else "asymmetric",
                       apex_height=gait.apex_height, apex_offset=gait.apex_offset, average_speed=gait.speed,
                       double_support_time=gait.double_support_time, eigenvalue_modulus=gait.max_eigenvalue_modulus,
                       stability="stable" if gait.stable else "unstable", failure_reason="")
        else:
            row.update(status="failed", symmetry=None, apex_height=None, apex_offset=None, average_speed=None,
                       double_support_time=None, eigenvalue_modulus=None, stability=None,
                       failure_reason=f"{type(error).__name__}: {getattr(error, 'summary', error)}")
        rows[(i, j)] = row
        if progress is not None and (n % 25 == 0 or n == len(order)):
            progress(n, len(order), SimpleNamespace(key=(f"k {stiffnesses[i] / 1000:g} kN/m",
                                                         f"alpha0 {angles[j]:g} deg")), gait)
    return [rows[ij] for ij in sorted(rows)]


@styled
def figure(fixed, region_rows):
    """(A) the return map's eigenvalues at the set-up and the unit circle; (B) walking over (k, alpha0)."""
    fig = Figure(figsize=(PRINT_WIDTH, 3.0), layout="constrained")
    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
    t = np.linspace(0, 2 * math.pi, 200)
    ax.plot(np.cos(t), np.sin(t), color="0.5", lw=0.8, label="unit circle")
    for r in fixed:
        ax.plot([r["eigenvalue_re"]] * 2, [r["eigenvalue_im"], -r["eigenvalue_im"]], "o", color=SIMULATION_COLOR,
                label=f"eigenvalues, |λ| = {r['eigenvalue_modulus']:.4f}")
    ax.set_aspect("equal")
    ax.set_xlabel("Re λ")
    ax.set_ylabel("Im λ")
    ax.legend(loc="lower left", frameon=False, fontsize="small")
    ax.set_title(f"A  k = {STIFFNESS / 1000:g} kN/m, α0 = {ANGLE_DEG:g}°", loc="left")
    k = np.array([r["stiffness"] for r in region_rows]) / 1000
    a = np.array([r["landing_angle_deg"] for r in region_rows])
    kinds = [f"{r['symmetry']} {r['stability']}" if r["status"] == "verified" else "none" for r in region_rows]
    for kind, marker, filled, label in (("symmetric stable", "s", True, "symmetric, stable"),
                                        ("symmetric unstable", "s", False, "symmetric, unstable"),
                                        ("asymmetric stable", "^", True, "asymmetric, stable"),
                                        ("asymmetric unstable", "^", False, "asymmetric, unstable")):
        pick = np.array([x == kind for x in kinds])
        if pick.any():
            bx.plot(k[pick], a[pick], ls="none", marker=marker, ms=4, mec=SIMULATION_COLOR,
                    mfc=SIMULATION_COLOR if filled else "white", label=label)
    pick = np.array([x == "none" for x in kinds])
    if pick.any():
        bx.plot(k[pick], a[pick], ls="none", marker="x", ms=4, color="0.6", label="no walking gait found")
    bx.plot(STIFFNESS / 1000, ANGLE_DEG, "k+", ms=10, mew=1.4, zorder=4, label="Geyer et al. 2006, Fig. 3A")
    bx.set_xlabel("leg stiffness $k$ (kN/m)")
    bx.set_ylabel(r"angle of attack $\alpha_0$ (°)")
    bx.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False, fontsize="small")
    bx.set_title(f"B  walking at E = {ENERGY:g} J", loc="left")
    return fig


def report(fixed, region_rows, prov):
    r = fixed[0]
    verdict = "agrees" if r["stable"] else "disagrees"
    ok = [x for x in region_rows if x["status"] == "verified" and x["symmetry"] == "symmetric"]
    stable = [x for x in ok if x["stability"] == "stable"]
    asym = [x for x in region_rows if x["symmetry"] == "asymmetric"]
    lines = [
        "# Self-stable walking of the bipedal spring-mass model (Geyer et al. 2006)",
        "",
        f"Set-up of Geyer, Seyfarth & Blickhan (2006), Fig. 3A, as public reimplementations use it: m = {MASS:g} kg, "
        f"l0 = {LEG:g} m, k = {STIFFNESS / 1000:g} kN/m per leg, α0 = {ANGLE_DEG:g}°, g = {GRAVITY:g} m/s², system "
        f"energy {ENERGY:g} J. Conventions: the angle of attack α0 from the ground; the system energy includes both "
        "springs'; a step from the leading leg's touchdown through double support (until the trailing leg is back at "
        "its rest length) and single support (until the swing leg, placed at α0, touches down). Every gait below is "
        "a verified periodic step of given energy: the five walking equations solved with CVODES, then each phase "
        "re-simulated on a dense grid with its event located as the first zero of its value (the touchdown armed "
        "after the mid-stance), every leg loaded and the energy conserved; the eigenvalues are exact (the implicit "
        "function theorem on the equations' Jacobian, on the energy surface).",
        "",
        "## The symmetric fixed point",
        "",
        "| apex height (m) | apex offset (m) | touchdown v (m/s) | foot spacing (m) | double support (s) | "
        "step (s) | speed (m/s) | peak force (N) | eigenvalues | stable |",
        "|---|---|---|---|---|---|---|---|---|---|",
        f"| {r['apex_height']:.7f} | {r['apex_offset']:.1e} | ({r['touchdown_vx']:.6f}, {r['touchdown_vy']:.6f}) | "
        f"{r['foot_spacing']:.6f} | {r['double_support_time']:.6f} | {r['step_time']:.6f} | "
        f"{r['average_speed']:.6f} | {r['peak_vertical_force']:.1f} | {r['eigenvalue_re']:.5f} ± "
        f"{r['eigenvalue_im']:.5f}i (|λ| = {r['eigenvalue_modulus']:.5f}) | {'yes' if r['stable'] else 'no'} |",
        "",
        f"**Verdict: {verdict}.** Geyer et al. (2006), Fig. 3A, place self-stable walking at k = {STIFFNESS / 1000:g} "
        f"kN/m, α0 = {ANGLE_DEG:g}° and {ENERGY:g} J: the symmetric gait's return map has a complex pair of "
        f"eigenvalues of modulus {r['eigenvalue_modulus']:.5f}, inside the unit circle (an oscillating, slowly "
        "decaying return to the gait), with the apex over the stance foot.",
        "",
        f"## Walking over (k, α0) at {ENERGY:g} J",
        "",
        f"On the grid k = {STIFFNESSES[0] / 1000:g}-{STIFFNESSES[-1] / 1000:g} kN/m × α0 = {ANGLES_DEG[0]:g}-"
        f"{ANGLES_DEG[-1]:g}° ({len(region_rows)} points), {len(ok)} points have a verified symmetric walking gait, "
        f"{len(stable)} of them stable (`region.csv`; each solved from its nearest symmetric neighbours; a point "
        f"without a gait records why). At {len(asym)} point{'s' * (len(asym) != 1)} every neighbour led to an "
        "asymmetric fixed point (the apex ahead of or behind the stance foot; near a pitchfork of the symmetric "
        "family, where its eigenvalue passes +1): recorded as such, left out of the table below.",
        "",
        "| k (kN/m) | stable α0 (°) | symmetric walking α0 (°) |",
        "|---|---|---|",
    ]
    for k in STIFFNESSES:
        at = [x for x in ok if x["stiffness"] == k]
        st = [x["landing_angle_deg"] for x in at if x["stability"] == "stable"]
        wa = [x["landing_angle_deg"] for x in at]
        lines.append(f"| {k / 1000:g} | {f'{min(st):g}-{max(st):g}' if st else '-'} | "
                     f"{f'{min(wa):g}-{max(wa):g}' if wa else '-'} |")
    lines += [
        "",
        "Checked in the tests against an independent integration (tests/springmass_reference.py: numpy, "
        "Dormand-Prince with event location, from the single-support apex, no code of the package): the fixed "
        "point's state and times to 1e-7, its eigenvalues to 1e-6.",
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
        "",
        "Files: `fixed_point.csv`, `region.csv`, `geyer2006.png` (and `.pdf`), `report.md`.",
    ]
    return "\n".join(lines) + "\n"


def redraw(out_dir=f"results/{NAME}", *, figure_output=None):
    """The figure drawn again from the tables in ``out_dir`` (nothing is solved)."""
    fixed, region_rows = (read_table(Path(out_dir) / name, f"study:{NAME}/{name}")
                          for name in ("fixed_point.csv", "region.csv"))
    return figure_files({NAME: figure(fixed, region_rows)}, figure_output)


def run(out_dir=f"results/{NAME}", *, progress=None, command=None, figure_output=None):
    """Solve the fixed point and the region and write the tables, figure and report into ``out_dir``.

    Nothing is written unless every computation completes; each file is written atomically.

    Parameters
    ----------
    out_dir : str or path
        The results folder.
    progress : callable, optional
        ``progress(i, n, case, gait)`` every 25 grid points.
    command : str, optional
        The command line, for the provenance.
    figure_output : FigureOutput, optional
        Formats and dpi of the figure (default 300-dpi PNG and PDF).
    """
    gait = solve_gait(params(), energy=ENERGY, model=MODEL)
    fixed = [fixed_point_row(gait)]
    region_rows = region(gait, progress=progress)
    files = {
        "fixed_point.csv": csv_text(fixed, FIXED_COLUMNS),
        "region.csv": csv_text(region_rows, REGION_COLUMNS),
        **figure_files({NAME: figure(fixed, region_rows)}, figure_output),
        "report.md": report(fixed, region_rows, provenance(command)),
    }
    return write_files(out_dir, files)
