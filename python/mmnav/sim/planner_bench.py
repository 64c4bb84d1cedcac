"""Planner benchmark (issue 6): heading_astar and astar against the OMPL
planners, on the same graphs, judged by one cost (:func:`mmnav.evaluate_path`).

Scenes: the simulation scenes ``doorway``, ``terrain``, ``multilevel``
(artaban) and ``drone`` (x3), each from a simulated LiDAR survey (reduced
beam count) -> ``build_map`` -> ``build_graph``, with the scene's start/goal
and headings; and the ISPRS airborne samples ``samp11`` / ``samp12``
(recentred, 1 m map cells, a coarse-terrain profile) with a start/goal pair
picked deterministically far apart on the graph.

For every scene: heading_astar and astar (median of repeated queries), and
every OMPL planner over ``seeds`` x ``budgets``.  Reported per row: status,
query time, time to first solution, evaluate_path cost (and its ratio to the
heading_astar cost), total turning, minimum clearance, collision-free flag.
The headline: the smallest budget at which an OMPL planner's median cost over
the seeds is within 5 % of heading_astar's cost, divided by heading_astar's
own median query time measured in the same run.

Run ``python benchmarks/planners.py [--quick]`` or ``mmnav bench --planners``.
Writes ``planners.csv``, ``planners.md`` and ``planners.png``.
"""

from __future__ import annotations

import csv
import math
import os
import platform
import statistics
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..evaluation import evaluate_path
from ..ompl import OMPL_ALGORITHMS, OmplConfig, plan_ompl
from ..planning import Algorithm, PlannerConfig, build_graph, plan

SIM_SCENES = ("doorway", "terrain", "multilevel", "drone")
ISPRS_SAMPLES = ("samp11", "samp12")
FULL_BUDGETS = (0.1, 1.0, 5.0)
QUICK_BUDGETS = (0.1, 1.0)
GRAPH_PLANNERS: tuple[Algorithm, ...] = ("heading_astar", "astar")
WITHIN = 0.05  # headline: cost within 5 % of heading_astar's


@dataclass
class Case:
    """One planning problem: a graph and a query."""

    name: str
    graph: Any
    start: np.ndarray
    goal: np.ndarray
    start_heading: float | None
    goal_heading: float | None
    build_s: float  # [s] map + graph build time (not part of any query)


def sim_case(name: str, seed: int = 0) -> Case:
    """A simulation scene surveyed by the reduced LiDAR, mapped and graphed."""
    import mmnav
    from . import lidar, scenes

    t0 = time.perf_counter()
    sc = scenes.make_scene(name, seed)
    profile = mmnav.RobotProfile.builtin(sc.robot)
    cloud = lidar.scan_scene(sc, lidar.LidarConfig(num_azimuth=360, num_ground_beams=64, num_upper_beams=24),
                             seed=seed).points
    graph = build_graph(mmnav.build_map(cloud, profile), profile)
    gh = None if sc.goal_heading is None else float(sc.goal_heading)
    return Case(name, graph, np.asarray(sc.start, float), np.asarray(sc.goal, float), float(sc.start_heading), gh,
                time.perf_counter() - t0)


def isprs_case(sample: str, data_dir: str) -> Case:
    """ISPRS airborne sample ``data_dir/isprs_terrain/<sample>-utm.pcd``, recentred,
    1 m cells; start/goal far apart on the graph."""
    import mmnav

    t0 = time.perf_counter()
    cloud = mmnav.load_cloud(os.path.join(data_dir, "isprs_terrain", f"{sample}-utm.pcd"))
    cloud = cloud - np.array([np.median(cloud[:, 0]), np.median(cloud[:, 1]), 0.0])
    profile = mmnav.RobotProfile(name="coarse_terrain", length=0.9, width=0.45, height=2.0, max_step=1.0,
                                 max_slope=math.radians(40.0))
    cfg = mmnav.TraversabilityConfig(voxel_size=0, normal_radius=3, grid_resolution=1, slope_fit_radius=2.5,
                                     cluster_tolerance=3, max_roughness=0.5)
    graph = build_graph(mmnav.build_map(cloud, profile, cfg), profile)
    p = graph.positions
    if len(p) < 2:
        raise RuntimeError(f"{sample}: the graph has {len(p)} vertices")
    # Deterministic far-apart pair in the largest connected component (label
    # propagation over the edges): its extreme vertices along x + y, then x - y.
    e = graph.edges
    labels = np.arange(len(p))
    while True:
        new_labels = labels.copy()
        np.minimum.at(new_labels, e[:, 0], labels[e[:, 1]])
        np.minimum.at(new_labels, e[:, 1], labels[e[:, 0]])
        new_labels = new_labels[new_labels]
        if np.array_equal(new_labels, labels):
            break
        labels = new_labels
    big = np.flatnonzero(labels == np.bincount(labels).argmax())
    for key in (p[big, 0] + p[big, 1], p[big, 0] - p[big, 1]):
        s, g = p[big[np.argmin(key)]], p[big[np.argmax(key)]]
        if plan(graph, s, g).found:
            return Case(sample, graph, s.copy(), g.copy(), None, None, time.perf_counter() - t0)
    raise RuntimeError(f"{sample}: no connected far-apart start/goal pair found")


