"""Speed of the online map and planner on a 100 m x 100 m map (issue 12 targets: insert <= 15 ms, graph update plus replan <= 50 ms, medians).

World: a 100 m x 100 m floor with 200 boxes (0.3-1.5 m wide, 0.2-1.2 m
tall), seeded.  The map is seeded with a survey of the whole world (floor
and box faces, 30 points/m^2 of floor) through ``insert_prior``; then
scans of exactly 30,000 returns, from a simulated 32-ring LiDAR 0.6 m above
the floor (elevation -30..+10 deg, range 30 m, 5 mm noise), ray cast
analytically against the floor and the boxes, are inserted at sensor
positions along a line through the map.  The window (180 m) holds the whole
world at every sensor position, so no cell leaves the map between scans.  Per scan: the wall-clock time of
``insert`` and its phases (ray casting, stages 6-8 over the changed region,
of which outliers and normals).  Peer, in the same run, interleaved: the
same map rebuilt with ``build_map`` on every point inserted so far.

Part "replan": the same world surveyed densely enough for a connected
ground graph (``--replan-density`` points/m^2 of floor), an
``OnlinePlanner`` seeded with it and given a goal; then scans as above.
Per scan: ``update_graph`` (snapshot + graph patch, timed apart) and
``replan`` from the sensor's ground position.  Peer, in the same run on the
same snapshot: ``build_graph`` followed by ``plan``; their costs are checked
equal.

Writes ``benchmarks/results/online.md`` (the section of each part run).
Run: ``python benchmarks/bench_online.py [--part all|insert|replan] [--scans 12] [--peer-repeats 3] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import time

import numpy as np

import mmnav

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
TARGET_S = 0.015
REPLAN_TARGET_S = 0.050
REPLAN_HEADING = "## Graph update plus replan after a scan"
SIZE = 100.0  # [m] world edge
SCAN_POINTS = 30_000
ROUTE = 30.0  # [m] the sensor moves along x in [-ROUTE, ROUTE] (y = x / 2)
# [m] window edge: the whole world stays inside the window at every sensor
# position, so the map is the 100 m x 100 m map at every scan and no cell
# leaves the window between scans.
WINDOW = SIZE + 2 * ROUTE + 20.0


def world_boxes(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    """(n, 5) boxes [x0, y0, x1, y1, height] [m]."""
    c = rng.uniform(-0.45 * SIZE, 0.45 * SIZE, (n, 2))
    s = rng.uniform(0.3, 1.5, (n, 2))
    return np.c_[c - s / 2, c + s / 2, rng.uniform(0.2, 1.2, n)]


def survey(rng: np.random.Generator, boxes: np.ndarray, density: float = 30.0) -> np.ndarray:
    """Floor points (outside the boxes) and box tops and sides [m]."""
    floor = np.c_[rng.uniform(-SIZE / 2, SIZE / 2, (int(SIZE * SIZE * density), 2)), np.zeros(int(SIZE * SIZE * density))]
    inside = np.zeros(len(floor), bool)
    parts = []
    for x0, y0, x1, y1, h in boxes:
        inside |= (floor[:, 0] >= x0) & (floor[:, 0] <= x1) & (floor[:, 1] >= y0) & (floor[:, 1] <= y1)
        n_top = max(8, int((x1 - x0) * (y1 - y0) * 400))
        parts.append(np.c_[rng.uniform(x0, x1, n_top), rng.uniform(y0, y1, n_top), np.full(n_top, h)])
        for (ax, ay, bx, by) in ((x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)):
            n = max(8, int(np.hypot(bx - ax, by - ay) * h * 400))
            t = rng.uniform(0, 1, n)
            parts.append(np.c_[ax + t * (bx - ax), ay + t * (by - ay), rng.uniform(0, h, n)])
    pts = np.vstack([floor[~inside], *parts])
    return pts + rng.normal(0.0, 0.003, pts.shape)


def lidar_scan(rng: np.random.Generator, boxes: np.ndarray, sensor: np.ndarray) -> np.ndarray:
    """SCAN_POINTS returns of a 32-ring LiDAR at `sensor` [m], world frame."""
    az = np.linspace(-np.pi, np.pi, 1600, endpoint=False)
    el = np.radians(np.linspace(-30.0, 10.0, 32))
    A, E = np.meshgrid(az, el)
    d = np.c_[(np.cos(E) * np.cos(A)).ravel(), (np.cos(E) * np.sin(A)).ravel(), np.sin(E).ravel()]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[:, 2] < 0, -sensor[2] / d[:, 2], np.inf)
        for x0, y0, x1, y1, h in boxes:
            lo = (np.array([x0, y0, 0.0]) - sensor) / d
            hi = (np.array([x1, y1, h]) - sensor) / d
            tn = np.nanmax(np.minimum(lo, hi), axis=1)
            tx = np.nanmin(np.maximum(lo, hi), axis=1)
            hit = (tn <= tx) & (tn > 0) & (tn < t)
            t = np.where(hit, tn, t)
    ok = np.flatnonzero(t < 30.0)
    assert len(ok) >= SCAN_POINTS, len(ok)
    ok = np.sort(rng.choice(ok, SCAN_POINTS, replace=False))
    p = sensor + d[ok] * t[ok, None]
    return np.ascontiguousarray(p + rng.normal(0.0, 0.005, p.shape))


def bench_insert(args: argparse.Namespace) -> list[str]:
    """The insert part: its markdown lines."""
    rng = np.random.default_rng(args.seed)
    boxes = world_boxes(rng)
    prior = survey(rng, boxes)
    om = mmnav.OnlineMap("artaban", mmnav.OnlineMapConfig(window_size=WINDOW))
    t0 = time.perf_counter()
    om.insert_prior(prior)
    seed_s = time.perf_counter() - t0
    inserted = [prior]
    rows = []
    peer = []
    cpu: list[float] = []  # [s] process CPU time of each insert (all threads)
    peer_cpu: list[float] = []
    xs = np.linspace(-ROUTE, ROUTE, args.scans)
    for k, x in enumerate(xs):
        sensor = np.array([x, 0.5 * x, 0.6])
        scan = lidar_scan(rng, boxes, sensor)
        c0 = time.process_time()
        st = om.insert(scan, np.r_[sensor, 1.0, 0.0, 0.0, 0.0], stamp=0.1 * k)
        cpu.append(time.process_time() - c0)
        inserted.append(scan)
        rows.append(st)
        if k % max(1, args.scans // args.peer_repeats) == 0 and len(peer) < args.peer_repeats:
            allpts = np.vstack(inserted)
            t0 = time.perf_counter()
            c0 = time.process_time()
            mmnav.build_map(allpts, "artaban")
            peer.append(time.perf_counter() - t0)
            peer_cpu.append(time.process_time() - c0)
        print(f"scan {k}: insert {st.seconds * 1e3:.1f} ms (rays {st.seconds_clear * 1e3:.1f}, region "
              f"{st.seconds_region * 1e3:.1f}, normals {st.seconds_normals * 1e3:.1f}); "
              f"{st.num_cells_changed} cells changed, {st.num_cells_updated} updated, "
              f"{st.num_voxels_cleared} voxels cleared", flush=True)
    t0 = time.perf_counter()
    snap = om.snapshot()
    snap_s = time.perf_counter() - t0
    med = statistics.median(r.seconds for r in rows)
    peer_med = statistics.median(peer)
    md = [
        "# OnlineMap.insert speed (issue 12)",
        "",
        f"Measured {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC by `benchmarks/bench_online.py "
        f"--scans {args.scans} --peer-repeats {args.peer_repeats} --seed {args.seed}` on {platform.machine()}, "
        f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end (shared machine).",
        "",
        f"Map: 100 m x 100 m world, 200 boxes; seeded with a {len(prior):,}-point survey "
        f"(`insert_prior`, {seed_s:.1f} s); window {WINDOW:.0f} m (the world stays inside it); then {args.scans} scans of "
        f"{SCAN_POINTS:,} points each. Snapshot at the end: {len(snap.points):,} points, "
        f"{snap.grid.num_levels:,} levels, {snap_s:.2f} s.",
        "",
        "| measure | median | min | max |",
        "|---|---:|---:|---:|",
        f"| insert, total [ms] | {med * 1e3:.1f} | {min(r.seconds for r in rows) * 1e3:.1f} | "
        f"{max(r.seconds for r in rows) * 1e3:.1f} |",
        f"| of which ray casting [ms] | {statistics.median(r.seconds_clear for r in rows) * 1e3:.1f} | | |",
        f"| of which stages 6-8 over the region [ms] | {statistics.median(r.seconds_region for r in rows) * 1e3:.1f} | | |",
        f"| (of which outliers and normals) [ms] | {statistics.median(r.seconds_normals for r in rows) * 1e3:.1f} | | |",
        f"| cells changed per scan | {statistics.median(r.num_cells_changed for r in rows):.0f} | | |",
        f"| cells recomputed per scan | {statistics.median(r.num_cells_updated for r in rows):.0f} | | |",
        f"| of which levels replaced (moved > update_tolerance) | "
        f"{statistics.median(r.num_cells_replaced for r in rows):.0f} | | |",
        f"| peer: build_map on all points so far [ms] | {peer_med * 1e3:.0f} | {min(peer) * 1e3:.0f} | "
        f"{max(peer) * 1e3:.0f} |",
        f"| insert, process CPU time (all threads) [ms] | {statistics.median(cpu) * 1e3:.1f} | | |",
        f"| peer, process CPU time [ms] | {statistics.median(peer_cpu) * 1e3:.0f} | | |",
        "",
        f"Ratio peer / insert (medians): {peer_med / med:.1f}x. Target <= {TARGET_S * 1e3:.0f} ms: "
        f"{'met' if med <= TARGET_S else 'not met'}.",
        "",
    ]
    return md


def bench_replan(args: argparse.Namespace) -> list[str]:
    """The replan part: its markdown lines."""
    rng = np.random.default_rng(args.seed)
    boxes = world_boxes(rng)
    prior = survey(rng, boxes, density=args.replan_density)
    op = mmnav.OnlinePlanner("artaban", mmnav.OnlineMapConfig(window_size=WINDOW))
    t0 = time.perf_counter()
    op.insert_prior(prior)
    seed_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    first = op.update_graph()
    first_s = time.perf_counter() - t0

    def on_graph(p: np.ndarray) -> np.ndarray:
        """The graph vertex nearest p [m] (3,): start and goal lie on the map."""
        pos = op.graph().positions
        return np.array(pos[int(np.argmin(np.linalg.norm(pos[:, :2] - p[:2], axis=1)))])

    goal = on_graph(np.array([28.0, -30.0, 0.0]))  # inside the window at every sensor position
    op.set_goal(goal)
    rows = []
    xs = np.linspace(-ROUTE, ROUTE, args.replan_scans)
    for k, x in enumerate(xs):
        sensor = np.array([x, 0.5 * x, 0.6])
        op.insert(lidar_scan(rng, boxes, sensor), np.r_[sensor, 1.0, 0.0, 0.0, 0.0], stamp=0.1 * k)
        start = on_graph(np.array([x, 0.5 * x, 0.0]))
        cpu0 = time.process_time()
        t0 = time.perf_counter()
        st = op.update_graph()
        t1 = time.perf_counter()
        r = op.replan(start)
        t2 = time.perf_counter()
        cpu1 = time.process_time()
        snap = op.map()
        cpu2 = time.process_time()
        t3 = time.perf_counter()
        g = mmnav.build_graph(snap, "artaban")
        t4 = time.perf_counter()
        f = mmnav.plan(g, start, goal)
        t5 = time.perf_counter()
        cpu3 = time.process_time()
        same = r.status == f.status and (not f.found or abs(r.cost - f.cost) <= 1e-9 * max(1.0, abs(f.cost)))
        rows.append(dict(update=t1 - t0, snapshot=st.seconds_snapshot, patch=st.seconds_graph, replan=t2 - t1,
                         diff=st.seconds_diff, obstacles=st.seconds_obstacles, region=st.seconds_region,
                         splice=st.seconds_splice,
                         finish=st.seconds_finish,
                         peer_build=t4 - t3, peer_plan=t5 - t4, changed=st.num_cells_changed,
                         changed_obstacles=st.num_cells_obstacles_changed,
                         replan_cpu=cpu1 - cpu0, peer_cpu=cpu3 - cpu2,
                         recomputed=st.num_vertices_recomputed, vertices=st.num_vertices, full=st.full_rebuild,
                         status=r.status, same=same))
        print(f"scan {k}: update {(t1 - t0) * 1e3:.0f} ms (snapshot {st.seconds_snapshot * 1e3:.0f}, graph "
              f"{st.seconds_graph * 1e3:.0f}{', full rebuild' if st.full_rebuild else ''}: diff "
              f"{st.seconds_diff * 1e3:.0f}, obstacles {st.seconds_obstacles * 1e3:.0f}, region "
              f"{st.seconds_region * 1e3:.0f}, splice "
              f"{st.seconds_splice * 1e3:.0f}, finish {st.seconds_finish * 1e3:.0f}), replan "
              f"{(t2 - t1) * 1e3:.1f} ms ({r.status}); peer build_graph {(t4 - t3) * 1e3:.0f} ms + plan "
              f"{(t5 - t4) * 1e3:.1f} ms; {st.num_cells_changed} cells changed ({st.num_cells_obstacles_changed} "
              f"obstacle), {st.num_vertices_recomputed} of "
              f"{st.num_vertices} vertices recomputed; same result: {same}", flush=True)

    def med(key: str) -> float:
        return statistics.median(float(r[key]) for r in rows)

    ours = statistics.median(r["update"] + r["replan"] for r in rows)
    graph_only = statistics.median(r["patch"] + r["replan"] for r in rows)
    peer = statistics.median(r["peer_build"] + r["peer_plan"] for r in rows)
    return [
        REPLAN_HEADING,
        "",
        f"Measured {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC by `benchmarks/bench_online.py "
        f"--part replan --replan-scans {args.replan_scans} --replan-density {args.replan_density:g} --seed "
        f"{args.seed}` on {platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at "
        f"the end (shared machine).",
        "",
        f"Map: the world above surveyed at {args.replan_density:g} points/m^2 of floor ({len(prior):,} points, "
        f"`insert_prior` {seed_s:.1f} s); first graph (full build) {first_s:.1f} s, {first.num_vertices:,} "
        f"vertices; goal the vertex nearest (28, -30) m, each replan from the vertex nearest the sensor's ground position; {args.replan_scans} scans of "
        f"{SCAN_POINTS:,} points.",
        "",
        "| measure, per scan | median [ms] |",
        "|---|---:|",
        f"| OnlinePlanner: update_graph + replan | {ours * 1e3:.0f} |",
        f"| of which snapshot | {med('snapshot') * 1e3:.0f} |",
        f"| of which graph patch | {med('patch') * 1e3:.0f} |",
        f"| (patch: diff of the snapshots) | {med('diff') * 1e3:.0f} |",
        f"| (patch: obstacle points and footprint checker of the new map) | {med('obstacles') * 1e3:.0f} |",
        f"| (patch: clearance and masks of the recomputed vertices) | {med('region') * 1e3:.0f} |",
        f"| (patch: splice, edges of the recomputed vertices) | {med('splice') * 1e3:.0f} |",
        f"| (patch: derived arrays, finalize_patched) | {med('finish') * 1e3:.0f} |",
        f"| of which replan (plan on the patched graph) | {med('replan') * 1e3:.1f} |",
        f"| graph patch + replan (without the snapshot) | {graph_only * 1e3:.0f} |",
        f"| peer: build_graph + plan on the same snapshot | {peer * 1e3:.0f} |",
        f"| (peer build_graph alone) | {med('peer_build') * 1e3:.0f} |",
        f"| update_graph + replan, process CPU time (all threads) | {med('replan_cpu') * 1e3:.0f} |",
        f"| peer build_graph + plan, process CPU time | {med('peer_cpu') * 1e3:.0f} |",
        "",
        f"Cells changed per scan (median): {med('changed'):.0f}, of which with changed obstacle geometry "
        f"{med('changed_obstacles'):.0f}; vertices recomputed {med('recomputed'):.0f} of "
        f"{med('vertices'):.0f}; full rebuilds: {sum(bool(r['full']) for r in rows)} of {len(rows)}; replan "
        f"statuses: {', '.join(sorted(set(str(r['status']) for r in rows)))}; result equal to the peer's (status, "
        f"cost to 1e-9): {sum(bool(r['same']) for r in rows)} of {len(rows)}"
        + ("." if all(r["same"] for r in rows) else
           " (why a result can differ: docs/online.md, \"A moved grid origin\")."),
        "",
        f"Ratio peer / (graph patch + replan): {peer / graph_only:.1f}x; peer / (update_graph + replan): "
        f"{peer / ours:.1f}x. Target <= {REPLAN_TARGET_S * 1e3:.0f} ms (update + replan): "
        f"{'met' if ours <= REPLAN_TARGET_S else 'not met'}.",
        "",
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("all", "insert", "replan"), default="all")
    ap.add_argument("--scans", type=int, default=12)
    ap.add_argument("--peer-repeats", type=int, default=3)
    ap.add_argument("--replan-scans", type=int, default=6)
    ap.add_argument("--replan-density", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(RESULTS, "online.md"))
    args = ap.parse_args()
    old = open(args.out).read() if os.path.exists(args.out) else ""
    old_insert, _, old_replan = old.partition(REPLAN_HEADING)
    insert_md = "\n".join(bench_insert(args)) if args.part in ("all", "insert") else old_insert.rstrip("\n") + "\n"
    replan_md = "\n".join(bench_replan(args)) if args.part in ("all", "replan") else (
        REPLAN_HEADING + old_replan if old_replan else "")
    text = insert_md.rstrip("\n") + "\n\n" + replan_md if replan_md else insert_md
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
