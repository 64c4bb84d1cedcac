"""Tiled traversability maps for clouds bigger than memory.

:func:`build_map_tiled` streams a cloud file in chunks, spills every point to
the square tiles whose halo holds it (files under a work folder), computes
the few things :func:`mmnav.build_map` derives from the whole cloud
(recentring offset, height filter bands, voxel method, ground plane) from
those files, then maps each tile with its halo in that frame and keeps the
grid cells the tile owns.  The result, a :class:`TiledMap`, shares the grid
of the monolithic map (same origin and resolution), saves to and loads from
a folder, and gives the :class:`~mmnav.TraversabilityMap` of a region or of
all tiles (:meth:`TiledMap.to_map`), which :func:`mmnav.build_graph` accepts.
Which stages are local, their radii, the overlap bound and where a tiled map
may differ from the monolithic one: ``docs/tiled_maps.md``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Union

import numpy as np
import numpy.typing as npt

from . import _core
from ._config import coerce_config
from .io import iter_cloud_chunks
from .mapping import TraversabilityConfig, TraversabilityMap
from .robot import RobotProfile, as_robot, robot_core

PathLike = Union[str, "os.PathLike[str]"]

#: Version of the on-disk layout (``index.json`` + ``tiles/*.npz``).
FORMAT_VERSION = 1
_INDEX = "index.json"
_CHUNK = 1 << 21  # [points] per streamed block
_HIST_BINS = 1 << 16  # bins of the exact selection passes
_MAX_COLUMNS = 1 << 22  # the height filter's column cap (stage 3 of build_map)
_LEVEL_FIELDS = ("elevation", "bottom", "slope", "normal", "step", "roughness", "clearance", "num_points", "label")
_POINT_FIELDS = ("points", "labels", "normals", "slope", "point_level")


def min_overlap(config: TraversabilityConfig | None, robot: RobotProfile | str) -> float:
    """[m] The smallest halo with which every owned cell of a tile sees all the
    data its local stages read (``docs/tiled_maps.md``, "The overlap bound").

    Sum of: voxel edge + normal radius (a point's voxel, outlier test and
    normal), the Eq. 3 fit radius or two cells, plus one (slope, step,
    undersampled tops and sampling holes of the step rule), (min cluster
    size - 1) cluster tolerances + one cell (a noise cluster and its
    surroundings), and the larger of the robot's core square and the biggest
    sampling hole (stage 9b's local tests), plus one cell (stage 10).
    """
    cfg = coerce_config(config, TraversabilityConfig)
    rob = as_robot(robot)
    res = cfg.grid_resolution
    k_core = math.floor(robot_core(rob).inscribed_radius() / res + 1e-9)
    r_point = cfg.voxel_size + cfg.normal_radius
    r8 = r_point + max(cfg.slope_fit_radius, 2 * res) + res
    r9a = r8 + (cfg.min_obstacle_cluster_size - 1) * cfg.cluster_tolerance + res
    r9b = max(r9a + k_core * res, r_point + (1 + (2 * k_core + 1) ** 2) * res)
    return float(r9b + res)


@dataclass
class _Frame:
    """What build_map takes from the whole cloud (mirrors C++ ``MapFrame``)."""

    centroid: np.ndarray
    column_x0: float
    column_y0: float
    column_cell: float
    ncx: int
    ncy: int
    column_lo: np.ndarray
    column_hi: np.ndarray
    downsample_method: str

    def to_core(self) -> Any:
        f = _core.MapFrame()
        f.centroid = self.centroid
        f.column_x0, f.column_y0, f.column_cell = self.column_x0, self.column_y0, self.column_cell
        f.ncx, f.ncy = self.ncx, self.ncy
        f.column_lo, f.column_hi = self.column_lo, self.column_hi
        f.downsample_method = self.downsample_method
        return f


class TiledMap:
    """Tiles of one traversability grid, stored in a folder.

    Tile ``(tx, ty)`` owns the grid cells whose centres lie in
    ``[tx*tile_size, (tx+1)*tile_size) x [ty*tile_size, ...)`` (input frame);
    cell ``(kx, ky)`` covers ``[cx + kx*res, cx + (kx+1)*res) x ...`` with
    ``(cx, cy)`` the first two entries of :attr:`centroid`, as in the
    monolithic map.  Each tile file holds the levels and points of its own
    cells only.  Tiles load lazily; :meth:`to_map` stitches them.
    """

    def __init__(self, directory: PathLike, index: dict[str, Any], *, owned_tmp: bool = False) -> None:
        self.directory = Path(directory)
        self._index = index
        if owned_tmp:
            weakref.finalize(self, shutil.rmtree, str(self.directory), True)

    # --------------------------------------------------------------- metadata
    @property
    def resolution(self) -> float:
        """[m] grid cell edge."""
        return float(self._index["resolution"])

    @property
    def tile_size(self) -> float:
        """[m] tile edge."""
        return float(self._index["tile_size"])

    @property
    def overlap(self) -> float:
        """[m] halo each tile was mapped with."""
        return float(self._index["overlap"])

    @property
    def centroid(self) -> np.ndarray:
        """(3,) [m] recentring offset of the whole cloud (the grid's alignment)."""
        return np.asarray(self._index["centroid"], dtype=np.float64)

    @property
    def ground_plane(self) -> Optional[np.ndarray]:
        """(4,) ground plane (a, b, c, d), input frame, or ``None``."""
        gp = self._index["ground_plane"]
        return None if gp is None else np.asarray(gp, dtype=np.float64)

    @property
    def num_input(self) -> int:
        """Points streamed from the source."""
        return int(self._index["num_input"])

    @property
    def tiles(self) -> list[tuple[int, int]]:
        """Keys ``(tx, ty)`` of the tiles that hold levels."""
        return [(int(t["key"][0]), int(t["key"][1])) for t in self._index["tiles"]]

    @property
    def timings(self) -> dict[str, float]:
        """Wall seconds per pass of the build."""
        return dict(self._index.get("timings", {}))

    def tile(self, key: tuple[int, int]) -> dict[str, np.ndarray]:
        """The arrays of one tile: ``kx0, ky0, nx, ny`` (its cell window),
        ``cell_start`` (local CSR), the level arrays (``elevation``, ``bottom``,
        ``slope``, ``normal``, ``step``, ``roughness``, ``clearance``,
        ``num_points``, ``label``) and the point arrays (``points``,
        ``labels``, ``normals``, ``point_slope``, ``point_level`` local)."""
        entry = next((t for t in self._index["tiles"] if tuple(t["key"]) == tuple(key)), None)
        if entry is None:
            raise ValueError(f"tile {key} is not in the tiled map at '{self.directory}'")
        return _read_tile(self.directory / entry["file"])

    # --------------------------------------------------------------- stitching
    def to_map(self, bounds: Optional[npt.ArrayLike] = None) -> TraversabilityMap:
        """The monolithic :class:`~mmnav.TraversabilityMap` of the tiles that
        meet ``bounds`` ``(xmin, ymin, xmax, ymax)`` [m] (``None``: all), cut
        to the cells whose centres lie in ``bounds``.  Its grid is the
        bounding box of the occupied cells, aligned as the monolithic map's;
        points come grouped by tile.  Memory: the whole stitched region (about
        the size of build_map's result for it), tiles are read one at a time.
        """
        res, c = self.resolution, self.centroid
        box = None if bounds is None else _check_bounds(bounds)
        parts = []
        for t in self._index["tiles"]:
            if box is not None and not _tile_meets(t, box, res, c):
                continue
            parts.append(_crop_tile(_read_tile(self.directory / t["file"]), box, res, c))
        return _stitch(parts, res, c, self.ground_plane)

    # --------------------------------------------------------------- storage
    def save(self, directory: PathLike) -> TiledMap:
        """Copy the tiles and index to ``directory`` (created if needed); returns
        the :class:`TiledMap` stored there."""
        dst = Path(os.fspath(directory))
        dst.mkdir(parents=True, exist_ok=True)
        (dst / "tiles").mkdir(exist_ok=True)
        if dst.resolve() != self.directory.resolve():
            for t in self._index["tiles"]:
                shutil.copyfile(self.directory / t["file"], dst / t["file"])
        (dst / _INDEX).write_text(json.dumps(self._index, indent=1))
        return TiledMap(dst, json.loads(json.dumps(self._index)))

    @classmethod
    def load(cls, directory: PathLike) -> TiledMap:
        """The :class:`TiledMap` saved in ``directory``.

        Raises:
            FileNotFoundError: no folder, no ``index.json`` or a missing tile file (named).
            ValueError: an index that is not valid JSON, of another format version or
                missing fields, or a tile file that cannot be read (named).
        """
        d = Path(os.fspath(directory))
        path = d / _INDEX
        if not path.is_file():
            raise FileNotFoundError(f"tiled map index not found: '{path}'")
        try:
            index = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"tiled map index '{path}' is not valid JSON: {exc}") from None
        if not isinstance(index, dict) or index.get("format") != "mmnav-tiled-map":
            raise ValueError(f"tiled map index '{path}' is not an mmnav tiled map index")
        if index.get("version") != FORMAT_VERSION:
            raise ValueError(f"tiled map index '{path}' has format version {index.get('version')!r}, "
                             f"this mmnav reads version {FORMAT_VERSION}")
        missing = [k for k in ("resolution", "tile_size", "overlap", "centroid", "ground_plane", "tiles",
                               "num_input") if k not in index]
        if missing:
            raise ValueError(f"tiled map index '{path}' lacks {', '.join(missing)}")
        for t in index["tiles"]:
            f = d / t["file"]
            if not f.is_file():
                raise FileNotFoundError(f"tiled map tile file not found: '{f}'")
        return cls(d, index)

    def __repr__(self) -> str:
        return (f"TiledMap({len(self._index['tiles'])} tiles of {self.tile_size:g} m, "
                f"overlap {self.overlap:g} m, resolution {self.resolution:g} m, at '{self.directory}')")


# ------------------------------------------------------------------ tile files

def _read_tile(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"tiled map tile file not found: '{path}'")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:
        raise ValueError(f"tiled map tile file '{path}' cannot be read: {exc}") from None
    need = ("kx0", "ky0", "nx", "ny", "cell_start", "cell") + _LEVEL_FIELDS + (
        "points", "labels", "normals", "point_slope", "point_level")
    lacking = [k for k in need if k not in data]
    if lacking:
        raise ValueError(f"tiled map tile file '{path}' lacks {', '.join(lacking)}")
    return data


def _tile_meets(t: dict[str, Any], box: tuple[float, float, float, float], res: float, c: np.ndarray) -> bool:
    x0 = c[0] + t["kx0"] * res
    y0 = c[1] + t["ky0"] * res
    return not (x0 + t["nx"] * res < box[0] or x0 > box[2] or y0 + t["ny"] * res < box[1] or y0 > box[3])


def _check_bounds(bounds: npt.ArrayLike) -> tuple[float, float, float, float]:
    b = np.asarray(bounds, dtype=np.float64).reshape(-1)
    if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] < b[0] or b[3] < b[1]:
        raise ValueError(f"bounds must be finite (xmin, ymin, xmax, ymax) [m] with xmax >= xmin and "
                         f"ymax >= ymin, got {np.asarray(bounds).tolist()}")
    return float(b[0]), float(b[1]), float(b[2]), float(b[3])


