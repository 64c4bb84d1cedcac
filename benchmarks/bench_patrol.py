"""Resident memory of a long simulated patrol with online sensing (issue 12 target: growth <= 50 MB after warm-up).

The quadruped patrols a changed-world scene (default ``boxes_dropped``,
seed 0) back and forth between its goal and its start
(:func:`mmnav.sim.online.patrol_goals`, run through
``mmnav.sim.run(..., sensing="online", goals=...)``'s closed loop) with the
harness's defaults: onboard LiDAR at 10 Hz, the C++ ``mmnav.OnlinePlanner``
seeded with the ``--quick`` survey of the world before the change, the
triggers every 0.5 s.  The run lasts ``--minutes`` of simulated time
(``SimConfig.time_limit``), with enough legs that it never runs out of goals.

Every simulated minute (and at the end) it samples this process's resident
set size (``VmRSS`` of ``/proc/self/status``), its peak (``VmHWM``), the
scans inserted and the goals reached so far.  Growth = final RSS minus the
RSS at the end of the warm-up (``--warmup`` simulated minutes: the map of
the patrolled area is complete and every allocator pool has been touched).

The closed loop keeps a 50 Hz log of the run in memory (``SimLog``: one
row per control tick), which grows linearly with the run; its size at the
end (the arrays ``SimResult.log`` would hold, and the Python lists the loop
builds them from) is reported next to the RSS growth so the two can be told
apart.

Writes ``benchmarks/results/patrol.md`` (``--out``).
Run: ``python benchmarks/bench_patrol.py [--minutes 30] [--warmup 5] [--scene boxes_dropped] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import subprocess
import sys
import time
from typing import Any

import numpy as np

from mmnav.robot import as_robot
from mmnav.sim import harness, lidar, online, scenes

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
TARGET_MB = 50.0
QUICK_LIDAR = {"num_azimuth": 360, "num_ground_beams": 64, "num_upper_beams": 24}  # mmnav bench --quick


def proc_status_mb(field: str) -> float:
    """[MB] a ``kB`` field of /proc/self/status (``VmRSS``, ``VmHWM``)."""
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"/proc/self/status has no {field} field")


class SampledSensing(harness.OnlineSensing):
    """The harness's online sensing, sampling memory every ``period`` [s] of simulated time."""

    def __init__(self, *args: Any, period: float, on_sample: Any = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.period = period
        self.on_sample = on_sample
        self.samples: list[dict[str, float]] = []
        self._next_sample = 0.0
        self._c0 = time.process_time()

    def sample(self, t: float) -> None:
        self.samples.append({"t_s": t, "rss_mb": proc_status_mb("VmRSS"), "hwm_mb": proc_status_mb("VmHWM"),
                             "scans": float(self.scans), "goals": float(len(self.goal_times)),
                             "replans": float(len(self.replan_times)), "cpu_s": time.process_time() - self._c0})
        if self.on_sample is not None:
            self.on_sample(self)

    def tick(self, t: float, base_position: np.ndarray, ref_point: np.ndarray, yaw: float) -> Any:
        if t >= self._next_sample - 1e-9:
            self.sample(t)
            self._next_sample += self.period
        return super().tick(t, base_position, ref_point, yaw)


def log_bytes(log: harness.SimLog) -> int:
    """[B] the arrays of a closed-loop log."""
    return int(sum(np.asarray(getattr(log, f)).nbytes for f in log.__dataclass_fields__))


def row_list_bytes(ticks: int) -> int:
    """[B] the Python lists ``closed_loop`` appends to for ``ticks`` control ticks: measured on lists of the same
    objects (floats, (3,) arrays, a 4-tuple of floats, a model name, bools), built with tracemalloc on."""
    import tracemalloc

    n = 2000
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    rows: list[list[Any]] = [[] for _ in range(12)]
    for k in range(n):
        x = float(k) + 0.5
        for j in (1, 2, 3, 4, 7):
            rows[j].append(np.array([x, x + 1.0, x + 2.0]))
        for j in (0, 8, 10):
            rows[j].append(x + j)
        rows[5].append((x + 0.1, x + 0.2, x + 0.3, x + 0.4))
        rows[6].append("unicycle")
        rows[9].append(False)
        rows[11].append(False)
    per_tick = (tracemalloc.get_traced_memory()[0] - base) / n
    tracemalloc.stop()
    return int(per_tick * ticks)


def run_patrol(scene_name: str, seed: int, minutes: float, period: float,
               on_sample: Any = None) -> tuple[Any, SampledSensing, dict]:
    """The patrol's closed loop; (log, sensing with its samples, summary).  ``on_sample(sensing)`` after each."""
    sc = scenes.make_scene(scene_name, seed)
    profile = as_robot(sc.robot)
    prior = lidar.scan_scene(sc, lidar.LidarConfig(**QUICK_LIDAR, max_range=sc.lidar_max_range), seed=seed).points
    cfg = harness.SimConfig(lidar=lidar.LidarConfig(**QUICK_LIDAR), time_limit=60.0 * minutes)
    legs = int(60.0 * minutes / 5.0) + 2  # a leg takes well over 5 s: never out of goals
    goals = online.patrol_goals(sc.start, sc.goal, legs)
    session = SampledSensing(sc, profile, "heading_astar", "multi", cfg, np.ascontiguousarray(prior), seed, False,
                             goals=online.goal_sequence(goals), period=period,
                             on_sample=on_sample)
    log, summary = harness.closed_loop(sc, profile, None, controller="multi", config=cfg, online=session)
    session.on_sample = None
    session.sample(float(log.t[-1]) if len(log.t) else 0.0)
    return log, session, summary


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def report(args: argparse.Namespace, log: Any, session: SampledSensing, summary: dict | None, wall: float,
           load: str, per_tick_lists: float) -> str:
    """The markdown of patrol.md; ``log``/``summary`` None while the run goes on (a partial report)."""
    s = session.samples
    warm = min(s, key=lambda r: abs(r["t_s"] - 60.0 * args.warmup))
    final = s[-1]
    growth = final["rss_mb"] - warm["rss_mb"]
    rate = harness.SimConfig().control_rate
    ticks = len(log.t) if log is not None else int(round(final["t_s"] * rate))
    lists_mb = per_tick_lists * ticks / 2**20
    arrays_mb = log_bytes(log) / 2**20 if log is not None else math.nan
    after = sum(1 for r in s if r["t_s"] >= warm["t_s"]) - 1
    per_min = growth / max((final["t_s"] - warm["t_s"]) / 60.0, 1e-9)
    contact = float(np.sum(log.contact)) / rate if log is not None else math.nan
    status = summary["status"] if summary is not None else f"running: partial report at {final['t_s']:.0f} s"
    lines = [
        "# Patrol memory (issue 12 target: resident memory grows <= 50 MB after warm-up)",
        "",
        f"`python benchmarks/bench_patrol.py --minutes {args.minutes:g} --warmup {args.warmup:g} "
        f"--scene {args.scene} --seed {args.seed}`, {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} "
        f"UTC, commit {commit()}, python {platform.python_version()}, {platform.machine()} {os.cpu_count()} cpu, "
        f"load average {load}.",
        "",
        f"Patrol of `{args.scene}` seed {args.seed} between its goal and its start, harness defaults (onboard "
        "LiDAR 10 Hz, C++ `OnlinePlanner` seeded with the `--quick` survey, triggers every 0.5 s).",
        "",
        "| | value |",
        "|---|---:|",
        f"| simulated time [s] | {final['t_s']:.0f} |",
        f"| wall time [s] / CPU time [s] | {wall:.0f} / {final['cpu_s']:.0f} |",
        f"| goals reached (legs) | {len(session.goal_times)} |",
        f"| status at the end | {status} |",
        f"| contact with an obstacle [s] | {contact:g} |",
        f"| scans inserted | {session.scans} |",
        f"| replans (found or not) | {len(session.replan_times)} |",
        f"| RSS at the end of the warm-up ({warm['t_s']:.0f} s) [MB] | {warm['rss_mb']:.1f} |",
        f"| RSS at the end [MB] | {final['rss_mb']:.1f} |",
        f"| **growth after warm-up [MB]** | **{growth:.1f}** (target <= {TARGET_MB:g}) |",
        f"| growth per simulated minute after warm-up [MB/min] | {per_min:.2f} |",
        f"| peak RSS (VmHWM) [MB] | {final['hwm_mb']:.1f} |",
        f"| the loop's 50 Hz log at the end: Python row lists, estimated [MB] | {lists_mb:.1f} |",
        f"| the same log as arrays (`SimLog`, built at the end) [MB] | {arrays_mb:.1f} |",
        "",
        f"Samples ({len(s)}, {after} after the warm-up):",
        "",
        "| t [s] | RSS [MB] | peak [MB] | scans | goals | replans | CPU [s] |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [f"| {r['t_s']:.0f} | {r['rss_mb']:.1f} | {r['hwm_mb']:.1f} | {r['scans']:.0f} | {r['goals']:.0f} | "
              f"{r['replans']:.0f} | {r['cpu_s']:.0f} |" for r in s]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="simulated minutes of patrol (default 30)")
    p.add_argument("--warmup", type=float, default=5.0, help="simulated minutes of warm-up (default 5)")
    p.add_argument("--period", type=float, default=60.0, help="[s] simulated time between samples (default 60)")
    p.add_argument("--scene", default="boxes_dropped", choices=scenes.CHANGED_SCENES)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=os.path.join(RESULTS, "patrol.md"))
    args = p.parse_args(argv)
    if not args.minutes > 0 or not 0 <= args.warmup < args.minutes or not args.period > 0:
        p.error(f"need --minutes > 0, 0 <= --warmup < --minutes and --period > 0, got --minutes {args.minutes} "
                f"--warmup {args.warmup} --period {args.period}")
    per_tick = row_list_bytes(1000) / 1000.0
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    t0 = time.perf_counter()

    def write(session: SampledSensing, log: Any = None, summary: dict | None = None) -> str:
        text = report(args, log, session, summary, time.perf_counter() - t0, load_average(), per_tick)
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text)
        return text

    log, session, summary = run_patrol(args.scene, args.seed, args.minutes, args.period, on_sample=write)
    sys.stdout.write(write(session, log, summary))
    return 0


def load_average() -> str:
    with open("/proc/loadavg", encoding="ascii") as fh:
        return " ".join(fh.read().split()[:3])


if __name__ == "__main__":
    raise SystemExit(main())
