"""Self-stable running of the passive spring-mass model (Seyfarth, Geyer, Blickhan & Herr 2002, J Biomech 35).

The set-up of Seyfarth, Geyer & Herr 2003 (J Exp Biol 206), Fig. 6: m 80 kg, l0 1 m, k 20 kN/m, no damping, no
hip torque, and the system energy of 5 m/s at an apex height of 1 m (1784.8 J at g = 9.81 m/s^2). Conventions:
the angle of attack alpha0 is measured from the ground (the package's landing angle); the system energy includes
the spring's; the leg is placed at alpha0 in flight (:class:`hipslip_casadi.PassiveSlip`).

1. The apex return map at alpha0 = 68 deg: one simulated stride (first-zero liftoff, CVODES) from each apex
   height at the fixed energy; its fixed points solved as periodic gaits of given energy, their slopes exact
   (the implicit function theorem on the gait equations' Jacobian).
2. The window of self-stable angles of attack: the family of the self-stable fixed point followed in alpha0 at
   fixed energy; its ends located and classified (a period doubling, slope -1; a fold, slope +1).
3. The window over stiffness, the same way at each of :data:`STIFFNESSES`.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from matplotlib.figure import Figure

from hipslip_casadi import GaitGuess, Parameters, PassiveSlip, solve_gait
from hipslip_casadi.continuation import continue_gait
from hipslip_casadi.io import csv_text, write_files
from hipslip_casadi.loaders import read_table
from hipslip_casadi.presentation import PRINT_WIDTH, SIMULATION_COLOR, figure_files, styled
from hipslip_casadi.schema import Field, define, study_table
from hipslip_casadi.simulation import simulate
from hipslip_casadi.study import provenance, provenance_markdown

NAME = "seyfarth2002"
MODEL = PassiveSlip()
MASS, LEG, STIFFNESS, GRAVITY = 80.0, 1.0, 20000.0, 9.81
ANGLE_DEG = 68.0  # Seyfarth, Geyer & Herr 2003, Fig. 6 (red line): a self-stable fixed point
ENERGY = MASS * (0.5 * 5.0**2 + GRAVITY * 1.0)  # J: 5 m/s at an apex height of 1 m
#: Apex heights of the drawn return map (m), from just above the touchdown height.
MAP_HEIGHTS = np.linspace(0.93, 1.6, 68)
#: Leg stiffnesses of the window map (N/m).
STIFFNESSES = (12e3, 14e3, 16e3, 18e3, 20e3, 23e3, 26e3, 30e3, 35e3, 40e3)

MAP_COLUMNS = ["apex_height", "next_apex_height"]
FIXED_COLUMNS = ["fixed_point", "apex_height", "touchdown_vx", "touchdown_vy", "stance_time", "flight_time",
                 "average_speed", "peak_vertical_force", "apex_map_slope", "self_stable"]
WINDOW_COLUMNS = ["stiffness", "fold_angle_deg", "period_doubling_angle_deg", "window_width_deg"]
define(
    Field("apex_height", "m", "float", "Apex height of a stride (the map's argument)."),
    Field("next_apex_height", "m", "float", "Apex height of the next stride at the same energy."),
    Field("fixed_point", "", "str", "Which fixed point of the apex map: lower or upper."),
    Field("self_stable", "", "bool", "|apex map slope| < 1 at fixed energy."),
    Field("fold_angle_deg", "deg", "float", "Lower end of the self-stable window: the fold (slope +1)."),
    Field("period_doubling_angle_deg", "deg", "float", "Upper end of the window: the period doubling (slope -1)."),
    Field("window_width_deg", "deg", "float", "Width of the window of self-stable angles of attack."),
)
study_table(NAME, "return_map.csv", "The apex return map at 68 deg.", *MAP_COLUMNS)
study_table(NAME, "fixed_points.csv", "The apex map's fixed points at 68 deg.", *FIXED_COLUMNS)
study_table(NAME, "window.csv", "The window of self-stable angles of attack over stiffness.", *WINDOW_COLUMNS)


def params(stiffness=STIFFNESS, angle_deg=ANGLE_DEG):
    return Parameters(mass=MASS, gravity=GRAVITY, stiffness=stiffness, damping=0.0, leg_length=LEG,
                      landing_angle=math.radians(angle_deg))


def touchdown_velocity(apex_height, p=None):
    """(vx, vy) at touchdown after the apex at ``apex_height`` at the study's energy (ballistic descent)."""
    p = params() if p is None else p
    y_td = p.leg_length * math.sin(p.landing_angle)
    return math.sqrt(2 * (ENERGY / p.mass - p.gravity * apex_height)), -math.sqrt(2 * p.gravity * (apex_height - y_td))


