"""Memory: a fixed workload of 1,000 map, graph and plan calls through the
Python module must not grow the resident set beyond a stated bound.

Workload (after a warm-up of the same calls, which fills the allocator's
pools, pybind11's type caches and the planner's per-thread scratch buffers):
1,000 calls in rounds of 10 = 4 build_map + 2 build_graph + 4 plan, on a
2 m x 2 m terrain with a box (~1,900 points).  Every round also takes the
error paths once: a build_map on an all-NaN cloud and a plan with a NaN
start (ValueError thrown in C++ or Python), and a graph save/load round
trip through a file.

Bound: 16 MiB of RSS growth over the 1,000 calls.  One leaked map of this
cloud holds ~200 kB of arrays, one leaked graph ~150 kB, one leaked plan
result a few kB plus its message; leaking any of them per call grows RSS by
well over 100 MiB (maps, graphs) or ~4+ MiB (results) while allocator noise
stays near zero, so the bound separates the two.  The C++ suite runs under
LeakSanitizer as well (tests/sanitize.sh).
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mmnav

planning = pytest.importorskip("mmnav.planning", reason="graph and planner Python API not in this build")

GROWTH_BOUND = 16 * 1024 * 1024  # [bytes]
ROUNDS = 100  # 10 calls each -> 1,000 calls
ARTABAN = mmnav.RobotProfile.builtin("artaban")
# One thread: the workload is about memory, and OpenMP's spinning worker threads
# make these tiny calls ~100x slower on a loaded 2-core machine.
MAP_CONFIG = mmnav.TraversabilityConfig(num_threads=1)
GRAPH_CONFIG = planning.GraphConfig(num_threads=1)


def rss_bytes() -> int:
    """Resident set size of this process [bytes] (Linux /proc)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _terrain(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xs = np.arange(0.0, 2.0, 0.05)
    gx, gy = np.meshgrid(xs, xs)
    ground = np.column_stack([gx.ravel(), gy.ravel(), 0.1 * gx.ravel() + rng.normal(0, 0.002, gx.size)])
    t = np.arange(-0.2, 0.2, 0.05)
    h = np.arange(0.0, 0.5, 0.05)
    tt, hh = (a.ravel() for a in np.meshgrid(t, h))
    box = np.concatenate([np.column_stack([1.0 + tt, 1.2 + 0 * tt, 0.1 + hh]),
                          np.column_stack([1.0 + tt, 0.8 + 0 * tt, 0.1 + hh])])
    return np.concatenate([ground, box])


def _round(clouds: list[np.ndarray], tmp: Path, counts: dict[str, int]) -> None:
    maps = [mmnav.build_map(c, ARTABAN, MAP_CONFIG) for c in clouds[:4]]
    counts["build_map"] += 4
    graphs = [planning.build_graph(m, ARTABAN, GRAPH_CONFIG) for m in maps[:2]]
    counts["build_graph"] += 2
    g = graphs[0]
    starts = g.positions[[0, len(g) // 3, len(g) // 2, len(g) - 1]]
    for i, algorithm in enumerate(("heading_astar", "dijkstra", "astar", "heading_astar")):
        r = planning.plan(g, starts[i], starts[(i + 2) % 4], start_heading=0.3 * i, goal_heading=1.0,
                          algorithm=algorithm)
        assert r.status in ("found", "no_path", "start_invalid", "goal_invalid")
    counts["plan"] += 4
    # error paths (not counted in the 1,000)
    with pytest.raises(ValueError):
        mmnav.build_map(np.full((100, 3), np.nan), ARTABAN, MAP_CONFIG)
    with pytest.raises(ValueError):
        planning.plan(g, [np.nan, 0, 0], starts[0])
    g.save(tmp / "g.bin")
    assert planning.TraversabilityGraph.load(tmp / "g.bin").num_vertices == g.num_vertices


def _measure_workload(tmp: Path) -> tuple[int, dict[str, int]]:
    """RSS growth [bytes] over the 1,000-call workload, after the warm-up."""
    clouds = [_terrain(s) for s in range(4)]
    counts = {"build_map": 0, "build_graph": 0, "plan": 0}
    for _ in range(10):  # warm-up
        _round(clouds, tmp, counts)
    gc.collect()
    before = rss_bytes()
    counts = {k: 0 for k in counts}
    for _ in range(ROUNDS):
        _round(clouds, tmp, counts)
    gc.collect()
    return rss_bytes() - before, counts


def _measure_kept_maps() -> int:
    """RSS growth [bytes] while keeping 400 maps alive (a leak by hand)."""
    cloud = _terrain(0)
    mmnav.build_map(cloud, ARTABAN, MAP_CONFIG)  # warm-up
    kept = []
    before = rss_bytes()
    for _ in range(400):
        kept.append(mmnav.build_map(cloud, ARTABAN, MAP_CONFIG))
    return rss_bytes() - before


def _in_fresh_interpreter(what: str, tmp: Path) -> dict:
    """Runs one measurement in a new Python process.

    RSS is only meaningful in a clean process: inside the full pytest run the
    allocator already holds hundreds of MiB freed by earlier tests, and new
    allocations reuse them without growing RSS, which would hide a leak.
    """
    out = subprocess.run([sys.executable, __file__, what, str(tmp)], capture_output=True, text=True,
                         timeout=600, check=False)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_rss_growth_over_1000_calls_is_bounded(tmp_path: Path) -> None:
    r = _in_fresh_interpreter("workload", tmp_path)
    growth, counts = r["growth"], r["counts"]
    assert sum(counts.values()) == 1000
    print(f"RSS growth over {sum(counts.values())} calls {counts}: {growth / 2**20:.2f} MiB")
    assert growth < GROWTH_BOUND, f"RSS grew {growth / 2**20:.1f} MiB over 1,000 calls (bound 16 MiB)"


def test_the_leak_check_detects_a_leak(tmp_path: Path) -> None:
    """The measurement can fail: keeping every map alive (a leak by hand) exceeds the bound."""
    growth = _in_fresh_interpreter("kept", tmp_path)["growth"]
    assert growth > GROWTH_BOUND, f"keeping 400 maps alive grew RSS by only {growth / 2**20:.1f} MiB"


if __name__ == "__main__":
    _what, _tmp = sys.argv[1], Path(sys.argv[2])
    if _what == "workload":
        _growth, _counts = _measure_workload(_tmp)
        print(json.dumps({"growth": _growth, "counts": _counts}))
    else:
        print(json.dumps({"growth": _measure_kept_maps()}))
