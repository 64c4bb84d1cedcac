"""Python-side checks of mmnav.build_map: input validation, config mirroring,
result arrays, timings and the input frame for UTM-sized coordinates.

The scene-level properties (ramps, steps, walls, bridges, ISPRS data) are
tested on mmnav.scenes in their own files and in tests/cpp.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import mmnav
from mmnav import _core
from mmnav.mapping import LAYERS, TraversabilityConfig, build_map

STAGES = [
    "sanitise",
    "recentre",
    "height_filter",
    "downsample",
    "ground_plane",
    "normals",
    "classify_normals",
    "grid",
    "clustering",
    "wall_foot",
    "assemble",
]


def floor_with_box(seed: int = 0, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """4 m x 4 m noisy floor with a 0.6 m tall 1 m box at (1, 1) (sides and top)."""
    rng = np.random.default_rng(seed)
    floor = np.c_[rng.uniform(-2, 2, (16000, 2)), rng.normal(0.0, 0.003, 16000)]
    floor = floor[~((np.abs(floor[:, 0] - 1) < 0.5) & (np.abs(floor[:, 1] - 1) < 0.5))]
    top = np.c_[rng.uniform(0.5, 1.5, (1000, 2)), np.full(1000, 0.6)]
    u, z = rng.uniform(0.5, 1.5, 600), rng.uniform(0.0, 0.6, 600)
    sides = np.vstack([np.c_[np.full(600, 0.5), u, z], np.c_[np.full(600, 1.5), u, z],
                       np.c_[u, np.full(600, 0.5), z], np.c_[u, np.full(600, 1.5), z]])
    return np.vstack([floor, top, sides]) + np.asarray(offset)


@pytest.fixture(scope="module")
def scene() -> np.ndarray:
    return floor_with_box()


@pytest.fixture(scope="module")
def result(scene: np.ndarray) -> mmnav.TraversabilityMap:
    return build_map(scene, "artaban")


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("points", "match"),
    [
        (np.zeros((0, 3)), r"points is empty"),
        (np.zeros((2, 3)), r"only 2 finite point\(s\), a plane fit needs at least 3"),
        (np.full((50, 3), np.nan), r"all 50 points are NaN or Inf"),
        (np.array([[np.inf, 0, 0], [np.nan, 1, 1], [0, 0, 0], [1, 1, 1]]), r"only 2 finite point"),
        (np.zeros((10, 2)), r"points must have shape \(N, 3\), got shape \(10, 2\)"),
        (np.zeros((10, 4)), r"got shape \(10, 4\)"),
        (np.zeros(3), r"got shape \(3,\)"),
        (np.zeros((2, 5, 3)), r"got shape \(2, 5, 3\)"),
        ([], r"got shape \(0,\)"),
        (np.array([["a", "b", "c"]] * 5), r"points must be numeric, got dtype <U1"),
        (np.array([[1, 2, None]] * 5, dtype=object), r"got dtype object"),
        (np.zeros((5, 3), dtype=complex), r"real numbers .* complex128"),
        (np.zeros((5, 3), dtype=bool), r"real numbers .* bool"),
        ([[0, 0, 0], [1, 2]], r"points must be an \(N, 3\) array"),
    ],
)
def test_bad_points_raise_value_error_naming_points(points: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build_map(points, "artaban")


def test_too_sparse_cloud_names_normal_radius() -> None:
    grid = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), -1).reshape(-1, 2)
    with pytest.raises(ValueError, match=r"too sparse for config\.normal_radius = 0\.15 m"):
        build_map(np.c_[grid, np.zeros(100)], "artaban")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("voxel_size", -1.0, "config.voxel_size must be >= 0 [m], got -1"),
        ("grid_resolution", 0.0, "config.grid_resolution must be > 0 [m], got 0"),
        ("normal_radius", -0.1, "config.normal_radius must be > 0 [m], got -0.1"),
        ("max_roughness", math.inf, "config.max_roughness must be > 0 [m], got inf"),
        ("ransac_max_iterations", 0, "config.ransac_max_iterations must be >= 1, got 0"),
        ("height_reference_percentile", 150.0, "config.height_reference_percentile must be in [0, 100] [%], got 150"),
        ("min_obstacle_cluster_size", 0, "config.min_obstacle_cluster_size must be >= 1, got 0"),
        ("min_free_region_area", -1.0, "config.min_free_region_area must be >= 0 [m^2], got -1"),
        ("max_island_area", -0.5, "config.max_island_area must be >= 0 [m^2], got -0.5"),
        ("num_threads", -2, "config.num_threads must be >= 0, got -2"),
    ],
)
def test_bad_config_value_names_field_bound_and_value(scene: np.ndarray, field: str, value: float, message: str) -> None:
    cfg = TraversabilityConfig(**{field: value})
    with pytest.raises(ValueError) as info:
        build_map(scene, "artaban", cfg)
    assert str(info.value) == message
    with pytest.raises(ValueError, match=field):
        cfg.validate()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"voxel_size": 0.2, "normal_radius": 0.15}, r"config\.normal_radius must be > config\.voxel_size \(0\.2 m\)"),
        ({"voxel_size": 0.2, "normal_radius": 0.5, "grid_resolution": 0.1},
         r"config\.voxel_size must be <= config\.grid_resolution \(0\.1 m\)"),
        ({"slope_fit_radius": 0.05}, r"config\.slope_fit_radius must be >= config\.grid_resolution"),
    ],
)
def test_contradictory_config_is_refused(scene: np.ndarray, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build_map(scene, "artaban", TraversabilityConfig(**kwargs))


def test_config_contradicting_the_robot_is_refused(scene: np.ndarray) -> None:
    cfg = TraversabilityConfig(obstacle_normal_tilt=math.radians(20))  # artaban max_slope = 25 deg
    cfg.validate()  # fine on its own ...
    with pytest.raises(ValueError, match=r"config\.obstacle_normal_tilt must be > robot\.max_slope \(0\.436"):
        cfg.validate("artaban")
    with pytest.raises(ValueError, match=r"obstacle_normal_tilt"):
        build_map(scene, "artaban", cfg)


def test_kdtree_search_gives_the_same_map(scene: np.ndarray, result: mmnav.TraversabilityMap) -> None:
    m = build_map(scene, "artaban", TraversabilityConfig(kdtree_search=True))
    np.testing.assert_array_equal(m.points, result.points)
    assert (m.labels == result.labels).mean() >= 0.999
    with pytest.raises(ValueError, match=r"config\.kdtree_search must be true or false, got 1"):
        TraversabilityConfig(kdtree_search=1)  # type: ignore[arg-type]


def test_config_field_types_are_checked() -> None:
    with pytest.raises(ValueError, match=r"config\.voxel_size must be a number, got 'big'"):
        TraversabilityConfig(voxel_size="big")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"config\.ransac_max_iterations must be an integer, got 2\.5"):
        TraversabilityConfig(ransac_max_iterations=2.5)  # type: ignore[arg-type]


def test_bad_robot_and_config_objects(scene: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"unknown built-in robot profile 'spot'"):
        build_map(scene, "spot")
    with pytest.raises(ValueError, match=r"robot must be an mmnav.RobotProfile"):
        build_map(scene, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"config must be an mmnav.TraversabilityConfig"):
        build_map(scene, "artaban", {"voxel_size": 0.1})  # type: ignore[arg-type]


_FLOATS = st.one_of(st.floats(-100, 100, width=32), st.just(math.nan), st.just(math.inf))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    hnp.arrays(dtype=st.sampled_from([np.float64, np.float32]),
               shape=hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=40), elements=_FLOATS)
    | hnp.arrays(dtype=np.int64, shape=hnp.array_shapes(min_dims=1, max_dims=2, min_side=0, max_side=40),
                 elements=st.integers(-10, 10))
    | hnp.arrays(dtype=np.float64, shape=st.tuples(st.integers(0, 400), st.just(3)),
                 elements=st.floats(-5, 5) | st.just(math.nan))
)
def test_any_array_gives_a_map_or_a_value_error(points: np.ndarray) -> None:
    """Never a crash or another exception type, whatever the array."""
    try:
        m = build_map(points, "artaban")
    except ValueError:
        return
    assert m.points.shape[1] == 3 and np.isfinite(m.points).all()
    assert set(np.unique(m.labels)) <= {mmnav.FREE, mmnav.OBSTACLE}


# ---------------------------------------------------------------- config mirror


def test_dataclass_defaults_are_the_cpp_defaults() -> None:
    core = _core.TraversabilityConfig()
    fields = {f.name for f in dataclasses.fields(TraversabilityConfig)}
    cpp_fields = {n for n in dir(core) if not n.startswith("_") and n not in ("validate", "validate_for")}
    assert fields == cpp_fields
    cfg = TraversabilityConfig()
    for name in fields:
        assert getattr(cfg, name) == getattr(core, name), name
    cfg.validate()
    cfg.validate(mmnav.RobotProfile.builtin("artaban"))


# ---------------------------------------------------------------- results


def test_result_arrays_shapes_dtypes_and_views(result: mmnav.TraversabilityMap) -> None:
    n = result.points.shape[0]
    assert n > 1000
    assert result.points.shape == (n, 3) and result.points.dtype == np.float64
    assert result.labels.shape == (n,) and result.labels.dtype == np.uint8
    assert result.normals.shape == (n, 3) and result.normals.dtype == np.float64
    assert result.slope.shape == (n,) and result.slope.dtype == np.float64
    assert result.point_level.shape == (n,)
    assert not result.points.flags.writeable  # a view into the C++ result
    np.testing.assert_allclose(np.linalg.norm(result.normals, axis=1), 1.0, atol=1e-6)
    assert (result.normals[:, 2] >= 0).all()
    np.testing.assert_allclose(result.slope, np.arccos(np.clip(result.normals[:, 2], -1, 1)), atol=1e-9)
    assert len(result.free_points) + len(result.obstacle_points) == n
    assert len(result.free_points) > 0 and len(result.obstacle_points) > 0
    assert result.num_input == len(floor_with_box())
    assert isinstance(result.num_nonfinite_dropped, int) and isinstance(result.num_height_filtered, int)
    plane = result.ground_plane
    assert plane is not None and plane.shape == (4,)
    assert plane[2] > 0.99 and abs(plane[3]) < 0.02  # the floor z = 0


def test_grid_arrays_are_consistent(result: mmnav.TraversabilityMap) -> None:
    g = result.grid
    L = g.num_levels
    assert g.cell_start.shape == (g.nx * g.ny + 1,) and g.cell_start[-1] == L
    for name in ("cell", "elevation", "bottom", "slope", "step", "roughness", "clearance", "num_points", "label"):
        assert getattr(g, name).shape == (L,), name
    assert g.normal.shape == (L, 3)
    assert g.label.dtype == np.uint8
    assert (np.diff(g.cell_start) >= 0).all()
    np.testing.assert_array_equal(np.repeat(np.arange(g.nx * g.ny), np.diff(g.cell_start)), g.cell)
    assert g.num_points.sum() == result.points.shape[0]
    # every point lies in its level's cell, between the level's bottom and top
    lev = result.point_level
    p = result.points
    ix = np.floor((p[:, 0] - g.x0) / g.resolution).astype(int)
    iy = np.floor((p[:, 1] - g.y0) / g.resolution).astype(int)
    np.testing.assert_array_equal(iy * g.nx + ix, g.cell[lev])
    assert (p[:, 2] <= g.elevation[lev] + 1e-6).all() and (p[:, 2] >= g.bottom[lev] - 1e-6).all()
    # points of obstacle levels are obstacles, except floor at the foot of a
    # wall (stage 10: far under its level's top, and counted)
    obstacle_level = g.label[lev] == mmnav.OBSTACLE
    foot = p[:, 2] < g.elevation[lev] - mmnav.RobotProfile.builtin("artaban").max_step
    assert (result.labels[obstacle_level & ~foot] == mmnav.OBSTACLE).all()
    assert np.count_nonzero(result.labels[obstacle_level & foot] == mmnav.FREE) <= result.num_wall_foot_freed


def test_layers_are_images_with_nan_for_empty_cells(result: mmnav.TraversabilityMap) -> None:
    g = result.grid
    counts = g.levels_per_cell
    for name in LAYERS:
        for level in ("top", "bottom"):
            img = result.layer(name, level)
            assert img.shape == (g.ny, g.nx) and img.dtype == np.float64
            assert np.array_equal(np.isnan(img), counts == 0) or name == "clearance"
    top = result.layer("elevation")
    c = g.cell_index(-1.0, -1.0)
    iy, ix = divmod(c, g.nx)
    assert top[iy, ix] == g.elevation[g.cell_start[c + 1] - 1]
    assert abs(np.nanmax(top) - 0.6) < 0.02  # the box top
    with pytest.raises(ValueError, match=r"layer name must be one of"):
        result.layer("height")
    with pytest.raises(ValueError, match=r"level must be 'top' or 'bottom'"):
        result.layer("slope", "middle")  # type: ignore[arg-type]


def test_timings_cover_every_stage_in_order(result: mmnav.TraversabilityMap) -> None:
    assert list(result.timings) == STAGES
    assert all(t >= 0 for t in result.timings.values())
    assert result.total_time == pytest.approx(sum(result.timings.values()))


def test_labels_make_sense_on_the_box_scene(result: mmnav.TraversabilityMap) -> None:
    p, lab = result.points, result.labels
    far = (np.maximum(np.abs(p[:, 0] - 1), np.abs(p[:, 1] - 1)) > 0.5 + 0.51) & (np.abs(p).max(axis=1) < 1.9)
    assert (lab[far] == mmnav.FREE).mean() >= 0.99
    sides = (p[:, 2] > 0.05) & (p[:, 2] < 0.55)
    assert (lab[sides] == mmnav.OBSTACLE).mean() >= 0.99


def test_input_dtype_and_layout_do_not_change_the_result(scene: np.ndarray, result: mmnav.TraversabilityMap) -> None:
    fortran = np.asfortranarray(scene)
    strided = np.repeat(scene, 2, axis=0)[::2]
    listed = scene.tolist()
    for variant in (fortran, strided, listed):
        m = build_map(variant, "artaban")
        np.testing.assert_array_equal(m.labels, result.labels)
    ints = build_map((scene * 1000).astype(np.int64), "artaban",
                     TraversabilityConfig(voxel_size=50, normal_radius=150, grid_resolution=100,
                                          slope_fit_radius=250, cluster_tolerance=150, max_roughness=50,
                                          ransac_distance_threshold=50, height_filter_cell_size=10000))
    assert ints.points.shape[0] > 0  # millimetre integers are accepted (and converted)


def test_utm_coordinates_come_back_in_the_input_frame() -> None:
    offset = np.array([512_345.678, 5_403_210.987, 250.0])
    local = floor_with_box(seed=3)
    utm = local + offset
    cfg = TraversabilityConfig(voxel_size=0.0)
    a = build_map(local, "artaban", cfg)
    b = build_map(utm, "artaban", cfg)
    assert b.points.shape == a.points.shape
    # No downsampling: output points are input points, to float32 precision of
    # the recentred cloud (float32 of raw UTM northing would be 0.5 m coarse).
    # The outputs are the kept inputs in input order: match them one by one.
    kept, j = [], 0
    for i in range(len(local)):
        if j < len(a.points) and np.abs(local[i] - a.points[j]).max() < 1e-5:
            kept.append(i)
            j += 1
    assert len(kept) == a.points.shape[0]
    assert np.abs(b.points - utm[kept]).max() < 1e-5
    assert np.abs(b.points - offset - a.points).max() < 1e-5
    assert (a.labels == b.labels).mean() >= 0.999
    assert b.grid.x0 == pytest.approx(a.grid.x0 + offset[0], abs=1e-6)
    np.testing.assert_allclose(b.centroid, a.centroid + offset, atol=1e-6)
    assert np.nanmax(b.layer("elevation")) == pytest.approx(offset[2] + 0.6, abs=0.02)


def test_deterministic(scene: np.ndarray, result: mmnav.TraversabilityMap) -> None:
    again = build_map(scene, "artaban", TraversabilityConfig(num_threads=1))
    np.testing.assert_array_equal(again.points, result.points)
    np.testing.assert_array_equal(again.labels, result.labels)
    np.testing.assert_array_equal(again.grid.elevation, result.grid.elevation)


def test_robot_profile_object_and_name_agree(scene: np.ndarray, result: mmnav.TraversabilityMap) -> None:
    m = build_map(scene, mmnav.RobotProfile.builtin("artaban"))
    np.testing.assert_array_equal(m.labels, result.labels)
    assert "free" in repr(m) and "levels" in repr(m)
