"""The footprint guard of the multi-model switching (docs/controller.md, "Footprint guard").

Eq. 18 chooses the kinematic model from the heading error and the vertical
displacement alone.  Next to a wall that choice can swing the robot's body
into an obstacle: the unicycle cuts the lattice path's corners and turns
early, the omnidirectional law heads straight for the lookahead point.  The
planner validated one motion only: the planned headings along the planned
polyline.  :func:`guard_intervals` finds, before the robot moves, the stretches
of the path where following Eq. 18 would bring the robot's oriented
footprint within a margin of an obstacle, by rolling the controller out
kinematically (:func:`mmnav.rollout`) and checking every pose with
:class:`ObstacleFootprint`.  On those stretches the controller follows the
planned polyline at the planned headings (the guarded law of
:class:`mmnav.MultiModelPurePursuit`); everywhere else Eq. 18 stays the rule.

Frames: world ENU (REP-103), metres, radians.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Sequence

import numpy as np

from .controller import ControllerConfig, ReferencePath
from .robot import RobotProfile, as_robot
from .trajectory import rollout

Interval = tuple[float, float]
#: [m] an exact-turn interval reaches this far past the ramps of the turns that swept the footprint
_EXACT_PAD = 0.1


class ObstacleFootprint:
    """The robot's oriented footprint (length x width box, centred on the
    reference point, x along the heading) against obstacle points, at any
    pose, not only at the graph's vertices.

    ``points`` (M, 3) float64 [m] world obstacle points; ``robot`` a
    :class:`mmnav.RobotProfile`; ``margin`` [m]: a pose collides when a point
    is this close to the box or inside it; ``band`` (lo, hi) [m]: the box spans z +
    lo to z + hi above the pose's ground level z (a kerb lower than the step
    limit or a beam above the body is not in it).  The same test as the
    graph's FCL check (a sphere of radius ``margin`` per point against the
    box), written out so that it runs at any pose.
    """

    def __init__(self, points: Any, robot: RobotProfile, margin: float, band: tuple[float, float]) -> None:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(p).all():
            raise ValueError("obstacle points must be finite")
        if not margin >= 0.0:
            raise ValueError(f"footprint margin must be >= 0 [m], got {margin}")
        self.half_length = 0.5 * float(robot.length)
        self.half_width = 0.5 * float(robot.width)
        self.margin = float(margin)
        self.band = (float(band[0]), float(band[1]))
        self.cell = math.hypot(self.half_length, self.half_width) + self.margin
        keys = np.floor(p[:, :2] / self.cell).astype(np.int64)
        order = np.lexsort((keys[:, 1], keys[:, 0]))
        self._sorted = p[order]
        cells, starts, counts = np.unique(keys[order], axis=0, return_index=True, return_counts=True)
        self._cells = {(int(a), int(b)): (int(s), int(s + c)) for (a, b), s, c in zip(cells, starts, counts)}

    @classmethod
    def from_graph(cls, graph: Any, robot: Any, extra_margin: float = 0.0) -> ObstacleFootprint:
        """The footprint test of ``graph`` (a :class:`mmnav.TraversabilityGraph`): its obstacle points,
        its ``config.obstacle_margin`` plus ``extra_margin`` [m], and its height band (obstacles from
        ``obstacle_min_height`` (or the robot's max step) up to the robot's height above the pose)."""
        profile = as_robot(robot)
        cfg = graph.config
        lo = cfg.obstacle_min_height if cfg.obstacle_min_height >= 0 else profile.max_step
        return cls(graph.obstacles, profile, float(cfg.obstacle_margin) + float(extra_margin),
                   (float(lo), float(profile.height)))

    def _near(self, x: float, y: float) -> np.ndarray:
        i, j = math.floor(x / self.cell), math.floor(y / self.cell)
        spans = [self._cells.get((a, b)) for a in (i - 1, i, i + 1) for b in (j - 1, j, j + 1)]
        parts = [self._sorted[s:e] for s, e in (sp for sp in spans if sp is not None)]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def collides(self, x: float, y: float, z: float, yaw: float) -> bool:
        """True when an obstacle point in the height band is within ``margin`` of the box at
        (x, y) [m], heading ``yaw`` [rad], on the ground level ``z`` [m]."""
        q = self._near(x, y)
        if not len(q):
            return False
        lo, hi = z + self.band[0], z + self.band[1]
        q = q[(q[:, 2] > lo - self.margin) & (q[:, 2] < hi + self.margin)]
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = q[:, 0] - x, q[:, 1] - y
        bx = np.maximum(np.abs(c * dx + s * dy) - self.half_length, 0.0)
        by = np.maximum(np.abs(-s * dx + c * dy) - self.half_width, 0.0)
        bz = np.maximum(np.maximum(lo - q[:, 2], q[:, 2] - hi), 0.0)
        return bool(np.any(bx * bx + by * by + bz * bz <= self.margin * self.margin))


def _merge(intervals: Sequence[Interval]) -> list[Interval]:
    out: list[Interval] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def first_collision(traj: Any, footprint: ObstacleFootprint, stride: int = 2,
                    skip: Sequence[Interval] = ()) -> int:
    """Index of the first pose of ``traj`` (every ``stride``-th, then the last) whose footprint
    collides, -1 if none; poses whose progress [m] lies in an interval of ``skip`` are passed over."""
    n = len(traj.t)
    for k in list(range(0, n, stride)) + [n - 1]:
        if any(a <= traj.progress[k] <= b for a, b in skip):
            continue
        if footprint.collides(float(traj.position[k, 0]), float(traj.position[k, 1]),
                              float(traj.position[k, 2]), float(traj.yaw[k])):
            return k
    return -1


def guard_stretches(path: Any, robot: Any, obstacles: Any, config: Optional[ControllerConfig] = None, *,
                    dt: float = 0.02, terrain: Any = None,
                    max_rounds: int = 40) -> tuple[list[Interval], list[Interval]]:
    """The guard intervals of ``path`` and, inside them, its exact-turn intervals (arc length [m]).

    Rolls the controller (``config``, multi-model) out on ``path`` with the
    stretches found so far, and finds the first pose whose footprint
    collides (``obstacles``: an :class:`ObstacleFootprint`, or a graph for
    :meth:`ObstacleFootprint.from_graph` with ``config.guard_margin``),
    passing over the exact-turn intervals (there the robot follows the plan,
    so a collision is the plan's own distance to the obstacle).  A pose
    outside the guard intervals guards [s - (L_d + r), s + r] around its
    progress s (r = the robot's circumscribed radius); a pose inside them,
    where the guarded law spread a planned turn over ``guard_turn_blend``
    b_g, makes [s - b_g - 0.1, s + b_g + 0.1] an exact-turn interval (the
    turns whose ramps reach the pose, and one lattice step more).  Until no
    pose collides or ``max_rounds`` rounds.  Deterministic."""
    profile = as_robot(robot)
    cfg = config or ControllerConfig()
    fp = obstacles if isinstance(obstacles, ObstacleFootprint) else \
        ObstacleFootprint.from_graph(obstacles, profile, cfg.guard_margin)
    base = ReferencePath.from_any(path)
    r = float(profile.circumscribed_radius)
    back, ahead = float(cfg.lookahead_distance) + r, r
    blend = float(cfg.guard_turn_blend)
    guard: list[Interval] = []
    exact: list[Interval] = []
    for _ in range(max_rounds):
        ref = ReferencePath(base.points, base.headings, base.goal_heading, base.clearance, guard, exact)
        traj = rollout(ref, profile, config=cfg, dt=dt, terrain=terrain)
        k = first_collision(traj, fp, skip=exact if blend > 0.0 else guard)
        if k < 0:
            break
        s = float(traj.progress[k])
        if any(a <= s <= b for a, b in guard):
            exact = _merge(exact + [(max(0.0, s - blend - _EXACT_PAD), s + blend + _EXACT_PAD)])
        else:
            guard = _merge(guard + [(max(0.0, s - back), s + ahead)])
    return guard, exact


def guard_intervals(path: Any, robot: Any, obstacles: Any, config: Optional[ControllerConfig] = None, *,
                    dt: float = 0.02, terrain: Any = None, max_rounds: int = 40) -> list[Interval]:
    """The arc-length stretches [m] of ``path`` on which the controller must follow the plan: the
    guard intervals of :func:`guard_stretches`."""
    return guard_stretches(path, robot, obstacles, config, dt=dt, terrain=terrain, max_rounds=max_rounds)[0]


def guarded_path(path: Any, robot: Any, obstacles: Any, config: Optional[ControllerConfig] = None, *,
                 dt: float = 0.02, terrain: Any = None) -> ReferencePath:
    """``path`` as a :class:`ReferencePath` carrying the guard and exact-turn intervals of
    :func:`guard_stretches`."""
    base = ReferencePath.from_any(path)
    guard, exact = guard_stretches(base, robot, obstacles, config, dt=dt, terrain=terrain)
    return ReferencePath(base.points, base.headings, base.goal_heading, base.clearance, guard, exact)
