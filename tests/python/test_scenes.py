"""mmnav.scenes: determinism, geometry against the analytic definitions, truth consistency, options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmnav import RobotProfile, scenes
from mmnav.scenes import Part


@pytest.mark.parametrize("name", sorted(scenes.SCENES))
def test_deterministic_per_seed(name: str) -> None:
    make = scenes.SCENES[name]
    kw = {"n_points": 20000} if name == "terrain" else {}
    a, b, c = make(seed=7, **kw), make(seed=7, **kw), make(seed=8, **kw)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.truth_obstacle, b.truth_obstacle)
    assert a.points.shape != c.points.shape or not np.array_equal(a.points, c.points)
    assert a.points.dtype == np.float64 and a.points.flags.c_contiguous
    assert a.truth_obstacle.shape == a.part.shape == (len(a),)


def test_ramp_surface_lies_on_the_analytic_plane() -> None:
    s = scenes.ramp(15.0)
    p = s.points[s.mask(Part.RAMP)]
    np.testing.assert_allclose(p[:, 2], p[:, 0] * math.tan(math.radians(15.0)), atol=1e-12)
    assert not s.truth_obstacle[s.mask(Part.RAMP)].any()
    assert s.truth_obstacle[s.mask(Part.RAMP)].size > 1000
    steep = scenes.ramp(30.0)  # beyond artaban's 25 deg
    assert steep.truth_obstacle[steep.mask(Part.RAMP)].all()


def test_stairs_truth_follows_max_step() -> None:
    low, high = scenes.stairs(rise=0.10), scenes.stairs(rise=0.30)
    assert not low.truth_obstacle[low.mask(Part.RISER)].any()
    assert high.truth_obstacle[high.mask(Part.RISER)].all()
    treads = low.points[low.mask(Part.TREAD)]
    np.testing.assert_allclose(np.unique(np.round(treads[:, 2], 9)), [0.1, 0.2])
    # a lenient robot changes the truth, not the points
    goat = RobotProfile(name="goat", max_step=0.4)
    assert not scenes.stairs(rise=0.30, robot=goat).truth_obstacle[high.mask(Part.RISER)].any()


def test_doorway_gap_is_the_door_width() -> None:
    s = scenes.doorway(door_width=0.7, door_offset=1.0)
    wall = s.points[s.mask(Part.OBSTACLE) & (s.points[:, 0] >= 0) & (s.points[:, 0] <= 0.2)]
    y = np.sort(wall[np.abs(wall[:, 1] - 1.0) < 1.0, 1])
    gap = np.diff(y).max()
    assert gap == pytest.approx(0.7, abs=0.02)
    r = RobotProfile.builtin("artaban")
    assert r.width < 0.7 < 2 * r.circumscribed_radius
    for p in (s.start, s.goal):  # task endpoints on free floor, clear of obstacles
        assert s.distance_to_obstacles_xy(p[None, :])[0] > r.circumscribed_radius


def test_bridge_geometry_and_clearance_check() -> None:
    s = scenes.bridge()
    deck, ceiling = s.points[s.mask(Part.DECK)], s.points[s.mask(Part.CEILING)]
    np.testing.assert_allclose(deck[:, 2], 1.2)
    np.testing.assert_allclose(ceiling[:, 2], 1.05)
    under = s.mask(Part.FLOOR) & (np.abs(s.points[:, 0]) < 0.9) & (np.abs(s.points[:, 1]) < 0.7)
    assert under.sum() > 500
    with pytest.raises(ValueError, match=r"deck_height - deck_thickness must be > robot.height = 0.55"):
        scenes.bridge(deck_height=0.6, deck_thickness=0.1)


def test_terrain_has_exactly_n_points_and_bounded_slope() -> None:
    s = scenes.terrain(50_000, seed=3)
    assert len(s) == 50_000
    ground = s.mask(Part.FLOOR)
    assert ground.mean() > 0.8
    assert np.abs(s.points[:, :2]).max() <= 25.0 + 1e-9
    assert not s.truth_obstacle[ground].any()  # slopes stay under artaban's 25 deg


def test_noise_and_outliers() -> None:
    clean = scenes.flat_boxes(seed=1)
    noisy = scenes.flat_boxes(seed=1, noise_std=0.02, outlier_fraction=0.01)
    floor = noisy.mask(Part.FLOOR)
    assert np.std(noisy.points[floor, 2]) == pytest.approx(0.02, rel=0.05)
    n_out = int((noisy.part == Part.OUTLIER).sum())
    assert n_out == round(0.01 * len(clean))
    assert not noisy.truth_obstacle[noisy.part == Part.OUTLIER].any()
    with pytest.raises(ValueError, match="noise_std must be >= 0"):
        scenes.flat_boxes(noise_std=-1.0)
    with pytest.raises(ValueError, match="outlier_fraction must be in"):
        scenes.flat_boxes(outlier_fraction=0.9)
    with pytest.raises(ValueError, match="density must be > 0"):
        scenes.flat_boxes(density=0)


def test_distance_to_obstacles_matches_box_geometry() -> None:
    s = scenes.flat_boxes(seed=2)
    rng = np.random.default_rng(0)
    q = rng.uniform(-5, 5, size=(3000, 2))
    exact = np.min([b.footprint_distance(q) for b in s.boxes], axis=0)
    d = s.distance_to_obstacles_xy(q, max_distance=1.0)
    near = (exact > 0) & (exact < 0.9)  # outside the boxes, where the side faces are the nearest matter
    # the side faces project densely onto the footprint edge; thinning adds <= 1.5 cm
    np.testing.assert_allclose(d[near], exact[near], atol=0.03)
    assert np.all(d[near] >= exact[near] - 1e-9)
