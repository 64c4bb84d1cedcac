"""Properties of ``mmnav.build_map`` checked against independent references.

References: the analytic geometry and per-point truth of the synthetic
scenes (``mmnav.scenes``), a flat noisy scan that must come out free
(ANYbotics grid_map ``grid_map_pcl/data/input_cloud.pcd``, BSD-3), and the
reference ground of two ISPRS filter-test samples (PointCloudLibrary/data
``terrain/samp11-utm*.pcd``, ``samp12-utm*.pcd``, BSD-3; original data
Sithole & Vosselman 2004).

The map's output is voxel-downsampled, so scene points are matched to map
points by nearest neighbour (``mmnav._spatial.nearest_neighbor``, an exact
search within a radius, itself tested here against brute force).
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest

import mmnav
from mmnav import scenes
from mmnav._spatial import nearest_neighbor
from mmnav.scenes import Part

DATA = Path(__file__).resolve().parents[1] / "data"
ARTABAN = mmnav.RobotProfile.builtin("artaban")
MATCH_RADIUS = 0.1  # [m] > the voxel diagonal (0.087 m at the default 5 cm voxels)
THINNING = 0.015  # [m] most by which Scene.distance_to_obstacles_xy overstates a distance


def labels_at(points: np.ndarray, m: mmnav.TraversabilityMap, radius: float = MATCH_RADIUS) -> np.ndarray:
    """Label of the nearest map point to each of ``points``; -1 where none lies within ``radius``."""
    _, idx = nearest_neighbor(points, m.points, radius)
    out = np.full(len(points), -1, dtype=np.int64)
    out[idx >= 0] = m.labels[idx[idx >= 0]]
    return out


def cell_centres(m: mmnav.TraversabilityMap) -> tuple[np.ndarray, np.ndarray]:
    """(ny, nx) x and y [m] of the grid cell centres."""
    g = m.grid
    xs = g.x0 + (np.arange(g.nx) + 0.5) * g.resolution
    ys = g.y0 + (np.arange(g.ny) + 0.5) * g.resolution
    return np.meshgrid(xs, ys)


def free_path_exists(m: mmnav.TraversabilityMap, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> bool:
    """4-connected breadth-first search over the cells whose top level is FREE."""
    free = m.layer("label") == mmnav.FREE
    g = m.grid
    ny, nx = free.shape

    def cell(p: tuple[float, float]) -> tuple[int, int]:
        return int((p[1] - g.y0) // g.resolution), int((p[0] - g.x0) // g.resolution)

    s, t = cell(start_xy), cell(goal_xy)
    assert free[s] and free[t], "start and goal cells must be free for the question to make sense"
    seen = np.zeros_like(free)
    seen[s] = True
    queue = deque([s])
    while queue:
        iy, ix = queue.popleft()
        if (iy, ix) == t:
            return True
        for jy, jx in ((iy + 1, ix), (iy - 1, ix), (iy, ix + 1), (iy, ix - 1)):
            if 0 <= jy < ny and 0 <= jx < nx and free[jy, jx] and not seen[jy, jx]:
                seen[jy, jx] = True
                queue.append((jy, jx))
    return False


# ---------------------------------------------------------------- the reference itself


def test_nearest_neighbor_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    for d, radius in ((2, 0.07), (3, 0.3), (3, 2.0)):
        ref = rng.uniform(0, 3, size=(600, d))
        query = rng.uniform(-0.5, 3.5, size=(700, d))
        dist, idx = nearest_neighbor(query, ref, radius)
        full = np.sqrt(((query[:, None, :] - ref[None]) ** 2).sum(-1))
        best = full.min(axis=1)
        within = best <= radius
        assert np.all(idx[~within] == -1) and np.all(np.isinf(dist[~within]))
        np.testing.assert_allclose(dist[within], best[within])
        np.testing.assert_array_equal(full[np.flatnonzero(within), idx[within]], best[within])


# ---------------------------------------------------------------- slope (paper Eq. 3)


@pytest.mark.parametrize("slope_deg", [10.0, 15.0, 20.0])
def test_ramp_slope_within_one_degree(slope_deg: float) -> None:
    """Interior cells of a ramp (0.5 m from its edges, away from the fit
    window's reach over the foot and crest) measure the analytic slope."""
    scene = scenes.ramp(slope_deg)
    m = mmnav.build_map(scene.points, ARTABAN)
    x, y = cell_centres(m)
    run, half_w = scene.params["run"], 0.5 * scene.params["width"]
    inner = (x > 0.5) & (x < run - 0.5) & (np.abs(y) < half_w - 0.5)
    measured = np.degrees(m.layer("slope")[inner])
    assert np.isfinite(measured).mean() > 0.95
    measured = measured[np.isfinite(measured)]
    assert abs(np.median(measured) - slope_deg) < 1.0
    assert np.mean(np.abs(measured - slope_deg) < 1.0) >= 0.9
    # Per-point normals agree too.
    on_ramp = labels_at(m.points, m) >= 0
    _, src = nearest_neighbor(m.points, scene.points, MATCH_RADIUS)
    p = m.points
    ramp_pts = on_ramp & (src >= 0) & (scene.part[np.maximum(src, 0)] == Part.RAMP)
    ramp_pts &= (p[:, 0] > 0.5) & (p[:, 0] < run - 0.5) & (np.abs(p[:, 1]) < half_w - 0.5)
    assert abs(np.degrees(np.median(m.slope[ramp_pts])) - slope_deg) < 1.0
    # Below the robot's 25 deg limit the ramp is free.
    assert np.mean(m.layer("label")[inner] == mmnav.FREE) > 0.95


def test_ramp_steeper_than_max_slope_is_obstacle() -> None:
    scene = scenes.ramp(30.0)
    m = mmnav.build_map(scene.points, ARTABAN)
    x, y = cell_centres(m)
    inner = (x > 0.5) & (x < scene.params["run"] - 0.5) & (np.abs(y) < 0.5 * scene.params["width"] - 0.5)
    assert np.mean(m.layer("label")[inner] == mmnav.OBSTACLE) > 0.95


# ---------------------------------------------------------------- steps


def test_step_of_10cm_is_traversable_for_max_step_15cm() -> None:
    scene = scenes.stairs(rise=0.10, n_steps=3)
    assert ARTABAN.max_step == pytest.approx(0.15)
    m = mmnav.build_map(scene.points, ARTABAN)
    assert free_path_exists(m, (-1.5, 0.0), tuple(scene.goal[:2]))
    labels = labels_at(scene.points, m)
    treads = scene.mask(Part.TREAD, Part.PLATFORM) & (np.abs(scene.points[:, 1]) < 0.5 * scene.params["width"] - 0.3)
    assert np.mean(labels[treads] == mmnav.FREE) > 0.9
    risers = scene.mask(Part.RISER) & (np.abs(scene.points[:, 1]) < 0.5 * scene.params["width"] - 0.3)
    assert np.mean(labels[risers] == mmnav.FREE) > 0.9


def test_step_of_30cm_is_not_traversable() -> None:
    """The landing above three 30 cm steps is an elevated island: obstacle by
    default; with the island rule off it is free but still unreachable."""
    scene = scenes.stairs(rise=0.30, n_steps=3)
    goal = tuple(scene.goal[:2])
    for config, goal_label in ((None, mmnav.OBSTACLE), (mmnav.TraversabilityConfig(max_island_area=1e-6), mmnav.FREE)):
        m = mmnav.build_map(scene.points, ARTABAN, config)
        assert m.layer("label")[int((goal[1] - m.grid.y0) // m.grid.resolution),
                                int((goal[0] - m.grid.x0) // m.grid.resolution)] == goal_label
        if goal_label == mmnav.FREE:
            assert not free_path_exists(m, (-1.5, 0.0), goal)
        labels = labels_at(scene.points, m)
        assert np.mean(labels[scene.mask(Part.RISER)] == mmnav.OBSTACLE) > 0.95


def _raised_block_cloud(side: float, height: float, spacing: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A 12 m x 12 m floor with a side x side block of `height` [m] at its
    centre (top and faces sampled): the points and the mask of the top's
    points at least 0.3 m in from its edges."""
    g = np.arange(-6.0, 6.0 + 1e-9, spacing)
    fx, fy = np.meshgrid(g, g)
    floor = np.column_stack([fx.ravel(), fy.ravel(), np.zeros(fx.size)])
    floor = floor[np.max(np.abs(floor[:, :2]), axis=1) > 0.5 * side]
    t = np.arange(-0.5 * side, 0.5 * side + 1e-9, spacing)
    tx, ty = np.meshgrid(t, t)
    top = np.column_stack([tx.ravel(), ty.ravel(), np.full(tx.size, height)])
    z = np.arange(spacing, height, spacing)
    faces = [np.column_stack([np.full(t.size * z.size, sx * 0.5 * side) if ax == 0 else np.repeat(t, z.size),
                              np.repeat(t, z.size) if ax == 0 else np.full(t.size * z.size, sx * 0.5 * side),
                              np.tile(z, t.size)]) for ax in (0, 1) for sx in (-1, 1)]
    points = np.vstack([floor, top, *faces])
    inner = np.zeros(len(points), dtype=bool)
    k0 = len(floor)
    inner[k0:k0 + len(top)] = np.max(np.abs(top[:, :2]), axis=1) < 0.5 * side - 0.3
    return points, inner


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("family", ["doorway", "flat_boxes"])
def test_box_tops_are_obstacles(seed: int, family: str) -> None:
    """Box tops (issue 11, item 3: wall and box points >= 98% obstacle): a
    top the robot cannot step onto is no place to stand, even where it is
    flat and larger than the footprint."""
    scene = scenes.doorway(seed=seed) if family == "doorway" else scenes.flat_boxes(seed=seed, n_boxes=10)
    m = mmnav.build_map(scene.points, ARTABAN)
    labels = labels_at(scene.points, m)
    obstacle = scene.mask(Part.OBSTACLE)
    top = np.array([b.center[2] + 0.5 * b.size[2] for b in scene.boxes])
    nearest = np.argmin([b.footprint_distance(scene.points[:, :2]) for b in scene.boxes], axis=0)
    tops = obstacle & (scene.points[:, 2] >= top[nearest] - 0.02)
    assert tops.sum() > 500
    assert np.mean(labels[tops] == mmnav.OBSTACLE) >= 0.98
    assert np.mean(labels[obstacle] == mmnav.OBSTACLE) >= 0.98


def test_large_raised_deck_keeps_its_free_top() -> None:
    """A 3 m x 3 m block 0.5 m high (9 m^2, over max_island_area's default
    of 10 L*W = 4.05 m^2 for the artaban) keeps its free top, a 1.5 m one
    (2.25 m^2) does not, and max_island_area moves the line."""
    big, big_inner = _raised_block_cloud(3.0, 0.5)
    small, small_inner = _raised_block_cloud(1.5, 0.5)
    m = mmnav.build_map(big, ARTABAN)
    assert np.mean(labels_at(big, m)[big_inner] == mmnav.FREE) >= 0.99
    assert np.mean(labels_at(small, mmnav.build_map(small, ARTABAN))[small_inner] == mmnav.OBSTACLE) == 1.0
    tight = mmnav.TraversabilityConfig(max_island_area=10.0)
    assert np.mean(labels_at(big, mmnav.build_map(big, ARTABAN, tight))[big_inner] == mmnav.OBSTACLE) == 1.0


# ---------------------------------------------------------------- obstacles and free floor


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wall_faces_are_obstacles(seed: int) -> None:
    """Every vertical face of the doorway's wall (above the floor's noise band)."""
    scene = scenes.doorway(seed=seed, noise_std=0.005)
    m = mmnav.build_map(scene.points, ARTABAN)
    on_wall = np.zeros(len(scene), dtype=bool)
    for wall in scene.boxes[:2]:
        on_wall |= wall.footprint_contains(scene.points, margin=0.01)
    faces = on_wall & scene.mask(Part.OBSTACLE) & (scene.points[:, 2] > 0.03)
    faces &= scene.points[:, 2] < scene.params["wall_height"] - 0.03
    labels = labels_at(scene.points, m)
    assert np.mean(labels[faces] == mmnav.OBSTACLE) >= 0.99


@pytest.mark.parametrize("seed", [0, 1])
def test_wall_tops_are_obstacles(seed: int) -> None:
    """The 0.2 m wide top of the 2 m wall is no place to stand."""
    scene = scenes.doorway(seed=seed)
    m = mmnav.build_map(scene.points, ARTABAN)
    tops = scene.mask(Part.OBSTACLE) & (scene.points[:, 2] > scene.params["wall_height"] - 0.01)
    assert np.mean(labels_at(scene.points, m)[tops] == mmnav.OBSTACLE) >= 0.99


FLOOR_SCENES = {
    "flat_boxes": lambda: scenes.flat_boxes(seed=3),
    "flat_boxes_noisy": lambda: scenes.flat_boxes(seed=4, noise_std=0.01),
    "doorway": lambda: scenes.doorway(seed=0),
    "doorway_noisy": lambda: scenes.default_scene(),
    "ramp": lambda: scenes.ramp(15.0),
    "stairs": lambda: scenes.stairs(rise=0.10),
    "bridge": lambda: scenes.bridge(),
}


@pytest.mark.parametrize("name", sorted(FLOOR_SCENES))
def test_floor_far_from_obstacles_is_free(name: str) -> None:
    """>= 99 % of floor points farther than r_robot (xy) from every truth obstacle are free."""
    scene = FLOOR_SCENES[name]()
    m = mmnav.build_map(scene.points, ARTABAN)
    floor = scene.mask(Part.FLOOR)
    far = floor & (scene.distance_to_obstacles_xy(scene.points) > ARTABAN.circumscribed_radius + THINNING)
    assert far.sum() > 10000
    labels = labels_at(scene.points[far], m)
    assert np.mean(labels == mmnav.FREE) >= 0.99


@pytest.mark.parametrize("make", [scenes.flat_boxes, scenes.doorway])
def test_isolated_outliers_create_no_obstacles(make) -> None:
    """0.3 % spurious points anywhere from 0.5 m below the floor to 1.5 m
    above the highest surface: no obstacle appears away from the real ones,
    and the floor stays as free as without them."""
    clean = make(seed=5)
    noisy = make(seed=5, outlier_fraction=0.003)
    assert (noisy.part == Part.OUTLIER).sum() > 100
    m_clean = mmnav.build_map(clean.points, ARTABAN)
    m_noisy = mmnav.build_map(noisy.points, ARTABAN)
    r = ARTABAN.circumscribed_radius
    # No obstacle-labelled map point farther than r_robot from the true obstacles.
    obstacle = m_noisy.obstacle_points
    assert np.count_nonzero(noisy.distance_to_obstacles_xy(obstacle) > r + THINNING) == 0
    # The floor keeps its labels.
    floor = clean.mask(Part.FLOOR)
    lab_clean = labels_at(clean.points[floor], m_clean)
    lab_noisy = labels_at(clean.points[floor], m_noisy)
    assert np.mean(lab_clean != lab_noisy) < 0.002


# ---------------------------------------------------------------- multi-level


def test_bridge_has_two_levels_over_the_passage() -> None:
    scene = scenes.bridge()
    m = mmnav.build_map(scene.points, ARTABAN)
    x, y = cell_centres(m)
    under = (np.abs(x) < 0.5 * scene.params["passage_width"] - 0.3) & (np.abs(y) < 0.5 * scene.params["deck_width"] - 0.2)
    levels = m.grid.levels_per_cell[under]
    assert np.mean(levels >= 2) > 0.9
    two = under & (m.grid.levels_per_cell >= 2)
    np.testing.assert_allclose(np.nanmedian(m.layer("elevation", "bottom")[two]), 0.0, atol=0.02)
    np.testing.assert_allclose(np.nanmedian(m.layer("elevation", "top")[two]), scene.params["deck_height"], atol=0.02)
    clearance = m.layer("clearance", "bottom")[two]
    np.testing.assert_allclose(np.nanmedian(clearance), scene.params["clearance"], atol=0.03)


BRIDGE_CASES = [pytest.param(seed, noise, id=f"seed{seed}-noise{noise}") for seed in (0, 1, 2) for noise in (0.0, 0.01)]


def _bridge_inner_labels(seed: int, noise: float) -> tuple[scenes.Scene, np.ndarray, np.ndarray]:
    scene = scenes.bridge(seed=seed, noise_std=noise)
    m = mmnav.build_map(scene.points, ARTABAN)
    half_p, half_w = 0.5 * scene.params["passage_width"] - 0.3, 0.5 * scene.params["deck_width"] - 0.3
    p = scene.points
    inner = (np.abs(p[:, 0]) < half_p) & (np.abs(p[:, 1]) < half_w)
    return scene, inner, labels_at(p, m)


@pytest.mark.parametrize(("seed", "noise"), BRIDGE_CASES)
def test_bridge_passage_under_the_deck_is_free(seed: int, noise: float) -> None:
    """The lower level: the passage floor under the deck, 0.3 m in from the edges, >= 95 % free."""
    scene, inner, labels = _bridge_inner_labels(seed, noise)
    passage = scene.mask(Part.FLOOR) & inner
    assert passage.sum() > 300
    assert np.mean(labels[passage] == mmnav.FREE) >= 0.95


@pytest.mark.parametrize(("seed", "noise"), BRIDGE_CASES)
def test_bridge_deck_top_is_mostly_free(seed: int, noise: float) -> None:
    """The upper level exists and is free in bulk (>= 85 % of inner deck points):
    a guard on the multi-level mechanism; the 95 % target is the test below."""
    scene, inner, labels = _bridge_inner_labels(seed, noise)
    deck = scene.mask(Part.DECK) & inner
    assert deck.sum() > 300
    assert np.mean(labels[deck] == mmnav.FREE) >= 0.85


@pytest.mark.parametrize(("seed", "noise"), BRIDGE_CASES)
def test_bridge_deck_top_is_free(seed: int, noise: float) -> None:
    """The upper level: the deck top, 0.3 m in from the edges, >= 95 % free."""
    scene, inner, labels = _bridge_inner_labels(seed, noise)
    deck = scene.mask(Part.DECK) & inner
    assert np.mean(labels[deck] == mmnav.FREE) >= 0.95


# ---------------------------------------------------------------- real data


def test_noisy_flat_scan_is_free() -> None:
    """ANYbotics grid_map input_cloud.pcd: nearly flat ground, z noise ~2.6 cm."""
    points = mmnav.load_cloud(DATA / "grid_map" / "input_cloud.pcd")
    m = mmnav.build_map(points, ARTABAN)
    assert len(m.points) > 0.5 * m.num_after_downsample
    assert np.mean(m.labels == mmnav.FREE) >= 0.99
    assert np.mean(labels_at(points, m) == mmnav.FREE) >= 0.99


#: A "ground" profile for the airborne samples: ground segmentation asks
#: which returns are terrain, whatever a quadruped could climb.  45 deg
#: admits the samples' steep natural slopes; a 1 m step at 1 m cells is the
#: same 45 deg; 2 m of clearance keeps ground under canopies.
GROUND_PROFILE = mmnav.RobotProfile(name="ground", max_slope=math.radians(45.0), max_step=1.0, height=2.0)
#: Coarse config for 0.1-1 points/m^2 (the map's docstring), with the
#: roughness limit opened to 0.5 m: at 1 m cells natural ground and ~0.15 m
#: airborne ranging noise give RMS residuals of decimetres.
AIRBORNE = dict(voxel_size=0, normal_radius=3, grid_resolution=1, slope_fit_radius=2.5, cluster_tolerance=3,
                max_roughness=0.5)


def isprs_error_rates(sample: str, config: object = None) -> dict[str, float]:
    full = mmnav.load_cloud(DATA / "isprs_terrain" / f"{sample}-utm.pcd")
    ground = mmnav.load_cloud(DATA / "isprs_terrain" / f"{sample}-utm-ground.pcd")
    # The reference ground is a subset of the full cloud: match exact float32 coordinates.
    as_keys = lambda a: np.ascontiguousarray(a.astype(np.float32)).view(np.dtype((np.void, 12))).ravel()  # noqa: E731
    is_ground = np.isin(as_keys(full), as_keys(ground))
    assert np.isin(as_keys(ground), as_keys(full)).all()  # (the full cloud repeats a few points)
    m = mmnav.build_map(full, GROUND_PROFILE, config if config is not None else mmnav.TraversabilityConfig(**AIRBORNE))
    labels = labels_at(full, m, radius=3.0)
    matched = labels >= 0
    return {
        "type_I": float(np.mean(labels[is_ground & matched] == mmnav.OBSTACLE)),
        "type_II": float(np.mean(labels[~is_ground & matched] == mmnav.FREE)),
        "unmatched": float(np.mean(~matched)),
        "ground_fraction": float(np.mean(is_ground)),
    }


@pytest.mark.parametrize("sample", ["samp11", "samp12"])
def test_isprs_ground_segmentation_error_rates(sample: str, record_property) -> None:
    """Type I (reference ground labelled obstacle) and Type II (non-ground
    labelled free) on ISPRS samp11 / samp12 (PCL data, BSD-3).

    Bound: Type I + Type II < 0.9 on each sample.  A labelling that ignores
    the geometry (each point free with some probability p) has Type I =
    1 - p and Type II = p, a sum of exactly 1 whatever p; a sum below 0.9
    means the map separates ground from objects at least 10 points better
    than chance.  That is deliberately weak, a guard against regressions:
    the map is a traversability filter for a ground robot, not a tuned
    airborne ground filter.  The rates are printed (``pytest -s``) and
    recorded as test properties; the target of a usable ground filter is the
    xfail test below.  Unmatched points (dropped by the map as isolated)
    must stay under 2 %.
    """
    rates = isprs_error_rates(sample)
    print(f"ISPRS {sample}: " + ", ".join(f"{k} = {v:.3f}" for k, v in rates.items()))
    for k, v in rates.items():
        record_property(f"{sample}_{k}", round(v, 4))
    assert rates["unmatched"] < 0.02
    assert rates["type_I"] + rates["type_II"] < 0.9, rates


@pytest.mark.parametrize("sample", ["samp11", "samp12"])
def test_isprs_auto_settings_keep_the_ground(sample: str, record_property) -> None:
    """``build_map(..., "auto")`` (settings from the measured spacing) on the
    airborne samples: reference ground labelled obstacle (type I) at most
    25 %, and still better than chance (type I + type II < 0.9).  The rules
    were chosen on samp11; samp12 was never tuned on."""
    rates = isprs_error_rates(sample, "auto")
    for k, v in rates.items():
        record_property(f"{sample}_auto_{k}", round(v, 4))
    assert rates["unmatched"] < 0.02
    assert rates["type_I"] <= 0.25, rates
    assert rates["type_I"] + rates["type_II"] < 0.9, rates


@pytest.mark.xfail(strict=True, reason="known gap: with 'auto', objects accepted as ground (type II) are 35 % "
                                        "(samp11) and 57 % (samp12): at 1 pt/m^2 a 1 m cell of low vegetation or a "
                                        "flat roof edge is indistinguishable from ground by slope and roughness")
@pytest.mark.parametrize("sample", ["samp11", "samp12"])
def test_isprs_usable_ground_filter(sample: str) -> None:
    """The target for a usable ground filter on these samples: both error
    rates at most 25 %, with the automatic settings."""
    rates = isprs_error_rates(sample, "auto")
    assert rates["type_I"] <= 0.25 and rates["type_II"] <= 0.25, rates


# ---------------------------------------------------------------- the floor beside walls and boxes


def _face_distance(scene, pts: np.ndarray) -> np.ndarray:
    return np.min([b.footprint_distance(pts[:, :2]) for b in scene.boxes], axis=0)


@pytest.mark.parametrize("seed, noise", [(3, 0.0), (11, 0.01), (27, 0.0)])
def test_floor_beside_walls_and_boxes_is_free_and_their_faces_are_not(seed: int, noise: float) -> None:
    """Floor 0.05-0.3 m from a wall or box face (the band the old 'farther
    than r_robot' metric hid) is >= 95% free; wall points and the side faces
    of boxes stay >= 98% obstacle."""
    scene = scenes.doorway(seed=seed, noise_std=noise)
    m = mmnav.build_map(scene.points, ARTABAN)
    labels = labels_at(scene.points, m)
    d = _face_distance(scene, scene.points)
    band = scene.mask(Part.FLOOR) & (d > 0.05) & (d <= 0.3)
    assert band.sum() > 3000
    assert np.mean(labels[band] == mmnav.FREE) >= 0.95
    for lo, hi in ((0.05, 0.1), (0.1, 0.2), (0.2, 0.3)):
        sub = scene.mask(Part.FLOOR) & (d > lo) & (d <= hi)
        assert np.mean(labels[sub] == mmnav.FREE) >= 0.9, (lo, hi)
    obstacle = scene.mask(Part.OBSTACLE)
    top = np.array([b.center[2] + 0.5 * b.size[2] for b in scene.boxes])
    nearest = np.argmin([b.footprint_distance(scene.points[:, :2]) for b in scene.boxes], axis=0)
    faces = obstacle & (scene.points[:, 2] < top[nearest] - 0.02)
    assert np.mean(labels[faces] == mmnav.OBSTACLE) >= 0.98
