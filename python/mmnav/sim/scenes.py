"""Simulation scenes: one definition gives both the MuJoCo geometry and the truth.

A :class:`Scene` is a list of oriented boxes (walls, columns, ramps, stairs,
decks), an optional height field (rough ground) and a flat floor, plus the
task (start, goal, goal heading) and the LiDAR survey poses.  The same objects
write the MJCF (:meth:`Scene.to_mjcf`) and answer truth queries (signed
distance to a box, which geoms are obstacles), so the physics and the ground
truth can never disagree.

Frames: world ENU (x east/forward, y north/left, z up), metres, radians.
Headings are yaw angles in (-pi, pi].

Scenes (``make_scene(name, seed)``):

- ``"doorway"``: the paper's quadruped scenario.  A wall with a door of
  0.70 m, narrower than the artaban's circumscribed diameter (1.006 m) but
  wider than its width (0.45 m), then an open area with scattered boxes.
- ``"terrain"``: rough ground (height field), a 15 deg ramp, stairs within the
  0.15 m step limit (0.10 m rise) and stairs beyond it (0.25 m rise), all
  leading up to one platform that holds the goal.
- ``"multilevel"``: a bridge deck with ramps over a passage; the robot starts
  on the ground and its goal is on the deck, right above the passage.
- ``"drone"``: a closed room with columns, beams and a cross wall whose only
  opening is a window high up, so the goal is reached only by climbing.

The seed moves obstacles and the door/window within fixed ranges; the layout
families stay the same.  Nothing here is tuned to favour one planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

#: Geom kinds.  ``obstacle`` geoms must never touch the robot's body;
#: ``ground`` geoms (floor, ramps, stairs, decks, height field) may be walked on.
OBSTACLE = "obstacle"
GROUND = "ground"

SCENE_NAMES = ("doorway", "terrain", "multilevel", "drone")


def _quat_yaw_pitch(yaw: float, pitch: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of R = Rz(yaw) @ Ry(pitch)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    # q = qz * qy
    return np.array([cy * cp, -sy * sp, cy * sp, sy * cp])


def _rot_yaw_pitch(yaw: float, pitch: float) -> np.ndarray:
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rz @ ry


@dataclass(frozen=True)
class Box:
    """An oriented box.  ``center`` [m] world, ``half_size`` [m] along its own
    axes, orientation R = Rz(yaw) Ry(pitch) [rad]."""

    name: str
    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    kind: str = OBSTACLE
    yaw: float = 0.0
    pitch: float = 0.0
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 1.0)

    @property
    def rotation(self) -> np.ndarray:
        """(3,3) body-to-world rotation."""
        return _rot_yaw_pitch(self.yaw, self.pitch)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Exact signed distance [m] of world points (N,3) to the box surface
        (negative inside)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        local = (p - np.asarray(self.center)) @ self.rotation  # world -> box frame
        q = np.abs(local) - np.asarray(self.half_size)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = np.minimum(np.max(q, axis=1), 0.0)
        return outside + inside

    def mjcf(self) -> str:
        q = _quat_yaw_pitch(self.yaw, self.pitch)
        c, h = self.center, self.half_size
        return (
            f'<geom name="{self.name}" type="box" pos="{c[0]:.6g} {c[1]:.6g} {c[2]:.6g}" '
            f'size="{h[0]:.6g} {h[1]:.6g} {h[2]:.6g}" quat="{q[0]:.9g} {q[1]:.9g} {q[2]:.9g} {q[3]:.9g}" '
            f'rgba="{" ".join(f"{v:.3g}" for v in self.rgba)}" group="{0 if self.kind == GROUND else 1}"/>'
        )


@dataclass(frozen=True)
class HeightField:
    """Rough ground: heights [m] on a regular grid centred at ``center`` (x, y),
    covering ``half_extent`` (hx, hy) [m].  ``heights[i, j]`` is the surface
    height at row i (y) and column j (x), as MuJoCo stores an hfield."""

    name: str
    center: tuple[float, float]
    half_extent: tuple[float, float]
    heights: np.ndarray  # (nrow, ncol) [m], >= 0
    base: float = 0.05  # [m] thickness of the solid below z = 0 (MuJoCo hfield base)

    @property
    def max_height(self) -> float:
        return float(max(np.max(self.heights), 1e-3))

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear surface height [m] at world (x, y); NaN outside the field."""
        nrow, ncol = self.heights.shape
        u = (np.asarray(x) - self.center[0] + self.half_extent[0]) / (2 * self.half_extent[0]) * (ncol - 1)
        v = (np.asarray(y) - self.center[1] + self.half_extent[1]) / (2 * self.half_extent[1]) * (nrow - 1)
        inside = (u >= 0) & (u <= ncol - 1) & (v >= 0) & (v <= nrow - 1)
        uc, vc = np.clip(u, 0, ncol - 1.000001), np.clip(v, 0, nrow - 1.000001)
        j, i = np.floor(uc).astype(int), np.floor(vc).astype(int)
        fu, fv = uc - j, vc - i
        h = self.heights
        z = (h[i, j] * (1 - fu) * (1 - fv) + h[i, j + 1] * fu * (1 - fv) + h[i + 1, j] * (1 - fu) * fv
             + h[i + 1, j + 1] * fu * fv)
        return np.where(inside, z, np.nan)


