"""The evaluation protocol of ``mmnav bench``: seed ranges, disjoint tuning/report sets, labelled tables."""

from __future__ import annotations

import csv
import re
import sys
from pathlib import Path

import pytest

from mmnav import cli
from mmnav.sim import bench


@pytest.mark.parametrize(("text", "seeds"), [("0-49", range(0, 50)), ("7", range(7, 8)), (" 3-3 ", range(3, 4)),
                                             ("1000-1049", range(1000, 1050))])
def test_seed_ranges_parse_inclusive(text: str, seeds: range) -> None:
    assert bench.parse_seed_range(text) == seeds


@pytest.mark.parametrize("text", ["", "a-b", "-1", "1-2-3", "9-3", "1.5", "0-", "4 5"])
def test_bad_seed_ranges_raise_naming_the_input(text: str) -> None:
    with pytest.raises(ValueError, match=re.escape(repr(text))):
        bench.parse_seed_range(text)


def test_overlapping_sets_are_refused_naming_both() -> None:
    with pytest.raises(ValueError, match=r"tuning seeds 0-49 and report seeds 40-60 overlap in 10 seed\(s\) \(40-49\)"):
        bench.check_disjoint(range(0, 50), range(40, 61))
    with pytest.raises(ValueError, match="overlap"):
        bench.check_disjoint([5], range(0, 10))
    bench.check_disjoint(range(0, 50), range(1000, 1050))  # disjoint: accepted
    bench.check_disjoint(range(0, 50), range(50, 51))  # adjacent, not overlapping


def test_unknown_bench_scene_raises_naming_it() -> None:
    with pytest.raises(ValueError, match="'hallway'"):
        bench.check_scenes(["doorway", "hallway"])
    with pytest.raises(ValueError, match="'hallway'"):
        bench.run_experiments([0], scenes=["hallway"])
    with pytest.raises(ValueError, match="seeds must not be empty"):
        bench.run_experiments([], scenes=["doorway"])
    bench.check_scenes(bench.BENCH_SCENES)


def _fake_row(scene: str, planner: str, controller: str, seed: int) -> dict:
    return {"scene": scene, "robot": "artaban", "planner": planner, "controller": controller, "seed": seed,
            "status": "success", "success": True, "time_to_goal_s": 10.0 + seed % 3, "path_length_m": 7.0,
            "energy_J": 400.0, "rmse_x_m": 0.03, "rmse_y_m": 0.04, "rmse_z_m": 0.01, "rmse_yaw_rad": 0.02,
            "rmse_roll_rad": 0.01, "rmse_pitch_rad": 0.01, "mode_switches": 2}


