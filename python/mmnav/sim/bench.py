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

Execution: the grid is a list of :class:`SceneTask` (one scene and seed with its
planner/controller pairs, :func:`grid_tasks`), run by an executor of
:mod:`mmnav.sim.executors`: in this process (the default) or as Ray tasks.
Each run depends only on its own (scene, seed, planner, controller) key, so
the rows are the same on either.

Evaluation protocol: settings are chosen on *tuning seeds* and results are
reported on disjoint *report seeds* (:func:`parse_seed_range`,
:func:`check_disjoint`, :func:`run_protocol`).  A table from tuning seeds is
labelled ``tuning seeds (not a result)``.
"""

from __future__ import annotations

import csv
import math
import os
import platform
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence, Union

import numpy as np

from . import harness
from .executors import RayExecutor, SerialExecutor, TaskFailure
from .scenes import make_scene

Executor = Union[SerialExecutor, RayExecutor]

GROUND_SCENES = ("doorway", "terrain")
#: Every scene ``--scenes`` may name: the quadruped scenes of :mod:`mmnav.sim.scenes`
#: (the drone scene runs with the quadrotor, see ``drone=``).
BENCH_SCENES = ("doorway", "terrain", "multilevel", "corridor", "slalom", "bay", "stairs", "unknown_door",
                "boxes_dropped")
#: Changed-world scenes: run with heading_astar x multi twice, on the static survey (which predates the
#: change) and with online sensing seeded by that survey (``sensing`` column "survey" / "online").
ONLINE_SCENES = ("unknown_door", "boxes_dropped")

#: Seed-set labels written into the tables and the CSV's ``seed_set`` column.
TUNING = "tuning seeds (not a result)"
REPORT = "report seeds"
UNSPLIT = "seeds not split into tuning and report seeds"


def parse_seed_range(text: str) -> range:
    """The seeds of ``"A-B"`` (A to B inclusive, 0 <= A <= B) or of ``"A"``.

    Raises ValueError naming ``text`` when it is malformed, negative, empty or
    reversed (``"9-3"``)."""
    parts = str(text).strip().split("-")
    if len(parts) not in (1, 2) or not all(p.strip().isdigit() for p in parts):
        raise ValueError(f"seed range must be 'A-B' or 'A' with integers 0 <= A <= B, got {text!r}")
    lo, hi = int(parts[0]), int(parts[-1])
    if hi < lo:
        raise ValueError(f"seed range {text!r} is empty: its end {hi} is before its start {lo}")
    return range(lo, hi + 1)


def format_seeds(seeds: Sequence[int]) -> str:
    """``"0-49"`` for consecutive seeds, else the seeds separated by spaces."""
    seeds = list(seeds)
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return " ".join(str(s) for s in seeds)


def check_disjoint(tune: Sequence[int], report: Sequence[int]) -> None:
    """Raise ValueError naming both sets when a seed is in ``tune`` and ``report``
    (a result must come from seeds that were not used to choose the settings)."""
    common = sorted(set(tune) & set(report))
    if common:
        raise ValueError(f"tuning seeds {format_seeds(tune)} and report seeds {format_seeds(report)} overlap "
                         f"in {len(common)} seed(s) ({format_seeds(common)}); report seeds must be disjoint "
                         "from tuning seeds")


def check_scenes(scenes: Sequence[str]) -> None:
    """Raise ValueError naming the first name not in :data:`BENCH_SCENES`."""
    for name in scenes:
        if name not in BENCH_SCENES:
            raise ValueError(f"bench scene must be one of {list(BENCH_SCENES)}, got {name!r}")


def versions() -> dict[str, str]:
    import matplotlib
    import mujoco

    import mmnav

    return {"mmnav": getattr(mmnav, "__version__", "?"), "mujoco": mujoco.__version__, "numpy": np.__version__,
            "matplotlib": matplotlib.__version__, "python": platform.python_version(),
            "machine": f"{platform.machine()} {os.cpu_count()} cpu"}


def ablation_presets() -> dict[str, Any]:
    """The controller presets that the ablation runs besides the default
    (heading_astar x multi): ``paper`` (:meth:`ControllerConfig.paper`,
    Eq. 18 exactly) and ``previous`` (the default before the footprint
    guard: no guard, δ_ψ = 0.5 rad; docs/controller.md).  Their rows carry
    the controller label ``multi:<name>``."""
    from ..controller import ControllerConfig

    return {"paper": ControllerConfig.paper(), "previous": ControllerConfig(footprint_guard=False, delta_psi=0.5)}


def check_controllers(controllers: Sequence[str] | None) -> None:
    """Raise ValueError naming the first name not in ``harness.CONTROLLERS`` (None: all, accepted)."""
    for name in controllers or ():
        if name not in harness.CONTROLLERS:
            raise ValueError(f"bench controller must be one of {list(harness.CONTROLLERS)}, got {name!r}")


def configurations(scenes: Sequence[str] = GROUND_SCENES, drone: bool = True,
                   ablation: bool = False, robot: str = "artaban",
                   controllers: Sequence[str] | None = None) -> list[tuple[str, str, str, str]]:
    """(scene, robot, planner, controller) tuples of the experiment: per
    quadruped scene heading_astar x {multi, unicycle, omni} and astar x
    multi; with ``ablation`` also heading_astar x ``multi:<preset>`` for each
    of :func:`ablation_presets`.  A scene of :data:`ONLINE_SCENES` has
    heading_astar x multi only (run with both sensings, :func:`run_scene_task`).
    ``robot``: the ground robot of the quadruped scenes (a built-in profile name, e.g. ``go2``; each
    scene is built sized for it).  ``controllers``: heading_astar x these controllers only, no astar
    row (None: the full grid above)."""
    check_controllers(controllers)
    out = []
    for sc in scenes:
        if sc in ONLINE_SCENES:
            out.append((sc, robot, "heading_astar", "multi"))
            continue
        for ct in controllers or harness.CONTROLLERS:
            out.append((sc, robot, "heading_astar", ct))
        if controllers is None:
            out.append((sc, robot, "astar", "multi"))
        if ablation:
            out.extend((sc, robot, "heading_astar", f"multi:{name}") for name in ablation_presets())
    if drone:
        for pl in harness.PLANNERS:
            out.append(("drone", "x3", pl, "multi"))
    return out


def _run_config(config: harness.SimConfig | None, controller: str) -> tuple[str, harness.SimConfig | None]:
    """(controller, SimConfig) of a configuration's controller label (``multi:<preset>`` sets the preset)."""
    import dataclasses

    name, _, preset = controller.partition(":")
    if not preset:
        return name, config
    return name, dataclasses.replace(config or harness.SimConfig(), controller_config=ablation_presets()[preset])


