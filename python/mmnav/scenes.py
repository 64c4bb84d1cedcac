"""Synthetic point clouds with known truth, for tests, benchmarks and the demo.

Each function samples the exposed surfaces of a small world made of a floor,
boxes, walls, ramps, stairs and decks, uniformly at ``density`` points per
square metre, and returns a :class:`Scene`: the points, a ground-truth label
per point and the geometry it came from.  Everything is deterministic for a
given ``seed``.

Frames and units: world ENU (x forward, y left, z up), metres, radians; the
floor is the plane z = 0 unless stated.

Truth (``Scene.truth_obstacle``) is geometric and object based, for the
robot given as ``robot`` (default: the built-in ``"artaban"`` quadruped,
max_step 0.15 m, max_slope 25 deg, height 0.55 m):

- obstacle objects (boxes, walls, pillars): every point on them, tops included;
- vertical faces of terrain (stair risers, the sides of ramps, stairs and
  abutments): obstacle where the face is higher than ``robot.max_step``;
- inclined surfaces steeper than ``robot.max_slope`` (ramps, terrain);
- ceilings (the underside of a deck) are obstacles: nothing stands on them;
- everything else (floor, gentle ramps, treads, platforms, deck tops) is free;
- outliers are not obstacles: they are noise, not matter (``Part.OUTLIER``).

``Scene.part`` says which kind of surface each point was sampled from.

Noise options, on every scene: ``noise_std`` [m] adds Gaussian noise to z
(a range sensor's main error on ground); ``outlier_fraction`` adds that
fraction of isolated spurious points, uniform in the scene's bounding box
grown by 0.5 m below and 1.5 m above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike

from ._spatial import nearest_neighbor
from .robot import RobotProfile

#: [points/m^2] default sampling density: about 5 cm between neighbours,
#: what a ground robot's LiDAR gives within a few metres.
DEFAULT_DENSITY = 400.0


class Part(IntEnum):
    """Kind of surface a scene point was sampled from."""

    FLOOR = 0  #: the ground plane (or the terrain surface)
    OBSTACLE = 1  #: faces of an obstacle object: box, wall, pillar
    RAMP = 2  #: inclined ramp surface
    PLATFORM = 3  #: flat top of a ramp or stairs
    TREAD = 4  #: horizontal stair step
    RISER = 5  #: vertical face between two treads
    SIDE = 6  #: vertical side face of a ramp, stairs or abutment
    DECK = 7  #: top of a bridge deck
    CEILING = 8  #: underside of a bridge deck
    OUTLIER = 9  #: spurious return


@dataclass(frozen=True)
class Box:
    """A box standing upright: ``center`` (x, y, z) [m], full ``size`` along its
    own axes [m], rotated by ``yaw`` [rad] about +z."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def footprint_contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(M,) bool: points (M, >=2) whose x, y lie in the footprint grown by ``margin`` [m]."""
        local = self._to_local_xy(xy)
        half = 0.5 * np.asarray(self.size[:2]) + margin
        return np.asarray(np.all(np.abs(local) <= half, axis=1), dtype=bool)

    def footprint_distance(self, xy: np.ndarray) -> np.ndarray:
        """(M,) [m] distance in the xy plane from points to the footprint (0 inside)."""
        q = np.abs(self._to_local_xy(xy)) - 0.5 * np.asarray(self.size[:2])
        return np.asarray(np.linalg.norm(np.maximum(q, 0.0), axis=1), dtype=np.float64)

    def _to_local_xy(self, xy: np.ndarray) -> np.ndarray:
        d = np.asarray(xy, dtype=np.float64)[:, :2] - np.asarray(self.center[:2])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def faces(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The 4 side faces and the top as (origin, u, v) parallelograms (world frame)."""
        cx, cy, cz = self.center
        sx, sy, sz = self.size
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ex = np.array([c, s, 0.0]) * sx  # box x edge
        ey = np.array([-s, c, 0.0]) * sy  # box y edge
        ez = np.array([0.0, 0.0, sz])
        o = np.array([cx, cy, cz]) - 0.5 * (ex + ey + ez)  # bottom corner
        return [
            (o, ex, ez),
            (o + ey, ex, ez),
            (o, ey, ez),
            (o + ex, ey, ez),
            (o + ez, ex, ey),
        ]


@dataclass
class Scene:
    """A synthetic cloud and its truth.

    Attributes:
        name: scene family, e.g. ``"doorway"``.
        points: float64 (N, 3) [m], world frame.
        truth_obstacle: bool (N,): ground truth per point (see the module docstring).
        part: int8 (N,): :class:`Part` of each point.
        boxes: the obstacle objects (boxes, walls, pillars).
        params: the parameters that shaped the scene, e.g. ``slope_deg``, ``door_width``.
        start, goal: float64 (3,) [m] suggested start and goal positions on
            free ground (``None`` where the scene has no task; a
            :class:`TaskScene` always has both).
    """

    name: str
    points: np.ndarray
    truth_obstacle: np.ndarray
    part: np.ndarray
    boxes: tuple[Box, ...] = ()
    params: dict[str, Any] = field(default_factory=dict)
    start: np.ndarray | None = None
    goal: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def mask(self, *parts: Part) -> np.ndarray:
        """(N,) bool: points sampled from any of ``parts``."""
        return np.isin(self.part, np.asarray([int(p) for p in parts], dtype=np.int8))

    def distance_to_obstacles_xy(self, query: np.ndarray, max_distance: float = 1.0) -> np.ndarray:
        """(M,) [m] xy distance from query points (M, >=2) to the nearest
        truth-obstacle point, ``inf`` beyond ``max_distance``.

        The obstacle points are thinned to one per 1 cm xy cell (the cell's
        lowest-index point) first, so the result may overstate the distance by
        at most 1.5 cm; tall walls project millions of points onto a thin strip.
        """
        ref = self.points[self.truth_obstacle, :2]
        if len(ref):
            _, first = np.unique(np.floor(ref / 0.01).astype(np.int64), axis=0, return_index=True)
            ref = ref[np.sort(first)]
        dist, _ = nearest_neighbor(np.asarray(query, dtype=np.float64)[:, :2], ref, max_distance)
        return dist


class TaskScene(Scene):
    """A :class:`Scene` with a task: ``start`` and ``goal`` are always set
    (float64 (3,) [m]), e.g. the result of :func:`doorway`."""

    start: np.ndarray
    goal: np.ndarray

    def __post_init__(self) -> None:
        if self.start is None or self.goal is None:
            raise ValueError("a TaskScene needs both a start and a goal")


# ---------------------------------------------------------------- sampling helpers


class _Builder:
    """Collects sampled surfaces with their part and truth."""

    def __init__(self, rng: np.random.Generator, density: float, robot: RobotProfile) -> None:
        if not (density > 0 and math.isfinite(density)):
            raise ValueError(f"scene density must be > 0 [points/m^2], got {density}")
        self.rng = rng
        self.density = density
        self.robot = robot
        self.points: list[np.ndarray] = []
        self.truth: list[np.ndarray] = []
        self.parts: list[np.ndarray] = []

    def count(self, area: float) -> int:
        return int(round(area * self.density))

    def add(self, pts: np.ndarray, part: Part, truth: np.ndarray | bool) -> None:
        n = pts.shape[0]
        self.points.append(pts)
        self.parts.append(np.full(n, int(part), dtype=np.int8))
        self.truth.append(np.broadcast_to(np.asarray(truth, dtype=bool), (n,)).copy())

    def rect(self, origin: np.ndarray, u: np.ndarray, v: np.ndarray, n: int | None = None) -> np.ndarray:
        """Uniform points on the parallelogram origin + s u + t v, s, t in [0, 1]."""
        if n is None:
            n = self.count(float(np.linalg.norm(np.cross(u, v))))
        st = self.rng.random((n, 2))
        return np.asarray(np.asarray(origin) + st[:, :1] * np.asarray(u) + st[:, 1:] * np.asarray(v), dtype=np.float64)

    def face(self, origin: Any, u: Any, v: Any, part: Part, truth: np.ndarray | bool) -> None:
        """Samples the parallelogram origin + s u + t v (3-vectors [m]) as ``part``."""
        self.add(self.rect(np.asarray(origin, dtype=np.float64), np.asarray(u, dtype=np.float64),
                           np.asarray(v, dtype=np.float64)), part, truth)

    def triangle(self, a: ArrayLike, b: ArrayLike, c: ArrayLike) -> np.ndarray:
        """Uniform points on triangle abc."""
        pa, pb, pc = (np.asarray(p, dtype=np.float64) for p in (a, b, c))
        n = self.count(0.5 * float(np.linalg.norm(np.cross(pb - pa, pc - pa))))
        st = self.rng.random((n, 2))
        flip = st.sum(axis=1) > 1.0
        st[flip] = 1.0 - st[flip]
        return np.asarray(pa + st[:, :1] * (pb - pa) + st[:, 1:] * (pc - pa), dtype=np.float64)

    def box(self, box: Box, ground: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """Samples the box's sides and top; ``ground`` (xy -> z) drops points below it."""
        for origin, u, v in box.faces():
            pts = self.rect(origin, u, v)
            if ground is not None:
                pts = pts[pts[:, 2] >= ground(pts)]
            self.add(pts, Part.OBSTACLE, True)

    def floor(self, x: tuple[float, float], y: tuple[float, float], holes: list[Callable[[np.ndarray], np.ndarray]],
              z: float = 0.0) -> None:
        """Floor rectangle at height z minus the footprints in ``holes`` (each xy -> bool)."""
        pts = self.rect(np.array([x[0], y[0], z]), np.array([x[1] - x[0], 0, 0]), np.array([0, y[1] - y[0], 0]))
        keep = np.ones(len(pts), dtype=bool)
        for inside in holes:
            keep &= ~inside(pts)
        self.add(pts[keep], Part.FLOOR, False)

    def boxes_on_floor(self, x: tuple[float, float], y: tuple[float, float], boxes: list[Box]) -> None:
        """The floor rectangle x by y [m] with the boxes' footprints cut out, then the boxes."""
        self.floor(x, y, [bx.footprint_contains for bx in boxes])
        for bx in boxes:
            self.box(bx)

    def vertical_face_truth(self, face_height: np.ndarray | float) -> np.ndarray:
        return np.asarray(face_height) > self.robot.max_step

    def finish(self, name: str, noise_std: float, outlier_fraction: float, **kwargs: Any) -> Scene:
        return Scene(**self._fields(name, noise_std, outlier_fraction, kwargs))

    def finish_task(self, name: str, noise_std: float, outlier_fraction: float, start: np.ndarray,
                    goal: np.ndarray, **kwargs: Any) -> TaskScene:
        return TaskScene(start=start, goal=goal, **self._fields(name, noise_std, outlier_fraction, kwargs))

    def _fields(self, name: str, noise_std: float, outlier_fraction: float, kwargs: dict[str, Any]) -> dict[str, Any]:
        """The Scene fields: the sampled surfaces with noise and outliers, the params and ``kwargs``."""
        if not (noise_std >= 0 and math.isfinite(noise_std)):
            raise ValueError(f"noise_std must be >= 0 [m], got {noise_std}")
        if not (0.0 <= outlier_fraction <= 0.5):
            raise ValueError(f"outlier_fraction must be in [0, 0.5], got {outlier_fraction}")
        pts = np.concatenate(self.points) if self.points else np.zeros((0, 3))
        truth = np.concatenate(self.truth) if self.truth else np.zeros(0, dtype=bool)
        part = np.concatenate(self.parts) if self.parts else np.zeros(0, dtype=np.int8)
        if noise_std > 0:
            pts[:, 2] += self.rng.normal(0.0, noise_std, size=len(pts))
        n_out = int(round(outlier_fraction * len(pts)))
        if n_out:
            lo = pts.min(axis=0) - np.array([0.0, 0.0, 0.5])
            hi = pts.max(axis=0) + np.array([0.0, 0.0, 1.5])
            out = lo + self.rng.random((n_out, 3)) * (hi - lo)
            pts = np.concatenate([pts, out])
            truth = np.concatenate([truth, np.zeros(n_out, dtype=bool)])
            part = np.concatenate([part, np.full(n_out, int(Part.OUTLIER), dtype=np.int8)])
        params = dict(kwargs.pop("params", {}))
        params.update(noise_std=noise_std, outlier_fraction=outlier_fraction, density=self.density,
                      robot=self.robot.name)
        return dict(name=name, points=np.ascontiguousarray(pts), truth_obstacle=truth, part=part,
                    params=params, **kwargs)


def _robot(robot: RobotProfile | None) -> RobotProfile:
    return robot if robot is not None else RobotProfile.builtin("artaban")


def _place_boxes(rng: np.random.Generator, n: int, x: tuple[float, float], y: tuple[float, float],
                 size: tuple[float, float], height: tuple[float, float], keep_clear: list[Box],
                 base_z: float = 0.0, gap: float = 1.2) -> list[Box]:
    """Up to n random boxes inside x, y, at least ``gap`` [m] apart (footprint to
    footprint, so a robot fits between them) and outside the keep-clear areas."""
    boxes: list[Box] = []
    for _ in range(50 * n):
        if len(boxes) == n:
            break
        sx, sy = rng.uniform(*size, size=2)
        h = rng.uniform(*height)
        yaw = rng.uniform(-math.pi / 2, math.pi / 2)
        r = 0.5 * math.hypot(sx, sy)
        cx, cy = rng.uniform(x[0] + r, x[1] - r), rng.uniform(y[0] + r, y[1] - r)
        cand = Box((cx, cy, base_z + h / 2), (sx, sy, h), yaw)
        if any(k.footprint_distance(np.array([[cx, cy]]))[0] < r for k in keep_clear):
            continue
        if all(math.hypot(cx - b.center[0], cy - b.center[1]) > r + 0.5 * math.hypot(*b.size[:2]) + gap for b in boxes):
            boxes.append(cand)
    return boxes


# ---------------------------------------------------------------- scenes


def flat_boxes(
    size: tuple[float, float] = (10.0, 10.0),
    n_boxes: int = 6,
    box_height: tuple[float, float] = (0.3, 1.0),
    *,
    seed: int = 0,
    density: float = DEFAULT_DENSITY,
    noise_std: float = 0.0,
    outlier_fraction: float = 0.0,
    robot: RobotProfile | None = None,
) -> Scene:
    """A flat floor of ``size`` [m] (centred on the origin) with ``n_boxes``
    randomly placed, rotated boxes of height in ``box_height`` [m]."""
    rng = np.random.default_rng(seed)
    b = _Builder(rng, density, _robot(robot))
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    boxes = _place_boxes(rng, n_boxes, (-hx, hx), (-hy, hy), (0.4, 1.5), box_height, [])
    b.boxes_on_floor((-hx, hx), (-hy, hy), boxes)
    return b.finish("flat_boxes", noise_std, outlier_fraction, boxes=tuple(boxes),
                    params={"size": size, "n_boxes": len(boxes)})


def ramp(
    slope_deg: float = 15.0,
    run: float = 4.0,
    width: float = 3.0,
    platform: float = 2.0,
    *,
    seed: int = 0,
    density: float = DEFAULT_DENSITY,
    noise_std: float = 0.0,
    outlier_fraction: float = 0.0,
    robot: RobotProfile | None = None,
) -> TaskScene:
    """A solid ramp rising along +x at ``slope_deg`` [deg] over a horizontal
    ``run`` [m], ``width`` [m] wide (|y| <= width/2), then a flat platform of
    length ``platform`` [m]; on a 14 m x 9 m floor.  The ramp starts at x = 0.
    Vertical side faces are sampled; the ramp surface truth is obstacle only
    if steeper than the robot's max_slope."""
    if not (0.0 < slope_deg < 80.0):
        raise ValueError(f"slope_deg must be in (0, 80) [deg], got {slope_deg}")
    rng = np.random.default_rng(seed)
    rob = _robot(robot)
    b = _Builder(rng, density, rob)
    t = math.tan(math.radians(slope_deg))
    h = run * t
    w2 = 0.5 * width
    x_end = run + platform
    footprint = Box((0.5 * x_end, 0.0, 0.5 * h), (x_end, width, h))
    b.floor((-4.0, x_end + 4.0), (-4.5, 4.5), [footprint.footprint_contains])
    steep = math.radians(slope_deg) > rob.max_slope
    b.face([0, -w2, 0], [run, 0, h], [0, width, 0], Part.RAMP, steep)
    b.face([run, -w2, h], [platform, 0, 0], [0, width, 0], Part.PLATFORM, False)
    for y in (-w2, w2):  # side faces: wedge triangles then platform rectangles
        tri = b.triangle([0, y, 0], [run, y, 0], [run, y, h])
        b.add(tri, Part.SIDE, b.vertical_face_truth(tri[:, 0] * t))
        b.face([run, y, 0], [platform, 0, 0], [0, 0, h], Part.SIDE, b.vertical_face_truth(h))
    b.face([x_end, -w2, 0], [0, width, 0], [0, 0, h], Part.SIDE, b.vertical_face_truth(h))
    return b.finish_task("ramp", noise_std, outlier_fraction,
                    params={"slope_deg": slope_deg, "run": run, "width": width, "platform": platform, "height": h},
                    start=np.array([-2.0, 0.0, 0.0]), goal=np.array([run + 0.5 * platform, 0.0, h]))


def stairs(
    rise: float = 0.10,
    n_steps: int = 3,
    tread: float = 0.40,
    width: float = 2.0,
    platform: float = 1.5,
    *,
    seed: int = 0,
    density: float = DEFAULT_DENSITY,
    noise_std: float = 0.0,
    outlier_fraction: float = 0.0,
    robot: RobotProfile | None = None,
) -> TaskScene:
    """A solid flight of ``n_steps`` steps of ``rise`` [m] and ``tread`` [m]
    depth climbing along +x from x = 0 (|y| <= width/2), the last step being a
    ``platform`` [m] long landing; on a 12 m x 8 m floor.  Risers and side
    faces are obstacles where higher than the robot's max_step."""
    if not (rise > 0):
        raise ValueError(f"rise must be > 0 [m], got {rise}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    rng = np.random.default_rng(seed)
    b = _Builder(rng, density, _robot(robot))
    w2 = 0.5 * width
    x_end = (n_steps - 1) * tread + platform
    top = n_steps * rise
    footprint = Box((0.5 * x_end, 0.0, 0.5 * top), (x_end, width, top))
    b.floor((-4.0, x_end + 4.0), (-4.0, 4.0), [footprint.footprint_contains])
    for k in range(1, n_steps + 1):
        x0 = (k - 1) * tread
        length = tread if k < n_steps else platform
        z = k * rise
        part = Part.TREAD if k < n_steps else Part.PLATFORM
        b.face([x0, -w2, z], [length, 0, 0], [0, width, 0], part, False)
        b.face([x0, -w2, z - rise], [0, width, 0], [0, 0, rise], Part.RISER, b.vertical_face_truth(rise))
        for y in (-w2, w2):
            b.face([x0, y, 0], [length, 0, 0], [0, 0, z], Part.SIDE, b.vertical_face_truth(z))
    b.face([x_end, -w2, 0], [0, width, 0], [0, 0, top], Part.SIDE, b.vertical_face_truth(top))
    return b.finish_task("stairs", noise_std, outlier_fraction,
                    params={"rise": rise, "n_steps": n_steps, "tread": tread, "width": width, "platform": platform},
                    start=np.array([-2.0, 0.0, 0.0]), goal=np.array([x_end - 0.5 * platform, 0.0, top]))


def doorway(
    door_width: float = 0.70,
    n_obstacles: int = 8,
    wall_thickness: float = 0.20,
    wall_height: float = 2.0,
    door_offset: float = 0.0,
    *,
    seed: int = 0,
    density: float = DEFAULT_DENSITY,
    noise_std: float = 0.0,
    outlier_fraction: float = 0.0,
    robot: RobotProfile | None = None,
) -> TaskScene:
    """The paper's quadruped scenario: a wall across the floor with one
    doorway, then an open area with scattered obstacles.

    Floor x in [-4, 10], y in [-5, 5]; the wall occupies x in [0, wall_thickness]
    across the whole floor, except a doorway of ``door_width`` [m] centred at
    y = ``door_offset``.  The default 0.70 m is narrower than the artaban's
    circumscribed diameter (2 x 0.503 m) but wider than its width (0.45 m):
    it passes only heading straight through.  Beyond the wall, ``n_obstacles``
    boxes (0.4-1.2 m, 0.5-1.2 m high) stand at least 1.2 m apart, clear of
    the 1.5 m behind the door.  ``start`` is in front of the wall, ``goal`` in
    the far area."""
    if not (door_width > 0):
        raise ValueError(f"door_width must be > 0 [m], got {door_width}")
    if abs(door_offset) + 0.5 * door_width > 4.5:
        raise ValueError(f"door_offset +- door_width/2 must stay within |y| <= 4.5 [m], got {door_offset}")
    rng = np.random.default_rng(seed)
    b = _Builder(rng, density, _robot(robot))
    y0, y1 = -5.0, 5.0
    d0, d1 = door_offset - 0.5 * door_width, door_offset + 0.5 * door_width
    t = wall_thickness
    walls = [
        Box((0.5 * t, 0.5 * (y0 + d0), 0.5 * wall_height), (t, d0 - y0, wall_height)),
        Box((0.5 * t, 0.5 * (d1 + y1), 0.5 * wall_height), (t, y1 - d1, wall_height)),
    ]
    door_exit = Box((t + 1.0, door_offset, 0.0), (2.0, door_width + 2.0, 0.0))
    goal_area = Box((8.0, 0.0, 0.0), (2.4, 2.4, 0.0))
    obstacles = _place_boxes(rng, n_obstacles, (t + 1.0, 9.8), (y0 + 0.2, y1 - 0.2), (0.4, 1.2), (0.5, 1.2),
                             [door_exit, goal_area])
    boxes = walls + obstacles
    b.boxes_on_floor((-4.0, 10.0), (y0, y1), boxes)
    return b.finish_task("doorway", noise_std, outlier_fraction, boxes=tuple(boxes),
                    params={"door_width": door_width, "door_offset": door_offset, "wall_x": (0.0, t),
                            "wall_height": wall_height, "n_obstacles": len(obstacles)},
                    start=np.array([-2.5, door_offset, 0.0]), goal=np.array([8.0, 0.0, 0.0]))


def bridge(
    deck_height: float = 1.2,
    deck_thickness: float = 0.15,
    deck_width: float = 1.6,
    passage_width: float = 2.0,
    ramp_slope_deg: float = 12.0,
    *,
    seed: int = 0,
    density: float = DEFAULT_DENSITY,
    noise_std: float = 0.0,
    outlier_fraction: float = 0.0,
    robot: RobotProfile | None = None,
) -> TaskScene:
    """A bridge over a passage: two solid ramps along x climb to a deck of
    top height ``deck_height`` [m] that spans the passage |x| <= passage_width/2;
    the passage runs along y under the deck, whose underside is at
    deck_height - deck_thickness (the clearance, which must exceed the robot's
    height).  The deck is ``deck_width`` [m] wide (|y| <= deck_width/2).  In the
    passage cells both the floor and the deck top are free levels; the deck
    underside is a ceiling (obstacle)."""
    rob = _robot(robot)
    clearance = deck_height - deck_thickness
    if not (deck_thickness > 0 and clearance > rob.height):
        raise ValueError(
            f"deck_height - deck_thickness must be > robot.height = {rob.height} [m], got {clearance}"
        )
    rng = np.random.default_rng(seed)
    b = _Builder(rng, density, rob)
    t = math.tan(math.radians(ramp_slope_deg))
    run = deck_height / t
    p2, w2 = 0.5 * passage_width, 0.5 * deck_width
    x_out = p2 + run
    solids = [Box((-(p2 + 0.5 * run), 0, 0), (run, deck_width, 0)), Box((p2 + 0.5 * run, 0, 0), (run, deck_width, 0))]
    b.floor((-x_out - 3.0, x_out + 3.0), (-4.0, 4.0), [s.footprint_contains for s in solids])
    steep = math.radians(ramp_slope_deg) > rob.max_slope
    for sgn in (-1.0, 1.0):
        b.face([sgn * x_out, -w2, 0.0], [-sgn * run, 0, deck_height], [0, deck_width, 0], Part.RAMP, steep)
        for y in (-w2, w2):
            tri = b.triangle([sgn * x_out, y, 0], [sgn * p2, y, 0], [sgn * p2, y, deck_height])
            b.add(tri, Part.SIDE, b.vertical_face_truth((x_out - np.abs(tri[:, 0])) * t))
        # the abutment face towards the passage, below the deck
        b.face([sgn * p2, -w2, 0], [0, deck_width, 0], [0, 0, clearance], Part.SIDE,
               b.vertical_face_truth(clearance))
    b.face([-p2, -w2, deck_height], [passage_width, 0, 0], [0, deck_width, 0], Part.DECK, False)
    b.face([-p2, -w2, clearance], [passage_width, 0, 0], [0, deck_width, 0], Part.CEILING, True)
    return b.finish_task("bridge", noise_std, outlier_fraction,
                    params={"deck_height": deck_height, "deck_thickness": deck_thickness, "deck_width": deck_width,
                            "passage_width": passage_width, "ramp_slope_deg": ramp_slope_deg, "clearance": clearance},
                    start=np.array([0.0, -3.0, 0.0]), goal=np.array([0.0, 0.0, deck_height]))


def _terrain_height(x: np.ndarray, y: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undulating ground z(x, y) [m] and its gradient: a few long waves, slopes up to ~20 deg."""
    k1, k2, k3 = 2 * math.pi / 17.0, 2 * math.pi / 11.0, 2 * math.pi / 23.0
    z = 0.48 * np.sin(k1 * x) * np.cos(k1 * 0.7 * y) + 0.21 * np.sin(k2 * (x + y)) + 0.36 * np.cos(k3 * (y - 0.3 * x))
    dzdx = (0.48 * k1 * np.cos(k1 * x) * np.cos(k1 * 0.7 * y) + 0.21 * k2 * np.cos(k2 * (x + y))
            + 0.36 * k3 * 0.3 * np.sin(k3 * (y - 0.3 * x)))
    dzdy = (-0.48 * k1 * 0.7 * np.sin(k1 * x) * np.sin(k1 * 0.7 * y) + 0.21 * k2 * np.cos(k2 * (x + y))
            - 0.36 * k3 * np.sin(k3 * (y - 0.3 * x)))
    return z, dzdx, dzdy


def terrain(
    n_points: int = 1_000_000,
    seed: int = 0,
    *,
    size: float = 50.0,
    n_boxes: int = 40,
    noise_std: float = 0.01,
    outlier_fraction: float = 0.0,
    robot: RobotProfile | None = None,
) -> Scene:
    """Benchmark terrain of exactly ``n_points`` points: ``size`` x ``size`` [m]
    of undulating ground (slopes up to ~20 deg), ``n_boxes`` boxes standing on
    it and one 15 deg ramp to a platform, sampled uniformly by area (1e6
    points on 50 m x 50 m is 400 points/m^2).  Terrain truth is obstacle
    where its analytic slope exceeds the robot's max_slope."""
    if n_points < 1000:
        raise ValueError(f"n_points must be >= 1000, got {n_points}")
    rng = np.random.default_rng(seed)
    rob = _robot(robot)
    half = 0.5 * size
    run, platform, width, t = 4.0, 2.0, 3.0, math.tan(math.radians(15.0))
    rx0 = 6.0
    ramp_box = Box((rx0 + 0.5 * (run + platform), 0.0, 0.0), (run + platform, width, 0.0))

    def ground(p: np.ndarray) -> np.ndarray:
        return _terrain_height(p[:, 0], p[:, 1], size)[0]

    # Boxes from just below the lowest ground under them to `height` above the highest.
    probe = rng.uniform(-half, half, size=(20000, 2))
    boxes = []
    for bx in _place_boxes(rng, n_boxes, (-half, half), (-half, half), (0.5, 2.0), (0.5, 1.5),
                           [Box(ramp_box.center, (ramp_box.size[0] + 2.0, ramp_box.size[1] + 2.0, 0.0))]):
        inside = bx.footprint_contains(probe, margin=0.2)
        g = ground(np.concatenate([probe[inside], np.array([bx.center[:2]])]))
        base, top_z = float(g.min()) - 0.05, float(g.max()) + bx.size[2]
        boxes.append(Box((bx.center[0], bx.center[1], 0.5 * (base + top_z)), (bx.size[0], bx.size[1], top_z - base),
                         bx.yaw))
    ramp_z0 = float(_terrain_height(np.array([rx0]), np.array([0.0]), size)[0][0])
    # Area-proportional point counts.
    area_boxes = sum(2 * (bx.size[0] + bx.size[1]) * bx.size[2] + bx.size[0] * bx.size[1] for bx in boxes)
    h = run * t + 1.0  # worst case platform height above the ramp foot plus the sink below it
    area_ramp = run / math.cos(math.atan(t)) * width + platform * width + 2 * (run + platform) * h + width * h
    area_ground = size * size
    density = n_points / (area_ground + area_boxes + area_ramp)
    b = _Builder(rng, density, rob)
    for bx in boxes:
        b.box(bx, ground)
    top = ramp_z0 + run * t
    ground_under = float(_terrain_height(np.linspace(rx0, rx0 + run + platform, 50), np.zeros(50), size)[0].min())
    ramp_base = min(ground_under, ramp_z0) - 0.05
    b.face([rx0, -0.5 * width, ramp_z0], [run, 0, run * t], [0, width, 0], Part.RAMP,
           math.radians(15.0) > rob.max_slope)
    b.face([rx0 + run, -0.5 * width, top], [platform, 0, 0], [0, width, 0], Part.PLATFORM, False)
    for y in (-0.5 * width, 0.5 * width):
        side = b.rect(np.array([rx0, y, ramp_base]), np.array([run + platform, 0, 0]), np.array([0, 0, top - ramp_base]))
        z_top = np.where(side[:, 0] < rx0 + run, ramp_z0 + (side[:, 0] - rx0) * t, top)
        g = _terrain_height(side[:, 0], side[:, 1], size)[0]
        keep = (side[:, 2] <= z_top) & (side[:, 2] >= g)
        b.add(side[keep], Part.SIDE, b.vertical_face_truth(z_top[keep] - g[keep]))
    back = b.rect(np.array([rx0 + run + platform, -0.5 * width, ramp_base]), np.array([0, width, 0]),
                  np.array([0, 0, top - ramp_base]))
    g = _terrain_height(back[:, 0], back[:, 1], size)[0]
    keep = back[:, 2] >= g
    b.add(back[keep], Part.SIDE, b.vertical_face_truth(top - g[keep]))
    # Ground: exactly the remaining count, outside every footprint.
    need = n_points - sum(len(p) for p in b.points)
    if need <= 0:
        raise ValueError(f"n_points = {n_points} is too small for {len(boxes)} boxes and a ramp")
    chunks, have = [], 0
    while have < need:
        xy = rng.uniform(-half, half, size=(int(1.1 * (need - have)) + 100, 2))
        keep = ~ramp_box.footprint_contains(xy)
        for bx in boxes:
            keep &= ~bx.footprint_contains(xy)
        chunks.append(xy[keep])
        have += int(keep.sum())
    xy = np.concatenate(chunks)[:need]
    z, gx, gy = _terrain_height(xy[:, 0], xy[:, 1], size)
    slope = np.arctan(np.hypot(gx, gy))
    b.add(np.column_stack([xy, z]), Part.FLOOR, slope > rob.max_slope)
    scene = b.finish("terrain", noise_std, 0.0, boxes=tuple(boxes),
                     params={"size": size, "n_boxes": len(boxes), "ramp_slope_deg": 15.0})
    if outlier_fraction:
        # Keep the count exact: replace points rather than add them.
        n_out = int(round(outlier_fraction * n_points))
        idx = rng.choice(n_points, size=n_out, replace=False)
        lo, hi = scene.points.min(axis=0) - [0, 0, 0.5], scene.points.max(axis=0) + [0, 0, 1.5]
        scene.points[idx] = lo + rng.random((n_out, 3)) * (hi - lo)
        scene.truth_obstacle[idx] = False
        scene.part[idx] = int(Part.OUTLIER)
        scene.params["outlier_fraction"] = outlier_fraction
    return scene


def default_scene(seed: int = 0) -> TaskScene:
    """The demo's scene: :func:`doorway` with 1 cm z noise and 0.05 % outliers."""
    return doorway(seed=seed, noise_std=0.01, outlier_fraction=0.0005)


#: Scene families by name (for the CLI), read-only.
SCENES: Mapping[str, Callable[..., Scene]] = MappingProxyType({
    "flat_boxes": flat_boxes,
    "ramp": ramp,
    "stairs": stairs,
    "doorway": doorway,
    "bridge": bridge,
    "terrain": terrain,
})