def _metrics(graph: Any, r: Any, cfg: PlannerConfig, goal_heading: float | None) -> dict[str, Any]:
    if not r.found:
        return {"cost": math.nan, "length": math.nan, "total_turning": math.nan, "min_clearance": math.nan,
                "collision_free": ""}
    e = evaluate_path(graph, r.path, r.headings, config=cfg, goal_heading=goal_heading)
    return {"cost": e.total, "length": e.length, "total_turning": e.total_turning, "min_clearance": e.min_clearance,
            "collision_free": e.collision_free}


def run_case(case: Case, seeds: Sequence[int], budgets: Sequence[float], planners: Sequence[str],
             repeats: int = 5, progress: Callable[[str], None] | None = None,
             ompl_range: float = 0.0) -> list[dict[str, Any]]:
    """Every planner on one case; one row per (planner, seed, budget)."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    cfg = PlannerConfig()
    rows: list[dict[str, Any]] = []
    ref_cost = math.nan
    for algorithm in [g for p in planners for g in GRAPH_PLANNERS if g == p]:  # in the order of `planners`
        runs = [plan(case.graph, case.start, case.goal, start_heading=case.start_heading,
                     goal_heading=case.goal_heading, algorithm=algorithm, config=cfg) for _ in range(repeats)]
        r, times = runs[-1], [x.time_s for x in runs]
        m = _metrics(case.graph, r, cfg, case.goal_heading)
        if algorithm == "heading_astar":
            ref_cost = m["cost"]
        rows.append({"scene": case.name, "planner": algorithm, "seed": "", "budget_s": "", "status": r.status,
                     "time_s": statistics.median(times), "time_to_first_s": statistics.median(times), **m})
    for name in [p for p in planners if p in OMPL_ALGORITHMS]:
        for b in budgets:
            for seed in seeds:
                r = plan_ompl(case.graph, case.start, case.goal, start_heading=case.start_heading,
                              goal_heading=case.goal_heading, algorithm=name,
                              config=OmplConfig(budget=b, seed=seed, planner=cfg, range=ompl_range))
                rows.append({"scene": case.name, "planner": name, "seed": seed, "budget_s": b, "status": r.status,
                             "time_s": r.time_s, "time_to_first_s": r.time_to_first_solution,
                             **_metrics(case.graph, r, cfg, case.goal_heading)})
            if progress:
                progress(f"{case.name} {name} {b:g} s")
    for row in rows:
        row["cost_ratio"] = row["cost"] / ref_cost if ref_cost and math.isfinite(ref_cost) else math.nan
    return rows


def _median(v: list[float]) -> float:
    v = [x for x in v if isinstance(x, (int, float)) and math.isfinite(x)]
    return statistics.median(v) if v else math.nan


def summarise(rows: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(per scene/planner/budget summary, headline per scene/OMPL planner)."""
    summary, headline = [], []
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    for sc in scenes:
        srows = [r for r in rows if r["scene"] == sc]
        ref = next((r for r in srows if r["planner"] == "heading_astar"), None)
        ref_time = ref["time_s"] if ref else math.nan
        for pl in dict.fromkeys(r["planner"] for r in srows):
            prow = [r for r in srows if r["planner"] == pl]
            for b in dict.fromkeys(r["budget_s"] for r in prow):
                g = [r for r in prow if r["budget_s"] == b]
                ok = [r for r in g if r["status"] == "found"]
                summary.append({
                    "scene": sc, "planner": pl, "budget_s": b, "runs": len(g),
                    "success": len(ok) / len(g) if g else math.nan,
                    "collision_free": sum(1 for r in ok if r["collision_free"] is True) / len(ok) if ok else math.nan,
                    "time_s": _median([r["time_s"] for r in g]),
                    "time_to_first_s": _median([r["time_to_first_s"] for r in ok]),
                    "cost": _median([r["cost"] for r in ok]),
                    "cost_ratio": _median([r["cost_ratio"] for r in ok]),
                    "total_turning": _median([r["total_turning"] for r in ok]),
                    "min_clearance": _median([r["min_clearance"] for r in ok]),
                })
            if pl in OMPL_ALGORITHMS:
                within = math.nan
                for b in sorted({r["budget_s"] for r in prow}):
                    g = [r for r in prow if r["budget_s"] == b]
                    # median over all seeds, a failed run counting as +inf cost
                    costs = [r["cost_ratio"] if r["status"] == "found" else math.inf for r in g]
                    if costs and statistics.median(costs) <= 1.0 + WITHIN:
                        within = b
                        break
                headline.append({"scene": sc, "planner": pl, "heading_astar_time_s": ref_time,
                                 "budget_within_5pct_s": within,
                                 "ratio": within / ref_time if math.isfinite(within) and ref_time > 0 else math.nan,
                                 "max_budget_s": max(r["budget_s"] for r in prow)})
    return summary, headline