@dataclass
class Scene:
    """A simulation scene: geometry (boxes, height field, floor) + task.

    ``start`` and ``goal`` are world points [m] on (ground robots: at ground
    level) or in (drones) free space; ``start_heading`` / ``goal_heading``
    [rad] in (-pi, pi] (``goal_heading`` may be None).  ``sensor_poses`` are
    LiDAR origins (K,3) [m] of the survey that produces the input cloud.
    """

    name: str
    seed: int
    boxes: list[Box]
    start: np.ndarray
    goal: np.ndarray
    start_heading: float
    goal_heading: float | None
    sensor_poses: np.ndarray
    floor_half_extent: tuple[float, float] = (10.0, 10.0)  # [m] floor plane half size (x, y)
    floor_center: tuple[float, float] = (0.0, 0.0)
    heightfield: HeightField | None = None
    goal_tolerance: float = 0.35  # [m] success radius around the goal
    robot: str = "artaban"  # built-in profile this scene is meant for
    description: str = ""
    lidar_max_range: float = 12.0  # [m]
    extra: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ truth
    @property
    def obstacle_boxes(self) -> list[Box]:
        return [b for b in self.boxes if b.kind == OBSTACLE]

    @property
    def ground_boxes(self) -> list[Box]:
        return [b for b in self.boxes if b.kind == GROUND]

    def obstacle_distance(self, points: np.ndarray) -> np.ndarray:
        """[m] distance of world points (N,3) to the nearest obstacle box
        (negative inside one); +inf when the scene has none."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        out = np.full(len(p), np.inf)
        for b in self.obstacle_boxes:
            out = np.minimum(out, b.signed_distance(p))
        return out

    # ------------------------------------------------------------------ MJCF
    def mjcf_assets(self) -> str:
        s = ['<texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.8" rgb2="0.7 0.7 0.68" '
             'width="256" height="256"/>',
             '<material name="floor" texture="grid" texrepeat="10 10"/>']
        if self.heightfield is not None:
            hf = self.heightfield
            nrow, ncol = hf.heights.shape
            s.append(f'<hfield name="{hf.name}" nrow="{nrow}" ncol="{ncol}" '
                     f'size="{hf.half_extent[0]:.6g} {hf.half_extent[1]:.6g} {hf.max_height:.6g} {hf.base:.6g}"/>')
        return "\n".join(s)

    def mjcf_world(self) -> str:
        fx, fy = self.floor_half_extent
        cx, cy = self.floor_center
        s = [f'<geom name="floor" type="plane" pos="{cx:.6g} {cy:.6g} 0" size="{fx:.6g} {fy:.6g} 0.1" '
             'material="floor" group="0"/>']
        if self.heightfield is not None:
            hf = self.heightfield
            s.append(f'<geom name="{hf.name}" type="hfield" hfield="{hf.name}" '
                     f'pos="{hf.center[0]:.6g} {hf.center[1]:.6g} 0" rgba="0.55 0.5 0.4 1" group="0"/>')
        s += [b.mjcf() for b in self.boxes]
        return "\n".join(s)

    def to_mjcf(self, robot_xml: str = "", robot_assets: str = "", timestep: float = 0.002) -> str:
        """The full MJCF: the scene, and optionally a robot body (``robot_xml``
        goes into the worldbody, ``robot_assets``/actuators are raw MJCF)."""
        return f"""<mujoco model="mmnav_{self.name}">
  <option timestep="{timestep:.6g}" integrator="implicitfast"/>
  <visual><global offwidth="960" offheight="720"/></visual>
  <asset>
{self.mjcf_assets()}
  </asset>
  <worldbody>
    <light pos="0 0 8" dir="0 0 -1" directional="true"/>
{self.mjcf_world()}
{robot_xml}
  </worldbody>
{robot_assets}
</mujoco>"""

    def load_heightfield(self, model) -> None:  # noqa: ANN001 (mujoco.MjModel)
        """Copy the height-field samples into a compiled model (MuJoCo stores
        them normalised to [0, 1] of the hfield's size[2])."""
        if self.heightfield is None:
            return
        import mujoco

        hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, self.heightfield.name)
        adr = model.hfield_adr[hid]
        nrow, ncol = self.heightfield.heights.shape
        model.hfield_data[adr:adr + nrow * ncol] = (self.heightfield.heights / self.heightfield.max_height).ravel()

    def compile(self, robot_xml: str = "", robot_assets: str = "", timestep: float = 0.002):  # noqa: ANN201
        """Compile to a ``mujoco.MjModel`` (height field filled in)."""
        import mujoco

        model = mujoco.MjModel.from_xml_string(self.to_mjcf(robot_xml, robot_assets, timestep))
        self.load_heightfield(model)
        return model


