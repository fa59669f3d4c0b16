"""Tutorial: Table 2 and Fig 3 of Ackerman & Seipel (2016) through the Python API.

Teunissen et al. (2007) had people run at 3 m/s with their body weight reduced
(100/25 ... 100/100: % body mass / % body weight) or with weight and mass added.
The paper models each condition with the Hip-Actuated SLIP and reports the hip
torque and the positive mechanical work relative to 100/100 (Table 2, Figs 3-5).

    python examples/teunissen_tutorial.py                 # all 10 conditions: Table 2 (40 gaits) and Fig 3
    python examples/teunissen_tutorial.py --fig3-only     # the 4 conditions of Fig 3 (16 gaits, a few seconds)

docs/tutorial.md shows this file block by block; the test suite runs those blocks as
the page shows them, ending in ``main(FIG3_CONDITIONS)`` (tests/test_docs.py). The full
run is what ``hipslip study teunissen2007`` does.
"""

from __future__ import annotations

import argparse
import sys
from typing import Dict, Optional, Sequence

from hipslip_casadi import NOMINAL_GRAVITY, NOMINAL_MASS, Parameters, solve_gait
from hipslip_casadi.datasets import paper_table

# --- 1. The model of each condition: Table 1 with mass and gravity scaled ----------------------------------
# Four stiffness settings: k held at 10 or 15 kN/m, or Krel = k l0 / (m g) held at 20 or 25
# (eq 5), so that k follows the body weight. Bilinear damping c = 20,000 Ns/m^2 (eq 4), landing
# angle 65 deg, 3 m/s.
SETTINGS = {"k=10kN/m": ("stiffness", 10_000.0), "k=15kN/m": ("stiffness", 15_000.0),
            "Krel=20": ("relative_stiffness", 20.0), "Krel=25": ("relative_stiffness", 25.0)}
SPEED = 3.0
#: The reduced-body-weight conditions of Fig 3 (% body mass / % body weight), nominal first.
FIG3_CONDITIONS = ("100/100", "100/75", "100/50", "100/25")


def parameters(condition: dict, setting: str) -> Parameters:
    """The model parameters of one condition (a row of the paper's table) and stiffness setting."""
    kind, value = SETTINGS[setting]
    common = dict(mass=NOMINAL_MASS * condition["mass_factor"],
                  gravity=NOMINAL_GRAVITY * condition["gravity_factor"], damping=20_000.0)
    if kind == "stiffness":
        return Parameters(stiffness=value, **common)
    return Parameters.from_relative_stiffness(value, **common)


# --- 2. Solve: every gait is verified; each condition continues from the previous one ----------------------
def solve_conditions(conditions: Sequence[str]) -> Dict[tuple, object]:
    """{(condition, setting): GaitResult}, each gait warm-started from its neighbour."""
    table = {row["condition"]: row for row in paper_table()}
    gaits = {}
    for setting in SETTINGS:
        previous = None
        for name in conditions:
            gait = solve_gait(parameters(table[name], setting), SPEED, initial_guess=previous)
            gaits[(name, setting)] = previous = gait
    return gaits


# --- 3. Table 2: torque and % positive work beside the paper's ---------------------------------------------
def table_2(gaits: dict, conditions: Sequence[str]) -> list:
    """One row per condition and setting: our torque and % work (of 100/100) beside the paper's."""
    table = {row["condition"]: row for row in paper_table()}
    columns = {"k=10kN/m": "k10", "k=15kN/m": "k15", "Krel=20": "krel20", "Krel=25": "krel25"}
    rows = []
    for name in conditions:
        for setting, col in columns.items():
            g, ref = gaits[(name, setting)], gaits[("100/100", setting)]
            rows.append({"condition": name, "setting": setting, "torque": g.torque,
                         "paper_torque": table[name][f"paper_torque_{col}"],
                         "percent_positive_work": 100.0 * g.positive_work / ref.positive_work,
                         "paper_percent_positive_work": table[name][f"paper_work_{col}"],
                         "experimental_metabolic_mean": table[name]["experimental_mean"]})
    return rows


def print_table(rows: list) -> None:
    """Table 2 as text: ours / the paper's."""
    print(f"{'condition':9s} {'setting':9s} {'torque N m':>18s} {'% positive work':>18s}")
    for r in rows:
        print(f"{r['condition']:9s} {r['setting']:9s} "
              f"{r['torque']:8.1f} / {r['paper_torque']:7.1f} "
              f"{r['percent_positive_work']:8.1f} / {r['paper_percent_positive_work']:7.1f}")


# --- 4. Fig 3: % positive work against % body weight, the experiment beside it -----------------------------
def figure_3(rows: list):
    """Fig 3 (reduced body weight) as a matplotlib Figure."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.subplots()
    weight = {"100/25": 25, "100/50": 50, "100/75": 75, "100/100": 100}
    for setting, marker in zip(SETTINGS, "osD^"):
        mine = sorted((weight[r["condition"]], r) for r in rows
                      if r["setting"] == setting and r["condition"] in weight)
        x = [w for w, _ in mine]
        ax.plot(x, [r["percent_positive_work"] for _, r in mine], marker=marker,
                label=f"model, {setting}")
        ax.plot(x, [r["paper_percent_positive_work"] for _, r in mine], "x", color="k", ms=7,
                label="paper (Table 2)" if setting == "k=10kN/m" else None, zorder=5)
    exp = sorted((weight[r["condition"]], r["experimental_metabolic_mean"]) for r in rows
                 if r["setting"] == "k=10kN/m" and r["condition"] in weight)
    ax.plot([w for w, _ in exp], [m for _, m in exp], "k--",
            label="Teunissen et al. (2007), metabolic")
    ax.set_xlabel("body weight (% of normal)")
    ax.set_ylabel("positive mechanical work (% of 100/100)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def main(conditions: Optional[Sequence[str]] = None, out: Optional[str] = None) -> list:
    """Solve ``conditions`` (default all ten), print Table 2, and save Fig 3 to ``out`` if given."""
    if conditions is None:
        conditions = [row["condition"] for row in paper_table()]
    gaits = solve_conditions(conditions)
    rows = table_2(gaits, conditions)
    print_table(rows)
    if out is not None and all(c in conditions for c in FIG3_CONDITIONS):
        figure_3(rows).savefig(out, dpi=120)
        print(f"wrote {out}")
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fig3-only", action="store_true", help="only the four conditions of Fig 3")
    parser.add_argument("--out", default="fig3.png", help="file of Fig 3 (default fig3.png)")
    a = parser.parse_args()
    main(FIG3_CONDITIONS if a.fig3_only else None, a.out)
    sys.exit(0)
