"""Hierarchical planning against the flat heading_astar (issue 14, item 2).

World: the undulating terrain of ``bench_scale.py`` (``terrain_z``, slopes up
to about 14 deg; 1 x 1 m boxes on a 20 m lattice) over a ``--side`` x
``--side`` m square at 0.1 m cells, plus ``--boxes`` random box obstacles
(0.4-2.5 m), built with ``mmnav.heightmap_to_map`` (as ``bench_planner.py``
does) rather than from a cloud: at 316 m it is a 10M-cell map, the grid of
the 10M-point terrain of issue 14, without the 9 s of ``build_map``.  Robot:
artaban, default ``GraphConfig``.

Queries: the main diagonal (corner to corner, 1 m in from each corner) and
``--queries`` more random long ones (``--min-length`` m or longer).  Each is
planned flat (``hierarchical=False``, the peer) and hierarchically
(``hierarchical=True``) in the same run, ``smoothing="none"`` so that the
search alone is timed and the lattice optimum compared; medians over
``--repeat`` repeats of wall time (time.perf_counter) and CPU time of the
calling thread (time.thread_time; the search runs on it without the GIL).

Also measured: ``build_graph`` and the coarse graph build
(``TraversabilityGraph.coarse_graph``) for each block size of ``--blocks``,
and the cost ratio and time over the grid ``--blocks`` x ``--corridors``
(on the diagonal) that chose the defaults; and, for the "auto" threshold,
flat against hierarchical for queries of ``--short`` lengths on the same map.

Usage::

    nice python benchmarks/bench_hierarchical.py [--side 316] [--repeat 3] [--queries 4]

writes benchmarks/results/hierarchical.md (and .json).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import mmnav

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_scale import terrain_z  # noqa: E402

RES = 0.1


def peak_rss_gb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024**2
    return float("nan")


def make_map(side: float, boxes: int, seed: int = 0):
    """Heightmap of the terrain with lattice boxes and random boxes as obstacle cells."""
    n = int(round(side / RES))
    x = (np.arange(n) + 0.5) * RES
    z = terrain_z(x[None, :], x[:, None])
    obs = np.zeros((n, n), dtype=bool)
    lattice = (np.mod(x, 20.0) < 1.0)
    obs[np.ix_(lattice, lattice)] = True
    rng = np.random.default_rng(seed)
    for _ in range(boxes):
        cx, cy = rng.uniform(3.0, side - 3.0, 2)
        sx, sy = rng.uniform(0.4, 2.5, 2)
        obs[int((cy - sy / 2) / RES):int((cy + sy / 2) / RES), int((cx - sx / 2) / RES):int((cx + sx / 2) / RES)] = True
    return mmnav.heightmap_to_map(z, resolution=RES, obstacle=obs)


def snapped(g, p: np.ndarray) -> np.ndarray:
    v, _ = g.nearest_vertex(np.array([p[0], p[1], terrain_z(np.array(p[0]), np.array(p[1]))]), radius=5.0)
    return g.positions[v].copy()


def time_plan(g, s, t, cfg, hierarchical, repeat: int) -> dict:
    walls, cpus, res = [], [], None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.thread_time()
        res = mmnav.plan(g, s, t, config=cfg, hierarchical=hierarchical)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.thread_time() - c0)
    assert res is not None
    return {"wall_s": statistics.median(walls), "cpu_s": statistics.median(cpus), "status": res.status,
            "cost": res.lattice_cost, "expansions": res.expansions, "coarse_time_s": res.coarse_time_s,
            "coarse_expansions": res.coarse_expansions, "corridor_vertices": res.corridor_vertices,
            "fallback": res.hierarchical_fallback, "length_m": res.length}


def queries(g, side: float, count: int, min_length: float, seed: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    out = [(snapped(g, np.array([1.0, 1.0])), snapped(g, np.array([side - 1.0, side - 1.0])))]
    rng = np.random.default_rng(seed)
    while len(out) < count + 1:
        a, b = rng.uniform(1.0, side - 1.0, 2), rng.uniform(1.0, side - 1.0, 2)
        if np.linalg.norm(a - b) >= min_length:
            out.append((snapped(g, a), snapped(g, b)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--side", type=float, default=316.0)
    ap.add_argument("--boxes", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--queries", type=int, default=4, help="random long queries besides the diagonal")
    ap.add_argument("--min-length", type=float, default=150.0)
    ap.add_argument("--blocks", type=str, default="8,16,32")
    ap.add_argument("--corridors", type=str, default="1,2,3")
    ap.add_argument("--short", type=str, default="10,25,50,100", help="query lengths [m] for the auto threshold")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "hierarchical.md")
    args = ap.parse_args()
    blocks = [int(b) for b in args.blocks.split(",")]
    corridors = [int(r) for r in args.corridors.split(",")]
    report: dict = {"side_m": args.side, "boxes": args.boxes, "repeat": args.repeat,
                    "load_avg_start": os.getloadavg()}
    t0 = time.perf_counter()
    tmap = make_map(args.side, args.boxes)
    report["map_s"] = time.perf_counter() - t0
    w0, c0 = time.perf_counter(), time.process_time()
    g = mmnav.build_graph(tmap, "artaban")
    report["build_graph"] = {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
                             "vertices": g.num_vertices, "bytes": g.memory_bytes()}
    del tmap
    print("graph", report["build_graph"], flush=True)
    report["coarse"] = {}
    for k in blocks:
        w0, c0 = time.perf_counter(), time.process_time()
        c = g.coarse_graph(k)
        report["coarse"][k] = {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
                               "vertices": c.num_vertices, "edges": c.num_edges, "bytes": c.memory_bytes()}
        print("coarse", k, report["coarse"][k], flush=True)
    qs = queries(g, args.side, args.queries, args.min_length)
    base = mmnav.PlannerConfig(smoothing="none", time_limit=120.0)

    # The grid of block sizes and corridor widths on the diagonal.
    s, t = qs[0]
    flat = time_plan(g, s, t, base, False, 1)
    report["diagonal_flat_once"] = flat
    grid = []
    for k in blocks:
        for r in corridors:
            cfg = mmnav.PlannerConfig(smoothing="none", time_limit=120.0, hierarchical_block=k,
                                      hierarchical_corridor=r)
            h = time_plan(g, s, t, cfg, True, 1)
            h.update(block=k, corridor=r, ratio=h["cost"] / flat["cost"])
            grid.append(h)
            print("grid", k, r, h, flush=True)
    report["grid"] = grid

    # The main table: defaults, every query, flat and hierarchical in the same run.
    rows = []
    for i, (s, t) in enumerate(qs):
        f = time_plan(g, s, t, base, False, args.repeat)
        h = time_plan(g, s, t, base, True, args.repeat)
        rows.append({"query": "diagonal" if i == 0 else f"random {i}", "distance_m": float(np.linalg.norm(t - s)),
                     "flat": f, "hier": h, "ratio": h["cost"] / f["cost"], "load_avg": os.getloadavg()[0]})
        print("query", rows[-1], flush=True)
    report["queries"] = rows

    # Short queries for the auto threshold.
    short = []
    rng = np.random.default_rng(7)
    for length in [float(x) for x in args.short.split(",")]:
        for _ in range(2):
            a = rng.uniform(length, args.side - length, 2)
            ang = rng.uniform(0, 2 * math.pi)
            b = a + length * np.array([math.cos(ang), math.sin(ang)])
            s, t = snapped(g, a), snapped(g, b)
            f = time_plan(g, s, t, base, False, args.repeat)
            h = time_plan(g, s, t, base, True, args.repeat)
            short.append({"length_m": length, "flat": f, "hier": h, "ratio": h["cost"] / f["cost"]})
            print("short", short[-1], flush=True)
    report["short"] = short
    report["peak_rss_gb"] = peak_rss_gb()
    report["load_avg_end"] = os.getloadavg()
    write_report(report, args.out)


def write_report(rep: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(rep, indent=1, default=str))
    bg = rep["build_graph"]
    d = PlannerDefaults()
    lines = ["# Hierarchical planning (benchmarks/bench_hierarchical.py)", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores shared with other jobs; "
             f"{time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC; load average "
             f"{rep['load_avg_start'][0]:.1f} at the start, {rep['load_avg_end'][0]:.1f} at the end. "
             f"Map: {rep['side_m']:.0f} m x {rep['side_m']:.0f} m at 0.1 m, {rep['boxes']} random boxes "
             f"+ the 20 m lattice boxes; artaban; {bg['vertices']:,} vertices. Medians of {rep['repeat']} "
             "repeats; CPU = time.thread_time of the calling thread; `smoothing=\"none\"`, cost = lattice cost.",
             "", f"- build_graph: {bg['wall_s']:.1f} s wall, {bg['cpu_s']:.1f} s CPU, "
             f"{bg['bytes'] / 1e9:.2f} GB; peak RSS of the run {rep['peak_rss_gb']:.2f} GB", ""]
    lines += ["| block k | coarse vertices | coarse edges | build wall [s] | build CPU [s] | MB |",
              "|---:|---:|---:|---:|---:|---:|"]
    for k, c in rep["coarse"].items():
        lines.append(f"| {k} | {c['vertices']:,} | {c['edges']:,} | {c['wall_s']:.2f} | {c['cpu_s']:.2f} | "
                     f"{c['bytes'] / 1e6:.0f} |")
    f = rep["diagonal_flat_once"]
    lines += ["", f"Block size and corridor on the diagonal (one run each; flat: {f['wall_s'] * 1e3:.0f} ms wall, "
              f"{f['expansions']:,} expansions):", "",
              "| k | r | wall [ms] | CPU [ms] | coarse [ms] | corridor vertices | expansions | cost / flat | fallback |",
              "|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for h in rep["grid"]:
        lines.append(f"| {h['block']} | {h['corridor']} | {h['wall_s'] * 1e3:.0f} | {h['cpu_s'] * 1e3:.0f} | "
                     f"{h['coarse_time_s'] * 1e3:.1f} | {h['corridor_vertices']:,} | {h['expansions']:,} | "
                     f"{h['ratio']:.4f} | {h['fallback']} |")
    lines += ["", f"Defaults (k = {d.k}, r = {d.r}), flat peer in the same run:", "",
              "| query | distance [m] | flat wall [ms] | flat CPU [ms] | flat expansions | hier wall [ms] | "
              "hier CPU [ms] | coarse [ms] | hier expansions | corridor vertices | cost / flat | speed-up (wall) | load |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for q in rep["queries"]:
        fl, h = q["flat"], q["hier"]
        lines.append(f"| {q['query']} | {q['distance_m']:.0f} | {fl['wall_s'] * 1e3:.0f} | {fl['cpu_s'] * 1e3:.0f} | "
                     f"{fl['expansions']:,} | {h['wall_s'] * 1e3:.0f} | {h['cpu_s'] * 1e3:.0f} | "
                     f"{h['coarse_time_s'] * 1e3:.1f} | {h['expansions']:,} | {h['corridor_vertices']:,} | "
                     f"{q['ratio']:.4f} | {fl['wall_s'] / h['wall_s']:.1f}x | {q['load_avg']:.1f} |")
    lines += ["", "Short queries (the \"auto\" threshold):", "",
              "| length [m] | flat wall [ms] | hier wall [ms] | flat CPU [ms] | hier CPU [ms] | cost / flat |",
              "|---:|---:|---:|---:|---:|---:|"]
    for q in rep["short"]:
        lines.append(f"| {q['length_m']:.0f} | {q['flat']['wall_s'] * 1e3:.1f} | {q['hier']['wall_s'] * 1e3:.1f} | "
                     f"{q['flat']['cpu_s'] * 1e3:.1f} | {q['hier']['cpu_s'] * 1e3:.1f} | {q['ratio']:.4f} |")
    out.write_text("\n".join(lines) + "\n")


class PlannerDefaults:
    def __init__(self) -> None:
        c = mmnav.PlannerConfig()
        self.k, self.r = c.hierarchical_block, c.hierarchical_corridor


if __name__ == "__main__":
    main()
