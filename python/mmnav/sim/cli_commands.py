"""The ``demo``, ``sim``, ``plan`` and ``bench`` subcommands of the ``mmnav`` CLI.

:func:`add_commands` adds them to an ``argparse`` subparsers object; each
sets ``func`` to a handler ``(args) -> int`` (the exit status).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Any

QUICK_LIDAR: dict[str, Any] = {"num_azimuth": 360, "num_ground_beams": 64, "num_upper_beams": 24}


def _robot(name: str) -> Any:
    from ..robot import as_robot

    return as_robot(name)


def _config(quick: bool) -> Any:
    from . import harness, lidar

    return harness.SimConfig(lidar=lidar.LidarConfig(**QUICK_LIDAR)) if quick else harness.SimConfig()


def _print_summary(result: Any, written: list[str], wall: float) -> None:
    print(f"{result.scene} seed {result.seed}: {result.robot}, {result.planner} + {result.controller}: "
          f"{result.status}")
    if result.log is not None:
        print(f"  time to goal {result.time_to_goal:.2f} s, path {result.path_length:.2f} m, "
              f"RMSE xyz {' '.join(f'{v:.3f}' for v in result.position_rmse)} m, "
              f"mode switches {result.mode_switches}, energy {result.energy:.0f} J, "
              f"min clearance {result.min_clearance:.3f} m, real-time factor {result.real_time_factor:.1f}x")
    if result.sensing == "online":
        print(f"  online: {result.scans} scans, {result.replans} replans ({', '.join(result.replan_reasons) or '-'}), "
              f"stale {result.stale_distance:.2f} m")
    print("  stages [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in result.stage_times.items())
          + f"; wall {wall:.1f} s")
    if written:
        print(f"  wrote {len(written)} files to {os.path.dirname(written[0]) or '.'}")


def _online_prior(scene: str, seed: int, quick: bool, robot: Any = None) -> Any:
    """The static survey of ``scene`` sized for ``robot`` (of the world before any change) as the
    online map's prior cloud."""
    from . import lidar, scenes

    sc = scenes.make_scene(scene, seed, robot=robot)
    cfg = lidar.LidarConfig(**QUICK_LIDAR, max_range=sc.lidar_max_range) if quick else None
    return lidar.scan_scene(sc, cfg, seed=seed).points


def _simulate(scene: str, robot: Any, planner: str, controller: str, seed: int, out: str, quick: bool,
              progress: bool, figures: bool = True, online: bool = False, prior: bool = True) -> int:
    from . import harness, scenes
    from .progress import ProgressBar

    bar = ProgressBar(enabled=progress)
    t0 = time.perf_counter()
    cloud = _online_prior(scene, seed, quick, robot) if online and prior else None
    sized = scenes.make_scene(scene, seed, robot=robot)  # the scene sized for the robot being run
    result = harness.run(sized, robot, planner=planner, controller=controller, seed=seed, config=_config(quick),
                         progress=bar.stage, sensing="online" if online else "survey", cloud=cloud)
    written = harness.save_run(result, out, figures=figures)
    if figures and result.tmap is not None:
        try:  # the map picture of paper Fig. 2 style, from the map stage's plotting
            from ..plotting import save_map_png
        except ImportError:
            pass
        else:
            written.append(str(save_map_png(result.tmap, os.path.join(out, "map.png"), color="slope",
                                            robot=_robot(robot),
                                            title=f"{scene} (seed {seed}): map from the simulated LiDAR")))
    _print_summary(result, written, time.perf_counter() - t0)
    return 0 if result.success else 1


def demo_sim(ctx: Any) -> None:
    """A stage of ``mmnav demo`` (``mmnav.cli.DemoContext``): the doorway scene
    end to end in MuJoCo with the demo's robot and seed.  Writes the figures,
    ``truth.csv``, ``reference.csv``, ``path.csv`` and ``metrics.json`` into
    ``ctx.out_dir`` and appends its metrics to the demo's report."""
    import importlib.util

    from . import harness, scenes
    from .progress import ProgressBar

    if importlib.util.find_spec("mujoco") is None:
        ctx.report += ["## Closed loop in MuJoCo", "", "Skipped: the optional `mujoco` package is not installed "
                       "(`pip install mmnav[sim]`).", ""]
        return
    bar = ProgressBar()
    result = harness.run(scenes.make_scene("doorway", ctx.seed, robot=ctx.robot), ctx.robot, seed=ctx.seed,
                         progress=bar.stage)
    written = harness.save_run(result, str(ctx.out_dir), figures=True, report=False)
    for w in written:
        ctx.files[os.path.basename(w)] = w
    figs = [w for w in written if w.endswith(".png")]
    ctx.report += [harness.report_markdown(result, figs, level=2)]
    print(f"doorway closed loop: {result.status}, time to goal {result.time_to_goal:.2f} s, "
          f"{result.mode_switches} mode switches, real-time factor {result.real_time_factor:.1f}x")


