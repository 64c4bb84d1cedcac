"""Ctrl-C: a long build_map, build_graph, plan or OMPL plan answers SIGINT with KeyboardInterrupt within 0.5 s.

The C++ side polls a cancellation check every 2 ms (cpp/include/mmnav/cancel.hpp);
the binding's check takes the GIL and runs PyErr_CheckSignals()
(bindings/interrupt.hpp).  Without it the signal would only be seen when the
call returned, seconds later.

Each test runs a child Python process that first times the call
uninterrupted (``d``), then starts it again; the parent sends SIGINT a
while into the second call and checks that (1) the child caught
KeyboardInterrupt from inside the call, (2) within 0.5 s of the signal
(CLOCK_MONOTONIC is shared by the processes), and (3) well before the call
would have ended by itself.  The workloads are sized so that ``d`` is well over
a second on a 2-core machine.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("mmnav.planning", reason="graph and planner Python API not in this build")

ROOT = Path(__file__).resolve().parents[2]
LATENCY_BOUND = 0.5  # [s]

CHILD = r"""
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in an interactive session, even when started with SIGINT ignored
import numpy as np
import mmnav
from mmnav import planning

kind = sys.argv[1]
robot = mmnav.RobotProfile.builtin("artaban")


def walled_goal_graph(n):
    # An n x n flat grid at 0.1 m whose far corner is walled in, so no search
    # can reach its centre, the goal (returned as (x, y, 0) [m]).
    z = np.zeros((n, n))
    obstacle = np.zeros_like(z, dtype=bool)
    obstacle[n - 20:, n - 20:] = True
    obstacle[n - 15:n - 5, n - 15:n - 5] = False
    m = planning.heightmap_to_map(z, resolution=0.1, obstacle=obstacle)
    g = planning.build_graph(m, robot, planning.GraphConfig(num_threads=1, clearance_search_radius=0.3))
    return g, [0.1 * (n - 10), 0.1 * (n - 10), 0.0]


if kind == "build_map":
    rng = np.random.default_rng(0)
    n = 1_200_000  # ~1.7 s single-threaded on an idle machine (600k took 0.86 s)
    xy = rng.uniform(0.0, 106.0, (n, 2))
    pts = np.column_stack([xy, 0.05 * np.sin(xy[:, 0]) + rng.normal(0.0, 0.005, n)])
    cfg = mmnav.TraversabilityConfig(voxel_size=0.0, num_threads=1)
    call = lambda: mmnav.build_map(pts, robot, cfg)
elif kind == "build_graph":
    # 1400 x 1400 cells with 8000 one-cell posts: most of the ~2 s build
    # (single-threaded) is the oriented-footprint test of the cells near a
    # post, a parallel loop that polls the check on this thread.
    n = 1400
    rng = np.random.default_rng(0)
    obstacle = np.zeros((n, n), dtype=bool)
    obstacle[rng.integers(0, n, 8000), rng.integers(0, n, 8000)] = True
    m = planning.heightmap_to_map(np.zeros((n, n)), resolution=0.1, obstacle=obstacle)
    call = lambda: planning.build_graph(m, robot, planning.GraphConfig(num_threads=1))
elif kind == "ompl":
    # RRT* with a 2 s budget towards the walled-in goal: it can never
    # connect, so it runs for its whole budget (OMPL's termination condition
    # polls the check, cpp/src/ompl_planner.cpp).
    g, goal = walled_goal_graph(200)
    cfg = mmnav.OmplConfig(budget=2.0, seed=1)
    call = lambda: planning.plan(g, [0.55, 0.55, 0.0], goal, algorithm="ompl:rrtstar", config=cfg)
else:
    # 1400 x 1400 cells: Dijkstra must exhaust every (vertex, heading) state
    # (~17 M) before it can say "no_path" (800 x 800 took only 0.5 s on an
    # idle machine once the search queue became a bucket queue).
    g, goal = walled_goal_graph(1400)
    cfg = planning.PlannerConfig(time_limit=120.0)
    call = lambda: planning.plan(g, [0.55, 0.55, 0.0], goal, algorithm="dijkstra", config=cfg)

t0 = time.monotonic()
r = call()
print("DURATION", time.monotonic() - t0, getattr(r, "status", ""), flush=True)
print("READY", flush=True)
t0 = time.monotonic()
try:
    call()
    print("RETURNED", time.monotonic(), t0, flush=True)
except KeyboardInterrupt:
    print("INTERRUPTED", time.monotonic(), t0, flush=True)
"""


def _run(kind: str, tmp_path: Path) -> tuple[float, float, float, str]:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    with open(tmp_path / "stderr.txt", "w+") as err, subprocess.Popen(
            [sys.executable, "-c", CHILD, kind], stdout=subprocess.PIPE, stderr=err, text=True, cwd=ROOT,
            env=env) as proc:
        try:
            assert proc.stdout is not None
            duration_line = proc.stdout.readline().split()
            if not duration_line or duration_line[0] != "DURATION":
                err.seek(0)
                pytest.fail(f"child failed before the call: {err.read()[-2000:]}")
            duration = float(duration_line[1])
            assert proc.stdout.readline().strip() == "READY"
            time.sleep(min(0.3, duration / 4))
            t_signal = time.monotonic()
            proc.send_signal(signal.SIGINT)
            outcome, t_end, t_start = proc.stdout.readline().split()
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
    return duration, float(t_end) - t_signal, float(t_end) - float(t_start), outcome


@pytest.mark.parametrize("kind", ["build_map", "build_graph", "plan", "ompl"])
def test_long_call_answers_sigint_within_half_a_second(kind: str, tmp_path: Path) -> None:
    duration, latency, elapsed, outcome = _run(kind, tmp_path)
    print(f"{kind}: uninterrupted {duration:.2f} s; SIGINT answered after {latency * 1e3:.1f} ms")
    assert duration > 0.8, f"the workload must be long to mean anything, took {duration:.2f} s"
    assert outcome == "INTERRUPTED", f"the call ran to its end ({elapsed:.2f} s) instead of raising KeyboardInterrupt"
    assert latency < LATENCY_BOUND, f"KeyboardInterrupt {latency:.3f} s after SIGINT (bound {LATENCY_BOUND} s)"
    assert elapsed < duration - 0.2, f"interrupted after {elapsed:.2f} s of a {duration:.2f} s call"
