"""The ``mmnav`` command line (also ``python -m mmnav``).

Subcommands:

- ``mmnav map CLOUD -o map.png``: build the traversability map of a cloud
  file and draw it from above (paper Fig. 2).
- ``mmnav demo [--out out/demo]``: run the pipeline on the built-in scene
  and write pictures and a ``report.md``.
- ``mmnav sim``, ``mmnav plan``, ``mmnav bench``: from
  :mod:`mmnav.sim.cli_commands` (closed-loop MuJoCo runs, planning on your
  own cloud, the simulation experiments), when that layer imports.

Adding a subcommand: write ``_add_<name>(parser)`` and ``_run_<name>(args) -> int``
and list them in :func:`commands`.  Adding a demo stage: write a function
``(ctx: DemoContext) -> None`` that reads what earlier stages left in ``ctx``,
writes its files under ``ctx.out_dir`` and appends report lines, and list it
in :func:`demo_stages`.

Exit status: 0 on success, 2 for bad input (a missing or unreadable cloud,
a bad option or profile), the error printed as one line without a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import settings

EXIT_OK = 0
EXIT_BAD_INPUT = 2
#: The settings sections ``mmnav map`` takes (``--config``, ``--set``).
MAP_SECTIONS = ("map",)


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, one-line help, argument setup and runner."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None  # longer text for ``mmnav NAME --help`` (default: help)


class InputError(Exception):
    """Bad input found by a command (reported as one line, exit status 2)."""


# ---------------------------------------------------------------- shared options


def _robot_from_arg(value: str) -> Any:
    from .robot import as_robot

    return as_robot(value)


def _add_robot_option(p: argparse.ArgumentParser) -> None:
    from .robot import RobotProfile

    p.add_argument(
        "--robot",
        default="artaban",
        metavar="NAME|YAML",
        help=f"robot profile: a built-in name ({', '.join(RobotProfile.builtin_names())}) or a YAML file "
        "(default: artaban). "
        "Its length/width/height [m], max_step [m] and max_slope set the map's limits.",
    )


# ---------------------------------------------------------------- mmnav map


def _add_map(p: argparse.ArgumentParser) -> None:
    p.add_argument("cloud", help="point cloud: .pcd, .ply, .npy, .xyz, .txt, .csv, .las, .laz, or a ROS bag "
                   "(.bag, .mcap, a ROS 2 bag folder); x y z in metres")
    p.add_argument("--topic", default=None, help="bag topic of sensor_msgs/PointCloud2 (default: the only one)")
    p.add_argument("--index", type=int, default=None,
                   help="bag: take only this message of the topic (default: merge all, which must share one frame)")
    p.add_argument("-o", "--output", default="map.png", help="PNG to write (default: map.png)")
    _add_robot_option(p)
    p.add_argument(
        "--color",
        choices=("slope", "elevation", "cost"),
        default="slope",
        help="colour of free points: slope θ [deg], elevation z [m] or cost (collision + slope terms "
        "of paper Eq. 1, dimensionless); obstacles are red (default: slope)",
    )
    settings.add_arguments(p, MAP_SECTIONS)
    p.add_argument("--dpi", type=int, default=150, help="PNG resolution [dots per inch] (default: 150)")


def _run_map(args: argparse.Namespace) -> int:
    from .io import load_cloud
    from .mapping import build_map
    from .plotting import save_map_png

    robot = _robot_from_arg(args.robot)
    chosen = settings.from_args(args, MAP_SECTIONS)
    points = load_cloud(args.cloud, topic=args.topic, index=args.index)
    m = build_map(points, robot, chosen.map_config(points, robot))
    out = Path(args.output)
    save_map_png(m, out, color=args.color, robot=robot, dpi=args.dpi,
                 title=f"{Path(args.cloud).name}: {robot.name}, coloured by {args.color}")
    n_free = int(np.count_nonzero(m.labels == 0))
    print(f"{args.cloud}: {len(points)} points -> {len(m.points)} mapped ({n_free} free, "
          f"{len(m.points) - n_free} obstacle) in {m.total_time:.3f} s; wrote {out}")
    return EXIT_OK


# ---------------------------------------------------------------- mmnav demo


@dataclass
class DemoContext:
    """What the demo stages share.  Each stage reads what earlier ones set and
    appends its part of the report (markdown lines) to ``report``."""

    out_dir: Path
    seed: int
    robot: Any
    scene: Any = None  # mmnav.scenes.Scene
    map: Any = None  # mmnav.TraversabilityMap
    report: list[str] = field(default_factory=list)
    files: dict[str, Path] = field(default_factory=dict)  # what each stage wrote
    timings: dict[str, float] = field(default_factory=dict)  # [s] wall time per stage


def _demo_map(ctx: DemoContext) -> None:
    """Stage 1: the traversability map of scenes.default_scene() and its picture."""
    from . import scenes
    from .mapping import build_map
    from .plotting import save_map_png

    ctx.scene = scenes.default_scene(seed=ctx.seed)
    ctx.map = m = build_map(ctx.scene.points, ctx.robot)
    ctx.files["map.png"] = save_map_png(m, ctx.out_dir / "map.png", color="slope", robot=ctx.robot,
                                        title=f"demo scene '{ctx.scene.name}' (seed {ctx.seed}): {ctx.robot.name}")
    n_free = int(np.count_nonzero(m.labels == 0))
    sc = ctx.scene
    # Agreement with the scene's truth: scene points take the label of the nearest map point.
    from ._spatial import nearest_neighbor

    _, nearest = nearest_neighbor(sc.points, m.points, 0.1)
    labels = np.where(nearest >= 0, m.labels[np.maximum(nearest, 0)], -1)
    r = ctx.robot.circumscribed_radius
    floor = sc.part == scenes.Part.FLOOR
    far = floor & (sc.distance_to_obstacles_xy(sc.points, max_distance=r + 0.1) > r + 0.015)
    truth_obstacle = sc.truth_obstacle & (sc.part != scenes.Part.OUTLIER)
    ctx.report += [
        "## Traversability map",
        "",
        f"Scene `{sc.name}` (seed {ctx.seed}): {len(sc)} points, door width {sc.params['door_width']:.2f} m, "
        f"z noise {sc.params['noise_std']:.3f} m, {int((sc.part == 9).sum())} outliers. Robot `{ctx.robot.name}`.",
        "",
        f"- mapped points: {len(m.points)} ({n_free} free, {len(m.points) - n_free} obstacle); "
        f"{m.num_nonfinite_dropped} non-finite, {m.num_height_filtered} height-filtered and "
        f"{m.num_outliers_dropped} isolated points dropped",
        f"- grid: {m.grid.nx} x {m.grid.ny} cells of {m.grid.resolution} m, {m.grid.num_levels} levels",
        f"- build_map total: {m.total_time * 1e3:.1f} ms",
        f"- against the scene's truth: {np.mean(labels[far] == 0):.2%} of floor points farther than r_robot = "
        f"{r:.3f} m from obstacles are free; {np.mean(labels[truth_obstacle] == 1):.2%} of obstacle points "
        f"(walls, boxes) are obstacles",
        "",
        "| stage | time [ms] |",
        "|---|---:|",
        *[f"| {k} | {v * 1e3:.2f} |" for k, v in m.timings.items()],
        "",
        "![map](map.png)",
        "",
    ]


def demo_stages() -> tuple[Callable[[DemoContext], None], ...]:
    """The demo's stages, in order: the map picture, then (when the simulation
    layer imports) the doorway scene end to end in MuJoCo and one online-sensing
    run (``unknown_door``, replanning while it drives)."""
    try:
        from .sim.cli_commands import demo_sim, demo_sim_online
    except ImportError:  # the simulation layer is optional
        return (_demo_map,)
    return (_demo_map, demo_sim, demo_sim_online)


def _add_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/demo", help="output directory (default: out/demo), created if missing")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default: 0); same seed, same output")
    _add_robot_option(p)


def _run_demo(args: argparse.Namespace) -> int:
    ctx = DemoContext(out_dir=Path(args.out), seed=args.seed, robot=_robot_from_arg(args.robot))
    ctx.out_dir.mkdir(parents=True, exist_ok=True)
    for stage in demo_stages():
        t0 = time.perf_counter()
        stage(ctx)
        ctx.timings[stage.__name__.removeprefix("_demo_")] = time.perf_counter() - t0
    lines = [
        "# mmnav demo",
        "",
        "Stages: " + ", ".join(f"{k} ({v:.2f} s)" for k, v in ctx.timings.items()),
        "",
        *ctx.report,
    ]
    report = ctx.out_dir / "report.md"
    report.write_text("\n".join(lines))
    ctx.files["report.md"] = report
    print("wrote " + ", ".join(str(p) for p in ctx.files.values()))
    return EXIT_OK


# ---------------------------------------------------------------- entry point


def _sim_commands() -> tuple[Command, ...]:
    """``sim``, ``plan`` and ``bench`` from :mod:`mmnav.sim.cli_commands` (its
    ``demo`` is not taken: ``mmnav demo`` is the map-stage demo above)."""
    try:
        from .sim import cli_commands
    except ImportError:  # the simulation layer is optional
        return ()
    return tuple(
        Command(name, help_, add_args, run, description)
        for name, help_, description, add_args, run in cli_commands.COMMANDS
        if name != "demo"
    )


def commands() -> tuple[Command, ...]:
    """Every subcommand, in the order ``--help`` lists them."""
    return (
        Command("map", "build a cloud's traversability map and draw it (paper Fig. 2)", _add_map, _run_map),
        Command("demo", "run the pipeline on the built-in scene; writes pictures and report.md", _add_demo, _run_demo),
        *_sim_commands(),
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mmnav",
        description="Global path planning with multi-model switching on non-planar terrain. "
        "Frames: x forward, y left, z up (ENU); units: metres, radians (degrees where labelled).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in commands():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.description or cmd.help)
        cmd.add_arguments(p)
        p.set_defaults(_run=cmd.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (see the module docstring)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args))
    except (FileNotFoundError, ValueError, InputError) as exc:
        print(f"mmnav {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
