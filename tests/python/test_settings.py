"""Settings from YAML and ``--set``, and the automatic map settings (``TraversabilityConfig.for_cloud``).

Properties: every config loads from YAML through its own checks (the same
message as the constructor); a ``--set`` with an unknown key names the valid
keys and exits 2; the measured spacing matches the true one; ``"auto"``
keeps the defaults exactly on dense scans and scales them with the spacing
of sparse ones.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import mmnav
from mmnav import cli, scenes
from mmnav._spatial import median_spacing
from mmnav.settings import SECTIONS, Settings, valid_keys

CLASSES = [mmnav.TraversabilityConfig, mmnav.GraphConfig, mmnav.PlannerConfig, mmnav.ControllerConfig,
           mmnav.OmplConfig]


def _changed(cls: type) -> dict[str, object]:
    """One field of ``cls`` with a valid non-default value."""
    values = {mmnav.TraversabilityConfig: {"voxel_size": 0.08}, mmnav.GraphConfig: {"collision_decay": 0.7},
              mmnav.PlannerConfig: {"goal_heading_mode": "hard"}, mmnav.ControllerConfig: {"u_max_omni": 0.4},
              mmnav.OmplConfig: {"planner": {"heading_weight": 3.0}, "budget": 0.5}}
    return values[cls]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_config_round_trips_through_yaml(cls: type, tmp_path: Path) -> None:
    import yaml

    changed = _changed(cls)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(changed))
    loaded = cls.from_yaml(path)
    for k, v in changed.items():
        got = getattr(loaded, k)
        assert (dataclasses.asdict(got) | v == dataclasses.asdict(got)) if isinstance(v, dict) else got == v
    path.write_text(yaml.safe_dump(loaded.to_dict()))
    assert cls.from_yaml(path) == loaded


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_yaml_refuses_with_the_constructors_message(cls: type, tmp_path: Path) -> None:
    field = next(f.name for f in dataclasses.fields(cls) if f.type in ("float", float))
    with pytest.raises(ValueError) as direct:
        cls(**{field: "fast"}).validate()
    path = tmp_path / "bad.yaml"
    path.write_text(f"{field}: fast\n")
    with pytest.raises(ValueError) as from_file:
        cls.from_yaml(path)
    assert str(direct.value) in str(from_file.value) and "bad.yaml" in str(from_file.value)
    path.write_text("no_such_field: 1\n")
    with pytest.raises(ValueError, match=r"unknown .* field\(s\) \['no_such_field'\]; valid fields: \["):
        cls.from_yaml(path)
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        cls.from_yaml(tmp_path / "missing.yaml")
    path.write_text("- 1\n")
    with pytest.raises(ValueError, match="YAML mapping"):
        cls.from_yaml(path)


def test_settings_file_sections_and_set_keys(tmp_path: Path) -> None:
    path = tmp_path / "run.yaml"
    path.write_text("map:\n  voxel_size: 0.07\nplanner:\n  heading_weight: 2.5\ncontroller:\n  model: omni\n")
    s = Settings.load(path, ["graph.collision_decay=0.6", "goal_heading_mode=ignore", "heading_weight=1.5"])
    assert s.config("map").voxel_size == 0.07
    assert s.config("graph").collision_decay == 0.6
    assert s.config("planner") == mmnav.PlannerConfig(heading_weight=1.5, goal_heading_mode="ignore")
    assert s.config("controller").model == "omni"
    assert Settings.load(None).config("graph") == mmnav.GraphConfig()
    flat = tmp_path / "flat.yaml"
    flat.write_text("voxel_size: 0.09\n")  # no sections: the map config's fields
    assert Settings.load(flat).config("map").voxel_size == 0.09


@pytest.mark.parametrize(("assignment", "message"), [
    ("bogus=1", r"--set bogus: unknown key; valid keys: map\.height_filter_below, "),
    ("planner.voxel_size=1", r"--set planner\.voxel_size: unknown key"),
    ("num_threads=2", r"ambiguous, it is a field of \['map', 'graph'\]; write map\.num_threads or graph\.num_threads"),
    ("voxel_size=-1", r"--set voxel_size: config\.voxel_size must be >= 0"),
    ("planner.goal_heading_mode=sideways", r"goal_heading_mode must be one of"),
    ("voxel_size", r"--set takes key=value"),
    ("voxel_size=[1", r"--set voxel_size: value '\[1' is not"),
])
def test_bad_set_names_the_key_and_the_problem(assignment: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Settings.load(None, [assignment])


def test_valid_keys_cover_every_field_of_every_section() -> None:
    keys = valid_keys()
    assert len(keys) == sum(len(c.field_names()) for c in SECTIONS.values())
    for key in keys:
        section, name = key.split(".")
        assert name in SECTIONS[section].field_names()


def test_cli_set_with_an_unknown_key_exits_2_naming_the_valid_keys(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    cloud = tmp_path / "c.npy"
    np.save(cloud, scenes.default_scene(seed=0).points)
    assert cli.main(["map", str(cloud), "-o", str(tmp_path / "m.png"), "--set", "voxel=0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "unknown key; valid keys: map.height_filter_below" in err
    assert "planner." not in err  # mmnav map takes only the map settings
    assert cli.main(["map", str(cloud), "-o", str(tmp_path / "m.png"), "--set", "voxel_size=0.08",
                     "--config", "auto"]) == 0


# ---------------------------------------------------------------- spacing and the automatic settings


@pytest.mark.parametrize("seed", range(4))
def test_measured_spacing_matches_the_lattice(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h = float(rng.uniform(0.02, 2.0))
    n = int(rng.integers(60, 300))
    ij = np.stack(np.meshgrid(np.arange(n), np.arange(n)), axis=-1).reshape(-1, 2) * h
    pts = np.column_stack([ij + rng.normal(0.0, 0.01 * h, ij.shape), rng.normal(0.0, 0.01 * h, len(ij))])
    pts += rng.uniform(-1e5, 1e5, 3)
    assert median_spacing(pts) == pytest.approx(h, rel=0.05)


def test_spacing_refuses_degenerate_clouds() -> None:
    with pytest.raises(ValueError, match="at least 2 finite points"):
        median_spacing(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="coincide"):
        median_spacing(np.zeros((50, 3)))
    with pytest.raises(ValueError, match="at least 2 finite points"):
        mmnav.TraversabilityConfig.for_cloud(np.zeros((1, 3)), "artaban")


@pytest.mark.parametrize("make", [lambda: scenes.doorway(seed=5).points, lambda: scenes.default_scene(seed=2).points])
def test_auto_keeps_the_defaults_on_dense_scans(make) -> None:
    points = make()
    assert mmnav.TraversabilityConfig.for_cloud(points, "artaban") == mmnav.TraversabilityConfig()
    auto = mmnav.build_map(points, "artaban", "auto")
    default = mmnav.build_map(points, "artaban")
    np.testing.assert_array_equal(auto.labels, default.labels)


@pytest.mark.parametrize("scale", [10.0, 40.0])
def test_auto_scales_with_the_spacing_of_a_sparse_cloud(scale: float) -> None:
    """A cloud scaled up k-fold has k-fold spacing: the derived lengths follow it.

    The surface stays within 0.6 deg of level, so that neighbouring cells of
    several metres differ by less than the robot's step (the step check
    compares raw cell elevations, see docs/traversability.md)."""
    rng = np.random.default_rng(int(scale))
    xy = rng.uniform(0.0, 30.0, (20000, 2))
    pts = np.column_stack([xy, 0.01 * np.sin(xy[:, 0])]) * scale  # slopes <= 0.6 deg
    s = median_spacing(pts)
    c = mmnav.TraversabilityConfig.for_cloud(pts, "artaban")
    d = mmnav.TraversabilityConfig()
    assert c.grid_resolution == pytest.approx(max(d.grid_resolution, 1.25 * s))
    assert c.normal_radius == pytest.approx(4.5 * s) and c.cluster_tolerance == pytest.approx(4.5 * s)
    assert c.slope_fit_radius == pytest.approx(1.5 * c.grid_resolution)
    assert c.voxel_size == 0.0
    assert c.max_roughness <= max(d.max_roughness, 0.5 * mmnav.RobotProfile.builtin("artaban").max_step) + 1e-12
    assert mmnav.TraversabilityConfig.for_cloud(pts, "artaban", max_roughness=0.2).max_roughness == 0.2
    m = mmnav.build_map(pts, "artaban", c)  # a gentle surface: free almost everywhere
    assert np.mean(m.labels == mmnav.FREE) > 0.95
    with pytest.raises(ValueError, match=r"unknown TraversabilityConfig field\(s\) \['voxel'\]"):
        mmnav.TraversabilityConfig.for_cloud(pts, "artaban", voxel=1.0)
