"""Independent completeness reference for a rectangular robot in an L-shaped corridor.

Test helper, numpy only; it uses nothing of mmnav's footprint or planning code.

* :func:`l_corridor_walls` gives the walls of an L corridor as axis-aligned
  rectangles (the geometry of ``mmnav.sim.scenes`` ``corridor``, turning left);
  :func:`wall_outline_points` samples their outlines densely in xy (the
  obstacle points of the reference) and :func:`corridor_cloud` samples floor
  and walls as a 3D cloud for ``mmnav.build_map``.
* :func:`free_pose_grid` marks which poses (x, y, theta) of a regular grid are
  collision-free for the L x W box grown by ``margin`` (a point collides when
  its distance to the box is <= margin: every obstacle point is a sphere of
  that radius, the graph's ``obstacle_margin``).
* :func:`reachable` flood-fills the free grid (6 neighbours, theta wrapping).
  The box is symmetric under a half turn, so theta spans [0, pi).
* :func:`corridor_verdict` runs both on the corner of an L corridor and
  answers whether a free pose in the second leg can be reached from the first.
* :func:`poses_free` is the exact test of single poses (a planner's path).
* :func:`analytic_min_width` is the classical bound: a W x L rectangle turns
  a right-angle corner between corridors of width w when
  L <= 2 (sqrt(2) w - W), i.e. w >= (L/2 + W) / sqrt(2).

Discretisation (see ``docs/planner.md``, "Completeness in L corridors"):
with ``rigorous="impassable"`` the box is shrunk by the largest displacement
between a pose and its nearest grid pose, so "not reachable" proves that no
continuous motion exists; with ``rigorous="passable"`` the box is grown by the
largest displacement between a pose on a grid step and the nearer end of the
step plus half the point spacing, so "reachable" proves that one exists.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

#: [m] wall slab thickness of the L corridor (as in ``mmnav.sim.scenes``).
WALL_T = 0.2


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle [x0, x1] x [y0, y1] [m]."""

    x0: float
    x1: float
    y0: float
    y1: float