def apex_of(gait):
    """Apex height of a gait's flight (m)."""
    return gait.liftoff_state[1] + gait.liftoff_state[3] ** 2 / (2 * gait.parameters.gravity)


def return_map(heights=MAP_HEIGHTS):
    """Rows (apex height, next apex height) of one simulated passive stride from each apex height."""
    rows = []
    for y in heights:
        stride = simulate(params(), 1, touchdown_velocity(y), 0.0, model=MODEL).rows()[0]
        rows.append({"apex_height": float(y), "next_apex_height": stride["apex_height"]})
    return rows


def fixed_points(rows):
    """The lower (self-stable) and the upper fixed point at 68 deg, solved from where the map crosses y = y."""
    lower = solve_gait(params(), energy=ENERGY, model=MODEL)
    y = np.array([r["apex_height"] for r in rows])
    gap = np.array([r["next_apex_height"] for r in rows]) - y
    upper = None
    for i in np.flatnonzero(np.sign(gap[:-1]) != np.sign(gap[1:])):
        y_cross = y[i] - gap[i] * (y[i + 1] - y[i]) / (gap[i + 1] - gap[i])
        if y_cross > apex_of(lower) + 0.05:
            vx, vy = touchdown_velocity(y_cross)
            stance = simulate(params(), 1, (vx, vy), 0.0, model=MODEL).rows()[0]["stance_time"]
            upper = solve_gait(params(), energy=ENERGY, model=MODEL, initial_guess=GaitGuess(0.0, vx, vy, stance))
    return {"lower": lower, "upper": upper}


def window(start, span=(6.0, 4.0)):
    """The fold and period-doubling angles (deg) of the family of ``start``, followed down and up in alpha0."""
    a0 = math.degrees(start.parameters.landing_angle)
    down = continue_gait(start, "landing_angle_deg", a0 - span[0])
    up = continue_gait(start, "landing_angle_deg", a0 + span[1])
    fold = [math.degrees(s.parameter_value) for s in down.special_points if s.type == "fold"]
    flip = [math.degrees(s.parameter_value) for s in up.special_points if s.type == "period_doubling"]
    if len(fold) != 1 or len(flip) != 1:
        raise RuntimeError(f"the window at k = {start.parameters.stiffness:g} N/m has {len(fold)} fold(s) below and "
                           f"{len(flip)} period doubling(s) above {a0:g} deg, not one each")
    return fold[0], flip[0]


def _angle_inside(found, k):
    """An angle (deg) inside the window at stiffness ``k``: the middles of the two nearest windows found,
    extrapolated linearly (the nearest gait's own angle while only one is known)."""
    near = sorted(found, key=lambda x: abs(x - k))[:2]
    if len(near) == 1:
        return math.degrees(found[near[0]][0].parameters.landing_angle)
    (k1, k2), (m1, m2) = near, [0.5 * sum(found[x][1]) for x in near]
    return m1 + (m2 - m1) * (k - k1) / (k2 - k1)


def windows(start, progress=None):
    """Rows of :data:`WINDOW_COLUMNS`: the window at each stiffness, each family reached from the nearest one
    found (the study's 20 kN/m gait first, then up, then down) at an angle inside its window."""
    found = {}
    order = sorted(STIFFNESSES, key=lambda k: (k < STIFFNESS, abs(k - STIFFNESS)))  # 20 kN/m, up, then down
    for i, k in enumerate(order, 1):
        if not found:
            gait = solve_gait(params(k, ANGLE_DEG), energy=ENERGY, model=MODEL, initial_guess=start)
        else:
            warm = found[min(found, key=lambda x: abs(x - k))][0]
            gait = solve_gait(params(k, _angle_inside(found, k)), energy=ENERGY, model=MODEL, initial_guess=warm)
        found[k] = (gait, window(gait))
        if progress is not None:
            progress(i, len(order), SimpleNamespace(key=("k", f"{k / 1000:g} kN/m")), gait)
    return [{"stiffness": k, "fold_angle_deg": found[k][1][0], "period_doubling_angle_deg": found[k][1][1],
             "window_width_deg": found[k][1][1] - found[k][1][0]} for k in sorted(found)]