#: The scene of the demo's online run.
DEMO_ONLINE_SCENE = "unknown_door"


def demo_sim_online(ctx: Any) -> None:
    """A stage of ``mmnav demo``: one online-sensing run of ``unknown_door`` (the
    demo's seed; the reduced LiDAR for the prior survey), seeded by the survey
    of the world before the door was closed.  Writes ``online/`` (the run's
    files) and ``online_moments.png`` (the map and the plan at three moments)
    and appends its metrics to the demo's report."""
    import importlib.util

    from . import figures as figures_mod
    from . import harness, scenes
    from .progress import ProgressBar

    if importlib.util.find_spec("mujoco") is None:
        ctx.report += ["## Online sensing in MuJoCo", "", "Skipped: the optional `mujoco` package is not installed.",
                       ""]
        return
    bar = ProgressBar()
    prior = _online_prior(DEMO_ONLINE_SCENE, ctx.seed, quick=True, robot=ctx.robot)
    result = harness.run(scenes.make_scene(DEMO_ONLINE_SCENE, ctx.seed, robot=ctx.robot), ctx.robot, seed=ctx.seed,
                         progress=bar.stage, sensing="online", cloud=prior)
    out = os.path.join(str(ctx.out_dir), "online")
    written = harness.save_run(result, out, figures=False, report=False)
    fig = figures_mod.save_online_moments(result, os.path.join(str(ctx.out_dir), "online_moments.png"))
    for w in written:
        ctx.files["online/" + os.path.basename(w)] = w
    ctx.files[os.path.basename(fig)] = fig
    ctx.report += [harness.report_markdown(result, [fig], level=2)]
    print(f"{DEMO_ONLINE_SCENE} online: {result.status}, {result.replans} replans, "
          f"stale {result.stale_distance:.2f} m, time to goal {result.time_to_goal:.2f} s")


def cmd_demo(args: argparse.Namespace) -> int:
    return _simulate("doorway", args.robot, "heading_astar", "multi", args.seed, args.out, args.quick,
                     not args.no_progress)


def cmd_sim(args: argparse.Namespace) -> int:
    from . import scenes

    scene_robot = scenes.make_scene(args.scene, args.seed).robot  # ValueError naming a bad scene or seed
    robot = args.robot if args.robot is not None else scene_robot
    tag = "_online" if args.online else ""
    out = args.out or os.path.join("out", "sim", f"{args.scene}_{args.planner}_{args.controller}{tag}_s{args.seed}")
    if args.no_prior and not args.online:
        raise ValueError("--no-prior needs --online")
    return _simulate(args.scene, _robot(robot), args.planner, args.controller,
                     args.seed, out, args.quick, not args.no_progress, figures=not args.no_figures,
                     online=args.online, prior=not args.no_prior)


def _plan_on_cloud(args: argparse.Namespace, bar: Any) -> tuple[Any, Any, Any, Any, Any]:
    """Load, map, graph and plan for ``mmnav plan``: (robot, settings, map, graph, plan)."""
    import numpy as np

    import mmnav

    from .. import settings

    robot = _robot(args.robot)
    chosen = settings.from_args(args)
    bar(0.0, "load")
    cloud = mmnav.load_cloud(args.cloud, topic=args.topic, index=args.index)
    bar(0.1, "map")
    tmap = mmnav.build_map(cloud, robot, chosen.map_config(cloud, robot))
    bar(0.5, "graph")
    graph = mmnav.build_graph(tmap, robot, chosen.config("graph"))
    bar(0.8, "plan")
    pcfg = chosen.config("planner")
    start, goal = np.array(args.start, dtype=np.float64), np.array(args.goal, dtype=np.float64)
    if args.planner.startswith("ompl:"):
        plan = mmnav.plan(graph, start, goal, start_heading=args.start_heading, goal_heading=args.goal_heading,
                          algorithm=args.planner, config=mmnav.OmplConfig(planner=pcfg))
    else:
        plan, graph = mmnav.plan_refined(tmap, robot, graph, start, goal, start_heading=args.start_heading,
                                         goal_heading=args.goal_heading, algorithm=args.planner, config=pcfg)
    return robot, chosen, tmap, graph, plan


