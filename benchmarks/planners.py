"""Planner benchmark (issue 6): heading_astar / astar vs OMPL RRT*, BIT*, PRM*,
RRT-Connect on the simulation scenes and the ISPRS samples, under one cost.

    python benchmarks/planners.py            # full: 20 seeds, budgets 0.1 1 5 s
    python benchmarks/planners.py --quick    # 3 seeds, budgets 0.1 1 s
    mmnav bench --planners [--quick]         # the same

Writes benchmarks/results/planners.{csv,md,png}.  Logic: mmnav/planner_bench.py.
"""

from __future__ import annotations

import sys

from mmnav.planner_bench import main

if __name__ == "__main__":
    sys.exit(main())
