"""The Unitree Go2 trot controller (mmnav.sim.legged) on flat ground: tracking and speed.

Measured in one run:

* tracking: the robot walks a sequence of constant body-velocity commands
  (vx, vy [m/s] heading frame, yaw rate [rad/s]), each held ``--segment`` s;
  the mean measured velocity over the second half of each segment is
  compared with the command.  Target: within 10% of each non-zero
  component for |v| <= 0.5 m/s and |yaw rate| <= 1 rad/s.
* speed: real-time factor (simulated time / CPU time, ``time.process_time``,
  and / wall time) of the controller plus MuJoCo at 500 Hz physics, for each
  ``--rates`` torque-update rate, medians over ``--repeats``; the named peer,
  measured in the same run on the same model and state, is MuJoCo's physics
  alone (``mj_step`` with the torques held).  Target: >= 5x real time (CPU).

The machine load (``os.getloadavg``) is printed before and after: on a
shared machine the CPU-time factor is the fairer figure, and both drift
with the load.

Run: ``python benchmarks/bench_legged.py [--segment 4] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np

import mmnav
from mmnav.sim import scenes
from mmnav.sim.legged import Go2, Go2Config
from mmnav.sim.robots import build_world

COMMANDS = [  # vx, vy, yaw rate
    (0.1, 0.0, 0.0), (0.25, 0.0, 0.0), (0.5, 0.0, 0.0), (-0.25, 0.0, 0.0), (-0.4, 0.0, 0.0),
    (0.0, 0.15, 0.0), (0.0, -0.3, 0.0), (0.0, 0.0, 0.5), (0.0, 0.0, -1.0),
    (0.3, 0.0, 0.6), (0.3, 0.2, 0.0), (0.4, 0.0, -1.0),
]


def flat_scene() -> scenes.Scene:
    return scenes.Scene(name="flat", seed=0, boxes=[], start=np.zeros(3), goal=np.array([5.0, 0.0, 0.0]),
                        start_heading=0.0, goal_heading=None, sensor_poses=np.zeros((1, 3)),
                        floor_half_extent=(60.0, 60.0))


def heading_velocity(robot: Go2) -> np.ndarray:
    """(vx, vy, yaw rate) of the trunk in the heading frame [m/s, rad/s]."""
    s = robot.state()
    c, si = math.cos(s.rpy[2]), math.sin(s.rpy[2])
    v = s.velocity_world
    return np.array([c * v[0] + si * v[1], -si * v[0] + c * v[1], s.omega_body[2]])


def tracking(segment: float, rate: float) -> list[dict[str, float]]:
    robot = Go2(mmnav.RobotProfile.builtin("go2"), Go2Config(control_rate=rate))
    build_world(flat_scene(), robot)
    robot.set_command(0.0, 0.0, 0.0, 0.0)
    robot.advance(0.5)
    rows = []
    for cmd in COMMANDS:
        n = round(segment / 0.02)
        seen = []
        for k in range(n):
            robot.set_command(cmd[0], cmd[1], 0.0, cmd[2])
            robot.advance(0.02)
            if robot.fallen():
                raise RuntimeError(f"the go2 fell at command {cmd}")
            if k >= n // 2:
                seen.append(heading_velocity(robot))
        mean = np.mean(seen, axis=0)
        errs = [abs(m - c) / abs(c) for m, c in zip(mean, cmd) if c != 0.0]
        rows.append({"vx": cmd[0], "vy": cmd[1], "wz": cmd[2], "mx": mean[0], "my": mean[1], "mw": mean[2],
                     "worst": max(errs)})
    return rows


def speed(rate: float, seconds: float) -> tuple[float, float, float]:
    """(CPU real-time factor, wall real-time factor, physics-alone CPU real-time factor)."""
    import mujoco

    robot = Go2(mmnav.RobotProfile.builtin("go2"), Go2Config(control_rate=rate))
    m, d = build_world(flat_scene(), robot)
    robot.set_command(0.4, 0.0, 0.0, 0.5)
    robot.advance(1.0)
    c0, w0 = time.process_time(), time.perf_counter()
    for _ in range(round(seconds / 0.02)):
        robot.set_command(0.4, 0.0, 0.0, 0.5)
        robot.advance(0.02)
    c1, w1 = time.process_time(), time.perf_counter()
    steps = round(seconds / m.opt.timestep)
    for _ in range(steps):
        mujoco.mj_step(m, d)
    c2 = time.process_time()
    return seconds / (c1 - c0), seconds / (w1 - w0), seconds / (c2 - c1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segment", type=float, default=4.0, help="[s] each tracking command is held this long")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=6.0, help="[s] simulated per speed repeat")
    ap.add_argument("--rates", type=float, nargs="+", default=[500.0, 250.0, 125.0], help="[Hz] torque updates")
    ap.add_argument("--tracking-rate", type=float, default=Go2Config().control_rate)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    rows = tracking(args.segment, args.tracking_rate)
    print(f"\n## Flat-ground tracking (control {args.tracking_rate:g} Hz, physics 500 Hz, mean of the last "
          f"{0.5 * args.segment:g} s of each {args.segment:g} s command)\n")
    print("| cmd vx | cmd vy | cmd yaw rate | vx | vy | yaw rate | worst rel. error |\n|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['vx']:.2f} | {r['vy']:.2f} | {r['wz']:.2f} | {r['mx']:.3f} | {r['my']:.3f} | {r['mw']:.3f} | "
              f"{100 * r['worst']:.1f}% |")
    print(f"\nworst over all commands: {100 * max(r['worst'] for r in rows):.1f}% (target <= 10%)")
    print(f"\n## Speed ({args.seconds:g} s simulated per repeat, median of {args.repeats})\n")
    print("| control rate [Hz] | RTF (CPU) | RTF (wall) | physics alone RTF (CPU) | ratio to physics alone |\n"
          "|---|---|---|---|---|")
    for rate in args.rates:
        runs = [speed(rate, args.seconds) for _ in range(args.repeats)]
        cpu, wall, phys = (statistics.median(x) for x in zip(*runs))
        print(f"| {rate:g} | {cpu:.2f} | {wall:.2f} | {phys:.1f} | {phys / cpu:.1f}x slower |")
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