def _crop_tile(t: dict[str, np.ndarray], box: Optional[tuple[float, float, float, float]], res: float,
               c: np.ndarray) -> dict[str, np.ndarray]:
    """The tile with only the levels (and their points) whose cell centre is in ``box``."""
    if box is None:
        return t
    nx = int(t["nx"])
    kx = int(t["kx0"]) + t["cell"] % nx
    ky = int(t["ky0"]) + t["cell"] // nx
    cxs = c[0] + (kx + 0.5) * res
    cys = c[1] + (ky + 0.5) * res
    keep = (cxs >= box[0]) & (cxs <= box[2]) & (cys >= box[1]) & (cys <= box[3])
    return _select_levels(t, keep)


def _select_levels(t: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    """``t`` restricted to the levels flagged in ``keep`` and the points on them."""
    out = dict(t)
    new_id = np.cumsum(keep) - 1
    for k in ("cell",) + _LEVEL_FIELDS:
        out[k] = t[k][keep]
    pkeep = keep[t["point_level"]]
    for k in ("points", "labels", "normals", "point_slope"):
        out[k] = t[k][pkeep]
    out["point_level"] = new_id[t["point_level"][pkeep]].astype(np.int32)
    ncell = int(t["nx"]) * int(t["ny"])
    out["cell_start"] = np.concatenate([[0], np.cumsum(np.bincount(out["cell"], minlength=ncell))]).astype(np.int32)
    return out


def _stitch(parts: list[dict[str, np.ndarray]], res: float, c: np.ndarray,
            ground_plane: Optional[np.ndarray]) -> TraversabilityMap:
    """One TraversabilityMap from tile parts: the grid over the occupied cells,
    levels ordered by cell and, within a cell, as in their tile."""
    gkx = [int(p["kx0"]) + p["cell"] % int(p["nx"]) for p in parts]
    gky = [int(p["ky0"]) + p["cell"] // int(p["nx"]) for p in parts]
    if not parts or sum(len(k) for k in gkx) == 0:
        raise ValueError("the tiled map holds no levels in the requested bounds")
    kx = np.concatenate(gkx)
    ky = np.concatenate(gky)
    kx0, ky0 = int(kx.min()), int(ky.min())
    nx, ny = int(kx.max()) - kx0 + 1, int(ky.max()) - ky0 + 1
    cell = ((ky - ky0) * nx + (kx - kx0)).astype(np.int64)
    order = np.argsort(cell, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    lv = {k: np.concatenate([p[k] for p in parts])[order] for k in _LEVEL_FIELDS}
    offsets = np.cumsum([0] + [len(p["cell"]) for p in parts])[:-1]
    point_level = np.concatenate([rank[p["point_level"] + off] for p, off in zip(parts, offsets)]).astype(np.int32)
    cell_start = np.concatenate([[0], np.cumsum(np.bincount(cell, minlength=nx * ny))]).astype(np.int32)
    gp = np.zeros(4) if ground_plane is None else ground_plane
    core = _core.map_from_arrays(
        points=np.concatenate([p["points"] for p in parts]).reshape(-1, 3),
        labels=np.concatenate([p["labels"] for p in parts]).astype(np.uint8),
        normals=np.concatenate([p["normals"] for p in parts]).reshape(-1, 3),
        slope=np.concatenate([p["point_slope"] for p in parts]),
        point_level=point_level, centroid=c, ground_plane=gp, ground_plane_found=ground_plane is not None,
        resolution=res, x0=float(c[0] + kx0 * res), y0=float(c[1] + ky0 * res), nx=nx, ny=ny,
        cell_start=cell_start, cell=cell[order].astype(np.int32), elevation=lv["elevation"], bottom=lv["bottom"],
        level_slope=lv["slope"], level_normal=lv["normal"].reshape(-1, 3), step=lv["step"],
        roughness=lv["roughness"], clearance=lv["clearance"], num_points=lv["num_points"].astype(np.int32),
        level_label=lv["label"].astype(np.uint8))
    return TraversabilityMap(core)


# ------------------------------------------------------------------ streaming passes

class _Spill:
    """Pass 1: the source's finite points, spilled to the tiles whose rectangle
    grown by ``margin`` holds them (raw float64 files), with counts and extent."""

    def __init__(self, folder: Path, tile: float, margin: float) -> None:
        self.folder, self.tile, self.margin = folder, tile, margin
        self.num_input = 0
        self.num_finite = 0
        self.lo = np.full(3, np.inf)
        self.hi = np.full(3, -np.inf)
        self.keys: set[tuple[int, int]] = set()

    def path(self, key: tuple[int, int]) -> Path:
        return self.folder / f"spill_{key[0]}_{key[1]}.f64"

    def add(self, block: np.ndarray) -> None:
        self.num_input += len(block)
        pts = block[np.isfinite(block).all(axis=1)]
        if len(pts) == 0:
            return
        self.num_finite += len(pts)
        np.minimum(self.lo, pts.min(axis=0), out=self.lo)
        np.maximum(self.hi, pts.max(axis=0), out=self.hi)
        t, m = self.tile, self.margin
        own = np.floor(pts[:, :2] / t).astype(np.int64)
        if m >= t:
            self._add_wide(pts, own)
            return
        # a point is also in the grown square of the tile below (above) when it
        # lies within m of its own tile's lower (upper) edge
        near = {-1: pts[:, :2] < own * t + m, 1: pts[:, :2] >= (own + 1) * t - m}
        for dx in (0, -1, 1):
            for dy in (0, -1, 1):
                if dx == 0 and dy == 0:
                    self._write(pts, own[:, 0], own[:, 1])
                    continue
                sel = np.ones(len(pts), dtype=bool)
                if dx:
                    sel &= near[dx][:, 0]
                if dy:
                    sel &= near[dy][:, 1]
                if sel.any():
                    self._write(pts[sel], own[sel, 0] + dx, own[sel, 1] + dy)

    def _add_wide(self, pts: np.ndarray, own: np.ndarray) -> None:
        """add() for a margin of a tile or more: every tile within reach is tested."""
        t, m = self.tile, self.margin
        reach = int(math.ceil(m / t))
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                bx, by = own[:, 0] + dx, own[:, 1] + dy
                sel = ((pts[:, 0] >= bx * t - m) & (pts[:, 0] < (bx + 1) * t + m)
                       & (pts[:, 1] >= by * t - m) & (pts[:, 1] < (by + 1) * t + m))
                if sel.any():
                    self._write(pts[sel], bx[sel], by[sel])

    def _write(self, pts: np.ndarray, bx: np.ndarray, by: np.ndarray) -> None:
        bx0, by0 = int(bx.min()), int(by.min())
        width = int(by.max()) - by0 + 1
        key = (bx - bx0) * width + (by - by0)
        if int(key.max()) < (1 << 15):
            key = key.astype(np.int16)  # numpy sorts 16-bit keys by radix (stable)
        order = np.argsort(key, kind="stable")
        counts = np.bincount(key, minlength=int(key.max()) + 1)
        bounds = np.concatenate([[0], np.cumsum(counts)])
        for u in np.nonzero(counts)[0]:
            k = (bx0 + int(u) // width, by0 + int(u) % width)
            self.keys.add(k)
            with open(self.path(k), "ab") as f:
                f.write(np.ascontiguousarray(pts[order[bounds[u]:bounds[u + 1]]]).tobytes())

    def read(self, key: tuple[int, int]) -> np.ndarray:
        return np.fromfile(self.path(key), dtype=np.float64).reshape(-1, 3)

    def owned_blocks(self) -> Iterator[np.ndarray]:
        """Each spilled point once: in the spill of the tile that contains it."""
        for key in sorted(self.keys):
            pts = self.read(key)
            own = np.floor(pts[:, :2] / self.tile).astype(np.int64)
            yield pts[(own[:, 0] == key[0]) & (own[:, 1] == key[1])]


def _select_kth(values: Callable[[], Iterator[np.ndarray]], k: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The exact k-th smallest (0-based) of each column of the (n, A) blocks
    the streams yield: histogram passes (all columns at once) narrow each
    column's range until the bin holding rank k is small, then that bin's
    values are collected and partitioned."""
    cap = 1 << 22
    lo, hi = np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
    axes = len(lo)
    while True:
        span = hi - lo
        below = np.zeros(axes, dtype=np.int64)
        counts = np.zeros((axes, _HIST_BINS), dtype=np.int64)
        for block in values():
            for a in range(axes):
                v = block[:, a]
                below[a] += int(np.count_nonzero(v < lo[a]))
                counts[a] += np.bincount(_bins(v[(v >= lo[a]) & (v <= hi[a])], lo[a], span[a]), minlength=_HIST_BINS)
        cum = np.cumsum(counts, axis=1)
        r = k - below
        if not np.all((r >= 0) & (r < cum[:, -1])):
            raise RuntimeError("exact selection lost its rank (non-deterministic input stream)")
        b = np.array([int(np.searchsorted(cum[a], r[a], side="right")) for a in range(axes)])
        r_in = [int(r[a] - (cum[a, b[a] - 1] if b[a] > 0 else 0)) for a in range(axes)]
        if all(counts[a, b[a]] <= cap or span[a] == 0.0 for a in range(axes)):
            picked: list[list[np.ndarray]] = [[] for _ in range(axes)]
            for block in values():
                for a in range(axes):
                    v = block[:, a]
                    v = v[(v >= lo[a]) & (v <= hi[a])]
                    picked[a].append(v[_bins(v, lo[a], span[a]) == b[a]])
            return np.array([np.partition(np.concatenate(picked[a]), r_in[a])[r_in[a]] for a in range(axes)])
        for a in range(axes):
            if counts[a, b[a]] > cap and span[a] > 0.0:
                new_lo = np.nextafter(lo[a] + span[a] * b[a] / _HIST_BINS, -np.inf)
                new_hi = np.nextafter(lo[a] + span[a] * (b[a] + 1) / _HIST_BINS, np.inf)
                lo[a], hi[a] = max(new_lo, lo[a]), min(new_hi, hi[a])


def _bins(v: np.ndarray, lo: float, span: float) -> np.ndarray:
    if span == 0.0:
        return np.zeros(len(v), dtype=np.int64)
    return np.clip(((v - lo) * (_HIST_BINS / span)).astype(np.int64), 0, _HIST_BINS - 1)


def _recentring_offset(spill: _Spill, res: float) -> np.ndarray:
    """Stage 2's offset of the whole cloud: the upper median point, minus half a cell in x, y."""
    med = _select_kth(spill.owned_blocks, spill.num_finite // 2, spill.lo, spill.hi)
    return np.array([med[0] - 0.5 * res, med[1] - 0.5 * res, med[2]])


def _recentred(pts: np.ndarray, c: np.ndarray) -> np.ndarray:
    """float32 p - c, as build_map computes it (difference in float64, then rounded)."""
    out: np.ndarray = (pts - c).astype(np.float32)
    return out


def _column_layout(spill: _Spill, c: np.ndarray, cfg: TraversabilityConfig) -> tuple[float, float, float, int, int]:
    """Stage 3's columns over the whole cloud: corner, edge and counts."""
    lo = (spill.lo - c).astype(np.float32).astype(np.float64)
    hi = (spill.hi - c).astype(np.float32).astype(np.float64)
    cell = cfg.height_filter_cell_size
    while True:
        fx = math.floor((hi[0] - lo[0]) / cell) + 1.0
        fy = math.floor((hi[1] - lo[1]) / cell) + 1.0
        if fx * fy <= float(_MAX_COLUMNS):
            return float(lo[0]), float(lo[1]), cell, int(fx), int(fy)
        cell *= 2.0


def _columns_of(q: np.ndarray, x0: float, y0: float, cell: float, ncx: int, ncy: int) -> np.ndarray:
    ix = np.minimum(ncx - 1, ((q[:, 0].astype(np.float64) - x0) / cell).astype(np.int64))
    iy = np.minimum(ncy - 1, ((q[:, 1].astype(np.float64) - y0) / cell).astype(np.int64))
    return iy * ncx + ix


def _column_bands(spill: _Spill, c: np.ndarray, cfg: TraversabilityConfig,
                  layout: tuple[float, float, float, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Stage 3's band per column: each column's reference is the exact
    height_reference_percentile of its float32 z; the band is the 3x3
    neighbourhood's lowest reference - below and highest + above."""
    x0, y0, cell, ncx, ncy = layout
    ncol = ncx * ncy
    zmin = np.full(ncol, np.inf, dtype=np.float32)
    zmax = np.full(ncol, -np.inf, dtype=np.float32)
    count = np.zeros(ncol, dtype=np.int64)
    for pts in spill.owned_blocks():
        q = _recentred(pts, c)
        col = _columns_of(q, x0, y0, cell, ncx, ncy)
        np.minimum.at(zmin, col, q[:, 2])
        np.maximum.at(zmax, col, q[:, 2])
        count += np.bincount(col, minlength=ncol)
    kth = np.floor(cfg.height_reference_percentile / 100.0 * (count - 1).astype(np.float64)).astype(np.int64)
    ref = _column_kth(spill, c, layout, zmin, zmax, count, kth)
    return _bands_from_references(ref, ncx, ncy, cfg)


def _column_kth(spill: _Spill, c: np.ndarray, layout: tuple[float, float, float, int, int], zmin: np.ndarray,
                zmax: np.ndarray, count: np.ndarray, kth: np.ndarray) -> np.ndarray:
    """The kth smallest float32 z of every column (NaN where empty): a
    histogram pass over each column's own z range, then the values of the bin
    holding rank kth."""
    x0, y0, cell, ncx, ncy = layout
    ncol = ncx * ncy
    nb = int(max(16, min(4096, (1 << 24) // max(ncol, 1))))
    lo = zmin.astype(np.float64)
    span = np.where(count > 0, zmax.astype(np.float64) - lo, 0.0)

    def bins(q: np.ndarray, col: np.ndarray) -> np.ndarray:
        s = span[col]
        b = np.where(s > 0, (q[:, 2].astype(np.float64) - lo[col]) * (nb / np.where(s > 0, s, 1.0)), 0.0)
        return np.clip(b.astype(np.int64), 0, nb - 1)

    hist = np.zeros(ncol * nb, dtype=np.int64)
    for pts in spill.owned_blocks():
        q = _recentred(pts, c)
        col = _columns_of(q, x0, y0, cell, ncx, ncy)
        hist += np.bincount(col * nb + bins(q, col), minlength=ncol * nb)
    cum = np.cumsum(hist.reshape(ncol, nb), axis=1)
    target = np.array([np.searchsorted(cum[i], kth[i], side="right") if count[i] > 0 else -1
                       for i in range(ncol)], dtype=np.int64)
    before = np.where(target > 0, cum[np.arange(ncol), np.maximum(target - 1, 0)], 0)
    picked: list[list[np.ndarray]] = [[] for _ in range(ncol)]
    for pts in spill.owned_blocks():
        q = _recentred(pts, c)
        col = _columns_of(q, x0, y0, cell, ncx, ncy)
        sel = bins(q, col) == target[col]
        zc, cc = q[sel, 2], col[sel]
        order = np.argsort(cc, kind="stable")
        zc, cc = zc[order], cc[order]
        starts = np.searchsorted(cc, np.arange(ncol + 1))
        for i in np.nonzero(starts[1:] > starts[:-1])[0]:
            picked[i].append(zc[starts[i]:starts[i + 1]])
    ref = np.full(ncol, np.nan, dtype=np.float32)
    for i in np.nonzero(count > 0)[0]:
        vals = np.concatenate(picked[i])
        r = int(kth[i] - before[i])
        ref[i] = np.partition(vals, r)[r]
    return ref


def _bands_from_references(ref: np.ndarray, ncx: int, ncy: int,
                           cfg: TraversabilityConfig) -> tuple[np.ndarray, np.ndarray]:
    grid = ref.reshape(ncy, ncx)
    pad = np.pad(grid, 1, constant_values=np.nan)
    stack = np.stack([pad[1 + dy:1 + dy + ncy, 1 + dx:1 + dx + ncx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    empty = np.all(np.isnan(stack), axis=0)
    mn = np.where(empty, np.float32(np.inf), np.nanmin(np.where(np.isnan(stack), np.inf, stack), axis=0))
    mx = np.where(empty, np.float32(-np.inf), np.nanmax(np.where(np.isnan(stack), -np.inf, stack), axis=0))
    lo = (mn.astype(np.float32) - np.float32(cfg.height_filter_below)).astype(np.float32).reshape(-1)
    hi = (mx.astype(np.float32) + np.float32(cfg.height_filter_above)).astype(np.float32).reshape(-1)
    return lo, hi


def _downsample_method(spill: _Spill, c: np.ndarray, cfg: TraversabilityConfig,
                       layout: tuple[float, float, float, int, int], lo: np.ndarray, hi: np.ndarray) -> str:
    """Stage 4's choice on the whole height-filtered cloud: PCL's voxel grid
    unless its int32 voxel index would overflow (then the 64-bit one)."""
    if not cfg.voxel_size > 0.0:
        return "none"
    x0, y0, cell, ncx, ncy = layout
    mn = np.full(3, np.inf, dtype=np.float32)
    mx = np.full(3, -np.inf, dtype=np.float32)
    for pts in spill.owned_blocks():
        q = _recentred(pts, c)
        col = _columns_of(q, x0, y0, cell, ncx, ncy)
        q = q[(q[:, 2] >= lo[col]) & (q[:, 2] <= hi[col])]
        if len(q):
            mn = np.minimum(mn, q.min(axis=0))
            mx = np.maximum(mx, q.max(axis=0))
    inv = np.float32(1.0) / np.float32(cfg.voxel_size)
    count = 1.0
    for a in range(3):
        count *= math.floor(float(np.float32((mx[a] - mn[a]) * inv))) + 1.0
    big = count > float(np.iinfo(np.int32).max) or any(
        abs(float(v) * float(inv)) > 1e9 for v in (*mn, *mx))
    return "hashed" if big else "pcl"


# ------------------------------------------------------------------ the build

def _check_tiling(tile_size: float, overlap: Optional[float], cfg: TraversabilityConfig,
                  robot: RobotProfile) -> float:
    for name, v in (("tile_size", tile_size), ("overlap", overlap)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float, np.number))
                              or not math.isfinite(float(v))):
            raise ValueError(f"{name} must be a finite number [m], got {v!r}")
    if not tile_size > 0:
        raise ValueError(f"tile_size must be > 0 [m], got {tile_size!r}")
    if tile_size < cfg.grid_resolution:
        raise ValueError(f"tile_size must be >= config.grid_resolution ({cfg.grid_resolution:g} m), got {tile_size!r}")
    bound = min_overlap(cfg, robot)
    if overlap is None:
        return bound
    if not float(overlap) >= bound:
        raise ValueError(f"overlap must be >= {bound:.6g} m for this config and robot (the sum of the local "
                         f"stages' radii, docs/tiled_maps.md), got {overlap!r}")
    return float(overlap)


def _source_blocks(source: Any, chunk: int) -> Iterator[np.ndarray]:
    if isinstance(source, (str, os.PathLike)):
        yield from iter_cloud_chunks(source, chunk)
        return
    arr = np.asarray(source)
    if arr.dtype.kind not in "iuf" or arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"source must be a cloud file path or a numeric array of shape (N, 3), "
                         f"got {type(source).__name__} {getattr(arr, 'dtype', '')} {getattr(arr, 'shape', '')}")
    for i in range(0, len(arr), chunk):
        yield np.asarray(arr[i:i + chunk], dtype=np.float64)


def _owned_range(b: int, tile: float, c: float, res: float) -> tuple[int, int]:
    """Cells k (along one axis) whose centre c + (k + 0.5) res lies in tile b."""
    lo = math.ceil((b * tile - c) / res - 0.5)
    hi = math.ceil(((b + 1) * tile - c) / res - 0.5)
    return lo, hi


def _map_tile(spill: _Spill, key: tuple[int, int], frame: _Frame, core_robot: Any, core_cfg: Any,
              res: float, halo: float) -> Optional[dict[str, np.ndarray]]:
    """Pass 2 for one tile: build_map of its spilled window in the whole
    cloud's frame, cut to the cells it owns."""
    c = frame.centroid
    kx0, kx1 = _owned_range(key[0], spill.tile, c[0], res)
    ky0, ky1 = _owned_range(key[1], spill.tile, c[1], res)
    if kx1 <= kx0 or ky1 <= ky0:
        return None
    pts = spill.read(key)
    win = ((pts[:, 0] >= c[0] + kx0 * res - halo) & (pts[:, 0] < c[0] + kx1 * res + halo)
           & (pts[:, 1] >= c[1] + ky0 * res - halo) & (pts[:, 1] < c[1] + ky1 * res + halo))
    pts = np.ascontiguousarray(pts[win])
    if len(pts) < 3:
        return None
    m = _core.build_map_window(pts, core_robot, core_cfg, frame.to_core())
    g = m.grid
    if g.num_levels == 0:
        return None
    wkx = int(round((g.x0 - c[0]) / res))
    wky = int(round((g.y0 - c[1]) / res))
    cell = np.asarray(g.cell)
    gx = wkx + cell % g.nx
    gy = wky + cell // g.nx
    keep = (gx >= kx0) & (gx < kx1) & (gy >= ky0) & (gy < ky1)
    if not keep.any():
        return None
    full: dict[str, np.ndarray] = {
            "kx0": np.array(kx0), "ky0": np.array(ky0), "nx": np.array(kx1 - kx0), "ny": np.array(ky1 - ky0),
            "cell": ((gy - ky0) * (kx1 - kx0) + (gx - kx0)).astype(np.int32),
            "elevation": np.array(g.elevation), "bottom": np.array(g.bottom), "slope": np.array(g.slope),
            "normal": np.array(g.normal), "step": np.array(g.step), "roughness": np.array(g.roughness),
            "clearance": np.array(g.clearance), "num_points": np.array(g.num_points),
            "label": np.array(g.label), "points": np.array(m.points), "labels": np.array(m.labels),
            "normals": np.array(m.normals), "point_slope": np.array(m.slope),
            "point_level": np.array(m.point_level), "cell_start": np.zeros(1, dtype=np.int32)}
    return _select_levels(full, keep)


def _ground_plane(folder: Path, entries: list[dict[str, Any]], cfg: TraversabilityConfig,
                  c: np.ndarray) -> Optional[list[float]]:
    """Stage 5 on an evenly strided subsample of all tiles' points."""
    total = sum(int(e["num_points"]) for e in entries)
    if total < 3:
        return None
    stride = max(1, -(-total // cfg.ransac_max_points))
    sub, offset = [], 0
    for e in entries:
        n = int(e["num_points"])
        first = (-offset) % stride
        if first < n:
            sub.append(_read_tile(folder / e["file"])["points"][first::stride])
        offset += n
    plane, found = _core.fit_ground_plane_in_frame(np.ascontiguousarray(np.concatenate(sub)), cfg.to_core(), c)
    return [float(v) for v in plane] if found else None


def build_map_tiled(
    source: Union[PathLike, npt.ArrayLike],
    robot: RobotProfile | str,
    config: TraversabilityConfig | None = None,
    *,
    tile_size: float = 50.0,
    overlap: Optional[float] = None,
    workdir: Optional[PathLike] = None,
    chunk_points: int = _CHUNK,
) -> TiledMap:
    """The traversability map of a cloud that need not fit in memory, as tiles.

    Args:
        source: a PCD (ascii/binary), PLY, LAS/LAZ or ``.npy`` path, read in
            chunks of ``chunk_points``; or an (N, 3) array (tests, small clouds).
        robot, config: as for :func:`mmnav.build_map`.
        tile_size: [m] edge of the square tiles (input frame xy, aligned to
            multiples of it); each owns the grid cells whose centres it holds.
        overlap: [m] halo mapped around each tile; at least
            :func:`min_overlap` (the default).
        workdir: folder for the spill files (removed at the end) and the
            tiles (kept: the returned map lives there); ``None``: a temporary
            folder removed with the map (:meth:`TiledMap.save` keeps it).

    Memory: one chunk, the spilled window of one tile and its map, and the
    per-column tables of the height filter; disk: about 24 bytes per point
    times (1 + overlap/tile_size)^2 while building, then the tiles.

    Raises:
        ValueError: ``tile_size <= 0`` or below the grid resolution, an
            ``overlap`` below :func:`min_overlap` (the message states the
            bound), a bad config/profile, an unreadable chunk (file and byte
            offset named), or fewer than 3 finite points.
        FileNotFoundError: ``source`` does not exist.
    """
    import time

    cfg = coerce_config(config, TraversabilityConfig)
    rob = as_robot(robot)
    core_robot, core_cfg = robot_core(rob), cfg.to_core()
    core_cfg.validate_for(core_robot)
    halo = _check_tiling(tile_size, overlap, cfg, rob)
    tile = float(tile_size)
    if workdir is None:
        folder, owned_tmp = Path(tempfile.mkdtemp(prefix="mmnav_tiled_")), True
    else:
        folder, owned_tmp = Path(os.fspath(workdir)), False
        folder.mkdir(parents=True, exist_ok=True)
    spill_dir = Path(tempfile.mkdtemp(prefix="spill_", dir=folder))
    (folder / "tiles").mkdir(exist_ok=True)
    timings: dict[str, float] = {}
    try:
        t0 = time.perf_counter()
        spill = _Spill(spill_dir, tile, halo + 2.0 * cfg.grid_resolution)
        for block in _source_blocks(source, int(chunk_points)):
            spill.add(block)
        if spill.num_finite < 3:
            raise ValueError(f"source holds {spill.num_finite} finite point(s), a map needs at least 3")
        timings["spill"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        c = _recentring_offset(spill, cfg.grid_resolution)
        layout = _column_layout(spill, c, cfg)
        lo, hi = _column_bands(spill, c, cfg, layout)
        method = _downsample_method(spill, c, cfg, layout, lo, hi)
        frame = _Frame(c, layout[0], layout[1], layout[2], layout[3], layout[4], lo, hi, method)
        timings["frame"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        entries = []
        for key in sorted(spill.keys):
            t = _map_tile(spill, key, frame, core_robot, core_cfg, cfg.grid_resolution, halo)
            if t is None:
                continue
            name = f"tiles/tile_{key[0]}_{key[1]}.npz"
            np.savez(folder / name, **t)  # type: ignore[arg-type]
            entries.append({"key": [key[0], key[1]], "file": name, "kx0": int(t["kx0"]), "ky0": int(t["ky0"]),
                            "nx": int(t["nx"]), "ny": int(t["ny"]), "num_levels": int(len(t["cell"])),
                            "num_points": int(len(t["points"]))})
        timings["tiles"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        plane = _ground_plane(folder, entries, cfg, c)
        timings["ground_plane"] = time.perf_counter() - t0
    except BaseException:
        if owned_tmp:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(spill_dir, ignore_errors=True)
    index = {"format": "mmnav-tiled-map", "version": FORMAT_VERSION, "resolution": cfg.grid_resolution,
             "tile_size": tile, "overlap": halo, "centroid": [float(v) for v in c], "ground_plane": plane,
             "num_input": spill.num_input, "num_finite": spill.num_finite, "downsample_method": method,
             "config": cfg.to_dict(), "tiles": entries, "timings": timings}
    (folder / _INDEX).write_text(json.dumps(index, indent=1))
    return TiledMap(folder, index, owned_tmp=owned_tmp)