def _plan_figure(args: argparse.Namespace, robot: Any, tmap: Any, plan: Any, traj: Any, fig_path: str,
                 controller: str) -> None:
    import numpy as np

    from . import figures, harness

    result = harness.SimResult(scene=os.path.basename(args.cloud), robot=robot.name, planner=args.planner,
                               controller=controller, seed=0, status=str(plan.status), success=True,
                               time_to_goal=math.nan, path_length=0.0, travelled_length=0.0, goal_error=math.nan,
                               position_rmse=np.full(3, np.nan), orientation_rmse=np.full(3, np.nan),
                               mode_switches=0, energy=0.0, min_clearance=math.nan, contact_time=0.0,
                               stage_times={}, sim_time=0.0, real_time_factor=math.nan, plan=plan, tmap=tmap)
    fig = figures.plot_topdown(result)
    ax = fig.axes[0]
    ax.plot(traj.position[:, 0], traj.position[:, 1], color="tab:blue", lw=1.5, label="trajectory (rollout)")
    ax.plot(args.start[0], args.start[1], "g^", ms=10)
    ax.plot(args.goal[0], args.goal[1], "r*", ms=14)
    ax.set_title(f"{os.path.basename(args.cloud)}: {robot.name}, {args.planner}")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(fig_path, dpi=110)


def cmd_plan(args: argparse.Namespace) -> int:
    import dataclasses

    import numpy as np

    import mmnav

    from .progress import ProgressBar

    bar = ProgressBar(enabled=not args.no_progress)
    robot, chosen, tmap, graph, plan = _plan_on_cloud(args, bar)
    if not plan.found:
        bar(1.0, "no path")
        print(f"no path: status {plan.status}: {plan.message}", file=sys.stderr)
        return 2
    bar(0.9, "trajectory")
    ccfg = chosen.config("controller")
    if args.controller is not None:
        ccfg = dataclasses.replace(ccfg, model=args.controller)
    traj = mmnav.rollout(plan, robot, config=ccfg, dt=0.02, terrain=None if robot.aerial else graph,
                         goal_heading=args.goal_heading)
    out = args.output
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    path = np.asarray(plan.path)
    np.savetxt(out, np.column_stack([path, np.asarray(plan.headings)]), delimiter=",",
               header="x_m,y_m,z_m,heading_rad", comments="", fmt="%.6f")
    stem = os.path.splitext(out)[0]
    traj.to_csv(stem + "_trajectory.csv")
    fig_path = args.figure or stem + ".png"
    _plan_figure(args, robot, tmap, plan, traj, fig_path, ccfg.model)
    bar(1.0, "done")
    print(f"path: {len(path)} points, {plan.length:.2f} m -> "
          f"{out}; trajectory {traj.duration:.2f} s -> {stem}_trajectory.csv; picture -> {fig_path}")
    return 0


def _bench_config(args: argparse.Namespace) -> Any:
    config = _config(args.quick)
    if args.lookahead is not None:
        if args.lookahead < 0:
            raise ValueError(f"--lookahead must be >= 0 [m], got {args.lookahead}")
        config.lookahead_distance = args.lookahead if args.lookahead > 0 else None
    return config


def _bench_seed_sets(args: argparse.Namespace) -> tuple[list[int], list[int], list[int]]:
    """(tuning, report, unsplit) seeds from the options; bad or overlapping ranges raise ValueError."""
    from . import bench

    split = args.tune_seeds is not None or args.report_seeds is not None
    if split and (args.seeds is not None or args.first_seed is not None):
        raise ValueError("--seeds/--first-seed cannot be combined with --tune-seeds/--report-seeds")
    if split:
        tune = list(bench.parse_seed_range(args.tune_seeds)) if args.tune_seeds is not None else []
        report = list(bench.parse_seed_range(args.report_seeds)) if args.report_seeds is not None else []
        bench.check_disjoint(tune, report)
        return tune, report, []
    n = 5 if args.seeds is None else args.seeds
    first = 0 if args.first_seed is None else args.first_seed
    if n < 1 or first < 0:
        raise ValueError(f"--seeds must be >= 1 and --first-seed >= 0, got --seeds {n} --first-seed {first}")
    return [], [], list(range(first, first + n))


