"""Speed of the traversability graph and the heading-aware A* (issue 3 targets).

World: a 1000 x 1000 grid at 0.1 m (100 m x 100 m, 1,000,000 cells) of gentle
hills (slopes <= ~6 deg) with ``--boxes`` random box obstacles (0.4-2.5 m,
1 m tall, sampled as wall points every 0.05 m), built with
``mmnav.heightmap_to_map``.  Queries: ``--queries`` start/goal pairs about
100 m apart (snapped to valid vertices).

Measured in one run, with ``time.perf_counter`` (medians over repeats):

* ``build_graph`` on the map (target <= 1 s);
* ``plan`` with ``heading_astar`` (target median <= 100 ms, >= 5 M state
  expansions/s), ``astar`` and ``dijkstra`` (same states as heading_astar,
  no heuristic);
* the peer, PyPI ``pyastar2d`` (C++ grid A*, 8-connected), on the same grid
  with the same cell costs: weight = 1 + c(v) / (w_dist * res) for a vertex
  cell, inf for a cell without one.  Its step cost is the target cell's
  weight for straight and diagonal moves alike (ours: c(v) + w_dist * l), so
  the problems match on straight moves and differ by the sqrt(2) on
  diagonals; it has no step/footprint edge rules.  pyastar2d 1.1.4 (its
  src/cpp/astar.cpp) keeps float32 g values and priorities (12 bytes per
  cell: weight, cost, parent), uses the Chebyshev distance in cells as its
  heuristic (exact on an empty grid, since a diagonal costs the same as a
  straight move there), a std::priority_queue binary heap and no closed set.
  Ours keeps g and f in float64 (the optimality tests compare costs to
  1e-9 relative) and evaluates the slope term per move.  Targets: our
  ``astar`` not slower than pyastar2d; ``heading_astar`` within 3x our
  ``astar``.
* memory: graph bytes per vertex; search scratch bytes per state (V x 9 states).

Writes ``benchmarks/results/planner.csv`` and ``planner.md``.
``--world open``: a flat floor (3 mm height noise) with 150 boxes of 1.2 m
and corner-to-corner diagonal queries of 100-135 m (issue 11); writes
``planner_open.csv`` / ``planner_open.md``.

``--headings 8,16,32`` (issue 11): the graph is built and heading_astar and
astar are timed at each heading count (``GraphConfig.headings``) in the
same run, on the same queries; dijkstra and pyastar2d at the first count.

Run: ``python benchmarks/bench_planner.py [--world hills|open] [--repeats N] [--queries Q] [--boxes B]
[--headings H,...]``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import statistics
import time

import numpy as np

import mmnav

RES = 0.1
N = 1000


def make_world(n_boxes: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = (np.arange(N) + 0.5) * RES
    X, Y = np.meshgrid(x, x)
    z = 0.4 * np.sin(X / 7.0) * np.cos(Y / 9.0)
    pts = []
    for _ in range(n_boxes):
        cx, cy = rng.uniform(3, 97, 2)
        sx, sy = rng.uniform(0.4, 2.5, 2)
        for ex in np.arange(-sx / 2, sx / 2 + 1e-9, 0.05):
            for ey in (-sy / 2, sy / 2):
                pts.append((cx + ex, cy + ey))
        for ey in np.arange(-sy / 2, sy / 2 + 1e-9, 0.05):
            for ex in (-sx / 2, sx / 2):
                pts.append((cx + ex, cy + ey))
    pts = np.array(pts)
    ix = np.clip((pts[:, 0] / RES).astype(int), 0, N - 1)
    iy = np.clip((pts[:, 1] / RES).astype(int), 0, N - 1)
    ground = z[iy, ix]
    layers = [np.column_stack([pts, ground + h]) for h in np.arange(0.0, 1.01, 0.1)]
    return z, np.vstack(layers)


def make_open_world(n_boxes: int, seed: int = 0):
    """Open floor: flat ground with 3 mm of height noise and ``n_boxes`` boxes of 1.2 m x 1.2 m x 1 m."""
    rng = np.random.default_rng(seed)
    z = rng.normal(0.0, 0.003, (N, N))
    edge = np.arange(-0.6, 0.6 + 1e-9, 0.05)
    pts = []
    for cx, cy in rng.uniform(3, 97, (n_boxes, 2)):
        pts += [(cx + e, cy + side) for e in edge for side in (-0.6, 0.6)]
        pts += [(cx + side, cy + e) for e in edge for side in (-0.6, 0.6)]
    xy = np.array(pts)
    return z, np.vstack([np.column_stack([xy, np.full(len(xy), h)]) for h in np.arange(0.0, 1.01, 0.1)])


def query_pairs(g, n: int, world: str) -> list:
    """n connected start/goal pairs: ~100 m apart (hills), or corner-to-corner diagonals of 100-135 m (open)."""
    rng = np.random.default_rng(1)
    pairs = []
    while len(pairs) < n:
        if world == "open":
            s = rng.uniform(2, 12, 2)
            goal = rng.uniform(80, 98, 2)
            if rng.uniform() < 0.5:
                s[1], goal[1] = 100 - s[1], 100 - goal[1]
        else:
            s = rng.uniform(2, 30, 2)
            a = rng.uniform(0.2, 1.35)
            goal = s + 100.0 * np.array([math.cos(a), math.sin(a)])
            if not (1 < goal[0] < 99 and 1 < goal[1] < 99):
                continue
        vs, _ = g.nearest_vertex([s[0], s[1], 0.0], 5.0)
        vg, _ = g.nearest_vertex([goal[0], goal[1], 0.0], 5.0)
        if vs < 0 or vg < 0:
            continue
        # Keep only connected pairs (an unreachable goal floods the whole map).
        if mmnav.plan(g, g.positions[vs], g.positions[vg], algorithm="astar").found:
            pairs.append((g.positions[vs].copy(), g.positions[vg].copy()))
    return pairs


CPU: dict[int, float] = {}


def median_time(fn, repeats: int) -> tuple[float, object]:
    """Median wall time [s] of fn() over repeats; the median CPU time of the
    thread goes to CPU[id(out)] (the machine may be shared: CPU time shows
    what the query itself cost)."""
    times, cpus, out = [], [], None
    for _ in range(repeats):
        c = time.thread_time()
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
        cpus.append(time.thread_time() - c)
    CPU[id(out)] = statistics.median(cpus)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--queries", type=int, default=5)
    ap.add_argument("--boxes", type=int, default=None, help="box count (default 300 hills, 150 open)")
    ap.add_argument("--world", choices=("hills", "open"), default="hills",
                    help="hills: the issue-3 world; open: a flat floor with 1.2 m boxes and diagonal queries")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    ap.add_argument("--headings", default=None,
                    help="comma-separated heading counts to compare (default: GraphConfig's default only)")
    args = ap.parse_args()
    heading_counts = ([int(h) for h in args.headings.split(",")] if args.headings
                      else [mmnav.GraphConfig().headings])

    if args.boxes is None:
        args.boxes = 150 if args.world == "open" else 300
    z, obstacles = make_open_world(args.boxes) if args.world == "open" else make_world(args.boxes)
    tmap = mmnav.heightmap_to_map(z, resolution=RES, obstacle_points=obstacles)
    robot = mmnav.RobotProfile.builtin("artaban")
    # The search itself is timed: the any-angle post-process (PlannerConfig.smoothing) and the
    # hierarchical dispatch (PlannerConfig.hierarchical), where the build has them, are off, so the
    # paths and costs are the exact lattice search's own.
    fields = mmnav.PlannerConfig.__dataclass_fields__
    plain = {k: v for k, v in (("smoothing", "none"), ("hierarchical", "off")) if k in fields}
    cfg = mmnav.PlannerConfig(time_limit=60.0, **plain)
    rows = []
    results: dict[str, list[float]] = {}
    cpu_results: dict[str, list[float]] = {}
    stats: dict[str, list] = {}
    per_h: dict[int, dict[str, float]] = {}
    pairs: list = []
    graphs = {}
    for hi, H in enumerate(heading_counts):
        builds, cpus = [], []
        for _ in range(args.repeats):
            c, t = time.process_time(), time.perf_counter()
            gh = mmnav.build_graph(tmap, robot, mmnav.GraphConfig(headings=H))
            builds.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)  # all OpenMP threads
        graphs[H] = gh
        print(f"headings {H}: graph {gh}  obstacle points {len(obstacles)}  build median "
              f"{statistics.median(builds) * 1e3:.1f} ms", flush=True)
        if hi == 0:
            g = gh
            t_build, c_build = statistics.median(builds), statistics.median(cpus)
            pairs = query_pairs(g, args.queries, args.world)
        hres: dict[str, list[float]] = {}
        hcpu: dict[str, list[float]] = {}
        for alg in (("heading_astar", "astar", "dijkstra") if hi == 0 else ("heading_astar", "astar")):
            for qi, (s, t) in enumerate(pairs):
                reps = args.repeats if alg != "dijkstra" else 1
                dt, r = median_time(lambda: mmnav.plan(gh, s, t, algorithm=alg, config=cfg), reps)
                hres.setdefault(alg, []).append(dt)
                hcpu.setdefault(alg, []).append(CPU[id(r)])
                if hi == 0:
                    results.setdefault(alg, []).append(dt)
                    cpu_results.setdefault(alg, []).append(CPU[id(r)])
                    stats.setdefault(alg, []).append(r)
                rows.append({"headings": H, "algorithm": alg, "query": qi, "distance_m": float(np.linalg.norm(t - s)),
                             "median_s": dt, "cpu_s": CPU[id(r)], "status": r.status, "cost": r.cost,
                             "expansions": r.expansions, "expansions_per_cpu_s": r.expansions / CPU[id(r)],
                             "turning_rad": r.total_turning, "scratch_bytes": r.scratch_bytes})
        per_h[H] = {"build_wall": statistics.median(builds), "build_cpu": statistics.median(cpus),
                    "vertices": gh.num_vertices, "edges": gh.num_edges,
                    **{f"{a}_wall": statistics.median(v) for a, v in hres.items()},
                    **{f"{a}_cpu": statistics.median(v) for a, v in hcpu.items()}}
        print(f"headings {H}: " + ", ".join(f"{k} {v:.4g}" for k, v in per_h[H].items()), flush=True)
    V = g.num_vertices

    # Peer: pyastar2d on the same grid and cell costs.
    try:
        import pyastar2d
    except ImportError:
        pyastar2d = None
    if pyastar2d is not None:
        w_dist = g._core.config.distance_weight
        weights = np.full((N, N), np.inf, dtype=np.float32)
        P = g.positions
        ix = np.floor(P[:, 0] / RES).astype(int)
        iy = np.floor(P[:, 1] / RES).astype(int)
        weights[iy, ix] = (1.0 + g.cost / (w_dist * RES)).astype(np.float32)
        for qi, (s, t) in enumerate(pairs):
            si = (int(s[1] / RES), int(s[0] / RES))
            ti = (int(t[1] / RES), int(t[0] / RES))
            dt, path = median_time(lambda: pyastar2d.astar_path(weights, si, ti, allow_diagonal=True), args.repeats)
            results.setdefault("pyastar2d", []).append(dt)
            cpu_results.setdefault("pyastar2d", []).append(CPU[id(path)])
            rows.append({"headings": heading_counts[0], "algorithm": "pyastar2d", "query": qi, "distance_m": float(np.linalg.norm(t - s)),
                         "median_s": dt, "cpu_s": CPU[id(path)], "status": "found" if path is not None else "no_path",
                         "cost": math.nan, "expansions": math.nan, "expansions_per_cpu_s": math.nan,
                         "turning_rad": math.nan, "scratch_bytes": math.nan})

    med = {k: statistics.median(v) for k, v in results.items()}
    cmed = {k: statistics.median(v) for k, v in cpu_results.items()}
    exp_rate = statistics.median(r.expansions / CPU[id(r)] for r in stats["heading_astar"])
    bytes_vertex = g.memory_bytes() / V
    scratch = max(r.scratch_bytes for r in stats["dijkstra"])
    bytes_state = scratch / (9 * V)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    os.makedirs(args.out, exist_ok=True)
    stem = "planner" if args.world == "hills" else "planner_open"
    with open(os.path.join(args.out, f"{stem}.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    cpu = platform.processor() or platform.machine()
    lines = [
        "# Planner benchmark (issue 3)" if args.world == "hills" else "# Planner benchmark: open floor (issue 11)",
        "",
        f"Heading counts {heading_counts}; the table below is for {heading_counts[0]}. "
        f"World `{args.world}`: 1000 x 1000 grid at 0.1 m, {V} vertices, {g.num_edges} directed edges, {len(obstacles)} obstacle points "
        f"({args.boxes} boxes); robot artaban; {len(pairs)} connected queries of {min(np.linalg.norm(t - s) for s, t in pairs):.0f}-{max(np.linalg.norm(t - s) for s, t in pairs):.0f} m; medians over "
        f"{args.repeats} repeats (dijkstra: 1); {os.cpu_count()} CPUs ({cpu}), one thread per query; load average "
        f"{load:.1f} at the end (a shared machine: wall times include waiting for a core, CPU times are what "
        f"the work cost). `python benchmarks/bench_planner.py --world {args.world}`.",
        "",
        "| measure | wall (median) | CPU (median) | target |",
        "|---|---|---|---|",
        f"| build_graph | {t_build * 1e3:.0f} ms | {c_build * 1e3:.0f} ms (all threads) | <= 1000 ms |",
        f"| heading_astar query | {med['heading_astar'] * 1e3:.1f} ms | {cmed['heading_astar'] * 1e3:.1f} ms | <= 100 ms |",
        f"| heading_astar state expansions per CPU second | | {exp_rate / 1e6:.2f} M/s | >= 5 M/s |",
        f"| astar query | {med['astar'] * 1e3:.1f} ms | {cmed['astar'] * 1e3:.1f} ms | |",
        f"| dijkstra query (heading states, h = 0) | {med['dijkstra'] * 1e3:.1f} ms | {cmed['dijkstra'] * 1e3:.1f} ms | |",
    ]
    if "pyastar2d" in med:
        lines += [
            f"| pyastar2d query (same grid and cell costs) | {med['pyastar2d'] * 1e3:.1f} ms | "
            f"{cmed['pyastar2d'] * 1e3:.1f} ms | |",
            f"| ratio astar / pyastar2d | {med['astar'] / med['pyastar2d']:.2f} | "
            f"{cmed['astar'] / cmed['pyastar2d']:.2f} | <= 1 |",
        ]
    hdr_lines = [
        "",
        "By heading count (`GraphConfig.headings`), same queries, same run; medians over the queries of each "
        "query's median; astar runs on the graph of the same heading count (its moves are that lattice's):",
        "",
        "| headings | vertices | directed edges | build_graph wall / CPU [ms] | heading_astar wall / CPU [ms] | "
        "astar wall / CPU [ms] | heading_astar / astar (CPU) |",
        "|---|---|---|---|---|---|---|",
    ]
    for H, d in per_h.items():
        hdr_lines.append(
            f"| {H} | {d['vertices']} | {d['edges']} | {d['build_wall'] * 1e3:.0f} / {d['build_cpu'] * 1e3:.0f} | "
            f"{d['heading_astar_wall'] * 1e3:.1f} / {d['heading_astar_cpu'] * 1e3:.1f} | "
            f"{d['astar_wall'] * 1e3:.1f} / {d['astar_cpu'] * 1e3:.1f} | "
            f"{d['heading_astar_cpu'] / d['astar_cpu']:.2f} |")
    lines += [
        f"| ratio heading_astar / astar | {med['heading_astar'] / med['astar']:.2f} | "
        f"{cmed['heading_astar'] / cmed['astar']:.2f} | <= 3 |",
        f"| graph bytes per vertex | {bytes_vertex:.0f} B | | |",
        f"| search scratch bytes per state (V x 9 states, dijkstra peak) | {bytes_state:.1f} B | | |",
        "",
        "pyastar2d solves an easier problem: float32 costs, a diagonal move costs the same as a straight one "
        "(so its Chebyshev heuristic is exact in open space), no slope term and no step/footprint rules; "
        "ours: float64 g and f, sqrt(2) diagonals, the octile heuristic.",
        "",
        *hdr_lines,
        "",
        "Per query:",
        "",
        "| headings | algorithm | query | distance [m] | wall [ms] | CPU [ms] | status | cost | expansions | turning [rad] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['headings']} | {r['algorithm']} | {r['query']} | {r['distance_m']:.1f} | {r['median_s'] * 1e3:.1f} | "
                     f"{r['cpu_s'] * 1e3:.1f} | {r['status']} | {r['cost']:.2f} | {r['expansions']} | "
                     f"{r['turning_rad']:.2f} |")
    with open(os.path.join(args.out, f"{stem}.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines[:20]))


if __name__ == "__main__":
    main()