@dataclass(frozen=True)
class SceneTask:
    """One task of the grid: a scene and seed, prepared once (LiDAR, map, graph), and the
    (planner, controller) pairs run on it.  Everything it computes follows from these fields."""

    scene: str
    robot: str
    seed: int
    pairs: tuple[tuple[str, str], ...]
    config: harness.SimConfig | None = None

    @property
    def label(self) -> str:
        return f"{self.scene}/s{self.seed}"


def grid_tasks(seeds: Iterable[int], scenes: Sequence[str] = GROUND_SCENES, drone: bool = True,
               config: harness.SimConfig | None = None, ablation: bool = False, robot: str = "artaban",
               controllers: Sequence[str] | None = None) -> list[SceneTask]:
    """The tasks of :func:`configurations` x ``seeds``, in the order of the table's rows."""
    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds must not be empty")
    check_scenes(scenes)
    groups: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for sc, rb, pl, ct in configurations(scenes, drone, ablation, robot, controllers):
        groups.setdefault((sc, rb), []).append((pl, ct))
    return [SceneTask(sc, rb, seed, tuple(pairs), config) for (sc, rb), pairs in groups.items() for seed in seeds]


def seed_from_key(*key: Any) -> None:
    """Seed Python's and numpy's global generators from ``key`` alone (CRC-32 of its repr), so a run
    does not depend on what its process ran before; the simulation's own generators take ``seed``."""
    import random
    import zlib

    value = zlib.crc32(repr(key).encode("utf-8"))
    random.seed(value)
    np.random.seed(value)