@dataclass(frozen=True)
class LCorridor:
    """L corridor of clear ``width`` [m]: centre line from (0, 0) along +x to the
    corner (leg1, 0), then along +y to (leg1, leg2); closed 1 m behind the start
    and 0.6 m past the end."""

    width: float
    leg1: float = 3.0
    leg2: float = 2.5
    height: float = 1.2

    @property
    def start(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0])

    @property
    def goal(self) -> np.ndarray:
        return np.array([self.leg1, self.leg2, 0.0])

    def interior(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """bool: (x, y) lies strictly inside the free space of the corridor."""
        h = 0.5 * self.width
        leg_a = (x > -1.0) & (x < self.leg1 + h) & (np.abs(y) < h)
        leg_b = (np.abs(x - self.leg1) < h) & (y > -h) & (y < self.leg2 + 0.6)
        return np.asarray(leg_a | leg_b)


def l_corridor_walls(c: LCorridor) -> list[Rect]:
    """The six wall slabs of ``c`` (outer and inner walls of both legs, back, end)."""
    h, t = 0.5 * c.width, WALL_T
    back, end = -1.0, c.leg2 + 0.6
    return [
        Rect(back - t, c.leg1 + h + t, -h - t, -h),  # outer wall of leg 1
        Rect(c.leg1 + h, c.leg1 + h + t, -h - t, end + t),  # outer wall of leg 2
        Rect(back - t, c.leg1 - h, h, h + t),  # inner wall of leg 1
        Rect(c.leg1 - h - t, c.leg1 - h, h, end + t),  # inner wall of leg 2
        Rect(back - t, back, -h, h),  # back wall
        Rect(c.leg1 - h, c.leg1 + h, end, end + t),  # end wall
    ]


def wall_outline_points(walls: list[Rect], spacing: float = 0.005) -> np.ndarray:
    """(M, 2) [m] points along every wall outline, at most ``spacing`` apart, corners included."""
    out = []
    for r in walls:
        corners = [(r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1), (r.x0, r.y0)]
        for (ax, ay), (bx, by) in zip(corners[:-1], corners[1:]):
            n = max(1, int(math.ceil(math.hypot(bx - ax, by - ay) / spacing)))
            s = np.arange(n) / n
            out.append(np.column_stack([ax + s * (bx - ax), ay + s * (by - ay)]))
    return np.concatenate(out)


def corridor_cloud(c: LCorridor, seed: int = 0, density: float = 400.0,
                   floor_density: float = 1600.0) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic scan of ``c``: (points (N, 3) [m], is_wall (N,) bool).  The floor (z = 0) outside
    the wall footprints at ``floor_density``, the four sides and the top of each wall at ``density``
    points per m^2, uniformly at random.  The floor is dense enough that every 0.1 m map cell keeps
    points after the map's 5 cm voxel filter (at 400 per m^2 about 2.5 % of the corridor's cells are
    empty, and their vertices missing)."""
    rng = np.random.default_rng(seed)
    walls = l_corridor_walls(c)
    parts = []

    def face(origin: np.ndarray, u: np.ndarray, v: np.ndarray, per_m2: float = density) -> np.ndarray:
        n = int(round(float(np.linalg.norm(np.cross(u, v))) * per_m2))
        st = rng.random((n, 2))
        return np.asarray(origin + st[:, :1] * u + st[:, 1:] * v)

    x0, x1 = min(r.x0 for r in walls) - 0.3, max(r.x1 for r in walls) + 0.3
    y0, y1 = min(r.y0 for r in walls) - 0.3, max(r.y1 for r in walls) + 0.3
    floor = face(np.array([x0, y0, 0.0]), np.array([x1 - x0, 0.0, 0.0]), np.array([0.0, y1 - y0, 0.0]),
                 floor_density)
    inside = np.zeros(len(floor), dtype=bool)
    for r in walls:
        inside |= (floor[:, 0] >= r.x0) & (floor[:, 0] <= r.x1) & (floor[:, 1] >= r.y0) & (floor[:, 1] <= r.y1)
    parts.append(floor[~inside])
    zh = np.array([0.0, 0.0, c.height])
    for r in walls:
        ex, ey = np.array([r.x1 - r.x0, 0.0, 0.0]), np.array([0.0, r.y1 - r.y0, 0.0])
        o = np.array([r.x0, r.y0, 0.0])
        parts += [face(o, ex, zh), face(o + ey, ex, zh), face(o, ey, zh), face(o + ex, ey, zh), face(o + zh, ex, ey)]
    is_wall = np.concatenate([np.full(len(p), k > 0) for k, p in enumerate(parts)])
    return np.ascontiguousarray(np.concatenate(parts)), is_wall


def free_pose_grid(points: np.ndarray, xs: np.ndarray, ys: np.ndarray, thetas: np.ndarray, length: float,
                   width: float, margin: float = 0.0, candidates: np.ndarray | None = None) -> np.ndarray:
    """bool (T, Y, X): the box ``length`` x ``width`` [m] centred at (xs[i], ys[j]) with its length
    along heading thetas[k] [rad] is free of every obstacle point (M, 2) grown by ``margin`` [m].

    ``candidates`` (Y, X) bool restricts the test to those cells; the others count as colliding.
    Exact for the given points, up to float32 rounding (about 1e-7 m): a point p collides at heading
    theta when its body-frame offset (u, v) = R(-theta) (p - c) lies within ``margin`` of
    [-L/2, L/2] x [-W/2, W/2]."""
    pts = np.asarray(points, dtype=np.float64)[:, :2]
    hl, hw = 0.5 * length, 0.5 * width
    r_out = math.hypot(hl, hw) + margin  # farther points never touch the box
    r_in = min(hl, hw) + margin  # nearer points touch it at every heading
    gx, gy = np.meshgrid(xs, ys)
    cand = np.ones(gx.shape, dtype=bool) if candidates is None else np.asarray(candidates, dtype=bool)
    cell_idx = np.flatnonzero(cand.ravel())
    cells = np.column_stack([gx.ravel()[cell_idx], gy.ravel()[cell_idx]])
    always = np.zeros(len(cells), dtype=bool)
    pair_cell, pair_dx, pair_dy = [], [], []
    block = 8  # cells per block side: each block meets only the points within r_out of its bounds
    rows, cols = np.divmod(cell_idx, gx.shape[1])
    key = (rows // block) * (gx.shape[1] // block + 1) + cols // block
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    for sel in np.split(order, bounds):
        if len(sel) == 0:
            continue
        c = cells[sel]
        lo, hi = c.min(axis=0) - r_out, c.max(axis=0) + r_out
        p = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
        dx = p[None, :, 0] - c[:, None, 0]
        dy = p[None, :, 1] - c[:, None, 1]
        d2 = dx * dx + dy * dy
        inside = np.any(d2 <= r_in * r_in, axis=1)
        always[sel] = inside
        ci, pi = np.nonzero((d2 <= r_out * r_out) & ~inside[:, None])
        pair_cell.append(sel[ci])
        pair_dx.append(dx[ci, pi])
        pair_dy.append(dy[ci, pi])
    pc = np.concatenate(pair_cell) if pair_cell else np.zeros(0, dtype=np.int64)
    pdx = (np.concatenate(pair_dx) if pair_dx else np.zeros(0)).astype(np.float32)
    pdy = (np.concatenate(pair_dy) if pair_dy else np.zeros(0)).astype(np.float32)
    collide = np.zeros((len(thetas), len(cells)), dtype=bool)
    collide[:, always] = True
    u, v = np.empty_like(pdx), np.empty_like(pdx)
    for k, th in enumerate(thetas):
        cs, sn = np.float32(math.cos(th)), np.float32(math.sin(th))
        np.multiply(pdx, cs, out=u)
        u += sn * pdy
        np.multiply(pdy, cs, out=v)
        v -= sn * pdx
        np.abs(u, out=u)
        np.abs(v, out=v)
        if margin > 0.0:
            u -= hl
            v -= hw
            np.maximum(u, 0.0, out=u)
            np.maximum(v, 0.0, out=v)
            hit = u * u + v * v <= margin * margin
        else:
            hit = (u <= hl) & (v <= hw)
        collide[k, pc[hit]] = True
    free = np.zeros((len(thetas), gx.size), dtype=bool)
    free[:, cell_idx] = ~collide
    return free.reshape(len(thetas), *gx.shape)


def reachable(free: np.ndarray, start: np.ndarray, goal: np.ndarray) -> bool:
    """Whether a free pose in ``goal`` can be reached from a free pose in ``start`` (all bool (T, Y, X))
    through free poses, stepping to one of the 6 neighbours: +-1 in x, in y and in theta (wrapping)."""
    reach = free & start
    frontier = reach.copy()
    while frontier.any():
        if (reach & goal).any():
            return True
        grown = np.roll(frontier, 1, axis=0) | np.roll(frontier, -1, axis=0)
        grown[:, 1:, :] |= frontier[:, :-1, :]
        grown[:, :-1, :] |= frontier[:, 1:, :]
        grown[:, :, 1:] |= frontier[:, :, :-1]
        grown[:, :, :-1] |= frontier[:, :, 1:]
        frontier = grown & free & ~reach
        reach |= frontier
    return bool((reach & goal).any())


@dataclass(frozen=True)
class Verdict:
    """Result of :func:`corridor_verdict`."""

    passable: bool  # a free pose of the second leg is reachable from the first
    resolution: float  # [m] grid step in x and y
    dtheta: float  # [rad] grid step in heading
    length: float  # [m] box length searched (after shrinking or growing)
    width: float  # [m] box width searched
    margin: float  # [m] margin searched (after growing)
    free_fraction: float  # share of the interior cells' poses that are free


def grid_slack(length: float, width: float, margin: float, resolution: float, dtheta: float,
               spacing: float) -> tuple[float, float]:
    """[m] (shrink, grow): the largest displacement of a point of the grown box between a pose and its
    nearest grid pose, and between a pose on a grid step and the step's nearer end plus half the
    point ``spacing`` (see the module docstring)."""
    r = math.hypot(0.5 * length, 0.5 * width) + margin
    shrink = resolution / math.sqrt(2.0) + r * 2.0 * math.sin(0.25 * dtheta)
    grow = max(0.5 * resolution, r * 2.0 * math.sin(0.25 * dtheta)) + 0.5 * spacing
    return shrink, grow


def _corner_axes(c: LCorridor, reach: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid coordinates [m] over the corner of ``c``, on multiples of ``step``: x from at least
    ``reach`` before the inner corner to the outer wall of leg 2, y from the outer wall of leg 1
    to at least ``reach`` past the inner corner."""
    h = 0.5 * c.width
    x0 = step * math.floor((c.leg1 - h - reach) / step + 1e-9)
    y0 = step * math.floor(-h / step + 1e-9)
    xs = x0 + step * np.arange(int(math.ceil((c.leg1 + h - x0) / step)))
    ys = y0 + step * np.arange(int(math.ceil((h + reach - y0) / step)) + 1)
    return xs, ys