# ---------------------------------------------------------------------- helpers
def _wall(name: str, x0: float, y0: float, x1: float, y1: float, height: float, thickness: float = 0.2,
          z0: float = 0.0) -> Box:
    """A vertical wall slab along the segment (x0,y0)-(x1,y1), from z0 to z0+height."""
    length = math.hypot(x1 - x0, y1 - y0)
    return Box(name, (0.5 * (x0 + x1), 0.5 * (y0 + y1), z0 + 0.5 * height),
               (0.5 * length, 0.5 * thickness, 0.5 * height), OBSTACLE, yaw=math.atan2(y1 - y0, x1 - x0))


def _ramp(name: str, x0: float, x1: float, y: float, width: float, z0: float, z1: float,
          thickness: float = 0.1) -> Box:
    """A ramp whose top surface rises from (x0, z0) to (x1, z1) along x, centred at y."""
    run = x1 - x0
    length = math.hypot(run, z1 - z0)
    pitch = -math.atan2(z1 - z0, run)  # Ry(pitch) tilts body +x upwards for pitch < 0
    r = _rot_yaw_pitch(0.0, pitch)
    top_mid = np.array([0.5 * (x0 + x1), y, 0.5 * (z0 + z1)])
    c = top_mid - r[:, 2] * 0.5 * thickness
    return Box(name, tuple(c), (0.5 * length, 0.5 * width, 0.5 * thickness), GROUND, pitch=pitch,
               rgba=(0.5, 0.6, 0.7, 1.0))


def _stairs(prefix: str, x0: float, y: float, width: float, rise: float, tread: float, n: int) -> list[Box]:
    """n steps rising along +x from x0: step k's top is at (k+1)*rise."""
    out = []
    for k in range(n):
        top = (k + 1) * rise
        xa = x0 + k * tread
        out.append(Box(f"{prefix}{k}", (xa + 0.5 * tread, y, 0.5 * top), (0.5 * tread, 0.5 * width, 0.5 * top),
                       GROUND, rgba=(0.65, 0.55, 0.5, 1.0)))
    return out


def _scatter(rng: np.random.Generator, n: int, xr: tuple[float, float], yr: tuple[float, float],
             keep_out: Sequence[tuple[float, float, float]], min_gap: float) -> list[tuple[float, float]]:
    """Up to n points in the rectangle xr x yr, at least keep-out radius r from
    each (x, y, r) and min_gap from each other (rejection sampling, seeded)."""
    pts: list[tuple[float, float]] = []
    for _ in range(200 * n):
        if len(pts) == n:
            break
        x, y = rng.uniform(*xr), rng.uniform(*yr)
        if any(math.hypot(x - kx, y - ky) < kr for kx, ky, kr in keep_out):
            continue
        if any(math.hypot(x - px, y - py) < min_gap for px, py in pts):
            continue
        pts.append((x, y))
    return pts


def _grid_poses(xs: Sequence[float], ys: Sequence[float], z: float) -> np.ndarray:
    return np.array([[x, y, z] for x in xs for y in ys], dtype=np.float64)