def _f(v: Any, digits: int = 3) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        if math.isinf(v):
            return "inf"
        return f"{v:.{digits}g}"
    return str(v)


def write_results(rows: list[dict[str, Any]], out_dir: str, cases: Sequence[Case], *, seeds: Sequence[int],
                  budgets: Sequence[float], quick: bool, wall_s: float) -> tuple[str, str, str]:
    """planners.csv (every run), planners.md (summary + headline), planners.png (cost against time)."""
    os.makedirs(out_dir, exist_ok=True)
    csv_path = os.path.join(out_dir, "planners.csv")
    md_path = os.path.join(out_dir, "planners.md")
    png_path = os.path.join(out_dir, "planners.png")
    keys = ["scene", "planner", "seed", "budget_s", "status", "time_s", "time_to_first_s", "cost", "cost_ratio",
            "length", "total_turning", "min_clearance", "collision_free"]
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    summary, headline = summarise(rows)
    import mmnav

    lines = [
        "# Planner benchmark: heading_astar vs astar vs OMPL",
        "",
        f"Generated by `benchmarks/planners.py{' --quick' if quick else ''}` (also `mmnav bench --planners`) in "
        f"{wall_s:.0f} s on {platform.machine()} with {os.cpu_count()} CPUs (shared machine: other builds may have "
        f"run at the same time), mmnav {mmnav.__version__}, OMPL 1.5 (Debian). Seeds {list(seeds)}, budgets "
        f"{list(budgets)} s. Every path is scored by `mmnav.evaluate_path` (the heading_astar step cost, Eq. 6) "
        "with the default PlannerConfig; `cost_ratio` = cost / heading_astar cost on the same graph. Graph "
        "searches: median of 5 queries. OMPL: medians over seeds of successful runs; success = exact solution "
        "that passed mmnav's dense footprint check. Time to first solution: RRT*/BIT* intermediate-solution "
        "callback, PRM* first time the roadmap connects start and goal (1 ms poll), RRT-Connect its solve time.",
        "",
        "## Scenes",
        "",
        "| scene | vertices | resolution [m] | robot | map+graph build [s] | start | goal |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        lines.append(f"| {c.name} | {c.graph.num_vertices} | {c.graph.resolution:g} | {c.graph.robot.name} | "
                     f"{c.build_s:.1f} | {np.round(c.start, 2).tolist()} | {np.round(c.goal, 2).tolist()} |")
    lines += ["", "## Headline: time for an OMPL planner to come within 5 % of the heading_astar cost", "",
              "Smallest budget (of those run) at which the median cost over the seeds (failures counting as "
              "infinite) is <= 1.05 x the heading_astar cost, and its ratio to heading_astar's own median query "
              "time in the same run. '-' = not reached within the largest budget.", "",
              "| scene | heading_astar query [s] | planner | budget to within 5 % [s] | ratio |",
              "|---|---|---|---|---|"]
    for h in headline:
        ratio = _f(h["ratio"], 3) if math.isfinite(h["ratio"]) else f"> {h['max_budget_s'] / h['heading_astar_time_s']:.3g}"
        lines.append(f"| {h['scene']} | {_f(h['heading_astar_time_s'], 3)} | {h['planner']} | "
                     f"{_f(h['budget_within_5pct_s'])} | {ratio} |")
    lines += ["", "## Per scene, planner and budget", "",
              "| scene | planner | budget [s] | runs | success | collision-free | median time [s] | "
              "median first solution [s] | median cost | cost ratio | turning [rad] | min clearance [m] |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['scene']} | {s['planner']} | {_f(s['budget_s'])} | {s['runs']} | {_f(s['success'], 2)} | "
                     f"{_f(s['collision_free'], 2)} | {_f(s['time_s'])} | {_f(s['time_to_first_s'])} | "
                     f"{_f(s['cost'], 4)} | {_f(s['cost_ratio'], 3)} | {_f(s['total_turning'])} | "
                     f"{_f(s['min_clearance'])} |")
    with open(md_path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    _plot(summary, [c.name for c in cases], png_path)
    return csv_path, md_path, png_path


def _plot(summary: list[dict[str, Any]], scenes: Sequence[str], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(scenes)
    cols = min(3, n)
    rows_ = math.ceil(n / cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(5 * cols, 3.8 * rows_), squeeze=False)
    for ax, sc in zip(axes.ravel(), scenes):
        ss = [s for s in summary if s["scene"] == sc]
        for pl in OMPL_ALGORITHMS:
            pts = sorted((s["budget_s"], s["cost_ratio"]) for s in ss if s["planner"] == pl)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=pl.replace("ompl:", ""))
        for pl, mk in (("heading_astar", "k*"), ("astar", "bs")):
            s = next((s for s in ss if s["planner"] == pl), None)
            if s and math.isfinite(s["cost_ratio"]):
                ax.plot([max(s["time_s"], 1e-4)], [s["cost_ratio"]], mk, ms=10, label=pl)
        ax.axhline(1.0 + WITHIN, color="grey", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlim(1e-4, 10.0)
        ax.set_title(sc)
        ax.set_xlabel("time / budget [s]")
        ax.set_ylabel("median cost / heading_astar cost")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=8)
    fig.suptitle("Cost under evaluate_path against time (graph searches: query time; OMPL: budget)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="heading_astar / astar vs OMPL planners under one cost (issue 6)")
    add_arguments(ap)
    return run_from_args(ap.parse_args(argv))


def add_arguments(ap: Any) -> None:
    ap.add_argument("--quick", action="store_true", help="3 seeds, budgets 0.1 and 1 s (default: 20 seeds, "
                    "budgets 0.1, 1, 5 s)")
    ap.add_argument("--seeds", type=int, default=None, help="number of OMPL seeds (default 20, quick 3)")
    ap.add_argument("--budgets", type=float, nargs="+", default=None, help="OMPL budgets [s]")
    ap.add_argument("--scenes", nargs="+", default=list(SIM_SCENES + ISPRS_SAMPLES),
                    choices=list(SIM_SCENES + ISPRS_SAMPLES), help="scenes (default all)")
    ap.add_argument("--out", default=os.path.join("benchmarks", "results"), help="output directory")
    ap.add_argument("--data-dir", default=None, metavar="DIR",
                    help="folder holding isprs_terrain/samp1[12]-utm.pcd (the repository's tests/data); "
                         "without it the ISPRS scenes are skipped")
    ap.add_argument("--range", type=float, default=0.0,
                    help="[m] RRT*/RRT-Connect extension length (default 0: OMPL's, 20%% of the space extent)")


def run_from_args(args: Any) -> int:
    quick = bool(args.quick)
    seeds = list(range(args.seeds if args.seeds is not None else (3 if quick else 20)))
    budgets = tuple(args.budgets) if args.budgets else (QUICK_BUDGETS if quick else FULL_BUDGETS)
    t0 = time.perf_counter()
    cases, rows = [], []
    data_dir = getattr(args, "data_dir", None)
    for name in args.scenes:
        if name not in SIM_SCENES and not data_dir:
            print(f"[planners] {name}: skipped (no --data-dir given)", flush=True)
            continue
        try:
            case = sim_case(name) if name in SIM_SCENES else isprs_case(name, str(data_dir))
        except Exception as exc:  # report and go on: one scene failing must not hide the others
            print(f"[planners] {name}: skipped ({type(exc).__name__}: {exc})", flush=True)
            continue
        print(f"[planners] {name}: {case.graph.num_vertices} vertices, built in {case.build_s:.1f} s", flush=True)
        cases.append(case)
        rows += run_case(case, seeds, budgets, GRAPH_PLANNERS + OMPL_ALGORITHMS,
                         progress=lambda m: print(f"[planners]   {m}", flush=True),
                         ompl_range=float(getattr(args, "range", 0.0) or 0.0))
    csv_path, md_path, png_path = write_results(rows, args.out, cases, seeds=seeds, budgets=budgets, quick=quick,
                                                wall_s=time.perf_counter() - t0)
    with open(md_path, encoding="utf-8") as fh:
        print(fh.read())
    print(f"wrote {csv_path}, {md_path}, {png_path}")
    return 0