@functools.lru_cache(maxsize=64)
def corridor_verdict(corridor_width: float, length: float, width: float, margin: float = 0.0, *,
                     resolution: float = 0.02, dtheta_deg: float = 2.0, spacing: float = 0.005,
                     rigorous: str | None = None) -> Verdict:
    """Can the box ``length`` x ``width`` [m] with ``margin`` turn the corner of ``LCorridor(corridor_width)``?

    Poses on a grid of ``resolution`` [m] and ``dtheta_deg`` over the corner and r + 0.05 m of each
    leg (r: the circumscribed radius plus the margin); the start set is the free poses of the first
    grid column, the goal set those of the last grid row.  The first column lies more than r before
    the inner corner, where leg 1 is a plain strip whose free poses are connected, so each of its
    free poses is connected to the start.  ``rigorous``: None (the box as given), ``"impassable"``
    (shrunk: False proves impassable) or ``"passable"`` (grown: True proves passable)."""
    if rigorous not in (None, "impassable", "passable"):
        raise ValueError(f"rigorous must be None, 'impassable' or 'passable', got {rigorous!r}")
    c = LCorridor(corridor_width)
    n_t = int(round(180.0 / dtheta_deg))
    dtheta = math.pi / n_t
    shrink, grow = grid_slack(length, width, margin, resolution, dtheta, spacing)
    L, W, m = length, width, margin
    if rigorous == "impassable":
        L, W = length - 2.0 * shrink, width - 2.0 * shrink
    elif rigorous == "passable":
        m = margin + grow
    reach = math.hypot(0.5 * length, 0.5 * width) + margin + 0.05
    xs, ys = _corner_axes(c, reach, resolution)
    thetas = np.arange(n_t) * dtheta
    gx, gy = np.meshgrid(xs, ys)
    cand = c.interior(gx, gy)
    pts = wall_outline_points(l_corridor_walls(c), spacing)
    free = free_pose_grid(pts, xs, ys, thetas, L, W, m, candidates=cand)
    start = np.zeros_like(free)
    start[:, :, 0] = True
    goal = np.zeros_like(free)
    goal[:, -1, :] = True
    frac = float(free[:, cand].mean()) if cand.any() else 0.0
    return Verdict(reachable(free, start, goal), resolution, dtheta, L, W, m, frac)


