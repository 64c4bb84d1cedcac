"""mmnav.OnlineMap: snapshots against build_map, pose forms, priors, bad input, the GIL.

The C++ side (ray casting, locality, bounded memory) is covered by
tests/cpp/test_online_map.cpp; here the Python face and its agreement with
build_map on the package's own scenes.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import mmnav
from mmnav import OnlineMap, OnlineMapConfig, _core, scenes

ROBOT = "artaban"


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    return np.array([x, y, z, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _matrix(pose7: np.ndarray) -> np.ndarray:
    w, x, y, z = pose7[3:]
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = pose7[:3]
    return T


def _match(snap: mmnav.TraversabilityMap, ref: mmnav.TraversabilityMap) -> tuple[float, np.ndarray]:
    """For each snapshot point, the nearest reference point of its grid cell.

    Returns the largest such distance [m] (max norm) and the matched indices.
    """
    g = ref.grid
    def cells(p: np.ndarray) -> np.ndarray:
        ix = np.floor((p[:, 0] - g.x0) / g.resolution).astype(np.int64)
        iy = np.floor((p[:, 1] - g.y0) / g.resolution).astype(np.int64)
        return iy * g.nx + ix
    cs, cr = cells(snap.points), cells(ref.points)
    order = np.argsort(cr, kind="stable")
    starts = np.searchsorted(cr[order], np.arange(g.nx * g.ny + 1))
    worst, match = 0.0, np.full(len(snap.points), -1)
    for i, c in enumerate(cs):
        cand = order[starts[c]:starts[c + 1]]
        if len(cand) == 0:
            return np.inf, match
        d = np.abs(ref.points[cand] - snap.points[i]).max(axis=1)
        j = int(np.argmin(d))
        worst, match[i] = max(worst, float(d[j])), cand[j]
    return worst, match


@pytest.mark.parametrize("make", [lambda: scenes.doorway(seed=0), lambda: scenes.stairs(seed=1)],
                         ids=["doorway", "stairs"])
def test_snapshot_equals_build_map_on_the_accumulated_scans(make) -> None:
    pts = make().points
    ref = mmnav.build_map(pts, ROBOT)
    assert ref.num_height_filtered == 0
    cfg = OnlineMapConfig(clear_seen_through=False, update_tolerance=0.0, anchor=tuple(ref.centroid))
    om = OnlineMap(ROBOT, cfg)
    order = np.random.default_rng(0).permutation(len(pts))
    for k, chunk in enumerate(np.array_split(order, 3)):
        om.insert(np.ascontiguousarray(pts[chunk]), _pose(0.0, 0.0, 0.6), float(k))
    snap = om.snapshot()
    assert len(snap.points) == len(ref.points)
    worst, match = _match(snap, ref)
    assert worst < 1e-5
    assert np.mean(snap.labels != ref.labels[match]) <= 1e-3
    g, h = snap.grid, ref.grid
    assert (g.nx, g.ny) == (h.nx, h.ny) and g.x0 == pytest.approx(h.x0) and g.y0 == pytest.approx(h.y0)
    np.testing.assert_array_equal(g.cell_start, h.cell_start)
    np.testing.assert_allclose(g.elevation, h.elevation, atol=1e-5)
    np.testing.assert_allclose(g.step, h.step, atol=1e-5)
    # Normals of near-degenerate neighbourhoods depend on the summation order
    # (docs/traversability.md, "Online map"): a level or two in 10^4 may differ.
    assert np.mean(np.abs(g.slope - h.slope) > 1e-3) <= 1e-3
    assert np.mean(g.label != h.label) <= 1e-3


def test_pose_forms_agree_and_the_window_follows_the_sensor() -> None:
    pts = scenes.flat_boxes(seed=0).points
    pose = _pose(1.0, -0.5, 0.6, yaw=0.7)
    a, b = OnlineMap(ROBOT), OnlineMap(ROBOT)
    a.insert(pts, pose)
    b.insert(pts, _matrix(pose))
    sa, sb = a.snapshot(), b.snapshot()
    np.testing.assert_array_equal(sa.points, sb.points)
    np.testing.assert_array_equal(sa.labels, sb.labels)
    x0, y0, edge = a.window
    assert edge == pytest.approx(100.0)
    assert x0 + edge / 2 == pytest.approx(1.0, abs=0.11) and y0 + edge / 2 == pytest.approx(-0.5, abs=0.11)


def test_prior_map_seeds_the_online_map() -> None:
    pts = scenes.flat_boxes(seed=1).points
    prior = mmnav.build_map(pts, ROBOT)
    om = OnlineMap(ROBOT, prior=prior)
    np.testing.assert_allclose(om.anchor, prior.centroid)  # the prior's frame
    assert om.num_voxels == len(prior.points)  # each of its points is a voxel of that frame
    snap = om.snapshot()
    assert abs(len(snap.points) - len(prior.points)) <= 0.01 * len(prior.points)
    assert abs(snap.labels.mean() - prior.labels.mean()) < 0.02


def test_bad_input_raises_value_error_naming_it() -> None:
    om = OnlineMap(ROBOT)
    good = scenes.flat_boxes(seed=2).points
    with pytest.raises(ValueError, match="dtype float64"):
        om.insert(good.astype(np.float32), _pose(0, 0, 0.5))
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        om.insert(good[:, :2].copy(), _pose(0, 0, 0.5))
    with pytest.raises(ValueError, match="numpy array"):
        om.insert(good.tolist(), _pose(0, 0, 0.5))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        om.insert(good, np.array([0, 0, np.nan, 1, 0, 0, 0]))
    with pytest.raises(ValueError, match="shape"):
        om.insert(good, np.zeros(6))
    with pytest.raises(ValueError, match="non-zero"):
        om.insert(good, np.array([0, 0, 0.5, 0, 0, 0, 0.0]))
    with pytest.raises(ValueError, match="rigid"):
        om.insert(good, np.diag([2.0, 1.0, 1.0, 1.0]))
    assert om.num_voxels == 0
    with_nan = good.copy()
    with_nan[[3, 10, 20]] = np.nan
    st = om.insert(with_nan, _pose(0, 0, 0.5), stamp=5.0)
    assert st.num_nonfinite_dropped == 3 and om.num_nonfinite_dropped == 3
    with pytest.raises(ValueError, match="backwards"):
        om.insert(good, _pose(0, 0, 0.5), stamp=4.0)
    n = om.num_voxels
    st = om.insert(np.empty((0, 3)), _pose(3, 3, 0.5), stamp=6.0)
    assert st.num_points == 0 and om.num_voxels == n and om.num_scans == 1
    with pytest.raises(ValueError, match="voxel_size"):
        OnlineMap(ROBOT, OnlineMapConfig(map=mmnav.TraversabilityConfig(voxel_size=0.03)))
    with pytest.raises(ValueError, match="window_size"):
        OnlineMap(ROBOT, OnlineMapConfig(window_size=-1.0))
    with pytest.raises(ValueError, match="anchor"):
        OnlineMapConfig(anchor=(0.0, np.nan, 0.0))
    with pytest.raises(ValueError, match="at least 3"):
        OnlineMap(ROBOT).snapshot()


def test_config_mirror_has_the_core_defaults() -> None:
    py, core = OnlineMapConfig().to_core(), _core.OnlineMapConfig()
    for name in ("window_size", "clear_seen_through", "clear_tolerance", "update_tolerance", "has_anchor"):
        assert getattr(py, name) == getattr(core, name), name
    assert OnlineMapConfig.from_dict({"window_size": 40.0, "map": {"grid_resolution": 0.2}}).map.grid_resolution == 0.2


def test_insert_releases_the_gil() -> None:
    pts = scenes.terrain(seed=0).points[:300_000].copy()
    om = OnlineMap(ROBOT)
    ticks = 0
    done = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    try:
        t0 = time.perf_counter()
        om.insert(pts, _pose(0, 0, 1.0))
        seconds = time.perf_counter() - t0
    finally:
        done.set()
        t.join()
    assert seconds > 0.05
    assert ticks >= 5  # the thread ran during the C++ call
