"""Eq. 1 against the formula, on a hand-built map whose obstacle distances and
slopes are known in closed form: a plane tilted by theta about the y axis and
two vertical pillars of obstacle points.  For every vertex,

    c(v) = w_coll * A * exp(-(d/sigma)^2) + w_slope * theta / max_slope

with d the xy distance to the nearer pillar (0 penalty beyond the clearance
search radius); the distance term of Eq. 1 is the search's, per edge."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mmnav

RES = 0.1
PILLARS = np.array([[1.03, 0.97], [2.61, 1.74]])  # [m] xy, off the cell centres


def _robot() -> mmnav.RobotProfile:
    return mmnav.RobotProfile(name="box", length=0.6, width=0.3, height=0.5, max_step=0.12,
                              max_slope=math.radians(30.0))


def _tilted_map(theta: float) -> mmnav.TraversabilityMap:
    ny, nx = 30, 40
    x = (np.arange(nx) + 0.5) * RES
    z = np.tile(np.tan(theta) * x, (ny, 1))
    zs = np.arange(-1.0, 4.0, 0.01)
    pillars = np.concatenate([np.c_[np.full_like(zs, px), np.full_like(zs, py), zs] for px, py in PILLARS])
    return mmnav.heightmap_to_map(z, resolution=RES, obstacle_points=pillars)


def _expected_clearance(xy: np.ndarray) -> np.ndarray:
    return np.min(np.linalg.norm(xy[:, None, :] - PILLARS[None], axis=2), axis=1)


@pytest.mark.parametrize("theta_deg", [0.0, 8.0, 17.0])
@pytest.mark.parametrize("weights", [(1.0, 0.2, 1.0, 0.5), (2.5, 0.7, 3.0, 0.35)])
def test_vertex_cost_is_eq1(theta_deg: float, weights: tuple[float, float, float, float]) -> None:
    w_coll, w_slope, penalty, sigma = weights
    theta = math.radians(theta_deg)
    robot = _robot()
    cfg = mmnav.GraphConfig(collision_weight=w_coll, slope_weight=w_slope, collision_penalty=penalty,
                            collision_decay=sigma, clearance_search_radius=1.0)
    g = mmnav.build_graph(_tilted_map(theta), robot, cfg)
    pos = np.asarray(g.positions)
    interior = (pos[:, 0] > 1.5 * RES) & (pos[:, 0] < 3.85) & (pos[:, 1] > 1.5 * RES) & (pos[:, 1] < 2.85)
    assert interior.sum() > 500
    np.testing.assert_allclose(np.asarray(g.slope)[interior], theta, atol=1e-9)
    d = _expected_clearance(pos[:, :2])
    clearance = np.asarray(g.clearance)
    near = d <= 1.0
    np.testing.assert_allclose(clearance[near], d[near], atol=1e-9)
    assert np.all(np.isinf(clearance[d > 1.0 + 1e-9]))
    soft = np.where(near, penalty * np.exp(-((d / sigma) ** 2)), 0.0)
    expected = w_coll * soft + w_slope * np.asarray(g.slope) / robot.max_slope
    np.testing.assert_allclose(np.asarray(g.cost), expected, rtol=1e-12, atol=1e-12)
    # The hard part of the collision term: inside the inscribed radius no vertex exists.
    assert np.all(d >= robot.inscribed_radius - 1e-9)


def test_weights_scale_their_own_term_only() -> None:
    """Doubling w_coll doubles the collision part and leaves the slope part alone."""
    m = _tilted_map(math.radians(12.0))
    robot = _robot()
    g1 = mmnav.build_graph(m, robot, mmnav.GraphConfig(collision_weight=1.0, slope_weight=0.0))
    g2 = mmnav.build_graph(m, robot, mmnav.GraphConfig(collision_weight=2.0, slope_weight=0.0))
    g3 = mmnav.build_graph(m, robot, mmnav.GraphConfig(collision_weight=0.0, slope_weight=1.0))
    np.testing.assert_allclose(np.asarray(g2.cost), 2.0 * np.asarray(g1.cost), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(g3.cost), np.asarray(g3.slope) / robot.max_slope, rtol=1e-12)
    assert np.asarray(g1.cost).max() > 0.5  # vertices close to a pillar carry a real penalty