def fixed_point_rows(points):
    rows = []
    for name, g in points.items():
        if g is None:
            continue
        rows.append({"fixed_point": name, "apex_height": apex_of(g), "touchdown_vx": g.touchdown_velocity[0],
                     "touchdown_vy": g.touchdown_velocity[1], "stance_time": g.stance_time,
                     "flight_time": g.flight_time, "average_speed": g.speed,
                     "peak_vertical_force": g.peak_vertical_force, "apex_map_slope": g.apex_map_slope,
                     "self_stable": bool(abs(g.apex_map_slope) < 1)})
    return rows


@styled
def figure(map_rows, fixed, window_rows):
    """(A) the apex return map at 68 deg with its fixed points; (B) the self-stable window over stiffness."""
    fig = Figure(figsize=(PRINT_WIDTH, 3.0), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    y = [r["apex_height"] for r in map_rows]
    ax.plot(y, [r["next_apex_height"] for r in map_rows], color=SIMULATION_COLOR, label="apex return map")
    ax.plot([min(y), max(y)], [min(y), max(y)], color="0.5", ls=":", lw=0.8, label="$y_{i+1} = y_i$")
    for r in fixed:
        stable = r["self_stable"]
        ax.plot(r["apex_height"], r["apex_height"], "o", ms=6, mfc=SIMULATION_COLOR if stable else "white",
                mec=SIMULATION_COLOR, zorder=3,
                label=f"{r['fixed_point']} fixed point (slope {r['apex_map_slope']:+.3f})")
    ax.set_xlabel("apex height $y_i$ (m)")
    ax.set_ylabel("next apex height $y_{i+1}$ (m)")
    ax.legend(loc="upper left", frameon=False)
    ax.set_title(f"A  return map, $\\alpha_0$ = {ANGLE_DEG:g}°", loc="left")
    k = np.array([r["stiffness"] for r in window_rows]) / 1000
    lo = np.array([r["fold_angle_deg"] for r in window_rows])
    hi = np.array([r["period_doubling_angle_deg"] for r in window_rows])
    bx.fill_between(k, lo, hi, color=SIMULATION_COLOR, alpha=0.25, lw=0, label="self-stable")
    bx.plot(k, lo, "v-", color=SIMULATION_COLOR, ms=4, label="fold (slope +1)")
    bx.plot(k, hi, "^--", color=SIMULATION_COLOR, ms=4, label="period doubling (slope -1)")
    bx.plot(STIFFNESS / 1000, ANGLE_DEG, "k+", ms=8, mew=1.2, zorder=4, label="Seyfarth et al. 2003, Fig. 6")
    bx.set_xlabel("leg stiffness $k$ (kN/m)")
    bx.set_ylabel(r"angle of attack $\alpha_0$ (°)")
    bx.legend(loc="lower right", frameon=False)
    bx.set_title(f"B  self-stable window, E = {ENERGY:.1f} J", loc="left")
    return fig


def report(map_rows, fixed, window_rows, prov):
    lower = next(r for r in fixed if r["fixed_point"] == "lower")
    at = next(r for r in window_rows if r["stiffness"] == STIFFNESS)
    verdict = "agrees" if lower["self_stable"] else "disagrees"
    lines = [
        "# Self-stable running of the passive spring-mass model (Seyfarth et al. 2002)",
        "",
        f"Set-up of Seyfarth, Geyer & Herr (2003), Fig. 6: m = {MASS:g} kg, l0 = {LEG:g} m, k = {STIFFNESS / 1000:g} "
        f"kN/m, no damping, no hip torque, system energy {ENERGY:.1f} J (5 m/s at an apex height of 1 m, "
        f"g = {GRAVITY:g} m/s²). Conventions: the angle of attack α0 from the ground; the system energy includes the "
        "spring's (zero at touchdown); the leg placed at α0 in flight. Every gait below is a verified periodic gait "
        "of given energy (residual and first-zero liftoff checks; its torque solves to zero); every slope is exact "
        "(the implicit function theorem on the gait equations' Jacobian); the map's curve is simulated stride by "
        "stride with event-located liftoff.",
        "",
        f"## The apex return map at α0 = {ANGLE_DEG:g}°",
        "",
        "| fixed point | apex height (m) | touchdown v (m/s) | stance (s) | speed (m/s) | peak force (N) | slope | "
        "self-stable |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in fixed:
        lines.append(f"| {r['fixed_point']} | {r['apex_height']:.6f} | ({r['touchdown_vx']:.5f}, {r['touchdown_vy']:.5f}) "
                     f"| {r['stance_time']:.5f} | {r['average_speed']:.5f} | {r['peak_vertical_force']:.1f} | "
                     f"{r['apex_map_slope']:+.5f} | {'yes' if r['self_stable'] else 'no'} |")
    lines += [
        "",
        f"**Verdict: {verdict}.** The paper's Fig. 6 shows a self-stable fixed point at α0 = {ANGLE_DEG:g}°: the lower "
        f"fixed point's slope is {lower['apex_map_slope']:+.4f}, inside (-1, 1).",
        "",
        "## The window of self-stable angles of attack",
        "",
        f"At k = {STIFFNESS / 1000:g} kN/m the lower fixed point is self-stable for α0 from {at['fold_angle_deg']:.4f}° "
        f"to {at['period_doubling_angle_deg']:.4f}° ({at['window_width_deg']:.3f}° wide): below, the two fixed points "
        "merge and vanish (a fold, slope +1); above, the slope passes -1 (a period doubling). The ends are located by "
        "pseudo-arclength continuation in α0 at fixed energy.",
        "",
        "| k (kN/m) | fold (°) | period doubling (°) | width (°) |",
        "|---|---|---|---|",
    ]
    lines += [f"| {r['stiffness'] / 1000:g} | {r['fold_angle_deg']:.4f} | {r['period_doubling_angle_deg']:.4f} | "
              f"{r['window_width_deg']:.3f} |" for r in window_rows]
    lines += [
        "",
        "Checked in the tests against an independent integration (tests/springmass_reference.py: numpy, "
        "Dormand-Prince with event location, no code of the package): the fixed point's state to 1e-7, its slope "
        "to 1e-6, the window's ends at 20 kN/m to 1e-4°.",
        "",
        "## Provenance",
        "",
        *provenance_markdown(prov),
        "",
        "Files: `return_map.csv`, `fixed_points.csv`, `window.csv`, `seyfarth2002.png` (and `.pdf`), `report.md`.",
    ]
    return "\n".join(lines) + "\n"


def redraw(out_dir=f"results/{NAME}", *, figure_output=None):
    """The figure drawn again from the tables in ``out_dir`` (nothing is solved): ``{file name: bytes}`` in the
    formats and dpi of ``figure_output`` (``hipslip study seyfarth2002 --redraw`` writes them)."""
    map_rows, fixed, window_rows = (read_table(Path(out_dir) / name, f"study:{NAME}/{name}")
                                    for name in ("return_map.csv", "fixed_points.csv", "window.csv"))
    return figure_files({NAME: figure(map_rows, fixed, window_rows)}, figure_output)


def run(out_dir=f"results/{NAME}", *, progress=None, command=None, figure_output=None):
    """Compute the map, its fixed points and the windows and write the tables, figure and report into ``out_dir``.

    Nothing is written unless every computation completes; each file is written atomically.

    Parameters
    ----------
    out_dir : str or path
        The results folder.
    progress : callable, optional
        ``progress(i, n, case, gait)`` after each stiffness of the window map.
    command : str, optional
        The command line, for the provenance.
    figure_output : FigureOutput, optional
        Formats and dpi of the figure (default 300-dpi PNG and PDF).
    """
    map_rows = return_map()
    points = fixed_points(map_rows)
    fixed = fixed_point_rows(points)
    window_rows = windows(points["lower"], progress)
    files = {
        "return_map.csv": csv_text(map_rows, MAP_COLUMNS),
        "fixed_points.csv": csv_text(fixed, FIXED_COLUMNS),
        "window.csv": csv_text(window_rows, WINDOW_COLUMNS),
        **figure_files({NAME: figure(map_rows, fixed, window_rows)}, figure_output),
        "report.md": report(map_rows, fixed, window_rows, provenance(command)),
    }
    return write_files(out_dir, files)
