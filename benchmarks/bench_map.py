"""Time ``mmnav.build_map`` stage by stage against Open3D's equivalent chain.

Workload: ``mmnav.scenes.terrain(N)`` (default N = 1,000,000 points: 50 m x
50 m undulating ground with 40 boxes and a 15 deg ramp, 1 cm z noise), the
same cloud for both libraries, built once per worker before the clock runs.

Chains, with the same parameters (mmnav's TraversabilityConfig defaults):

- mmnav: ``build_map(points, "artaban")``: sanitise, recentre, height filter,
  voxel grid, RANSAC plane, normals, normal classes, multi-level grid
  checks, obstacle clustering.  Per-stage times come from ``map.timings``;
  the total is the wall time of the whole call.
- Open3D: numpy -> PointCloud, ``voxel_down_sample``, ``segment_plane``
  (RANSAC), ``estimate_normals`` (hybrid radius = normal_radius, max_nn 30),
  tilt classification in numpy, then ``cluster_dbscan`` on the obstacle
  candidates (tilt >= max_slope) with eps = cluster_tolerance and
  min_points = 1, which is exactly Euclidean clustering, what mmnav runs on
  its obstacle points.  Open3D has no counterpart of mmnav's grid checks,
  so its chain does less work than mmnav's: the comparison favours Open3D.

Each library runs in its own subprocess, so that its peak memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``, the resident-set high-water
mark of the process) is its own; the report gives that peak and the
increment over the RSS just before the library first runs (the cloud is
already in memory then).  Each chain runs once untimed (warm-up), then
``--repeats`` times; the report gives medians of wall time and of process
CPU time (user + system; on a shared, busy machine wall time includes
waiting for a core).

Usage: ``python benchmarks/bench_map.py [--points N] [--repeats R] [--out DIR]``;
writes ``DIR/map.csv`` and ``DIR/map.md`` (default ``benchmarks/results``).
Needs ``pip install open3d`` (the ``bench`` extra).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

HERE = Path(__file__).resolve().parent


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _run_repeated(chain: Callable[[], dict[str, float]], repeats: int) -> dict[str, Any]:
    rss_before = _rss_mib()  # the cloud is in memory, the library has not run yet
    chain()  # warm-up: page faults, thread pools, lazy imports
    stages: dict[str, list[float]] = {}
    totals, cpus = [], []
    for _ in range(repeats):
        c0, t0 = _cpu_s(), time.perf_counter()
        st = chain()
        totals.append(time.perf_counter() - t0)
        cpus.append(_cpu_s() - c0)
        for k, v in st.items():
            stages.setdefault(k, []).append(v)
    return {
        "stages": {k: {"median": statistics.median(v), "min": min(v), "max": max(v)} for k, v in stages.items()},
        "total": {"median": statistics.median(totals), "min": min(totals), "max": max(totals)},
        "cpu_total_median": statistics.median(cpus),
        "rss_before_mib": rss_before,
        "rss_peak_mib": _rss_mib(),
        "repeats": repeats,
    }


def worker_mmnav(n_points: int, repeats: int) -> dict[str, Any]:
    import mmnav

    points = mmnav.scenes.terrain(n_points, seed=0).points
    robot = mmnav.RobotProfile.builtin("artaban")
    info: dict[str, Any] = {}

    def chain() -> dict[str, float]:
        m = mmnav.build_map(points, robot)
        info.update(n_out=len(m.points), n_obstacle=int((m.labels == mmnav.OBSTACLE).sum()))
        return dict(m.timings)

    out = _run_repeated(chain, repeats)
    out.update(info, library="mmnav", version=mmnav.__version__)
    return out


def worker_open3d(n_points: int, repeats: int) -> dict[str, Any]:
    import numpy as np
    import open3d as o3d

    import mmnav

    points = mmnav.scenes.terrain(n_points, seed=0).points
    cfg = mmnav.TraversabilityConfig()
    robot = mmnav.RobotProfile.builtin("artaban")
    info: dict[str, Any] = {}

    def chain() -> dict[str, float]:
        st: dict[str, float] = {}
        t = time.perf_counter()
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        st["to_open3d"] = time.perf_counter() - t
        t = time.perf_counter()
        down = pcd.voxel_down_sample(cfg.voxel_size)
        st["downsample"] = time.perf_counter() - t
        t = time.perf_counter()
        down.segment_plane(distance_threshold=cfg.ransac_distance_threshold, ransac_n=3,
                           num_iterations=cfg.ransac_max_iterations)
        st["ground_plane"] = time.perf_counter() - t
        t = time.perf_counter()
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius, max_nn=30))
        st["normals"] = time.perf_counter() - t
        t = time.perf_counter()
        tilt = np.arccos(np.clip(np.abs(np.asarray(down.normals)[:, 2]), 0.0, 1.0))
        candidates = np.flatnonzero(tilt >= robot.max_slope)
        st["classify_normals"] = time.perf_counter() - t
        t = time.perf_counter()
        obstacles = down.select_by_index(candidates)
        labels = np.asarray(obstacles.cluster_dbscan(eps=cfg.cluster_tolerance, min_points=1))
        st["clustering"] = time.perf_counter() - t
        info.update(n_out=len(down.points), n_obstacle=int(candidates.size),
                    n_clusters=int(labels.max()) + 1 if labels.size else 0)
        return st

    out = _run_repeated(chain, repeats)
    out.update(info, library="open3d", version=o3d.__version__)
    return out


WORKERS = {"mmnav": worker_mmnav, "open3d": worker_open3d}
#: Stages present in both chains, compared one to one.
COMMON_STAGES = ("downsample", "ground_plane", "normals", "classify_normals", "clustering")


def run_worker(name: str, n_points: int, repeats: int) -> dict[str, Any]:
    proc = subprocess.run(
        [sys.executable, __file__, "--worker", name, "--points", str(n_points), "--repeats", str(repeats)],
        capture_output=True, text=True, check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{name} worker failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def write_results(res: dict[str, dict[str, Any]], n_points: int, out_dir: Path, load: tuple[float, ...]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    ours, peer = res["mmnav"], res["open3d"]
    with open(out_dir / "map.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["library", "stage", "median_s", "min_s", "max_s", "runs", "n_points"])
        for lib, r in res.items():
            for stage, v in r["stages"].items():
                w.writerow([lib, stage, f"{v['median']:.6f}", f"{v['min']:.6f}", f"{v['max']:.6f}", r["repeats"], n_points])
            t = r["total"]
            w.writerow([lib, "total_wall", f"{t['median']:.6f}", f"{t['min']:.6f}", f"{t['max']:.6f}", r["repeats"], n_points])
            w.writerow([lib, "total_cpu", f"{r['cpu_total_median']:.6f}", "", "", r["repeats"], n_points])
            w.writerow([lib, "rss_peak_mib", f"{r['rss_peak_mib']:.1f}", "", "", "", n_points])
            w.writerow([lib, "rss_increment_mib", f"{r['rss_peak_mib'] - r['rss_before_mib']:.1f}", "", "", "", n_points])
    ratio = ours["total"]["median"] / peer["total"]["median"]
    cpu_ratio = ours["cpu_total_median"] / peer["cpu_total_median"]
    lines = [
        "# Traversability map benchmark: mmnav vs Open3D",
        "",
        f"`benchmarks/bench_map.py`, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: "
        f"`scenes.terrain({n_points})`, medians of {ours['repeats']} runs after one warm-up, each library in its "
        f"own process. Machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}; load average before the run {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
        f"(1/5/15 min; the machine is shared). mmnav {ours['version']} (PCL 1.13), Open3D {peer['version']}.",
        "",
        "| stage | mmnav [ms] | Open3D [ms] | mmnav / Open3D |",
        "|---|---:|---:|---:|",
    ]
    stages = list(ours["stages"]) + [s for s in peer["stages"] if s not in ours["stages"]]
    for s in stages:
        a = ours["stages"].get(s, {}).get("median")
        b = peer["stages"].get(s, {}).get("median")
        fa = f"{a * 1e3:.1f}" if a is not None else "—"
        fb = f"{b * 1e3:.1f}" if b is not None else "—"
        fr = f"{a / b:.2f}" if a is not None and b is not None and b > 0 else ""
        lines.append(f"| {s} | {fa} | {fb} | {fr} |")
    lines += [
        f"| **total (wall)** | **{ours['total']['median'] * 1e3:.1f}** | **{peer['total']['median'] * 1e3:.1f}** "
        f"| **{ratio:.2f}** |",
        f"| total (process CPU) | {ours['cpu_total_median'] * 1e3:.1f} | {peer['cpu_total_median'] * 1e3:.1f} "
        f"| {cpu_ratio:.2f} |",
        "",
        "| | mmnav | Open3D |",
        "|---|---:|---:|",
        f"| peak RSS (ru_maxrss) [MiB] | {ours['rss_peak_mib']:.0f} | {peer['rss_peak_mib']:.0f} |",
        f"| RSS increment over the loaded cloud [MiB] | {ours['rss_peak_mib'] - ours['rss_before_mib']:.0f} "
        f"| {peer['rss_peak_mib'] - peer['rss_before_mib']:.0f} |",
        f"| points after the voxel grid | {ours['n_out']} | {peer['n_out']} |",
        f"| obstacle points | {ours['n_obstacle']} | {peer['n_obstacle']} (candidates) |",
        "",
        f"Target: mmnav total <= 1.0 s and below Open3D: total {ours['total']['median']:.3f} s "
        f"({'met' if ours['total']['median'] <= 1.0 else 'MISSED'}), ratio {ratio:.2f} "
        f"({'lower' if ratio < 1 else 'NOT lower'}). Process CPU time {ours['cpu_total_median']:.3f} s: for "
        f"CPU-bound work at least one thread is always running, so on an idle machine the wall time would not "
        f"exceed it; the wall times above include waiting for a core on the shared machine.",
        "",
        "Stages without a counterpart (sanitise, recentre, height_filter, grid, assemble for mmnav; to_open3d "
        "for Open3D) count in each total. Open3D's clustering is `cluster_dbscan(eps=cluster_tolerance, "
        "min_points=1)` on its obstacle candidates, i.e. Euclidean clustering like mmnav's. Peak RSS is the "
        "process high-water mark (interpreter, numpy, the cloud and the library); the increment is over the "
        "RSS once the cloud was generated, before the library first ran.",
        "",
    ]
    (out_dir / "map.md").write_text("\n".join(lines))
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=1_000_000, help="points in the terrain cloud (default 1e6)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per library after one warm-up (default 5)")
    ap.add_argument("--out", default=str(HERE / "results"), help="output directory (default benchmarks/results)")
    ap.add_argument("--worker", choices=sorted(WORKERS), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(WORKERS[args.worker](args.points, args.repeats)))
        return 0
    load = os.getloadavg()
    res = {name: run_worker(name, args.points, args.repeats) for name in ("mmnav", "open3d")}
    write_results(res, args.points, Path(args.out), load)
    return 0


if __name__ == "__main__":
    sys.exit(main())