def _error_row(task: SceneTask, planner: str, controller: str, status: str) -> dict[str, Any]:
    return {"scene": task.scene, "robot": task.robot, "planner": planner, "controller": controller,
            "seed": task.seed, "status": status, "success": False}


def run_scene_task(task: SceneTask) -> list[dict[str, Any]]:
    """One metrics dict per pair of ``task``: prepare the scene and seed, then run each pair on it.
    A stage that raises gives ``error:<type>: <message>`` rows (a result, not a crash)."""
    seed_from_key(task.scene, task.robot, task.seed)
    t0 = time.perf_counter()
    try:
        prep = harness.prepare(make_scene(task.scene, task.seed, robot=task.robot), task.robot,
                               seed=task.seed, config=task.config)  # the scene sized for the robot run
    except Exception as exc:  # a stage failing is a result to report, not a reason to stop the table
        return [_error_row(task, pl, ct, f"error:{type(exc).__name__}: {exc}") for pl, ct in task.pairs]
    prep_time = time.perf_counter() - t0
    rows = []
    sensings = harness.SENSING if task.scene in ONLINE_SCENES else ("survey",)
    for pl, ct in task.pairs:
        for sensing in sensings:
            seed_from_key(task.scene, task.seed, pl, ct, *(() if sensing == "survey" else (sensing,)))
            try:
                name, run_config = _run_config(task.config, ct)
                if sensing == "online":
                    res = harness.run(prep.scene, task.robot, planner=pl, controller=name, seed=task.seed,
                                      config=run_config, cloud=prep.cloud, keep=False, sensing="online")
                else:
                    res = harness.run_prepared(prep, planner=pl, controller=name, config=run_config, keep=False)
                row = {**res.metrics(), "controller": ct}
            except Exception as exc:
                row = {**_error_row(task, pl, ct, f"error:{type(exc).__name__}: {exc}"), "sensing": sensing}
            row["prepare_s"] = prep_time
            rows.append(row)
    return rows


def crashed_rows(task: SceneTask, failure: "TaskFailure") -> list[dict[str, Any]]:
    """The rows of a task that crashed on every attempt: status ``crashed:<reason> (<n> attempts)``,
    so the table's runs and failures columns show them."""
    status = f"crashed:{failure.reason} ({failure.attempts} attempts)"
    return [_error_row(task, pl, ct, status) for pl, ct in task.pairs]