def cmd_bench(args: argparse.Namespace) -> int:
    if getattr(args, "planners", False):  # the OMPL planner benchmark (mmnav/sim/planner_bench.py)
        from . import planner_bench

        return planner_bench.run_from_args(argparse.Namespace(
            quick=args.quick, seeds=None, budgets=None, out=args.out, range=0.0, data_dir=args.data_dir,
            scenes=list(planner_bench.SIM_SCENES + planner_bench.ISPRS_SAMPLES)))
    from . import bench

    if args.merge:
        return _bench_merge(args)
    bench.check_scenes(args.scenes)
    seed_sets = _bench_seed_sets(args)
    config = _bench_config(args)
    try:
        executor = _bench_executor(args)
    except (ImportError, ConnectionError) as exc:
        print(f"mmnav bench: error: {exc}", file=sys.stderr)
        return 2
    try:
        with executor:
            written = _bench_run(args, seed_sets, config, executor)
    except KeyboardInterrupt:
        print("mmnav bench: interrupted", file=sys.stderr)
        return 130
    for csv_path, md_path in written:
        with open(md_path, encoding="utf-8") as fh:
            print(fh.read())
        print(f"wrote {csv_path} and {md_path}")
    return 0


def _bench_executor(args: argparse.Namespace) -> Any:
    """The executor of ``--executor``/``--address``/``--num-cpus`` (ValueError for a bad combination,
    ImportError without Ray, ConnectionError when the cluster does not answer)."""
    from .executors import make_executor

    if args.num_cpus is not None and args.num_cpus < 1:
        raise ValueError(f"--num-cpus must be >= 1, got {args.num_cpus}")
    return make_executor(args.executor, address=args.address, num_cpus=args.num_cpus)


def _bench_run(args: argparse.Namespace, seed_sets: tuple[list[int], list[int], list[int]], config: Any,
               executor: Any) -> list[tuple[str, str]]:
    """Run the seed sets of ``mmnav bench`` on ``executor``; the (csv, md) paths written."""
    from . import bench
    from .progress import ProgressBar

    tune, report, unsplit = seed_sets
    bar = ProgressBar(enabled=not args.no_progress)
    note = ("L_d = the controller's default" if config.lookahead_distance is None
            else f"L_d = {config.lookahead_distance} m")
    kwargs = dict(scenes=args.scenes, drone=not args.no_drone, config=config, progress=bar, ablation=args.ablation,
                  executor=executor)
    if args.robot != "artaban" or args.controllers is not None:
        kwargs.update(robot=args.robot, controllers=args.controllers)
    if unsplit:
        t0 = time.perf_counter()
        rows = bench.run_experiments(unsplit, **kwargs)
        return [bench.write_results(rows, args.out, stem=args.stem, seeds=unsplit,
                                    wall_s=time.perf_counter() - t0, note=note)]
    return list(bench.run_protocol(tune, report, args.out, stem=args.stem, note=note, **kwargs).values())


def _bench_merge(args: argparse.Namespace) -> int:
    """``mmnav bench --merge A.csv B.csv``: one table from runs split across processes or machines."""
    from . import bench

    for path in args.merge:
        if not os.path.isfile(path):
            raise FileNotFoundError(f"--merge: no such file {path!r}")
    rows, label = bench.read_rows(args.merge)
    seeds = sorted({int(r["seed"]) for r in rows})
    stem = args.stem + ("_tuning" if label == bench.TUNING else "")
    csv_path, md_path = bench.write_results(rows, args.out, stem=stem, seeds=seeds, seed_set=label)
    with open(md_path, encoding="utf-8") as fh:
        print(fh.read())
    print(f"wrote {csv_path} and {md_path}")
    return 0


UNITS = "Units: metres, seconds, radians; frames ENU (x east/forward, y north/left, z up)."


