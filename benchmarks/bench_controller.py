"""Speed of the multi-model pure pursuit and of the rollout (issue 4 targets).

Measures, with ``time.perf_counter`` and medians over repeats:

* the controller step rate, ``MultiModelPurePursuit.step(state, path)``,
  on a 100 m path sampled every 0.1 m (1001 points), robot moving along it
  (issue 10's target: >= 100,000 steps/s);
* the same with a fresh ``RobotState`` built for every call (what a control
  loop pays);
* the peer, in the same run: a textbook numpy pure pursuit written here for
  comparison (nearest point by ``np.argmin`` over the whole path, lookahead
  by ``np.searchsorted`` on the cumulative arc length, error with a numpy
  3x3 rotation), the way a first implementation is often written;
* ``mmnav.rollout`` of a 100 m path at dt = 0.02 s (target <= 0.1 s), for the
  quadruped (0.8 m/s) without and with terrain following, and the drone (2 m/s).

Writes ``benchmarks/results/controller.csv`` and ``controller.md``.
Run: ``python benchmarks/bench_controller.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import statistics
import time
from types import SimpleNamespace

import numpy as np

import mmnav
from mmnav.controller import ControllerConfig, MultiModelPurePursuit, ReferencePath, RobotState

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")


def s_curve(length: float = 100.0, spacing: float = 0.1, z_amp: float = 0.0) -> np.ndarray:
    """A 100 m gentle S-curve along x: y = 2 sin(2π x / 25), optional z undulation."""
    # arc length of the curve is ~length; sample x densely and resample by arc length
    x = np.linspace(0.0, length, 20001)
    y = 2.0 * np.sin(2 * math.pi * x / 25.0)
    z = z_amp * np.sin(2 * math.pi * x / 40.0)
    p = np.column_stack([x, y, z])
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))))
    scale = length / s[-1]
    p[:, :2] *= scale
    p[:, 2] *= scale
    s *= scale
    q = np.arange(0.0, length + 1e-9, spacing)
    return np.column_stack([np.interp(q, s, p[:, i]) for i in range(3)])


class NumpyPurePursuit:
    """Peer: straightforward numpy pure pursuit with the same laws (Eqs. 14-22), global nearest point."""

    def __init__(self, path: np.ndarray, cfg: ControllerConfig, robot: mmnav.RobotProfile) -> None:
        self.p = path
        self.s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
        self.cfg = cfg
        self.umax = robot.max_speed
        self.wmax = robot.max_yaw_rate

    def step(self, pos: np.ndarray, rpy: np.ndarray) -> tuple:
        i = int(np.argmin(((self.p - pos) ** 2).sum(axis=1)))
        sl = min(self.s[i] + self.cfg.lookahead_distance, self.s[-1])
        look = np.array([np.interp(sl, self.s, self.p[:, k]) for k in range(3)])
        r, p, y = rpy
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        R = np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                      [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                      [-sp, cp * sr, cp * cr]])
        e = R.T @ (look - pos)
        dpsi = math.atan2(e[1], e[0])
        if abs(dpsi) < self.cfg.delta_psi and abs(e[2]) < self.cfg.delta_z:
            u = float(np.clip(self.cfg.k_v * math.hypot(e[0], e[1]) * math.cos(dpsi), -self.umax, self.umax))
            return ("unicycle", u, 0.0, 0.0, float(np.clip(self.cfg.k_omega * dpsi, -self.wmax, self.wmax)))
        D = float(np.linalg.norm(e))
        v = np.zeros(3) if D < self.cfg.epsilon else min(self.umax / D, 1.0) * e
        return ("omni", v[0], v[1], v[2], 0.0)


CPU_TIMES: dict[int, float] = {}


def median_time(fn, repeats: int) -> float:
    """Median wall time [s] (perf_counter) of ``fn``; the median CPU time goes to CPU_TIMES[id(fn)]."""
    fn()  # warm-up
    times, cpu = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU_TIMES[id(fn)] = statistics.median(cpu)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed repeats per case (median reported)")
    ap.add_argument("--steps", type=int, default=20000, help="controller steps per timed repeat")
    ap.add_argument("--out", default=RESULTS, help="folder for controller.csv and controller.md")
    args = ap.parse_args()

    robot = mmnav.RobotProfile.builtin("artaban")
    drone = mmnav.RobotProfile.builtin("x3")
    cfg = ControllerConfig()
    path = s_curve()
    n = args.steps
    # states walking along the path with a small lateral offset, 5 mm apart
    s_q = np.linspace(0.0, 99.0, n)
    cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
    pts = np.column_stack([np.interp(s_q, cum, path[:, i]) for i in range(3)]) + [0.0, 0.05, 0.0]
    yaws = np.interp(s_q, cum[:-1], np.arctan2(np.diff(path[:, 1]), np.diff(path[:, 0])))
    states = [RobotState(position=p, yaw=float(y)) for p, y in zip(pts, yaws)]
    raw = [(p.copy(), float(y)) for p, y in zip(pts, yaws)]

    rows = []

    def bench_step() -> None:
        c = MultiModelPurePursuit(robot, cfg)
        step = c.step
        for st in states:
            step(st, path)

    def bench_step_with_state() -> None:
        c = MultiModelPurePursuit(robot, cfg)
        step = c.step
        for p, y in raw:
            step(RobotState(position=p, yaw=y), path)

    # The same path carrying clearance, as a PlanResult does: 0.3-1.3 m, so the lookahead
    # near obstacles (ControllerConfig.lookahead_min) is active over part of it.
    clearance = 0.8 + 0.5 * np.sin(np.arange(len(path)) * 0.05)
    ref_clr = ReferencePath(path, clearance=clearance)

    def bench_step_clearance() -> None:
        c = MultiModelPurePursuit(robot, cfg)
        step = c.step
        for st in states:
            step(st, ref_clr)

    peer = NumpyPurePursuit(path, cfg, robot)

    def bench_peer() -> None:
        for p, y in raw:
            peer.step(p, np.array([0.0, 0.0, y]))

    t_step = median_time(bench_step, args.repeats) / n
    t_state = median_time(bench_step_with_state, args.repeats) / n
    t_clr = median_time(bench_step_clearance, args.repeats) / n
    t_peer = median_time(bench_peer, args.repeats) / n
    for name, t, fn in (("step", t_step, bench_step), ("step incl. RobotState()", t_state, bench_step_with_state),
                        ("step, path with clearance (adaptive lookahead)", t_clr, bench_step_clearance),
                        ("peer: numpy pure pursuit", t_peer, bench_peer)):
        rows.append({"case": f"controller {name}", "robot": robot.name, "path": "100 m S-curve, 1001 pts",
                     "median_s": t, "cpu_s": CPU_TIMES[id(fn)] / n, "rate_per_s": 1.0 / t, "steps": n,
                     "ratio_vs_peer": t_peer / t, "target": ">= 100000 steps/s",
                     "status": "" if fn is bench_peer else ("met (CPU)" if n / CPU_TIMES[id(fn)] >= 1e5 else "not met (CPU)")})

    # rollouts of the 100 m path at dt = 0.02 s
    gx, gy = np.meshgrid(np.arange(-2.0, 102.0, 0.1), np.arange(-5.0, 5.0, 0.1), indexing="ij")
    terrain = SimpleNamespace(positions=np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)]),
                              normals=np.tile([0.0, 0.0, 1.0], (gx.size, 1)))
    surf = mmnav.TerrainSurface(terrain.positions, terrain.normals)  # built once, as a graph would be
    path_air = path + [0.0, 0.0, 1.5]
    cases = [
        ("rollout", robot, path, None),
        ("rollout + terrain following", robot, path, surf),
        ("rollout (3D path, z from path)", robot, s_curve(z_amp=0.5), None),
        ("rollout", drone, path_air, None),
    ]
    for name, rb, pth, terr in cases:
        holder = {}

        def run() -> None:
            holder["tr"] = mmnav.rollout(pth, rb, config=cfg, dt=0.02, terrain=terr)

        t = median_time(run, args.repeats)
        tr = holder["tr"]
        rows.append({"case": name, "robot": rb.name, "path": "100 m S-curve, dt 0.02 s",
                     "median_s": t, "cpu_s": CPU_TIMES[id(run)], "rate_per_s": len(tr) / t, "steps": len(tr),
                     "ratio_vs_peer": "", "target": "<= 0.1 s",
                     "status": f"{tr.status}, {'met' if CPU_TIMES[id(run)] <= 0.1 else 'not met'} (CPU)"})
    def build() -> None:
        mmnav.TerrainSurface(terrain.positions, terrain.normals)

    t_build = median_time(build, max(3, args.repeats // 3))
    rows.append({"case": "TerrainSurface build (once per graph)", "robot": "", "path": f"{gx.size} vertices",
                 "median_s": t_build, "cpu_s": CPU_TIMES[id(build)], "rate_per_s": "", "steps": "",
                 "ratio_vs_peer": "", "target": ""})

    os.makedirs(args.out, exist_ok=True)
    cols = ["case", "robot", "path", "steps", "median_s", "cpu_s", "rate_per_s", "ratio_vs_peer", "target", "status"]
    with open(os.path.join(args.out, "controller.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in cols})
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    env = (f"Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
           f"{os.cpu_count()} CPUs, load average {load:.1f} at the end, {args.repeats} repeats (median), "
           f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    with open(os.path.join(args.out, "controller.md"), "w") as fh:
        fh.write("# Controller and rollout speed\n\n")
        fh.write(f"`benchmarks/bench_controller.py`; {env}.\n\n")
        fh.write("Peer: a straightforward numpy pure pursuit with the same laws, global nearest point per step, "
                 "written in the benchmark (same run, same states).  Nav2's Regulated Pure Pursuit (C++) reports "
                 "\"well over 1 kHz\" for scale; it is not run here.\n\n")
        fh.write("Wall time is the median of `perf_counter`; CPU is the median of `process_time` (less "
                 "sensitive to other jobs on the machine).\n\n")
        fh.write("| case | robot | steps | median wall | median CPU | rate (wall) | x faster than peer | target "
                 "| status |\n")
        fh.write("|---|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            per_step = r["case"].startswith("controller")

            def fmt(v: float) -> str:
                return f"{v * 1e6:.2f} µs/step" if per_step else f"{v * 1e3:.1f} ms"

            cpu = fmt(r["cpu_s"]) if "cpu_s" in r else ""
            rate = f"{r['rate_per_s']:,.0f}/s" if r["rate_per_s"] != "" else ""
            ratio = f"{r['ratio_vs_peer']:.1f}" if r["ratio_vs_peer"] != "" else ""
            fh.write(f"| {r['case']} | {r['robot']} | {r['steps']} | {fmt(r['median_s'])} | {cpu} | {rate} | {ratio} "
                     f"| {r['target']} | {r.get('status', '')} |\n")
    for r in rows:
        print({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


if __name__ == "__main__":
    main()
