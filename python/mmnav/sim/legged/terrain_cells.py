"""Foot placement on the cells of the robot's own map: touchdown heights and
step edges from the planner's graph.

The graph holds one vertex per traversable map cell and level, at the cell's
centre in x, y and at its ground height in z (a step inside a cell gives the
cell the higher tread's height), with the cell's surface normal.
:class:`StepCells` indexes those vertices by cell and answers, for a
foothold, the height of the cell under it (the vertex's tangent plane, exact
on a ramp, within a cell's slope on a tread) and whether the cell is next to a
step edge (a neighbour on the same level differs by more than
``edge_height``).  :meth:`StepCells.foothold` moves a foothold off such cells
to the nearest point of a cell that is not, so a foot lands mid-tread, not on
a riser's edge.  World frame ENU, metres.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1))


class StepCells:
    """The graph's vertices by map cell.

    ``positions`` (V, 3) [m] vertices at cell centres (``TraversabilityGraph.positions``),
    ``normals`` (V, 3) their surface normals, ``resolution`` [m] the cell size.
    ``edge_height`` [m]: a cell whose neighbour on the same level is higher or
    lower by more than this is next to a step edge; ``level_gap`` [m]: vertices
    of one cell further apart than this in z are on different levels (a bridge
    over a passage); ``margin`` [m]: a moved foothold keeps this far inside its
    cell.
    """

    def __init__(self, positions: Any, normals: Any, resolution: float, edge_height: float = 0.035,
                 level_gap: float = 0.25, margin: float = 0.03) -> None:
        p = np.asarray(positions, dtype=np.float64)
        n = np.asarray(normals, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0 or n.shape != p.shape:
            raise ValueError(f"step cells: positions and normals must be (V, 3) arrays, V >= 1, got shapes "
                             f"{p.shape} and {n.shape}")
        if not resolution > 0:
            raise ValueError(f"step cells: resolution must be > 0 [m], got {resolution}")
        if not (edge_height > 0 and level_gap > edge_height and 0 <= margin < 0.5 * resolution):
            raise ValueError(f"step cells: need edge_height > 0, level_gap > edge_height and 0 <= margin < "
                             f"resolution / 2, got {edge_height}, {level_gap}, {margin}")
        self.resolution = float(resolution)
        self.edge_height, self.level_gap, self.margin = float(edge_height), float(level_gap), float(margin)
        self._x0 = float(p[:, 0].min()) - 0.5 * self.resolution  # vertices sit at cell centres
        self._y0 = float(p[:, 1].min()) - 0.5 * self.resolution
        nz = np.maximum(np.abs(n[:, 2]), 1e-3) * np.where(n[:, 2] < 0, -1.0, 1.0)
        gx, gy = (-n[:, 0] / nz).tolist(), (-n[:, 1] / nz).tolist()  # dz/dx, dz/dy of each vertex's plane
        ij = np.floor((p[:, :2] - [self._x0, self._y0]) / self.resolution).astype(np.int64).tolist()
        self._cells: dict[tuple[int, int], list[tuple[float, float, float, float, float]]] = {}
        for (i, j), (x, y, z), a, b in zip(ij, p.tolist(), gx, gy):
            self._cells.setdefault((i, j), []).append((x, y, z, a, b))

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(i, j) index of the cell holding (x, y) [m]."""
        return math.floor((x - self._x0) / self.resolution), math.floor((y - self._y0) / self.resolution)

    def _vertex(self, cell: tuple[int, int], z_hint: float) -> tuple[float, float, float, float, float] | None:
        """The cell's vertex on the level nearest ``z_hint`` [m], or None (no vertex there)."""
        rows = self._cells.get(cell)
        if not rows:
            return None
        return min(rows, key=lambda r: abs(r[2] - z_hint)) if len(rows) > 1 else rows[0]

    def height(self, x: float, y: float, z_hint: float) -> float | None:
        """[m] ground height at (x, y): the tangent plane of the cell's vertex on the level nearest
        ``z_hint``; None where the map has no vertex (an obstacle's or an unseen cell)."""
        v = self._vertex(self.cell_of(x, y), z_hint)
        if v is None:
            return None
        vx, vy, vz, a, b = v
        return vz + a * (x - vx) + b * (y - vy)

    def is_edge(self, cell: tuple[int, int], z: float) -> bool:
        """A neighbour of ``cell`` (4-connected) on the level of ``z`` [m] differs from it by more
        than ``edge_height``; cells without a vertex do not count."""
        i, j = cell
        for di, dj in _NEIGHBOURS:
            v = self._vertex((i + di, j + dj), z)
            if v is not None and self.edge_height < abs(v[2] - z) < self.level_gap:
                return True
        return False

    def foothold(self, x: float, y: float, z_hint: float, search: float) -> tuple[float, float] | None:
        """A foothold near (x, y) [m] off the step edges: (x, y) itself when its cell is not next to
        an edge, else the nearest point (``margin`` inside the cell) of the nearest such cell within
        ``search`` [m]; None when the map has no vertex at (x, y) or no such cell is in reach."""
        cell = self.cell_of(x, y)
        v = self._vertex(cell, z_hint)
        if v is None:
            return None
        if not self.is_edge(cell, v[2]):
            return x, y
        res, m = self.resolution, self.margin
        ring = int(math.ceil(search / res))
        best, best_d = None, math.inf
        for di in range(-ring, ring + 1):
            for dj in range(-ring, ring + 1):
                c = (cell[0] + di, cell[1] + dj)
                w = self._vertex(c, v[2])
                if w is None or abs(w[2] - v[2]) >= self.level_gap or self.is_edge(c, w[2]):
                    continue
                lo_x, lo_y = self._x0 + c[0] * res + m, self._y0 + c[1] * res + m
                px = min(max(x, lo_x), lo_x + res - 2 * m) if di else x  # moved along the axes it changes cell in
                py = min(max(y, lo_y), lo_y + res - 2 * m) if dj else y
                d = math.hypot(px - x, py - y)
                if d < best_d:
                    best, best_d = (px, py), d
        return best if best_d <= search else None

    def max_height(self, x0: float, y0: float, x1: float, y1: float, z_hint: float, step: float) -> float:
        """[m] the highest ground of the cells on the straight xy segment (x0, y0) -> (x1, y1) [m],
        sampled every ``step`` [m], on levels within ``level_gap`` of ``z_hint``; -inf where none."""
        n = max(1, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / step)))
        top = -math.inf
        for k in range(n + 1):
            u = k / n
            v = self._vertex(self.cell_of(x0 + (x1 - x0) * u, y0 + (y1 - y0) * u), z_hint)
            if v is not None and abs(v[2] - z_hint) < self.level_gap and v[2] > top:
                top = v[2]
        return top


def step_cells(terrain: Any, **kwargs: Any) -> StepCells | None:
    """:class:`StepCells` of a graph-like ``terrain`` (``.positions``, ``.normals``, ``.resolution``);
    None for a terrain without cells (a :class:`mmnav.TerrainSurface`, or None)."""
    if terrain is None or not all(hasattr(terrain, k) for k in ("positions", "normals", "resolution")):
        return None
    return StepCells(terrain.positions, terrain.normals, float(terrain.resolution), **kwargs)