@pytest.fixture
def fake_runs(monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    """Replaces the closed loop by one fake row per configuration and seed; records the seed sets run."""
    calls: list[list[int]] = []

    def run(seeds, scenes=bench.GROUND_SCENES, drone=True, config=None, progress=None,  # noqa: ANN001, ANN202
            ablation=False, executor=None, runner=None):
        seeds = list(seeds)
        bench.check_scenes(scenes)
        calls.append(seeds)
        return [_fake_row(sc, pl, ct, s) for sc, _, pl, ct in bench.configurations(scenes, drone, ablation)
                for s in seeds]

    monkeypatch.setattr(bench, "run_experiments", run)
    return calls


def _read_csv(path: str) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_protocol_writes_a_labelled_tuning_table_and_a_report_table(tmp_path: Path, fake_runs: list) -> None:
    out = bench.run_protocol(range(0, 3), range(1000, 1002), str(tmp_path), scenes=["corridor"], drone=False)
    assert fake_runs == [[0, 1, 2], [1000, 1001]]
    tune_csv, tune_md = out["tuning"]
    rep_csv, rep_md = out["report"]
    assert Path(tune_md).name == "sim_experiments_tuning.md" and Path(rep_md).name == "sim_experiments.md"
    tune_text, rep_text = Path(tune_md).read_text(), Path(rep_md).read_text()
    assert tune_text.startswith("# Simulation experiments (MuJoCo closed loop): tuning seeds (not a result)")
    assert "Seeds: 0-2 (tuning seeds (not a result))" in tune_text
    assert rep_text.startswith("# Simulation experiments (MuJoCo closed loop): report seeds")
    assert "Seeds: 1000-1001 (report seeds)" in rep_text and "not a result" not in rep_text
    assert {r["seed_set"] for r in _read_csv(tune_csv)} == {bench.TUNING}
    rep_rows = _read_csv(rep_csv)
    assert {r["seed_set"] for r in rep_rows} == {bench.REPORT}
    assert {int(r["seed"]) for r in rep_rows} == {1000, 1001}
    assert "| corridor | heading_astar | multi | 2 |" in rep_text


def test_protocol_refuses_overlap_before_running_anything(tmp_path: Path, fake_runs: list) -> None:
    with pytest.raises(ValueError, match="overlap"):
        bench.run_protocol(range(0, 10), range(9, 20), str(tmp_path))
    with pytest.raises(ValueError, match="both are empty"):
        bench.run_protocol([], [], str(tmp_path))
    assert fake_runs == [] and not any(tmp_path.iterdir())


def test_bench_command_runs_both_sets(tmp_path: Path, fake_runs: list, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "--tune-seeds", "0-1", "--report-seeds", "1000-1002", "--scenes", "stairs", "bay",
            "--no-drone", "--out", str(tmp_path), "--no-progress"]
    assert cli.main(argv) == 0
    assert fake_runs == [[0, 1], [1000, 1001, 1002]]
    assert (tmp_path / "sim_experiments_tuning.md").exists() and (tmp_path / "sim_experiments.md").exists()
    printed = capsys.readouterr().out
    assert "tuning seeds (not a result)" in printed and "report seeds" in printed
    # the old options still give an unsplit run, labelled as such
    assert cli.main(["bench", "--seeds", "2", "--first-seed", "4", "--no-drone", "--out", str(tmp_path / "u"),
                     "--no-progress"]) == 0
    assert fake_runs[-1] == [4, 5]
    assert bench.UNSPLIT in (tmp_path / "u" / "sim_experiments.md").read_text()


@pytest.mark.parametrize(("argv", "message"), [
    (["bench", "--tune-seeds", "0-49", "--report-seeds", "40-60"], "tuning seeds 0-49 and report seeds 40-60 overlap"),
    (["bench", "--report-seeds", "1049-1000"], "'1049-1000' is empty"),
    (["bench", "--tune-seeds", "0-x"], "'0-x'"),
    (["bench", "--report-seeds", ""], "got ''"),
    (["bench", "--scenes", "hallway", "--report-seeds", "1000"], "'hallway'"),
    (["bench", "--seeds", "5", "--report-seeds", "1000"], "cannot be combined"),
    (["bench", "--seeds", "0"], "--seeds must be >= 1"),
    (["sim", "hallway"], "'hallway'"),
    (["sim", "corridor", "--seed", "-1"], "-1"),
])
def test_bad_bench_and_sim_input_exits_2_with_one_line(argv: list[str], message: str, fake_runs: list,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mmnav {argv[0]}: error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert fake_runs == []


def test_configurations_cover_the_report_pairs_and_the_ablation() -> None:
    pairs = {(pl, ct) for _, _, pl, ct in bench.configurations(["bay"], drone=False)}
    assert pairs == {("heading_astar", "multi"), ("heading_astar", "unicycle"), ("heading_astar", "omni"),
                     ("astar", "multi")}
    abl = {ct for _, _, pl, ct in bench.configurations(["bay"], drone=False, ablation=True)}
    assert {f"multi:{name}" for name in bench.ablation_presets()} <= abl
    presets = bench.ablation_presets()
    assert presets["paper"].footprint_guard is False and presets["paper"].hysteresis == 0.0
    assert presets["previous"].footprint_guard is False and presets["previous"].delta_psi == 0.5
    assert presets["previous"].hysteresis > 0.0


def test_comparison_table_pairs_seeds_where_both_succeeded() -> None:
    rows = []
    for seed, (tm, tu, to) in enumerate([(10.0, 9.0, 20.0), (12.0, None, 18.0), (11.0, 10.0, 19.0)]):
        for ct, t in (("multi", tm), ("unicycle", tu), ("omni", to)):
            rows.append({**_fake_row("bay", "heading_astar", ct, seed), "time_to_goal_s": t,
                         "success": t is not None, "mode_switches": 1, "path_length_m": 4.0})
    (cmp,) = bench.compare_models(rows)
    assert cmp["multi_success"] == 1.0 and cmp["unicycle_success"] == pytest.approx(2 / 3)
    assert cmp["faster_single"] == "unicycle"
    assert cmp["time_ratio_vs_faster"] == pytest.approx(10.5 / 9.5)  # seeds 0 and 2 only
    assert cmp["time_ratio_vs_omni"] == pytest.approx(11.0 / 19.0)
    assert cmp["switches_per_2m"] == pytest.approx(0.5)


def test_merge_tabulates_split_runs_as_one_table(tmp_path: Path, fake_runs: list,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    for scene in ("bay", "slalom"):
        assert cli.main(["bench", "--report-seeds", "1000-1001", "--scenes", scene, "--no-drone", "--out",
                         str(tmp_path / scene), "--no-progress"]) == 0
    parts = [str(tmp_path / sc / "sim_experiments.csv") for sc in ("bay", "slalom")]
    assert cli.main(["bench", "--merge", *parts, "--out", str(tmp_path / "all")]) == 0
    text = (tmp_path / "all" / "sim_experiments.md").read_text()
    assert text.startswith("# Simulation experiments (MuJoCo closed loop): report seeds")
    assert "| bay | heading_astar | multi | 2 |" in text and "| slalom | astar | multi | 2 |" in text
    merged = _read_csv(str(tmp_path / "all" / "sim_experiments.csv"))
    assert len(merged) == sum(len(_read_csv(p)) for p in parts)
    capsys.readouterr()
    assert cli.main(["bench", "--merge", str(tmp_path / "missing.csv")]) == 2
    assert "missing.csv" in capsys.readouterr().err


def test_without_ray_the_ray_executor_names_the_extra(monkeypatch: pytest.MonkeyPatch, fake_runs: list,
                                                      capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from mmnav.sim import executors

    monkeypatch.setitem(sys.modules, "ray", None)  # what an environment without ray gives: ImportError
    with pytest.raises(ImportError, match=re.escape("pip install mmnav[cluster]")):
        executors.RayExecutor(num_cpus=1)
    assert cli.main(["bench", "--executor", "ray", "--seeds", "1", "--no-drone", "--out", str(tmp_path),
                     "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err == "mmnav bench: error: the Ray executor needs the optional package ray: pip install mmnav[cluster]\n"
    assert fake_runs == [] and not any(tmp_path.iterdir())
    # the serial executor, the default, needs no ray
    assert cli.main(["bench", "--seeds", "1", "--no-drone", "--out", str(tmp_path), "--no-progress"]) == 0
    assert fake_runs == [[0]]
