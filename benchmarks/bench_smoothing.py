"""Cost and effect of the path smoothing (issue 11, item 5; docs/planner.md, "Smoothing").

1. Cost per query on the issue-3 world (1000 x 1000 cells of hills, 300
   boxes) and the open floor (flat, 150 boxes of 1.2 m, diagonal queries),
   both from ``benchmarks/bench_planner.py`` (same worlds, same queries): the
   wall time of ``plan(..., algorithm="heading_astar")`` with
   ``PlannerConfig.smoothing`` = "none" (the peer: the search alone),
   "shortcut" and "arcs", medians over ``--repeats`` (``time.perf_counter``),
   and the core's own ``smoothing_time_s``; with the path length and total
   turning of the lattice and the smoothed path.
2. Effect on the doorway demo's reference (the simulated doorway scene,
   surveyed by its LiDAR, as ``mmnav demo`` and ``mmnav sim doorway`` plan
   it): ``mmnav.rollout`` of the lattice and of the smoothed plan on the
   graph's terrain, per control tick (50 Hz) the largest |dz|, |droll|,
   |dpitch|; and per waypoint the largest |dz| of the path itself.

Writes ``benchmarks/results/smoothing.md``.
Run: ``python benchmarks/bench_smoothing.py [--repeats N] [--queries Q] [--seeds S]``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

import mmnav
from mmnav.planning import PlannerConfig

sys.path.insert(0, os.path.dirname(__file__))
import bench_planner  # noqa: E402  (the benchmark worlds and queries)

MODES = ("none", "shortcut", "arcs")


def _turning(h: np.ndarray) -> float:
    return float(np.abs((np.diff(h) + math.pi) % (2 * math.pi) - math.pi).sum())


def time_modes(g, pairs, repeats: int) -> list[dict]:
    """Per query and mode: median wall time [s], median smoothing_time_s, length and turning."""
    rows = []
    for q, (s, t) in enumerate(pairs):
        for mode in MODES:
            cfg = PlannerConfig(smoothing=mode)
            walls, smooth = [], []
            r = None
            for _ in range(repeats):
                t0 = time.perf_counter()
                r = mmnav.plan(g, s, t, config=cfg)
                walls.append(time.perf_counter() - t0)
                smooth.append(r.smoothing_time_s)
            assert r is not None and r.found, r.message if r else "no result"
            rows.append({"query": q, "mode": mode, "stage": r.smoothing, "wall_s": statistics.median(walls),
                         "smooth_s": statistics.median(smooth), "length": r.length,
                         "lattice_length": float(np.linalg.norm(np.diff(r.lattice_path, axis=0), axis=1).sum()),
                         "turning": r.total_turning, "lattice_turning": _turning(r.lattice_headings),
                         "waypoints": len(r.path), "lattice_waypoints": len(r.lattice_path)})
    return rows


def world_table(name: str, rows: list[dict]) -> list[str]:
    out = [f"### {name}", "",
           "| query | search (none) [ms] | shortcut [ms] | arcs [ms] | smoothing_time_s arcs [ms] | arcs / none | "
           "length lattice → arcs [m] | turning lattice → arcs [rad] | stage |",
           "|---|---|---|---|---|---|---|---|---|"]
    by = {(r["query"], r["mode"]): r for r in rows}
    ratios = []
    for q in sorted({r["query"] for r in rows}):
        n, sc, a = by[(q, "none")], by[(q, "shortcut")], by[(q, "arcs")]
        ratios.append(a["wall_s"] / n["wall_s"])
        out.append(f"| {q} | {1e3 * n['wall_s']:.1f} | {1e3 * sc['wall_s']:.1f} | {1e3 * a['wall_s']:.1f} | "
                   f"{1e3 * a['smooth_s']:.1f} | {ratios[-1]:.2f} | {a['lattice_length']:.2f} → {a['length']:.2f} | "
                   f"{a['lattice_turning']:.2f} → {a['turning']:.2f} | {a['stage']} |")
    med = {m: statistics.median([r["wall_s"] for r in rows if r["mode"] == m]) for m in MODES}
    sm = statistics.median([r["smooth_s"] for r in rows if r["mode"] == "arcs"])
    out += ["", f"Medians over the queries: search {1e3 * med['none']:.1f} ms, with shortcuts "
            f"{1e3 * med['shortcut']:.1f} ms, with arcs {1e3 * med['arcs']:.1f} ms "
            f"(smoothing_time_s {1e3 * sm:.1f} ms); arcs / none per query: median "
            f"{statistics.median(ratios):.2f}, range {min(ratios):.2f}-{max(ratios):.2f}.", ""]
    return out


def reference_jumps(traj) -> dict[str, float]:
    """Largest per-tick |dz| [mm], |droll|, |dpitch| [deg] of a rollout."""
    return {"dz_mm": 1e3 * float(np.abs(np.diff(traj.position[:, 2])).max()),
            "droll_deg": math.degrees(float(np.abs(np.diff(traj.roll)).max())),
            "dpitch_deg": math.degrees(float(np.abs(np.diff(traj.pitch)).max()))}


def doorway_effect(seeds: list[int]) -> list[str]:
    from mmnav.sim import lidar
    from mmnav.sim import scenes as sim_scenes

    out = ["## Doorway demo reference (simulated doorway, LiDAR survey, artaban)", "",
           "| seed | plan | waypoints | length [m] | turning [rad] | path max |dz| per waypoint [mm] | "
           "rollout max |dz| per tick [mm] | max |droll| per tick [deg] | max |dpitch| per tick [deg] | rollout status |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for seed in seeds:
        sc = sim_scenes.make_scene("doorway", seed)
        pts = lidar.scan_scene(sc, seed=seed).points
        robot = mmnav.RobotProfile.builtin(sc.robot)
        g = mmnav.build_graph(mmnav.build_map(pts, robot), robot)
        for mode in ("none", "arcs"):
            r = mmnav.plan(g, sc.start, sc.goal, start_heading=sc.start_heading, goal_heading=sc.goal_heading,
                           config=PlannerConfig(smoothing=mode))
            if not r.found:
                out.append(f"| {seed} | {mode} | {r.status} | | | | | | | |")
                continue
            traj = mmnav.rollout(r, robot, terrain=g)
            j = reference_jumps(traj)
            out.append(f"| {seed} | {'lattice' if mode == 'none' else 'smoothed (arcs)'} | {len(r.path)} | "
                       f"{r.length:.2f} | {r.total_turning:.2f} | {1e3 * np.abs(np.diff(r.path[:, 2])).max():.1f} | "
                       f"{j['dz_mm']:.2f} | {j['droll_deg']:.3f} | {j['dpitch_deg']:.3f} | {traj.status} |")
    return out + [""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--queries", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=3, help="doorway seeds 0..S-1")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    args = ap.parse_args()
    lines = ["# Path smoothing: cost per query and effect (issue 11, item 5)", "",
             f"`python benchmarks/bench_smoothing.py --repeats {args.repeats} --queries {args.queries} "
             f"--seeds {args.seeds}`; {platform.node()}, {platform.processor() or platform.machine()}, "
             f"load average {os.getloadavg()[0]:.1f} at the start (shared 2-core machine: wall times, "
             "compare within a row).", "", "## Cost per query (heading_astar, 8 headings)", ""]
    for world, boxes in (("hills", 300), ("open", 150)):
        z, obst = (bench_planner.make_world if world == "hills" else bench_planner.make_open_world)(boxes)
        g = mmnav.build_graph(mmnav.heightmap_to_map(z, resolution=bench_planner.RES, obstacle_points=obst),
                              "artaban")
        pairs = bench_planner.query_pairs(g, args.queries, world)
        rows = time_modes(g, pairs, args.repeats)
        label = "issue-3 world (hills, 300 boxes)" if world == "hills" else "open floor (150 boxes, diagonals)"
        lines += world_table(label, rows)
        print("\n".join(lines[-(len(pairs) + 6):]), flush=True)
    lines += doorway_effect(list(range(args.seeds)))
    lines.append(f"load average {os.getloadavg()[0]:.1f} at the end.")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "smoothing.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
