"""Speed of the MuJoCo harness: real-time factor, demo wall time, time per stage.

Run:  python benchmarks/bench_sim.py [--repeats 3] [--out benchmarks/results]

Measured, each over ``--repeats`` runs (medians reported):
- the closed loop's real-time factor (simulated s per wall s) for the
  quadruped proxy on the doorway scene (target >= 20x; control 50 Hz, physics
  500 Hz), and, as its own peer in the same run, the physics-only factor of
  the same robot under a constant command (no controller, no contact checks),
  so the ratio shows what the pure pursuit and the monitoring cost;
- as a second peer, MuJoCo's ``mj_step`` alone on the same world (no
  actuation code at all): the ceiling any closed loop on this model has;
- the same for the quadrotor on the drone scene (its attitude loop runs in
  Python at 500 Hz);
- the demo's work end to end (doorway, seed 0: scan, map, graph, plan,
  reference, closed loop, files and figures) and, if the ``mmnav`` CLI is on
  PATH, ``mmnav demo`` as a subprocess;
- wall-clock per stage of the demo run.
Writes ``sim.csv`` and ``sim.md``.
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def physics_only_rtf(scene_name: str, robot_name: str, seconds: float = 10.0) -> tuple[float, float]:
    """(wall-clock, CPU-time) real-time factors of the robot model alone."""
    import mmnav
    from mmnav.sim import robots, scenes

    scene = scenes.make_scene(scene_name, 0)
    robot = robots.make_robot(mmnav.RobotProfile.builtin(robot_name))
    robots.build_world(scene, robot)
    robot.set_command(0.3, 0.0, 0.0, 0.1)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(round(seconds / 0.02)):
        robot.advance(0.02)
    return seconds / (time.perf_counter() - t0), seconds / (time.process_time() - c0)


def mujoco_only_rtf(scene_name: str, robot_name: str, seconds: float = 10.0) -> float:
    """CPU-time real-time factor of MuJoCo's ``mj_step`` alone on the same world (no actuation code,
    the controls left as they are after a short warm-up): the ceiling of the closed loop."""
    import mujoco

    import mmnav
    from mmnav.sim import robots, scenes

    scene = scenes.make_scene(scene_name, 0)
    robot = robots.make_robot(mmnav.RobotProfile.builtin(robot_name))
    model, data = robots.build_world(scene, robot)
    robot.set_command(0.3, 0.0, 0.0, 0.1)
    for _ in range(25):
        robot.advance(0.02)
    steps = round(seconds / model.opt.timestep)
    c0 = time.process_time()
    mujoco.mj_step(model, data, steps)
    return seconds / (time.process_time() - c0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    args = ap.parse_args()

    import mujoco

    import mmnav
    from mmnav.sim import harness

    rows: list[dict[str, object]] = []
    load0 = os.getloadavg()

    def add(metric: str, values: list[float], unit: str, note: str = "") -> None:
        rows.append({"metric": metric, "median": statistics.median(values), "min": min(values), "max": max(values),
                     "n": len(values), "unit": unit, "note": note})

    # closed loop + demo work (doorway, quadruped)
    rtf, rtf_cpu, phys, phys_cpu, mj, demo, stages = [], [], [], [], [], [], []
    for _ in range(args.repeats):
        out = tempfile.mkdtemp(prefix="mmnav_bench_")
        t0 = time.perf_counter()
        r = harness.run("doorway", "artaban", seed=0)
        harness.save_run(r, out)
        demo.append(time.perf_counter() - t0)
        shutil.rmtree(out, ignore_errors=True)
        rtf.append(r.real_time_factor)
        rtf_cpu.append(r.real_time_factor_cpu)
        stages.append(r.stage_times)
        w, c = physics_only_rtf("doorway", "artaban")
        phys.append(w)
        phys_cpu.append(c)
        mj.append(mujoco_only_rtf("doorway", "artaban"))
    add("quadruped closed-loop real-time factor (doorway), wall clock", rtf, "x",
        f"status {r.status}, sim {r.sim_time:.1f} s")
    add("quadruped closed-loop real-time factor (doorway), CPU time", rtf_cpu, "x", "sim time / process CPU time")
    add("quadruped physics-only real-time factor (peer), CPU time", phys_cpu, "x",
        "same robot, constant command, no controller/monitor")
    add("quadruped MuJoCo mj_step alone (peer), CPU time", mj, "x", "same world, no actuation code: the ceiling")
    add("ratio closed-loop / physics-only (CPU time)", [a / b for a, b in zip(rtf_cpu, phys_cpu)], "-")
    add("ratio closed-loop / mj_step alone (CPU time)", [a / b for a, b in zip(rtf_cpu, mj)], "-")
    add("demo work (run + save_run), in process", demo, "s", "doorway seed 0, full LiDAR")
    for k in stages[0]:
        add(f"stage: {k}", [s[k] for s in stages], "s", "doorway seed 0")

    # drone
    drtf, drtf_cpu, dphys, dmj = [], [], [], []
    for _ in range(args.repeats):
        r = harness.run("drone", "x3", seed=0, keep=False)
        drtf.append(r.real_time_factor)
        drtf_cpu.append(r.real_time_factor_cpu)
        dphys.append(physics_only_rtf("drone", "x3")[1])
        dmj.append(mujoco_only_rtf("drone", "x3"))
    add("quadrotor closed-loop real-time factor (drone), wall clock", drtf, "x", f"status {r.status}")
    add("quadrotor closed-loop real-time factor (drone), CPU time", drtf_cpu, "x", "sim time / process CPU time")
    add("quadrotor physics-only real-time factor (peer), CPU time", dphys, "x", "attitude loop in Python at 500 Hz")
    add("quadrotor MuJoCo mj_step alone (peer), CPU time", dmj, "x", "same world, no actuation code: the ceiling")

    exe = shutil.which("mmnav", path=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    if exe:
        walls = []
        for _ in range(args.repeats):
            out = tempfile.mkdtemp(prefix="mmnav_demo_")
            t0 = time.perf_counter()
            proc = subprocess.run([exe, "demo", "--out", out], capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
            shutil.rmtree(out, ignore_errors=True)
            if proc.returncode != 0:
                print(proc.stderr, file=sys.stderr)
                walls = []
                break
        if walls:
            add("`mmnav demo` wall time (subprocess)", walls, "s", "includes interpreter start-up and imports")

    os.makedirs(args.out, exist_ok=True)
    csv_path = os.path.join(args.out, "sim.csv")
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    md_path = os.path.join(args.out, "sim.md")
    import platform

    with open(md_path, "w", encoding="utf-8") as fh:
        fh.write("# MuJoCo harness speed\n\n")
        fh.write(f"mmnav {mmnav.__version__}, mujoco {mujoco.__version__}, numpy {np.__version__}, "
                 f"Python {platform.python_version()}, {platform.machine()} with {os.cpu_count()} CPUs; "
                 f"{args.repeats} repeats, medians. Control 50 Hz, physics 500 Hz. Load average at the start "
                 f"{load0[0]:.1f} and the end {os.getloadavg()[0]:.1f} (a shared, busy machine: the wall-clock "
                 f"factors are lower than the CPU-time ones by that contention).\n\n")
        fh.write("| metric | median | min | max | n | unit | note |\n|---|---|---|---|---|---|---|\n")
        for r_ in rows:
            fh.write(f"| {r_['metric']} | {r_['median']:.3g} | {r_['min']:.3g} | {r_['max']:.3g} | {r_['n']} | "
                     f"{r_['unit']} | {r_['note']} |\n")
    with open(md_path, encoding="utf-8") as fh:
        print(fh.read())
    return 0


if __name__ == "__main__":
    sys.exit(main())
