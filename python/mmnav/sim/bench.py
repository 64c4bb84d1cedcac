"""The paper's simulation experiments, over seeds, planners and controllers.

``run_experiments`` runs the doorway and terrain scenes with the quadruped
over N seeds x {heading_astar, astar} x {multi, unicycle, omni}, and the
drone scene with the quadrotor over N seeds x {heading_astar, astar} (the
drone has only the omnidirectional model, so "multi" is its one controller).
The map and graph of a scene and seed are built once and shared by every
planner/controller pair on it.  The scenes are the fixed families of
:mod:`mmnav.sim.scenes`; nothing is tuned per planner or controller.

Output: a CSV of every run and a markdown table per configuration (success
rate, median time to goal, energy proxy, tracking RMSE, mode switches), with
the seeds and the software versions.
"""

from __future__ import annotations

import csv
import math
import os
import platform
import time
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from . import harness

GROUND_SCENES = ("doorway", "terrain")


def versions() -> dict[str, str]:
    import matplotlib
    import mujoco

    import mmnav

    return {"mmnav": getattr(mmnav, "__version__", "?"), "mujoco": mujoco.__version__, "numpy": np.__version__,
            "matplotlib": matplotlib.__version__, "python": platform.python_version(),
            "machine": f"{platform.machine()} {os.cpu_count()} cpu"}


def configurations(scenes: Sequence[str] = GROUND_SCENES, drone: bool = True) -> list[tuple[str, str, str, str]]:
    """(scene, robot, planner, controller) tuples of the experiment."""
    out = []
    for sc in scenes:
        for pl in harness.PLANNERS:
            for ct in harness.CONTROLLERS:
                out.append((sc, "artaban", pl, ct))
    if drone:
        for pl in harness.PLANNERS:
            out.append(("drone", "x3", pl, "multi"))
    return out


def run_experiments(seeds: Iterable[int], scenes: Sequence[str] = GROUND_SCENES, drone: bool = True,
                    config: harness.SimConfig | None = None,
                    progress: Callable[[float, str], None] | None = None) -> list[dict[str, Any]]:
    """Every configuration on every seed; one metrics dict per run."""
    seeds = list(seeds)
    confs = configurations(scenes, drone)
    total = len(confs) * len(seeds)
    rows: list[dict[str, Any]] = []
    done = 0
    groups: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for sc, rb, pl, ct in confs:
        groups.setdefault((sc, rb), []).append((pl, ct))
    for (sc, rb), pairs in groups.items():
        for seed in seeds:
            t0 = time.perf_counter()
            try:
                prep = harness.prepare(sc, rb, seed=seed, config=config)
            except Exception as exc:  # a stage failing is a result to report, not a reason to stop the table
                for pl, ct in pairs:
                    rows.append({"scene": sc, "robot": rb, "planner": pl, "controller": ct, "seed": seed,
                                 "status": f"error:{type(exc).__name__}: {exc}", "success": False})
                    done += 1
                continue
            prep_time = time.perf_counter() - t0
            for pl, ct in pairs:
                if progress is not None:
                    progress(done / total, f"{sc}/{pl}/{ct}/s{seed}")
                try:
                    res = harness.run_prepared(prep, planner=pl, controller=ct, config=config, keep=False)
                    row = res.metrics()
                except Exception as exc:
                    row = {"scene": sc, "robot": rb, "planner": pl, "controller": ct, "seed": seed,
                           "status": f"error:{type(exc).__name__}: {exc}", "success": False}
                row["prepare_s"] = prep_time
                rows.append(row)
                done += 1
    if progress is not None:
        progress(1.0, "done")
    return rows


def _median(values: list[float]) -> float:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scene, planner, controller): success rate and medians."""
    keys: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        keys.setdefault((r["scene"], r["planner"], r["controller"]), []).append(r)
    out = []
    for (sc, pl, ct), rs in keys.items():
        ok = [r for r in rs if r.get("success")]
        out.append({
            "scene": sc, "planner": pl, "controller": ct, "runs": len(rs), "success_rate": len(ok) / len(rs),
            "seeds": " ".join(str(r["seed"]) for r in rs),
            "failures": "; ".join(sorted({str(r["status"]) for r in rs if not r.get("success")})),
            # medians over successful runs only (a failed run has no time to goal)
            "time_to_goal_s": _median([r.get("time_to_goal_s") for r in ok]),
            "path_length_m": _median([r.get("path_length_m") for r in ok]),
            "energy_J": _median([r.get("energy_J") for r in ok]),
            "rmse_xy_m": _median([math.hypot(r["rmse_x_m"], r["rmse_y_m"]) for r in ok]),
            "rmse_z_m": _median([r.get("rmse_z_m") for r in ok]),
            "rmse_yaw_deg": _median([math.degrees(r["rmse_yaw_rad"]) for r in ok]),
            "rmse_roll_pitch_deg": _median([math.degrees(math.hypot(r["rmse_roll_rad"], r["rmse_pitch_rad"]))
                                            for r in ok]),
            "mode_switches": _median([r.get("mode_switches") for r in ok]),
            "min_clearance_m": _median([r.get("min_clearance_m") for r in rs if "min_clearance_m" in r]),
            "real_time_factor": _median([r.get("real_time_factor") for r in rs if "real_time_factor" in r]),
        })
    return out


def _cell(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        return f"{v:.3g}"
    return str(v)


def write_results(rows: list[dict[str, Any]], outdir: str, stem: str = "sim_experiments",
                  seeds: Sequence[int] = (), wall_s: float | None = None, note: str = "") -> tuple[str, str]:
    """``<stem>.csv`` (every run) and ``<stem>.md`` (the summary table)."""
    os.makedirs(outdir, exist_ok=True)
    fields: list[str] = []
    for r in rows:
        for k in r:
            if k not in fields:
                fields.append(k)
    csv_path = os.path.join(outdir, f"{stem}.csv")
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in fields})
    summary = summarise(rows)
    cols = ["scene", "planner", "controller", "runs", "success_rate", "time_to_goal_s", "path_length_m", "energy_J",
            "rmse_xy_m", "rmse_z_m", "rmse_yaw_deg", "rmse_roll_pitch_deg", "mode_switches", "min_clearance_m",
            "failures"]
    md_path = os.path.join(outdir, f"{stem}.md")
    ver = versions()
    with open(md_path, "w", encoding="utf-8") as fh:
        fh.write("# Simulation experiments (MuJoCo closed loop)\n\n")
        fh.write(f"Seeds: {' '.join(str(s) for s in seeds)}. Versions: "
                 + ", ".join(f"{k} {v}" for k, v in ver.items()) + ".\n")
        if wall_s is not None:
            fh.write(f"Total wall time: {wall_s:.1f} s.\n")
        if note:
            fh.write(f"Pure pursuit: {note}.\n")
        fh.write("\nSuccess = goal reached within the scene tolerance with no robot/obstacle contact. Times, "
                 "energy and RMSEs are medians over the successful runs; RMSEs are against the kinematic "
                 "reference rollout at equal time stamps.\n\n")
        fh.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
        for r in summary:
            fh.write("| " + " | ".join(_cell(r[c]) for c in cols) + " |\n")
    return csv_path, md_path