def _common(p: argparse.ArgumentParser, out_default: str | None) -> None:
    p.add_argument("--seed", type=int, default=0, help="scene layout and LiDAR noise seed (default 0)")
    p.add_argument("--out", default=out_default, help=f"output directory (default {out_default or 'per run'})")
    p.add_argument("--quick", action="store_true",
                   help="reduced LiDAR resolution (360 azimuth samples, 88 beams) for CI; the same full chain")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_demo_arguments(p: argparse.ArgumentParser) -> None:
    _common(p, os.path.join("out", "demo"))
    p.add_argument("--robot", default="artaban", help="built-in profile name (default artaban)")


def add_sim_arguments(p: argparse.ArgumentParser) -> None:
    from . import harness, scenes

    p.add_argument("scene", metavar="SCENE", help=f"scene name: one of {', '.join(scenes.SCENE_NAMES)}")
    p.add_argument("--robot", default=None,
                   help="built-in profile name or a YAML profile path (default: the scene's robot)")
    p.add_argument("--planner", choices=harness.PLANNERS, default="heading_astar",
                   help="search (default heading_astar)")
    p.add_argument("--controller", choices=harness.CONTROLLERS, default="multi",
                   help="pure pursuit model: multi (Eq. 18 switching) or a forced baseline (default multi)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--online", action="store_true",
                   help="online sensing: the onboard LiDAR maps at 10 Hz while the robot drives and the plan is "
                        "replanned; the map is seeded with the static survey (taken before any change)")
    p.add_argument("--no-prior", action="store_true",
                   help="with --online: no prior survey, the map starts from the first onboard scan only")
    _common(p, None)


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    from . import harness

    from .. import settings

    p.add_argument("cloud", help="point cloud [m]: .pcd, .ply, .npy, .xyz, .txt, .csv, .las, .laz, a ROS bag "
                   "(.bag, .mcap or a ROS 2 bag folder)")
    p.add_argument("--topic", default=None, help="bag topic of sensor_msgs/PointCloud2 (default: the only one)")
    p.add_argument("--index", type=int, default=None,
                   help="bag: take only this message of the topic (negative counts from the end; "
                   "default: merge all of them, which must share one frame)")
    p.add_argument("--start", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"), help="start [m]")
    p.add_argument("--goal", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"), help="goal [m]")
    p.add_argument("--start-heading", type=float, default=None, help="start heading [rad] in (-pi, pi]")
    p.add_argument("--goal-heading", type=float, default=None, help="goal heading [rad] in (-pi, pi]")
    p.add_argument("--robot", default="artaban", help="built-in profile name or YAML profile path")
    p.add_argument("--planner", choices=harness.PLANNERS, default="heading_astar", help="search")
    p.add_argument("--controller", choices=harness.CONTROLLERS, default=None,
                   help="model for the trajectory (default: controller.model of the settings, multi)")
    settings.add_arguments(p)
    p.add_argument("-o", "--output", default="path.csv", help="path CSV (default path.csv)")
    p.add_argument("--figure", default=None, help="picture path (default <output stem>.png)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_bench_arguments(p: argparse.ArgumentParser) -> None:
    from . import bench, harness

    p.add_argument("--tune-seeds", default=None, metavar="A-B",
                   help="tuning seeds, e.g. 0-49: run and written to <stem>_tuning.{csv,md}, labelled "
                        "'tuning seeds (not a result)'")
    p.add_argument("--report-seeds", default=None, metavar="A-B",
                   help="report seeds, e.g. 1000-1049, disjoint from --tune-seeds: the result table "
                        "<stem>.{csv,md}")
    p.add_argument("--seeds", type=int, default=None,
                   help="without --tune-seeds/--report-seeds: number of seeds (default 5), an unsplit run")
    p.add_argument("--first-seed", type=int, default=None, help="with --seeds: first seed (default 0)")
    p.add_argument("--scenes", nargs="+", default=list(bench.GROUND_SCENES), metavar="SCENE",
                   help=f"quadruped scenes, any of {', '.join(bench.BENCH_SCENES)} (default doorway terrain)")
    p.add_argument("--no-drone", action="store_true", help="skip the drone scene")
    p.add_argument("--robot", default="artaban",
                   help="built-in ground robot of the quadruped scenes, each built sized for it (default artaban)")
    p.add_argument("--controllers", nargs="+", default=None, choices=harness.CONTROLLERS, metavar="CONTROLLER",
                   help="heading_astar with these controllers only, no astar row (default: heading_astar x "
                        "multi, unicycle, omni and astar x multi)")
    p.add_argument("--out", default=os.path.join("benchmarks", "results"), help="output directory")
    p.add_argument("--quick", action="store_true", help="reduced LiDAR resolution (same full chain)")
    p.add_argument("--lookahead", type=float, default=None, metavar="L_D",
                   help="pure pursuit lookahead L_d [m] for every run (default and 0: the controller's own "
                        "default, 0.6 m)")
    p.add_argument("--stem", default="sim_experiments", help="output file stem (default sim_experiments)")
    p.add_argument("--ablation", action="store_true",
                   help="also run heading_astar x multi under the presets of mmnav.sim.bench.ablation_presets "
                        "(paper: Eq. 18 exactly; no_guard: the default without the footprint guard)")
    p.add_argument("--merge", nargs="+", default=None, metavar="CSV",
                   help="instead of running: tabulate the rows of these <stem>.csv files (one seed set, e.g. "
                        "scenes run in separate processes) into <out>/<stem>.{csv,md}")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--executor", choices=("serial", "ray"), default="serial",
                   help="serial (default): every run in this process; ray: each scene and seed as a Ray task "
                        "(pip install mmnav[cluster]), the same table run by run")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="with --executor ray: join the Ray cluster whose head listens there (default: start a "
                        "local instance)")
    p.add_argument("--num-cpus", type=int, default=None, metavar="N",
                   help="with --executor ray and no --address: CPUs of the local instance (default: all)")
    p.add_argument("--planners", action="store_true",
                   help="instead: the planner benchmark (heading_astar/astar vs OMPL under evaluate_path; "
                        "mmnav.sim.planner_bench, docs/ompl.md) with --out and --quick; writes planners.csv/.md/.png")
    p.add_argument("--data-dir", default=None, metavar="DIR",
                   help="with --planners: folder holding isprs_terrain/samp1[12]-utm.pcd (the repository's "
                        "tests/data); without it the ISPRS scenes are skipped")


#: (name, one-line help, description, add_arguments, run) of each subcommand.
COMMANDS = (
    ("demo", "run the doorway scene end to end in MuJoCo and write out/demo/",
     "The paper's quadruped scenario: simulated LiDAR survey -> traversability map -> graph -> heading-aware "
     "A* -> multi-model pure pursuit at 50 Hz -> MuJoCo quadruped proxy. Writes figures, truth/reference/path "
     "CSVs and report.md with the metrics. Exit status 0 when the run succeeds. " + UNITS,
     add_demo_arguments, cmd_demo),
    ("sim", "run one scene with one planner and controller in MuJoCo",
     "Closed-loop simulation of one scene. Exit status 0 on success (goal within tolerance, no obstacle "
     "contact), 1 otherwise. " + UNITS, add_sim_arguments, cmd_sim),
    ("plan", "plan on your own point cloud; writes the path, the trajectory and a picture",
     "Load CLOUD, build the map and graph, plan from --start to --goal and write the path CSV "
     "(x_m,y_m,z_m,heading_rad), the 50 Hz kinematic trajectory (<output stem>_trajectory.csv) and a top-down "
     "picture. Exit status 2 when no path exists. " + UNITS, add_plan_arguments, cmd_plan),
    ("bench", "the simulation experiments over seeds, planners and controllers",
     "doorway and terrain (or --scenes) with the quadruped over seeds x {heading_astar, astar} x {multi, "
     "unicycle, omni}, plus the drone scene. With --tune-seeds A-B --report-seeds C-D (disjoint) it runs both "
     "sets and writes <out>/sim_experiments_tuning.{csv,md} (tuning seeds, not a result) and "
     "<out>/sim_experiments.{csv,md} (report seeds). Exit status 2 for an unknown scene or an empty, malformed "
     "or overlapping seed range. --executor ray runs each scene and seed as a Ray task (a local instance, or the "
     "cluster at --address) with the same table; exit status 2 without Ray or when the address does not answer, "
     "130 on Ctrl-C. " + UNITS, add_bench_arguments, cmd_bench),
)


def add_commands(subparsers: Any) -> None:
    """Register ``demo``, ``sim``, ``plan`` and ``bench`` on ``subparsers``
    (each sets both ``func`` and ``_run`` to its handler)."""
    for name, help_, description, add_args, run in COMMANDS:
        p = subparsers.add_parser(name, help=help_, description=description)
        add_args(p)
        p.set_defaults(func=run, _run=run)
