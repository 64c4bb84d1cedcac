"""build_map_tiled: tiles stitched by TiledMap.to_map equal the monolithic
build_map on clouds that fit both ways (every grid cell, tile borders
included), tiles round-trip through disk, the chunked readers equal
load_cloud, and bad input is refused with the bound or the byte offset.
Where tiled and monolithic may differ and why: docs/tiled_maps.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import mmnav
from mmnav import scenes
from mmnav.io import iter_cloud_chunks
from mmnav.tiled import TiledMap, build_map_tiled, min_overlap

try:
    import laspy
except ImportError:
    laspy = None

DATA = Path(__file__).resolve().parent.parent / "data"
ROBOT = "artaban"
AIRBORNE = dict(voxel_size=0.0, normal_radius=3.0, grid_resolution=1.0, slope_fit_radius=2.5, cluster_tolerance=3.0)
AIRBORNE_ROBOT = mmnav.RobotProfile(name="ground", length=2.0, width=2.0, height=2.0, max_step=1.0,
                                    max_slope=np.radians(45.0))


def _per_level_points(m: mmnav.TraversabilityMap) -> tuple[np.ndarray, np.ndarray]:
    """Points and obstacle points per grid level (order-free view of the point arrays)."""
    L = m.grid.num_levels
    lv = np.asarray(m.point_level)
    return np.bincount(lv, minlength=L), np.bincount(lv, weights=np.asarray(m.labels, dtype=float), minlength=L)


def assert_same_map(mono: mmnav.TraversabilityMap, tiled: mmnav.TraversabilityMap) -> None:
    """The stitched map equals the monolithic one: same grid frame and levels,
    identical labels, geometry to float32 rounding; a level's slope may differ
    only where its plane fit is degenerate (zero residual: slope from point
    normals, ill-conditioned) and on at most 0.2% of the levels."""
    g1, g2 = mono.grid, tiled.grid
    assert (g1.nx, g1.ny, g1.resolution) == (g2.nx, g2.ny, g2.resolution)
    assert g1.x0 == pytest.approx(g2.x0, abs=1e-9) and g1.y0 == pytest.approx(g2.y0, abs=1e-9)
    np.testing.assert_array_equal(g1.cell_start, g2.cell_start)
    np.testing.assert_array_equal(g1.label, g2.label)
    np.testing.assert_array_equal(g1.num_points, g2.num_points)
    for f in ("elevation", "bottom", "step", "clearance"):
        np.testing.assert_allclose(getattr(g2, f), getattr(g1, f), rtol=0, atol=1e-5, err_msg=f)
    np.testing.assert_allclose(g2.roughness, g1.roughness, rtol=0, atol=1e-5)
    ds = np.abs(np.asarray(g1.slope) - np.asarray(g2.slope))
    off = ds > 1e-4
    assert np.all(np.asarray(g1.roughness)[off] == 0.0), "slope differs on a level with a proper plane fit"
    assert off.sum() <= max(2, 0.002 * g1.num_levels)
    n1, o1 = _per_level_points(mono)
    n2, o2 = _per_level_points(tiled)
    np.testing.assert_array_equal(n1, n2)
    np.testing.assert_array_equal(o1, o2)


def _border_levels(m: mmnav.TraversabilityMap, tiles: TiledMap) -> int:
    """Levels in cells next to a tile border (the cells a halo exists for)."""
    g = m.grid
    cell = np.asarray(g.cell)
    cx = g.x0 + (cell % g.nx + 0.5) * g.resolution
    cy = g.y0 + (cell // g.nx + 0.5) * g.resolution
    t = tiles.tile_size
    near = lambda v: np.abs(v - np.round(v / t) * t) < 2 * g.resolution  # noqa: E731
    return int(np.sum(near(cx) | near(cy)))


def _hills() -> np.ndarray:
    return scenes.terrain(120_000, seed=3, size=16.0, n_boxes=6, noise_std=0.02, outlier_fraction=0.002).points


CLOUDS = {
    "flat_boxes": lambda: (scenes.flat_boxes(seed=1).points, None, ROBOT),
    "hills_noise": lambda: (_hills(), None, ROBOT),
    "grid_map_pcd": lambda: (str(DATA / "grid_map" / "input_cloud.pcd"), None, ROBOT),
    "isprs_utm_wide_halo": lambda: (mmnav.load_cloud(DATA / "isprs_terrain" / "samp11-utm.pcd"),
                                    mmnav.TraversabilityConfig(**AIRBORNE), AIRBORNE_ROBOT),
}
#: [m] added to the bound: the airborne sample's thin free regions reach beyond
#: the bound (stage 9b's regions are global, docs/tiled_maps.md; see
#: test_region_rule_beyond_the_halo).
EXTRA_HALO = {"isprs_utm_wide_halo": 30.0}


@pytest.mark.parametrize("cloud", list(CLOUDS))
@pytest.mark.parametrize(("fraction", "extra_overlap"), [(0.27, 0.0), (0.43, 1.5)])
def test_tiled_equals_monolithic(cloud: str, fraction: float, extra_overlap: float, tmp_path: Path) -> None:
    source, config, robot = CLOUDS[cloud]()
    pts = mmnav.load_cloud(source) if isinstance(source, str) else source
    tile_size = fraction * float(np.ptp(pts[:, :2], axis=0).max())  # 3 x 3 to 4 x 4 tiles
    mono = mmnav.build_map(pts, robot, config)
    overlap = min_overlap(config, robot) + extra_overlap + EXTRA_HALO.get(cloud, 0.0)
    tiles = build_map_tiled(source, robot, config, tile_size=tile_size, overlap=overlap, workdir=tmp_path / "w",
                            chunk_points=7777)
    assert len(tiles.tiles) >= 4
    stitched = tiles.to_map()
    assert _border_levels(stitched, tiles) > 0
    assert_same_map(mono, stitched)
    np.testing.assert_allclose(tiles.centroid, mono.centroid, rtol=0, atol=0)
    assert not list((tmp_path / "w").glob("spill_*")), "spill files left behind"


def test_region_rule_beyond_the_halo() -> None:
    """The known difference (docs/tiled_maps.md): stage 9b's rule "a free
    region nowhere as wide as the robot becomes obstacle" is global.  On the
    airborne sample at the bound, a few thin regions whose wide part lies
    beyond a tile's halo are blocked in the tiled map and free in the
    monolithic one; nothing else differs, and never the other way round."""
    source, config, robot = CLOUDS["isprs_utm_wide_halo"]()
    mono = mmnav.build_map(source, robot, config)
    tiled = build_map_tiled(source, robot, config, tile_size=0.27 * float(np.ptp(source[:, :2], axis=0).max()),
                            overlap=min_overlap(config, robot)).to_map()
    g1, g2 = mono.grid, tiled.grid
    np.testing.assert_array_equal(g1.cell_start, g2.cell_start)
    diff = np.asarray(g1.label) != np.asarray(g2.label)
    assert 0 < diff.sum() <= 0.005 * g1.num_levels
    assert np.all(np.asarray(g1.label)[diff] == mmnav.FREE) and np.all(np.asarray(g2.label)[diff] == mmnav.OBSTACLE)
    np.testing.assert_allclose(g2.elevation, g1.elevation, rtol=0, atol=1e-5)


def test_ground_plane_close_to_monolithic() -> None:
    """Stage 5 runs on another subsample (docs/tiled_maps.md): the same floor."""
    pts = scenes.flat_boxes(seed=4, noise_std=0.005).points
    mono = mmnav.build_map(pts, ROBOT)
    tiled = build_map_tiled(pts, ROBOT, tile_size=3.0)
    a, b = mono.ground_plane, tiled.ground_plane
    assert a is not None and b is not None
    assert np.degrees(np.arccos(min(1.0, abs(float(a[:3] @ b[:3]))))) < 0.5
    assert abs(a[3] - b[3]) < 0.02


def test_save_load_round_trip_and_bounds(tmp_path: Path) -> None:
    pts = scenes.flat_boxes(seed=2).points
    tiles = build_map_tiled(pts, ROBOT, tile_size=3.0)
    saved = tiles.save(tmp_path / "map")
    back = TiledMap.load(tmp_path / "map")
    assert back.tiles == tiles.tiles and back.resolution == tiles.resolution
    a, b = tiles.to_map(), back.to_map()
    for f in ("cell_start", "label", "elevation", "slope", "clearance", "step"):
        np.testing.assert_array_equal(getattr(a.grid, f), getattr(b.grid, f))
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert saved.directory == back.directory
    # a region: exactly the cells of the whole map whose centres lie in it
    box = (-2.0, -1.5, 1.7, 2.2)
    part = back.to_map(bounds=box)
    g, p = a.grid, part.grid
    kx = np.round((p.x0 - g.x0) / g.resolution).astype(int)
    ky = np.round((p.y0 - g.y0) / g.resolution).astype(int)
    cell = np.asarray(g.cell)
    cx = g.x0 + (cell % g.nx + 0.5) * g.resolution
    cy = g.y0 + (cell // g.nx + 0.5) * g.resolution
    inside = (cx >= box[0]) & (cx <= box[2]) & (cy >= box[1]) & (cy <= box[3])
    assert p.num_levels == int(inside.sum()) > 0
    np.testing.assert_array_equal(np.asarray(p.label), np.asarray(g.label)[inside])
    np.testing.assert_array_equal(np.asarray(p.elevation), np.asarray(g.elevation)[inside])
    pc = np.asarray(p.cell)
    np.testing.assert_array_equal((ky + pc // p.nx) * g.nx + kx + pc % p.nx, cell[inside])


def test_build_graph_accepts_tiled_map() -> None:
    pts = scenes.flat_boxes(seed=0).points
    mono = mmnav.build_map(pts, ROBOT)
    tiles = build_map_tiled(pts, ROBOT, tile_size=3.5)
    g1 = mmnav.build_graph(mono, ROBOT)
    g2 = mmnav.build_graph(tiles, ROBOT)
    assert g1.num_vertices == g2.num_vertices > 0
    start, goal = np.array([-4.0, -4.0, 0.0]), np.array([4.0, 4.0, 0.0])
    r1 = mmnav.plan(g1, start, goal)
    r2 = mmnav.plan(g2, start, goal)
    assert r1.status == r2.status
    if r1.status == "success":
        assert r2.cost == pytest.approx(r1.cost, rel=1e-9)


# ------------------------------------------------------------------ chunked readers

@pytest.mark.parametrize(("name", "kw"), [("a.pcd", dict(encoding="ascii")), ("b.pcd", dict(encoding="binary")),
                                          ("b32.pcd", dict(encoding="binary", precision="float32")),
                                          ("a.ply", dict(encoding="ascii")), ("b.ply", dict(encoding="binary")),
                                          ("c.npy", {})])
def test_chunked_readers_equal_load_cloud(tmp_path: Path, name: str, kw: dict) -> None:
    pts = np.random.default_rng(0).normal(size=(1003, 3)) * 100.0
    pts[7] = np.nan
    path = tmp_path / name
    mmnav.save_cloud(path, pts, **kw)
    blocks = list(iter_cloud_chunks(path, 100))
    assert len(blocks) == 11 and all(len(b) <= 100 for b in blocks)
    np.testing.assert_array_equal(np.concatenate(blocks), mmnav.load_cloud(path))


def test_chunked_reader_real_pcd_with_padding_field() -> None:
    path = DATA / "grid_map" / "input_cloud.pcd"
    np.testing.assert_array_equal(np.concatenate(list(iter_cloud_chunks(path, 5000))), mmnav.load_cloud(path))


@pytest.mark.skipif(laspy is None, reason="laspy is not installed")
@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_chunked_reader_las(tmp_path: Path, ext: str) -> None:
    rng = np.random.default_rng(1)
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([500000.0, 5000000.0, 100.0])
    las = laspy.LasData(header)
    ints = rng.integers(-10**6, 10**6, size=(2500, 3)).astype(np.int32)
    las.X, las.Y, las.Z = ints[:, 0], ints[:, 1], ints[:, 2]
    path = tmp_path / f"c{ext}"
    las.write(str(path))
    blocks = list(iter_cloud_chunks(path, 1000))
    assert [len(b) for b in blocks] == [1000, 1000, 500]
    np.testing.assert_array_equal(np.concatenate(blocks), mmnav.load_cloud(path))


def test_tiled_from_las_equals_array(tmp_path: Path) -> None:
    if laspy is None:
        pytest.skip("laspy is not installed")
    pts = scenes.flat_boxes(seed=3, size=(6.0, 6.0)).points
    header = laspy.LasHeader(point_format=0, version="1.2")
    # a scale that puts no point exactly on a cell border: there float rounding
    # may bin a point differently in a tile (docs/tiled_maps.md)
    header.scales = np.array([3e-5, 3e-5, 3e-5])
    header.offsets = np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.write(str(tmp_path / "c.las"))
    exact = mmnav.load_cloud(tmp_path / "c.las")
    mono = mmnav.build_map(exact, ROBOT)
    assert_same_map(mono, build_map_tiled(tmp_path / "c.las", ROBOT, tile_size=2.5, chunk_points=3000).to_map())


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("size", [0.0, -1.0, float("nan")])
def test_bad_tile_size(size: float) -> None:
    with pytest.raises(ValueError, match="tile_size"):
        build_map_tiled(scenes.flat_boxes().points, ROBOT, tile_size=size)


def test_overlap_too_small_states_the_bound() -> None:
    bound = min_overlap(None, ROBOT)
    with pytest.raises(ValueError, match=rf"overlap must be >= {bound:.6g} m"):
        build_map_tiled(scenes.flat_boxes().points, ROBOT, tile_size=3.0, overlap=0.5 * bound)
    # the bound follows the config and the robot
    assert min_overlap(mmnav.TraversabilityConfig(normal_radius=0.3), ROBOT) > bound


def test_missing_and_unreadable_sources(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.pcd"):
        build_map_tiled(tmp_path / "nope.pcd", ROBOT)
    path = tmp_path / "cut.pcd"
    mmnav.save_cloud(path, np.random.default_rng(0).random((500, 3)), encoding="binary")
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) - 8000])  # PCL pads binary data; this cuts into the points
    with pytest.raises(ValueError, match=r"cut\.pcd.*byte offset \d+"):
        build_map_tiled(path, ROBOT)
    text = tmp_path / "bad.pcd"
    mmnav.save_cloud(text, np.random.default_rng(0).random((50, 3)), encoding="ascii")
    body = text.read_text().replace("\n0.", "\nxx", 1) if "\n0." in text.read_text() else text.read_text() + "zz\n"
    text.write_text(body)
    with pytest.raises(ValueError, match=r"bad\.pcd.*byte offset \d+"):
        list(iter_cloud_chunks(text, 10))
    comp = tmp_path / "comp.pcd"
    mmnav.save_cloud(comp, np.random.default_rng(0).random((50, 3)))
    with pytest.raises(ValueError, match="binary_compressed"):
        build_map_tiled(comp, ROBOT)


def test_load_refuses_bad_folders(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="index.json"):
        TiledMap.load(tmp_path / "none")
    tiles = build_map_tiled(scenes.flat_boxes(size=(4.0, 4.0)).points, ROBOT, tile_size=2.0)
    d = tmp_path / "m"
    tiles.save(d)
    index = json.loads((d / "index.json").read_text())
    (d / "index.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"index\.json.*not valid JSON"):
        TiledMap.load(d)
    (d / "index.json").write_text(json.dumps({**index, "version": 99}))
    with pytest.raises(ValueError, match="format version 99"):
        TiledMap.load(d)
    (d / "index.json").write_text(json.dumps(index))
    first = d / index["tiles"][0]["file"]
    first.write_bytes(b"garbage")
    with pytest.raises(ValueError, match=str(first.name)):
        TiledMap.load(d).to_map()
    first.unlink()
    with pytest.raises(FileNotFoundError, match=str(first.name)):
        TiledMap.load(d)


INTERRUPT_CHILD = r"""
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in an interactive session, even when started with SIGINT ignored
import numpy as np
import mmnav
rng = np.random.default_rng(0)
n = 800_000
xy = rng.uniform(0.0, 45.0, (n, 2))
pts = np.column_stack([xy, 0.05 * np.sin(xy[:, 0]) + rng.normal(0.0, 0.005, n)])
print("start", flush=True)
try:
    mmnav.build_map_tiled(pts, "artaban", tile_size=10.0, workdir=sys.argv[1], chunk_points=100_000)
    print("finished", flush=True)
except KeyboardInterrupt:
    print("interrupted", time.monotonic(), flush=True)
"""


def test_ctrl_c_stops_a_tiled_build_and_removes_the_spill(tmp_path: Path) -> None:
    """SIGINT a second into the build: KeyboardInterrupt within 1 s, no spill files left."""
    import signal
    import subprocess
    import sys
    import time

    work = tmp_path / "w"
    child = subprocess.Popen([sys.executable, "-c", INTERRUPT_CHILD, str(work)], stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "start"
    time.sleep(1.5)
    sent = time.monotonic()
    child.send_signal(signal.SIGINT)
    out, _ = child.communicate(timeout=60)
    words = out.split()
    assert words and words[0] == "interrupted", out
    assert float(words[1]) - sent < 1.0
    assert not list(work.glob("spill_*"))