def poses_free(points: np.ndarray, poses: np.ndarray, length: float, width: float, margin: float = 0.0) -> np.ndarray:
    """bool (K,): the box at each pose (x, y, theta) (K, 3) is free of the points (M, 2) grown by ``margin``."""
    pts = np.asarray(points, dtype=np.float64)[:, :2]
    out = np.empty(len(poses), dtype=bool)
    for i, (x, y, th) in enumerate(np.asarray(poses, dtype=np.float64)):
        dx, dy = pts[:, 0] - x, pts[:, 1] - y
        cs, sn = math.cos(th), math.sin(th)
        qu = np.maximum(np.abs(cs * dx + sn * dy) - 0.5 * length, 0.0)
        qv = np.maximum(np.abs(cs * dy - sn * dx) - 0.5 * width, 0.0)
        out[i] = not np.any(qu * qu + qv * qv <= margin * margin)
    return out


def motion_poses(path: np.ndarray, headings: np.ndarray, step_deg: float = 0.5,
                 step_m: float = 0.02) -> np.ndarray:
    """(K', 3) poses (x, y, theta) a path passes through: each vertex at its heading and, between
    vertex i at headings[i] and the move to vertex i+1 at headings[i+1], the in-place turn the
    shorter way round, every ``step_deg`` degrees, then the move itself at headings[i+1], every
    ``step_m`` [m] (on a flat floor a move along the heading sweeps the union of its two end boxes,
    so these samples only confirm it)."""
    p = np.asarray(path, dtype=np.float64)
    h = np.asarray(headings, dtype=np.float64)
    out = []
    for i in range(len(p)):
        out.append((p[i, 0], p[i, 1], h[i]))
        if i + 1 < len(p):
            turn = math.remainder(h[i + 1] - h[i], 2.0 * math.pi)
            n = int(math.ceil(abs(turn) / math.radians(step_deg)))
            out += [(p[i, 0], p[i, 1], h[i] + turn * k / n) for k in range(1, n + 1)]
            m = max(1, int(math.ceil(math.hypot(*(p[i + 1, :2] - p[i, :2])) / step_m)))
            out += [(p[i, 0] + (p[i + 1, 0] - p[i, 0]) * k / m, p[i, 1] + (p[i + 1, 1] - p[i, 1]) * k / m, h[i + 1])
                    for k in range(1, m)]
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def analytic_min_width(length: float, width: float) -> float:
    """[m] narrowest corridor in which a ``length`` x ``width`` rectangle turns a right-angle corner:
    L <= 2 (sqrt(2) w - W)  <=>  w >= (L/2 + W) / sqrt(2)."""
    return (0.5 * length + width) / math.sqrt(2.0)
