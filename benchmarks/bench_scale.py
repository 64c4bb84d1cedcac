"""Site-scale maps: monolithic build_map against build_map_tiled (issue 14).

The benchmark writes undulating terrain clouds (400 points/m^2, z noise
1 cm, boxes every 20 m) to binary PCD files chunk by chunk, so no cloud is
ever whole in this process, then times each workload in a fresh child
process: wall time (time.perf_counter), CPU time of the process
(time.process_time, all threads) and peak RSS (VmHWM from /proc).

- ``mono``: load_cloud + build_map of the whole file (the peer: today's
  monolithic path), timed around build_map; RSS includes the loaded cloud.
- ``tiled``: build_map_tiled streaming the same file (spill, frame, tiles,
  ground plane), timed around the whole call.

Usage::

    nice python benchmarks/bench_scale.py --points 10e6 --big 30e6 [--repeat 1]

writes benchmarks/results/scale.md (and .json).  Sizes above ~40M points do
not fit build_map's grid (config.max_grid_cells) at 10 cm cells, so only
the tiled path runs there.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DENSITY = 400.0  # [points / m^2], as scenes.terrain; at 100 points/m^2 a third of the 10 cm cells are empty (docs/tiled_maps.md)
CHUNK = 1 << 21
HERE = Path(__file__).resolve().parent


def terrain_z(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """[m] undulating ground, slopes up to about 14 deg."""
    return 1.5 * np.sin(x / 7.0) * np.cos(y / 9.0) + 0.8 * np.sin((x + y) / 13.0)


def write_terrain_pcd(path: Path, n: int, seed: int = 0) -> float:
    """Writes n points on a square of n / DENSITY m^2 (boxes of 1 x 1 x 0.6 m on a
    20 m lattice) as binary float64 PCD, chunk by chunk; returns the side [m]."""
    side = math.sqrt(n / DENSITY)
    header = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\n"
              f"TYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
    rng = np.random.default_rng(seed)
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        done = 0
        while done < n:
            m = min(CHUNK, n - done)
            xy = rng.random((m, 2)) * side
            z = terrain_z(xy[:, 0], xy[:, 1]) + rng.normal(0.0, 0.01, m)
            # boxes: points whose xy falls in a 1 m square at each 20 m lattice node are lifted onto its top
            local = np.mod(xy, 20.0)
            box = (local[:, 0] < 1.0) & (local[:, 1] < 1.0)
            z[box] += 0.6
            f.write(np.ascontiguousarray(np.column_stack([xy, z])).tobytes())
            done += m
    return side


def peak_rss_gb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024**2
    return float("nan")


def child(kind: str, path: str, workdir: str) -> dict:
    import mmnav

    if kind == "mono":
        pts = mmnav.load_cloud(path)
        w0, c0 = time.perf_counter(), time.process_time()
        m = mmnav.build_map(pts, "artaban")
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        labels = np.asarray(m.grid.label)
        return {"wall_s": wall, "cpu_s": cpu, "peak_rss_gb": peak_rss_gb(), "levels": int(len(labels)),
                "obstacle_levels": int(labels.sum()), "stages": dict(m.timings)}
    w0, c0 = time.perf_counter(), time.process_time()
    tm = mmnav.build_map_tiled(path, "artaban", workdir=workdir)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    rss = peak_rss_gb()
    levels = obstacles = 0
    for key in tm.tiles:
        lab = tm.tile(key)["label"]
        levels += len(lab)
        obstacles += int(lab.sum())
    return {"wall_s": wall, "cpu_s": cpu, "peak_rss_gb": rss, "levels": levels, "obstacle_levels": obstacles,
            "tiles": len(tm.tiles), "stages": tm.timings}


def run_child(kind: str, path: Path, workdir: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", kind, str(path), str(workdir)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=float, default=10e6, help="cloud of the mono vs tiled comparison")
    ap.add_argument("--big", type=float, nargs="*", default=[30e6], help="clouds mapped tiled only")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "scale.md")
    ap.add_argument("--child", nargs=3, metavar=("KIND", "PATH", "WORKDIR"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(*args.child)))
        return
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp:
        for n, kinds in [(int(args.points), ("mono", "tiled"))] + [(int(b), ("tiled",)) for b in args.big]:
            path = Path(tmp) / f"terrain_{n}.pcd"
            t0 = time.perf_counter()
            side = write_terrain_pcd(path, n)
            gen = time.perf_counter() - t0
            for kind in kinds:
                runs = []
                for r in range(args.repeat):
                    work = Path(tmp) / f"work_{n}_{kind}_{r}"
                    runs.append(run_child(kind, path, work))
                    subprocess.run(["rm", "-rf", str(work)], check=False)
                    print(n, kind, json.dumps(runs[-1]), flush=True)
                rows.append({"points": n, "side_m": side, "kind": kind, "generate_s": gen, "runs": runs,
                             "load_avg": os.getloadavg()[0]})
            path.unlink()
    write_report(rows, args.out)


def write_report(rows: list[dict], out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    med = lambda r, k: statistics.median(x[k] for x in r["runs"])  # noqa: E731
    lines = ["# Site-scale maps (benchmarks/bench_scale.py)", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores shared with other jobs; "
             f"{time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC. Medians of {len(rows[0]['runs'])} run(s), "
             "each in a fresh process; RSS is VmHWM.", "",
             "| points | side [m] | path | wall [s] | CPU [s] | peak RSS [GB] | levels | obstacle levels | load avg |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['points']:,} | {r['side_m']:.0f} | {r['kind']} | {med(r, 'wall_s'):.1f} | "
                     f"{med(r, 'cpu_s'):.1f} | {med(r, 'peak_rss_gb'):.2f} | {r['runs'][0]['levels']:,} | "
                     f"{r['runs'][0]['obstacle_levels']:,} | {r['load_avg']:.1f} |")
    lines.append("")
    for r in rows:
        lines.append(f"- {r['points']:,} {r['kind']} stages [s]: " +
                     ", ".join(f"{k} {v:.2f}" for k, v in r["runs"][0]["stages"].items()))
    out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
