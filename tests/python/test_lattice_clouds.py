"""A cloud sampled on a regular lattice at the grid resolution (a height map
exported as points) maps like a scan: flat ground comes out free at any
extent.  Its points sit exactly on lattice coordinates, the worst case for
assigning points to cells."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mmnav

ARTABAN = mmnav.RobotProfile.builtin("artaban")


def _lattice(extent: float, spacing: float, z: float = 0.0, origin: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    n = int(round(extent / spacing))
    g = np.arange(n) * spacing
    x, y = np.meshgrid(g + origin[0], g + origin[1])
    return np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]


def _free_share(points: np.ndarray, config: mmnav.TraversabilityConfig | None = None) -> tuple[float, int, float]:
    m = mmnav.build_map(points, ARTABAN, config)
    cells = np.diff(np.asarray(m.grid.cell_start))
    return float(np.mean(m.labels == mmnav.FREE)), m.num_small_regions_blocked, float(np.mean(cells == 0))


def test_100m_lattice_at_the_grid_resolution_is_free() -> None:
    share, blocked, empty = _free_share(_lattice(100.0, 0.1))
    assert share >= 0.99, f"free share {share:.3f}, {blocked} levels blocked as small regions"
    assert empty == 0.0, "every cell of a lattice at the grid resolution holds one point"


def test_300m_lattice_at_the_grid_resolution_is_free() -> None:
    """300 m at a 0.5 m grid (the same lattice-to-grid ratio, 360k points),
    with UTM-sized coordinates on top."""
    cfg = mmnav.TraversabilityConfig(voxel_size=0.0, grid_resolution=0.5, normal_radius=0.75, slope_fit_radius=1.0,
                                     cluster_tolerance=0.75)
    share, blocked, empty = _free_share(_lattice(300.0, 0.5, z=120.0, origin=(5.0e5, 5.4e6)), cfg)
    assert share >= 0.99, f"free share {share:.3f}, {blocked} levels blocked as small regions"
    assert empty == 0.0


@pytest.mark.parametrize("spacing, jitter", [(0.07, 0.0), (0.1, 0.01), (0.05, 0.0)])
def test_denser_or_jittered_lattices_stay_free(spacing: float, jitter: float) -> None:
    pts = _lattice(40.0, spacing)
    if jitter:
        pts[:, :2] += np.random.default_rng(1).uniform(-jitter, jitter, (len(pts), 2))
    share, _, _ = _free_share(pts)
    assert share >= 0.99


def test_lattice_with_a_wall_keeps_the_wall() -> None:
    """The lattice fix does not free real obstacles: a 1 m wall sampled on the
    same lattice stays obstacle while the floor around it is free."""
    floor = _lattice(20.0, 0.1)
    zs = np.arange(0.1, 1.0, 0.1)
    ys = np.arange(0.0, 20.0, 0.1)
    wall = np.array([[10.0, y, z] for y in ys for z in zs])
    m = mmnav.build_map(np.vstack([floor, wall]), ARTABAN)
    p = m.points
    on_wall = np.isclose(p[:, 0], 10.0) & (p[:, 2] > 0.2)
    far_floor = (np.abs(p[:, 0] - 10.0) > 0.3) & (p[:, 2] < 0.01)
    assert np.mean(m.labels[on_wall] == mmnav.OBSTACLE) >= 0.98
    assert np.mean(m.labels[far_floor] == mmnav.FREE) >= 0.99
    assert math.isfinite(m.grid.x0)
