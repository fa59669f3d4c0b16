"""The main job against its 40 gaits and figures (a script, not a test).

    python3 benchmarks/bench_main_job.py [--rounds 2]

Runs, alternately, ``--rounds`` times, each in a fresh process (imports and start-up included in both):

(a) the main job, ``hipslip study teunissen2007`` into a temporary folder (the 40 gaits, Table 2, Figures
    3-5, the report), and
(b) its 40 gaits and figures alone through the public API: ``solve_cases(cases())``, ``table_rows``,
    ``figures`` drawn to file bytes in the default formats (as the study writes them).

Prints both times (median of the rounds), the ratio (a)/(b) (the median of the rounds' ratios; goal <= 1.5:
the torque-gap investigation and the damping scans of the paper's c = 14,000 claim are their own studies,
``hipslip study torque-gap`` and ``hipslip study damping-stability``) and the load average.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

GAITS_AND_FIGURES = """
from hipslip_casadi.presentation import figure_files
from hipslip_casadi.study import solve_cases
from hipslip_studies.teunissen2007 import cases, figures, table_rows
rows = table_rows(solve_cases(cases()))
assert len(rows) == 40
files = figure_files(figures(rows))
"""


def timed(argv):
    t = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    job, part = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.rounds):
            job.append(timed([sys.executable, "-m", "hipslip_casadi.cli", "study", "teunissen2007", "--quiet",
                              "--force", "--out", os.path.join(tmp, f"r{i}")]))
            part.append(timed([sys.executable, "-c", GAITS_AND_FIGURES]))
    ratios = [a / b for a, b in zip(job, part)]
    print(f"main job (hipslip study teunissen2007): {statistics.median(job):6.1f} s  (runs: "
          + ", ".join(f"{t:.1f}" for t in job) + ")")
    print(f"its 40 gaits + figures alone:           {statistics.median(part):6.1f} s  (runs: "
          + ", ".join(f"{t:.1f}" for t in part) + ")")
    print(f"ratio: {statistics.median(ratios):.2f}x (goal <= 1.5x)   load average: "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
