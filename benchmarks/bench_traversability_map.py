"""Stage-by-stage speed of build_map on 1,000,000 points (issue 2 target: <= 1.0 s).

Runs the Google Benchmark program ``bench_traversability_map`` (C++,
``benchmarks/cpp/``) with repetitions and reads its JSON: per stage, the
median over repetitions of the map's own stage timings; in the same run, the
peer ``BM_BuildMap_PclKdTree`` (the same pipeline with PCL's FLANN kd-tree
for the neighbour searches instead of mmnav's column index).  Peak memory is
the benchmark process's maximum resident set size.

Writes ``benchmarks/results/traversability_map.csv`` and ``.md``.
Run: ``python benchmarks/bench_traversability_map.py [--build-dir build/dev] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import os
import platform
import resource
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results")
STAGES = ["sanitise", "recentre", "height_filter", "downsample", "ground_plane", "normals",
          "classify_normals", "grid", "clustering", "assemble"]
TARGET_S = 1.0


def run(exe: str, repeats: int) -> tuple[dict[str, dict[str, list[float]]], dict[str, list[float]], dict, float]:
    """Both benchmarks in one process, repetitions interleaved at random so
    that background load hits ours and the peer alike.  Returns per benchmark
    the per-stage seconds and the total real time [s] of each repetition, the
    counters of one run (plus "cpu": process CPU seconds of all threads per
    call, for each benchmark), and the peak RSS [MiB] of the process."""
    out = subprocess.run(
        [exe, "--benchmark_filter=^BM_BuildMap", f"--benchmark_repetitions={repeats}",
         "--benchmark_enable_random_interleaving=true", "--benchmark_format=json"],
        check=True, capture_output=True, text=True,
    ).stdout
    peak_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    data = json.loads(out)
    stages: dict[str, dict[str, list[float]]] = {}
    totals: dict[str, list[float]] = {}
    counters: dict = {}
    cpu: dict[str, list[float]] = {}
    for b in data["benchmarks"]:
        if b.get("run_type") != "iteration":
            continue
        name = b["run_name"].split("/")[0]
        unit = {"ms": 1e-3, "us": 1e-6, "ns": 1e-9, "s": 1.0}[b["time_unit"]]
        stages.setdefault(name, {s: [] for s in STAGES})
        for s in STAGES:
            stages[name][s].append(float(b[s]))
        totals.setdefault(name, []).append(float(b["real_time"]) * unit)
        cpu.setdefault(name, []).append(float(b["cpu_time"]) * unit)
        counters = b
    counters["cpu"] = cpu
    return stages, totals, counters, peak_mib


def peak_mib_value(mib: float) -> str:
    return f"{mib:.0f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build-dir", default=os.environ.get("MMNAV_BUILD_DIR", "build/dev"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    exe = os.path.join(ROOT, args.build_dir, "bench_traversability_map")
    if not os.path.exists(exe):
        print(f"{exe} not found: build with MMNAV_BUILD_BENCHMARKS=ON (./dev.sh build)", file=sys.stderr)
        return 2
    stages, totals, counters, peak_all = run(exe, args.repeats)
    ours, our_totals = stages["BM_BuildMap"], totals["BM_BuildMap"]
    peer, peer_totals = stages["BM_BuildMap_PclKdTree"], totals["BM_BuildMap_PclKdTree"]
    med = {s: statistics.median(v) for s, v in ours.items()}
    med_peer = {s: statistics.median(v) for s, v in peer.items()}
    total, total_peer = statistics.median(our_totals), statistics.median(peer_totals)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "traversability_map.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["stage", "median_s", "min_s", "max_s", "peer_pcl_kdtree_median_s", "peer_over_ours"])
        for s in STAGES:
            w.writerow([s, f"{med[s]:.6f}", f"{min(ours[s]):.6f}", f"{max(ours[s]):.6f}", f"{med_peer[s]:.6f}",
                        f"{med_peer[s] / med[s]:.2f}" if med[s] > 0 else ""])
        w.writerow(["total (wall, build_map call)", f"{total:.6f}", f"{min(our_totals):.6f}", f"{max(our_totals):.6f}",
                    f"{total_peer:.6f}", f"{total_peer / total:.2f}"])
        c_ours, c_peer = counters["cpu"]["BM_BuildMap"], counters["cpu"]["BM_BuildMap_PclKdTree"]
        w.writerow(["cpu (process, all threads)", f"{statistics.median(c_ours):.6f}", f"{min(c_ours):.6f}",
                    f"{max(c_ours):.6f}", f"{statistics.median(c_peer):.6f}",
                    f"{statistics.median(c_peer) / statistics.median(c_ours):.2f}"])
        w.writerow(["peak_rss_mib", f"{peak_mib_value(peak_all)}", "", "", "", ""])
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Traversability map speed (build_map, 1,000,000 points)",
        "",
        f"`benchmarks/bench_traversability_map.py` running `benchmarks/cpp/bench_traversability_map.cpp`; "
        f"{platform.machine()}, {os.cpu_count()} CPUs, {args.repeats} repetitions (median), {when}; "
        f"load average {os.getloadavg()[0]:.1f} at the end. Repetitions of ours and the peer are interleaved "
        "at random, so background load hits both alike.",
        "",
        f"Terrain: 50 m x 50 m, 5 mm noise, a 15 deg ramp to a plateau, 40 boxes, a wall; "
        f"{int(counters['points_in']):,} points in, {int(counters['points_kept']):,} after the 5 cm voxel grid "
        "and outlier removal. Default `TraversabilityConfig`, robot `artaban`.",
        "",
        "Peer, same run: the same pipeline with PCL's FLANN kd-tree (`config.kdtree_search = true`) for the "
        "outlier, normal and cluster searches instead of mmnav's column index.",
        "",
        "| stage | median [ms] | min [ms] | max [ms] | peer: PCL kd-tree [ms] | peer / ours |",
        "|---|---|---|---|---|---|",
    ]
    for s in STAGES:
        ratio = f"{med_peer[s] / med[s]:.1f}" if med[s] > 0 else ""
        lines.append(f"| {s} | {med[s] * 1e3:.1f} | {min(ours[s]) * 1e3:.1f} | {max(ours[s]) * 1e3:.1f} | "
                     f"{med_peer[s] * 1e3:.1f} | {ratio} |")
    status = "meets" if total <= TARGET_S else "MISSES"
    cpu_ours = statistics.median(counters["cpu"]["BM_BuildMap"])
    cpu_peer = statistics.median(counters["cpu"]["BM_BuildMap_PclKdTree"])
    lines += [
        f"| **total** (build_map call) | **{total * 1e3:.1f}** | {min(our_totals) * 1e3:.1f} | "
        f"{max(our_totals) * 1e3:.1f} | {total_peer * 1e3:.1f} | {total_peer / total:.1f} |",
        "",
        f"Target <= {TARGET_S:.1f} s: {status} it in this run. Process CPU time per call, all threads "
        f"(independent of other load; on an idle 2-core machine the wall time lies between CPU/2 and CPU): "
        f"ours {cpu_ours * 1e3:.0f} ms, peer {cpu_peer * 1e3:.0f} ms, ratio {cpu_peer / cpu_ours:.2f}. "
        f"Peak resident memory of the benchmark process (input cloud and both pipelines): {peak_all:.0f} MiB.",
        "",
    ]
    with open(os.path.join(RESULTS, "traversability_map.md"), "w") as fh:
        fh.write("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
