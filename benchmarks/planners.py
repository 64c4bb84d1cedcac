"""Planner benchmark (issue 6): heading_astar / astar vs OMPL RRT*, BIT*, PRM*,
RRT-Connect on the simulation scenes and the ISPRS samples, under one cost.

    python benchmarks/planners.py            # full: 20 seeds, budgets 0.1 1 5 s
    python benchmarks/planners.py --quick    # 3 seeds, budgets 0.1 1 s
    mmnav bench --planners [--quick]         # the same

Writes benchmarks/results/planners.{csv,md,png}.  Logic: mmnav/sim/planner_bench.py; the
ISPRS samples are read from this repository's tests/data.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mmnav.sim.planner_bench import main

DATA_DIR = Path(__file__).resolve().parents[1] / "tests" / "data"

if __name__ == "__main__":
    args = sys.argv[1:]
    sys.exit(main(args if "--data-dir" in args else ["--data-dir", str(DATA_DIR), *args]))