# ---------------------------------------------------------------------- scenes
#: [m] the doorway's clear width: between the artaban width (0.45 m) and its
#: circumscribed diameter (1.006 m).
DOOR_WIDTH = 0.70


def doorway(seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    wall_x, height = 3.0, 1.2
    door_y = float(rng.uniform(-1.0, 1.0))
    ymin, ymax, xmin, xmax = -3.5, 3.5, -1.0, 9.0
    boxes = [
        _wall("wall_door_a", wall_x, ymin, wall_x, door_y - 0.5 * DOOR_WIDTH, height),
        _wall("wall_door_b", wall_x, door_y + 0.5 * DOOR_WIDTH, wall_x, ymax, height),
        _wall("wall_south", xmin, ymin - 0.1, xmax, ymin - 0.1, 1.0),
        _wall("wall_north", xmin, ymax + 0.1, xmax, ymax + 0.1, 1.0),
        _wall("wall_west", xmin - 0.1, ymin, xmin - 0.1, ymax, 1.0),
        _wall("wall_east", xmax + 0.1, ymin, xmax + 0.1, ymax, 1.0),
    ]
    goal = np.array([7.5, float(rng.uniform(-2.0, 2.0)), 0.0])
    start = np.array([0.0, float(rng.uniform(-1.5, 1.5)), 0.0])
    keep = [(goal[0], goal[1], 1.2), (wall_x + 0.6, door_y, 1.3)]
    for k, (x, y) in enumerate(_scatter(rng, 6, (4.3, 8.5), (-3.0, 3.0), keep, 1.6)):
        hx, hy = rng.uniform(0.15, 0.35, size=2)
        boxes.append(Box(f"box{k}", (x, y, 0.4), (hx, hy, 0.4), OBSTACLE, yaw=float(rng.uniform(-math.pi, math.pi)),
                         rgba=(0.75, 0.45, 0.35, 1.0)))
    return Scene(
        name="doorway", seed=seed, boxes=boxes, start=start, goal=goal, start_heading=0.0,
        goal_heading=float(rng.uniform(-math.pi / 2, math.pi / 2)),
        sensor_poses=_grid_poses([0.0, 3.0, 6.0, 8.5], [-2.0, 2.0], 1.6),
        floor_half_extent=(0.5 * (xmax - xmin) + 0.5, 0.5 * (ymax - ymin) + 0.5),
        floor_center=(0.5 * (xmin + xmax), 0.0), robot="artaban",
        description=f"wall at x={wall_x} m with a {DOOR_WIDTH:.2f} m door at y={door_y:.2f} m, then scattered boxes",
        extra={"door_y": door_y, "wall_x": wall_x},
    )


def terrain(seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    plat_h, plat_x0, plat_x1 = 0.5, 5.0, 7.0
    ymin, ymax, xmin, xmax = -4.0, 4.0, -1.0, 8.0
    slope = math.radians(15.0)
    ramp_run = plat_h / math.tan(slope)
    # The three approaches, in a seeded order along y (never tuned per planner).
    lanes = [-2.6, 0.0, 2.6]
    order = rng.permutation(3)
    y_ramp, y_easy, y_steep = (lanes[i] for i in order)
    boxes = [
        Box("platform", (0.5 * (plat_x0 + plat_x1), 0.0, 0.5 * plat_h), (0.5 * (plat_x1 - plat_x0), 3.8, 0.5 * plat_h),
            GROUND, rgba=(0.6, 0.62, 0.66, 1.0)),
        _ramp("ramp", plat_x0 - ramp_run, plat_x0, y_ramp, 1.6, 0.0, plat_h),
        # 0.10 m rise: within the artaban's 0.15 m step limit.
        *_stairs("stairs_ok", plat_x0 - 4 * 0.30, y_easy, 1.6, 0.10, 0.30, 4),
        # 0.25 m rise: beyond the step limit (only 1 step below the platform).
        *_stairs("stairs_steep", plat_x0 - 0.4, y_steep, 1.6, 0.25, 0.4, 1),
        _wall("wall_south", xmin, ymin - 0.1, xmax, ymin - 0.1, 1.0),
        _wall("wall_north", xmin, ymax + 0.1, xmax, ymax + 0.1, 1.0),
        _wall("wall_west", xmin - 0.1, ymin, xmin - 0.1, ymax, 1.0),
        _wall("wall_east", xmax + 0.1, ymin, xmax + 0.1, ymax, 1.0),
    ]
    # Rough ground: smooth random bumps, 0..6 cm, in front of the approaches.
    nr, nc = 41, 41
    raw = rng.normal(size=(nr, nc))
    k = np.ones(5) / 5.0
    sm = np.apply_along_axis(lambda r: np.convolve(r, k, mode="same"), 1, raw)
    sm = np.apply_along_axis(lambda c: np.convolve(c, k, mode="same"), 0, sm)
    sm -= sm.min()
    sm *= 0.06 / max(sm.max(), 1e-9)
    sm[[0, -1], :] = 0.0
    sm[:, [0, -1]] = 0.0
    hf = HeightField("rough", (0.6, 0.0), (1.4, 3.5), sm)
    start = np.array([-0.3, float(rng.uniform(-1.0, 1.0)), 0.0])
    goal = np.array([6.2, float(rng.uniform(-2.0, 2.0)), plat_h])
    return Scene(
        name="terrain", seed=seed, boxes=boxes, heightfield=hf, start=start, goal=goal, start_heading=0.0,
        goal_heading=0.0, sensor_poses=_grid_poses([-0.5, 2.5, 6.0], [-2.5, 0.0, 2.5], 1.8),
        floor_half_extent=(0.5 * (xmax - xmin) + 0.5, 0.5 * (ymax - ymin) + 0.5),
        floor_center=(0.5 * (xmin + xmax), 0.0), robot="artaban",
        description=(f"rough ground, a 15 deg ramp (y={y_ramp}), 0.10 m stairs (y={y_easy}) and a 0.25 m step "
                     f"(y={y_steep}) up to a {plat_h} m platform"),
        extra={"y_ramp": y_ramp, "y_easy": y_easy, "y_steep": y_steep, "platform_height": plat_h},
    )


def multilevel(seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    deck_h, deck_half_x, deck_half_y = 0.9, 1.5, 0.8
    slope = math.radians(14.0)
    run = deck_h / math.tan(slope)
    ymin, ymax = -4.0, 4.0
    xmin, xmax = -deck_half_x - run - 1.0, deck_half_x + run + 1.0
    boxes = [
        Box("deck", (0.0, 0.0, deck_h - 0.05), (deck_half_x, deck_half_y, 0.05), GROUND, rgba=(0.5, 0.6, 0.7, 1.0)),
        _ramp("ramp_w", -deck_half_x - run, -deck_half_x, 0.0, 2 * deck_half_y, 0.0, deck_h),
        _ramp("ramp_e", deck_half_x, deck_half_x + run, 0.0, 2 * deck_half_y, deck_h, 0.0),
    ]
    # Piers under the deck ends leave a 2.0 m-wide passage along y under the deck.
    for sx in (-1, 1):
        boxes.append(Box(f"pier{sx:+d}", (sx * (deck_half_x - 0.3), 0.0, 0.5 * (deck_h - 0.1)),
                         (0.2, deck_half_y, 0.5 * (deck_h - 0.1)), OBSTACLE))
    boxes += [
        _wall("wall_south", xmin, ymin - 0.1, xmax, ymin - 0.1, 1.0),
        _wall("wall_north", xmin, ymax + 0.1, xmax, ymax + 0.1, 1.0),
        _wall("wall_west", xmin - 0.1, ymin, xmin - 0.1, ymax, 1.0),
        _wall("wall_east", xmax + 0.1, ymin, xmax + 0.1, ymax, 1.0),
    ]
    for k, (x, y) in enumerate(_scatter(rng, 3, (xmin + 1, xmax - 1), (-3.5, -1.5), [(0.0, -3.0, 1.2)], 1.5)):
        boxes.append(Box(f"box{k}", (x, y, 0.3), (0.25, 0.25, 0.3), OBSTACLE, rgba=(0.75, 0.45, 0.35, 1.0)))
    start = np.array([float(rng.uniform(-0.5, 0.5)), -3.0, 0.0])
    goal = np.array([float(rng.uniform(-0.6, 0.6)), 0.0, deck_h])
    return Scene(
        name="multilevel", seed=seed, boxes=boxes, start=start, goal=goal, start_heading=math.pi / 2,
        goal_heading=None, sensor_poses=np.vstack([_grid_poses([xmin + 1, 0.0, xmax - 1], [-2.5, 2.5], 1.6),
                                                    _grid_poses([-1.0, 1.0], [0.0], deck_h + 1.0)]),
        floor_half_extent=(0.5 * (xmax - xmin) + 0.5, 0.5 * (ymax - ymin) + 0.5), robot="artaban",
        description=f"a {deck_h} m bridge deck with 14 deg ramps over a 2.0 m passage; goal on the deck",
        extra={"deck_height": deck_h},
    )


def drone(seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    xmin, xmax, ymin, ymax, ceil = -1.0, 11.0, -3.0, 3.0, 4.0
    cross_x = 5.0
    win_y = float(rng.uniform(-1.5, 1.5))
    win_z0, win_z1, win_w = 2.1, 3.3, 1.4  # [m] wide enough for the x3 (0.66 m diameter) with margin
    boxes = [
        _wall("wall_south", xmin, ymin - 0.1, xmax, ymin - 0.1, ceil),
        _wall("wall_north", xmin, ymax + 0.1, xmax, ymax + 0.1, ceil),
        _wall("wall_west", xmin - 0.1, ymin, xmin - 0.1, ymax, ceil),
        _wall("wall_east", xmax + 0.1, ymin, xmax + 0.1, ymax, ceil),
        Box("ceiling", (0.5 * (xmin + xmax), 0.0, ceil + 0.1), (0.5 * (xmax - xmin) + 0.2, ymax + 0.2, 0.1)),
        # cross wall with a window high up: below, beside and above it is solid
        _wall("cross_low", cross_x, ymin, cross_x, ymax, win_z0),
        _wall("cross_high", cross_x, ymin, cross_x, ymax, ceil - win_z1, z0=win_z1),
        _wall("cross_left", cross_x, ymin, cross_x, win_y - 0.5 * win_w, win_z1 - win_z0, z0=win_z0),
        _wall("cross_right", cross_x, win_y + 0.5 * win_w, cross_x, ymax, win_z1 - win_z0, z0=win_z0),
    ]
    keep = [(0.0, 0.0, 1.0), (10.0, 0.0, 1.0), (cross_x, 0.0, 1.0)]
    for k, (x, y) in enumerate(_scatter(rng, 6, (xmin + 1, xmax - 1), (ymin + 0.5, ymax - 0.5), keep, 1.4)):
        boxes.append(Box(f"column{k}", (x, y, 0.5 * ceil), (0.15, 0.15, 0.5 * ceil), rgba=(0.7, 0.5, 0.35, 1.0)))
    for k in range(3):
        x = float(rng.uniform(xmin + 1.5, xmax - 1.5))
        if abs(x - cross_x) < 0.8:
            x += 1.6
        z = float(rng.uniform(1.0, 2.6))
        boxes.append(Box(f"beam{k}", (x, 0.0, z), (0.1, ymax, 0.1), rgba=(0.4, 0.45, 0.6, 1.0)))
    start = np.array([0.0, 0.0, 1.0])
    goal = np.array([10.0, float(rng.uniform(-1.5, 1.5)), 1.0])
    return Scene(
        name="drone", seed=seed, boxes=boxes, start=start, goal=goal, start_heading=0.0, goal_heading=None,
        sensor_poses=_grid_poses([0.5, 3.0, 7.0, 9.5], [-1.5, 1.5], 2.0),
        floor_half_extent=(0.5 * (xmax - xmin) + 0.5, 0.5 * (ymax - ymin) + 0.5),
        floor_center=(0.5 * (xmin + xmax), 0.0), robot="x3", goal_tolerance=0.4,
        description=f"room with columns and beams; cross wall at x={cross_x} m with a window "
                    f"z in [{win_z0}, {win_z1}] m at y={win_y:.2f} m",
        extra={"window_y": win_y, "window_z": (win_z0, win_z1), "cross_x": cross_x},
    )


_FACTORIES = {"doorway": doorway, "terrain": terrain, "multilevel": multilevel, "drone": drone}


def make_scene(name: str, seed: int = 0) -> Scene:
    """The scene ``name`` (one of :data:`SCENE_NAMES`) for ``seed``."""
    if name not in _FACTORIES:
        raise ValueError(f"scene must be one of {list(SCENE_NAMES)}, got {name!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return _FACTORIES[name](int(seed))