def run_experiments(seeds: Iterable[int], scenes: Sequence[str] = GROUND_SCENES, drone: bool = True,
                    config: harness.SimConfig | None = None,
                    progress: Callable[[float, str], None] | None = None,
                    ablation: bool = False, executor: Executor | None = None,
                    runner: Callable[[SceneTask], list[dict[str, Any]]] = run_scene_task, robot: str = "artaban",
                    controllers: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Every configuration (:func:`configurations`) on every seed; one metrics dict per run, in the
    order of :func:`grid_tasks` whatever the executor.  ``executor``: a
    :class:`~mmnav.sim.executors.SerialExecutor` (default) or
    :class:`~mmnav.sim.executors.RayExecutor`; the rows are the same run by run (timings aside).
    ``runner``: the function run per task (default :func:`run_scene_task`; a replacement must be
    importable or picklable by value on the executor's workers, e.g. to inject crashes in tests).
    ``robot``, ``controllers``: of :func:`configurations`."""
    tasks = grid_tasks(seeds, scenes, drone, config, ablation, robot, controllers)
    results = (executor or SerialExecutor()).map(runner, tasks, progress=progress)
    rows: list[dict[str, Any]] = []
    for task, result in zip(tasks, results):
        rows.extend(crashed_rows(task, result) if isinstance(result, TaskFailure) else result)
    return rows


def _median(values: list[float | None]) -> float:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scene, planner, controller): success rate and medians."""
    keys: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        keys.setdefault((r["scene"], r["planner"], r["controller"], r.get("sensing") or "survey"), []).append(r)
    out = []
    for (sc, pl, ct, sensing), rs in keys.items():
        ok = [r for r in rs if r.get("success")]
        out.append({
            "scene": sc, "planner": pl, "controller": ct, "sensing": sensing, "runs": len(rs),
            "success_rate": _rate(rs),
            "contact_runs": sum(1 for r in rs if (r.get("contact_s") or 0.0) > 0.0),
            "replans": _median([r.get("replans") for r in rs if sensing == "online"]),
            "stale_m": _median([r.get("stale_distance_m") for r in rs if sensing == "online"]),
            "replan_ms": _median([1e3 * r["replan_time_median_s"] for r in rs
                                  if sensing == "online" and r.get("replan_time_median_s") is not None]),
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


def _paired_ratio(rows: list[dict[str, Any]], a: str, b: str) -> float:
    """median time of controller ``a`` / median time of ``b``, over the seeds where both succeeded."""
    ta = {r["seed"]: r["time_to_goal_s"] for r in rows if r["controller"] == a and r.get("success")}
    tb = {r["seed"]: r["time_to_goal_s"] for r in rows if r["controller"] == b and r.get("success")}
    both = sorted(set(ta) & set(tb))
    if not both:
        return math.nan
    return _median([ta[k] for k in both]) / _median([tb[k] for k in both])


def compare_models(rows: list[dict[str, Any]], planner: str = "heading_astar") -> list[dict[str, Any]]:
    """Per scene, multi against the single models (issue targets of docs/simulation.md): success rates,
    the faster single model (lower median time over its successes), multi's median time over it on the
    seeds where both succeeded, and multi's mode switches per 2 m of planned path (median)."""
    out = []
    for sc in dict.fromkeys(r["scene"] for r in rows):
        rs = [r for r in rows if r["scene"] == sc and r["planner"] == planner]
        rate = {ct: _rate([r for r in rs if r["controller"] == ct]) for ct in ("multi", "unicycle", "omni")}
        if any(math.isnan(v) for v in rate.values()):
            continue
        med = {ct: _median([r["time_to_goal_s"] for r in rs if r["controller"] == ct and r.get("success")])
               for ct in ("unicycle", "omni")}
        faster = min(med, key=lambda k: med[k] if not math.isnan(med[k]) else math.inf)
        ok = [r for r in rs if r["controller"] == "multi" and r.get("success")]
        out.append({"scene": sc, "multi_success": rate["multi"], "unicycle_success": rate["unicycle"],
                    "omni_success": rate["omni"], "faster_single": faster,
                    "time_ratio_vs_faster": _paired_ratio(rs, "multi", faster),
                    "time_ratio_vs_unicycle": _paired_ratio(rs, "multi", "unicycle"),
                    "time_ratio_vs_omni": _paired_ratio(rs, "multi", "omni"),
                    "switches_per_2m": _median([2.0 * r["mode_switches"] / r["path_length_m"] for r in ok
                                                if r.get("path_length_m")])})
    return out


def _rate(rows: list[dict[str, Any]]) -> float:
    return sum(1 for r in rows if r.get("success")) / len(rows) if rows else math.nan


def _cell(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        return f"{v:.3g}"
    return str(v)


def write_results(rows: list[dict[str, Any]], outdir: str, stem: str = "sim_experiments",
                  seeds: Sequence[int] = (), wall_s: float | None = None, note: str = "",
                  seed_set: str = UNSPLIT) -> tuple[str, str]:
    """``<stem>.csv`` (every run) and ``<stem>.md`` (the summary table), both
    labelled with ``seed_set`` (:data:`TUNING`, :data:`REPORT` or :data:`UNSPLIT`)."""
    rows = [{**r, "seed_set": seed_set} for r in rows]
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
    if any(r["sensing"] == "online" for r in summary):
        cols[3:3] = ["sensing"]
        cols[-1:-1] = ["contact_runs", "replans", "replan_ms", "stale_m"]
    md_path = os.path.join(outdir, f"{stem}.md")
    ver = versions()
    with open(md_path, "w", encoding="utf-8") as fh:
        fh.write(f"# Simulation experiments (MuJoCo closed loop): {seed_set}\n\n")
        fh.write(f"Seeds: {format_seeds(seeds)} ({seed_set}). Versions: "
                 + ", ".join(f"{k} {v}" for k, v in ver.items()) + ".\n")
        if wall_s is not None:
            fh.write(f"Total wall time: {wall_s:.1f} s.\n")
        if note:
            fh.write(f"Pure pursuit: {note}.\n")
        if seed_set == TUNING:
            fh.write("\n**Tuning seeds (not a result).** These seeds were used to choose settings; a result "
                     "comes from the disjoint report seeds (docs/simulation.md, evaluation protocol).\n")
        fh.write("\nSuccess = goal reached within the scene tolerance with no robot/obstacle contact. Times, "
                 "energy and RMSEs are medians over the successful runs; RMSEs are against the kinematic "
                 "reference rollout at equal time stamps.\n\n")
        _write_table(fh, summary, cols)
        comparison = compare_models(rows)
        if comparison:
            fh.write("\n## Multi against the single models (heading_astar)\n\nTime ratios: median time to goal "
                     "of multi over that of the model named, on the seeds where both succeeded. Switches: "
                     "multi's mode switches per 2 m of planned path, median over its successful runs.\n\n")
            _write_table(fh, comparison, list(comparison[0]))
    return csv_path, md_path


def _write_table(fh: Any, rows: list[dict[str, Any]], cols: list[str]) -> None:
    fh.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
    for r in rows:
        fh.write("| " + " | ".join(_cell(r[c]) for c in cols) + " |\n")


def read_rows(csv_paths: Sequence[str]) -> tuple[list[dict[str, Any]], str]:
    """The run rows of CSVs written by :func:`write_results` (e.g. scenes run in separate processes),
    numbers and flags parsed back, and their common seed-set label.  Raises ValueError naming a file
    that is missing a column or mixes seed sets with the others."""
    rows: list[dict[str, Any]] = []
    labels: set[str] = set()
    for path in csv_paths:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = {"scene", "planner", "controller", "seed", "success", "seed_set"} - set(reader.fieldnames or ())
            if missing:
                raise ValueError(f"{path}: not a sim_experiments CSV, missing column(s) {sorted(missing)}")
            for raw in reader:
                rows.append({k: _parse_cell(k, v) for k, v in raw.items()})
                labels.add(raw["seed_set"])
    if len(labels) > 1:
        raise ValueError(f"{list(csv_paths)}: the files mix seed sets {sorted(labels)}; merge one set at a time")
    return rows, labels.pop() if labels else UNSPLIT


def _parse_cell(key: str, value: str) -> Any:
    if value == "":
        return None
    if key == "success":
        return value == "True"
    if key == "seed":
        return int(value)
    if key in ("scene", "robot", "planner", "controller", "status", "seed_set"):
        return value
    try:
        return float(value)
    except ValueError:
        return value


def run_protocol(tune_seeds: Sequence[int], report_seeds: Sequence[int], outdir: str,
                 stem: str = "sim_experiments", **kwargs: Any) -> dict[str, tuple[str, str]]:
    """Run the experiments on the tuning and on the report seeds (either may be
    empty, not both; they must be disjoint) and write ``<stem>_tuning.{csv,md}``
    (labelled :data:`TUNING`) and ``<stem>.{csv,md}`` (:data:`REPORT`).
    ``kwargs``: ``scenes``, ``drone``, ``config``, ``progress``, ``ablation``, ``executor``,
    ``runner``, ``robot``, ``controllers`` of :func:`run_experiments`, ``note`` of :func:`write_results`.
    Returns {"tuning": (csv, md), "report": (csv, md)} for the sets run."""
    check_disjoint(tune_seeds, report_seeds)
    if not tune_seeds and not report_seeds:
        raise ValueError("give tuning seeds, report seeds or both; both are empty")
    check_scenes(kwargs.get("scenes", GROUND_SCENES))
    note = kwargs.pop("note", "")
    out: dict[str, tuple[str, str]] = {}
    for key, seeds, label, name in (("tuning", tune_seeds, TUNING, f"{stem}_tuning"),
                                    ("report", report_seeds, REPORT, stem)):
        if not seeds:
            continue
        t0 = time.perf_counter()
        rows = run_experiments(seeds, **kwargs)
        out[key] = write_results(rows, outdir, stem=name, seeds=seeds, wall_s=time.perf_counter() - t0,
                                 note=note, seed_set=label)
    return out
