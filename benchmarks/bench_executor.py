"""Throughput of ``mmnav bench`` on Ray against the serial executor, on the same grid in the same run.

Run:  python benchmarks/bench_executor.py [--seeds 4] [--repeats 3] [--num-cpus 2] [--out benchmarks/results]

The grid is the bench's own (doorway and terrain with the quadruped, every
planner/controller pair, plus the drone scene) over ``--seeds`` seeds with the
reduced LiDAR of ``--quick``: real closed loops, nothing shortened.  Each
repeat runs it once on the serial executor (this process) and once on a local
Ray instance with ``--num-cpus`` CPUs, alternating which goes first; every
repeat checks that the two give the same rows run by run (timing fields
aside).  Throughput is runs per wall-clock second, timed with
time.perf_counter.  The Ray instance is started once before the repeats and
warmed by one run of the grid (its workers import mmnav and MuJoCo once); the
start-up and that cold first run are reported on their own rows.  Writes
``executor.csv`` and ``executor.md``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import statistics
import sys
import time
from typing import Any


def _comparable(row: dict[str, Any]) -> dict[str, Any]:
    timing = ("prepare_s", "real_time_factor", "real_time_factor_cpu", "task_cpu_s")
    return {k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()
            if k not in timing and not (k.startswith("t_") and k.endswith("_s"))}


def timed_task(task: Any) -> list[dict[str, Any]]:
    """``bench.run_scene_task`` that also records the CPU time [s] its process spent on the task (``cpu_s``,
    the same value on each of the task's rows; not a field the executors' comparison looks at)."""
    from mmnav.sim import bench

    c0 = time.process_time()
    rows = bench.run_scene_task(task)
    cpu = time.process_time() - c0
    return [{**r, "task_cpu_s": cpu} for r in rows]


def _task_cpu(rows: list[dict[str, Any]]) -> float:
    """Sum over tasks of their CPU time (each task's rows carry the same ``task_cpu_s``)."""
    per_task = {(r["scene"], r["seed"]): r["task_cpu_s"] for r in rows}
    return float(sum(per_task.values()))


def _timed(run: Any) -> tuple[float, list[dict[str, Any]]]:
    t0 = time.perf_counter()
    rows = run()
    return time.perf_counter() - t0, rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--num-cpus", type=int, default=2)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    args = ap.parse_args()

    import ray

    import mmnav
    from mmnav.sim import bench, harness, lidar
    from mmnav.sim.cli_commands import QUICK_LIDAR
    from mmnav.sim.executors import RayExecutor, SerialExecutor

    config = harness.SimConfig(lidar=lidar.LidarConfig(**QUICK_LIDAR))
    seeds = list(range(args.seeds))
    grid = dict(scenes=list(bench.GROUND_SCENES), drone=True, config=config, runner=timed_task)
    load0 = os.getloadavg()
    serial = SerialExecutor()
    t_serial_warm, reference = _timed(lambda: bench.run_experiments(seeds, executor=serial, **grid))
    runs = len(reference)
    t0 = time.perf_counter()
    ex = RayExecutor(num_cpus=args.num_cpus)
    t_start = time.perf_counter() - t0
    t_cold, cold_rows = _timed(lambda: bench.run_experiments(seeds, executor=ex, **grid))
    identical = [_comparable(r) for r in cold_rows] == [_comparable(r) for r in reference]
    times: dict[str, list[float]] = {"serial": [], "ray": []}
    cpu: dict[str, list[float]] = {"serial": [], "ray": []}
    for rep in range(args.repeats):
        order = (("serial", serial), ("ray", ex)) if rep % 2 == 0 else (("ray", ex), ("serial", serial))
        for name, executor in order:
            wall, rows = _timed(lambda: bench.run_experiments(seeds, executor=executor, **grid))
            times[name].append(wall)
            cpu[name].append(_task_cpu(rows))
            identical &= [_comparable(r) for r in rows] == [_comparable(r) for r in reference]
            print(f"repeat {rep}: {name} {wall:.1f} s ({runs / wall:.2f} runs/s)", file=sys.stderr)
    ex.close()
    load1 = os.getloadavg()

    med = {k: statistics.median(v) for k, v in times.items()}
    ratios = [s / r for s, r in zip(times["serial"], times["ray"])]
    records = [
        ("serial throughput", runs / med["serial"], runs / max(times["serial"]), runs / min(times["serial"]),
         "runs/s", "this process"),
        (f"ray throughput, {args.num_cpus} local CPUs", runs / med["ray"], runs / max(times["ray"]),
         runs / min(times["ray"]), "runs/s", "warm instance"),
        ("ratio ray / serial (paired per repeat)", statistics.median(ratios), min(ratios), max(ratios), "x",
         "target >= 1.7"),
        ("CPU time of the tasks, serial", statistics.median(cpu["serial"]), min(cpu["serial"]), max(cpu["serial"]),
         "s", "sum over tasks, time.process_time in the process that ran each"),
        ("CPU time of the tasks, ray", statistics.median(cpu["ray"]), min(cpu["ray"]), max(cpu["ray"]), "s",
         "sum over tasks, in the workers"),
        ("CPU used per wall second, serial", statistics.median(c / w for c, w in zip(cpu["serial"], times["serial"])),
         min(c / w for c, w in zip(cpu["serial"], times["serial"])),
         max(c / w for c, w in zip(cpu["serial"], times["serial"])), "CPUs", "what the machine gave this run"),
        ("CPU used per wall second, ray", statistics.median(c / w for c, w in zip(cpu["ray"], times["ray"])),
         min(c / w for c, w in zip(cpu["ray"], times["ray"])), max(c / w for c, w in zip(cpu["ray"], times["ray"])),
         "CPUs", "what the machine gave this run"),
        ("ray start-up (ray.init)", t_start, t_start, t_start, "s", "once"),
        ("ray first grid, cold workers", runs / t_cold, runs / t_cold, runs / t_cold, "runs/s",
         "workers import mmnav and MuJoCo"),
        ("serial first grid (imports warm)", runs / t_serial_warm, runs / t_serial_warm, runs / t_serial_warm,
         "runs/s", "this process"),
    ]
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "executor.csv"), "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["metric", "median", "min", "max", "unit", "note"])
        w.writerows(records)
    with open(os.path.join(args.out, "executor.md"), "w", encoding="utf-8") as fh:
        fh.write("# `mmnav bench`: Ray executor against the serial executor\n\n")
        fh.write(f"mmnav {getattr(mmnav, '__version__', '?')}, ray {ray.__version__}, Python "
                 f"{platform.python_version()}, {platform.machine()} with {os.cpu_count()} CPUs. Grid: "
                 f"{', '.join(bench.GROUND_SCENES)} + drone, seeds {bench.format_seeds(seeds)}, reduced LiDAR: "
                 f"{runs} runs in {len(bench.grid_tasks(seeds, bench.GROUND_SCENES, True, config))} tasks. {args.repeats} repeats, "
                 f"medians; load average (1 min) {load0[0]:.1f} at the start and {load1[0]:.1f} at the end. "
                 f"Same rows run by run in every repeat: {'yes' if identical else 'NO'}.\n\n")
        fh.write("| metric | median | min | max | unit | note |\n|---|---|---|---|---|---|\n")
        for name, m, lo, hi, unit, note in records:
            fh.write(f"| {name} | {m:.3g} | {lo:.3g} | {hi:.3g} | {unit} | {note} |\n")
    print(open(os.path.join(args.out, "executor.md"), encoding="utf-8").read())
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
