"""Simulation scenes: one definition gives both the MuJoCo geometry and the truth.

A :class:`Scene` is a list of oriented boxes (walls, columns, ramps, stairs,
decks), an optional height field (rough ground) and a flat floor, plus the
task (start, goal, goal heading) and the LiDAR survey poses.  The same objects
write the MJCF (:meth:`Scene.to_mjcf`) and answer truth queries (signed
distance to a box, which geoms are obstacles), so the physics and the ground
truth can never disagree.

Frames: world ENU (x east/forward, y north/left, z up), metres, radians.
Headings are yaw angles in (-pi, pi].

Scenes (``make_scene(name, seed, robot=None)``), described below with the
artaban's sizes.  The sizes that give a scene its meaning (a door narrower
than the circumscribed diameter, a corridor near the corner bound, rises and
slopes within the limits) are derived from the robot's profile
(:class:`RobotSizes`, :func:`door_width`, :func:`corridor_width_range`, ...),
so that every robot gets the same test; for the artaban (``robot=None``)
they are exactly the numbers below.  Equations: docs/scenes.md, "Sizing".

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
- ``"corridor"``: an L-shaped corridor of seeded clear width 0.85-1.2 m
  (the low end is narrower than the artaban's circumscribed diameter,
  1.006 m); the goal is at the end of the second leg, heading along it.
- ``"slalom"``: a 2.0 m lane crossed by walls from alternating sides, each
  leaving a seeded 0.8-1.0 m gap, spaced 1.8-2.2 m apart.
- ``"bay"``: a 2.2 m lane with a parking bay of seeded width 0.75-0.9 m
  (narrower than the artaban's circumscribed diameter) off one side; the
  goal is inside the bay, its heading pointing into it.
- ``"stairs"``: one flight of 4-6 risers of seeded rise 0.08-0.12 m (within
  the 0.15 m step limit) up to a landing that holds the goal; the landing's
  front face beside the flight is too high to step on, so the flight is the
  only way up.  From the foot of a riser the 0.6 m pure pursuit lookahead
  spans two risers on 0.28-0.34 m treads, at least 0.16 m, beyond Eq. 18's
  δ_z = 0.1 m.
- ``"unknown_door"``: a hall crossed by a wall with two 1.0 m doors; the
  nearer one, on the straight line to the goal, was open when the world was
  surveyed and is closed now.  The door is beyond the onboard LiDAR's range
  from the start, so the robot finds it closed on approach and detours
  through the other door.
- ``"boxes_dropped"``: a 5 m hall where 2-3 boxes were dropped across the
  straight route after the survey (beyond the onboard range from the start),
  and a crate the survey saw beside the route has been taken away.

The last two are *changed worlds*: ``Scene.appeared`` names the boxes absent
from the survey and ``Scene.vanished`` holds the boxes only the survey saw;
:meth:`Scene.survey_world` is the world as it was surveyed, and
:func:`mmnav.sim.lidar.scan_scene` scans it (a survey taken before the
change).

The seed moves obstacles and the door/window within fixed ranges; the layout
families stay the same.  Nothing here is tuned to favour one planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Collection, Sequence

import numpy as np

#: Geom kinds.  ``obstacle`` geoms must never touch the robot's body;
#: ``ground`` geoms (floor, ramps, stairs, decks, height field) may be walked on.
OBSTACLE = "obstacle"
GROUND = "ground"

#: ``mujoco.MjModel`` and ``mujoco.MjData``: mujoco ships no type information, so they type-check as ``Any``.
MjModel = Any
MjData = Any

SCENE_NAMES = ("doorway", "terrain", "multilevel", "drone", "corridor", "slalom", "bay", "stairs", "unknown_door",
               "boxes_dropped")
#: Scenes whose world changed after the survey (``Scene.appeared`` / ``Scene.vanished`` not empty).
CHANGED_SCENES = ("unknown_door", "boxes_dropped")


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
    return np.asarray(rz @ ry, dtype=np.float64)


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
        return np.asarray(outside + inside, dtype=np.float64)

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
    ``appeared``: names of boxes that stand in the world now but not when
    it was surveyed; ``vanished``: boxes the survey saw that are gone
    (neither is in the physics).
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
    extra: dict[str, Any] = field(default_factory=dict)
    appeared: tuple[str, ...] = ()
    vanished: tuple[Box, ...] = ()

    def survey_world(self) -> Scene:
        """The world as surveyed: without the ``appeared`` boxes, with the ``vanished`` ones
        (``self`` when nothing changed)."""
        if not self.appeared and not self.vanished:
            return self
        import dataclasses

        unknown = set(self.appeared) - {b.name for b in self.boxes}
        if unknown:
            raise ValueError(f"scene.appeared names boxes the scene does not have: {sorted(unknown)}")
        kept = [b for b in self.boxes if b.name not in self.appeared]
        return dataclasses.replace(self, boxes=kept + list(self.vanished), appeared=(), vanished=())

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

    def load_heightfield(self, model: MjModel) -> None:
        """Copy the height-field samples into a compiled model (MuJoCo stores
        them normalised to [0, 1] of the hfield's size[2])."""
        if self.heightfield is None:
            return
        import mujoco

        hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, self.heightfield.name)
        adr = model.hfield_adr[hid]
        nrow, ncol = self.heightfield.heights.shape
        model.hfield_data[adr:adr + nrow * ncol] = (self.heightfield.heights / self.heightfield.max_height).ravel()

    def compile(self, robot_xml: str = "", robot_assets: str = "", timestep: float = 0.002) -> MjModel:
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


def _grid_poses(xs: Collection[float], ys: Collection[float], z: float) -> np.ndarray:
    return np.array([[x, y, z] for x in xs for y in ys], dtype=np.float64)


# ------------------------------------------------------------- robot sizing
#: The robot whose scenes the seeded ranges of this module were laid out for.
#: Every robot-dependent size is derived from the robot's profile so that it
#: equals today's number exactly for this robot (docs/scenes.md, "Sizing").
REFERENCE_ROBOT = "artaban"
#: The drone scene's reference robot.
REFERENCE_DRONE = "x3"


@dataclass(frozen=True)
class RobotSizes:
    """The quantities of a :class:`mmnav.RobotProfile` that scene sizes derive from.

    ``width`` W [m]; ``diameter`` D = 2 r_robot = sqrt(L^2 + W^2) [m];
    ``corner`` w* = (L/2 + W) / sqrt(2) [m], the narrowest clear width of an
    L-shaped corridor that an L x W box turns (L <= 2 (sqrt(2) w - W));
    ``length`` L [m]; ``max_step`` [m]; ``max_slope`` [rad].
    """

    name: str
    length: float
    width: float
    diameter: float
    corner: float
    max_step: float
    max_slope: float
    aerial: bool

    @classmethod
    def of(cls, robot: Any) -> RobotSizes:
        """The sizes of ``robot``: a RobotProfile, a built-in name or a profile YAML path
        (ValueError naming it otherwise)."""
        from ..robot import as_robot

        p = as_robot(robot, "scene robot")
        return cls(name=p.name, length=p.length, width=p.width, diameter=2.0 * p.circumscribed_radius,
                   corner=(0.5 * p.length + p.width) / math.sqrt(2.0), max_step=p.max_step,
                   max_slope=p.max_slope, aerial=p.aerial)


def _sizes(robot: Any, reference: str = REFERENCE_ROBOT) -> tuple[RobotSizes, RobotSizes]:
    """(the robot's sizes, the reference robot's); ``robot=None`` is the reference robot."""
    ref = RobotSizes.of(reference)
    return (ref if robot is None else RobotSizes.of(robot)), ref


def _between(value: float, low: tuple[float, float], high: tuple[float, float]) -> float:
    """``value`` placed between the robot's bounds as it lies between the reference's:
    (1 - f) lo + f hi with f = (value - lo_ref) / (hi_ref - lo_ref).  ``low`` and ``high``
    are (robot, reference) pairs; written as value + (1 - f)(lo - lo_ref) + f (hi - hi_ref),
    so the reference robot gets ``value`` exactly."""
    (lo, lo_ref), (hi, hi_ref) = low, high
    f = (value - lo_ref) / (hi_ref - lo_ref)
    return value + (1.0 - f) * (lo - lo_ref) + f * (hi - hi_ref)


def _scaled(value: float, quantity: tuple[float, float]) -> float:
    """``value`` x robot / reference for a (robot, reference) pair of one quantity
    (exactly ``value`` for the reference robot)."""
    return value * (quantity[0] / quantity[1])


def _robot_name(robot: Any) -> str:
    """The profile name a scene built for ``robot`` records (the reference robot's for None)."""
    return RobotSizes.of(robot).name if robot is not None else REFERENCE_ROBOT


def door_width(robot: Any = None, reference_width: float = 0.70) -> float:
    """[m] a door's clear width for ``robot``: W + f (D - W), f fixed by the
    reference robot's ``reference_width`` (0.70 m: f = 0.449, between its width and
    its circumscribed diameter)."""
    r, a = _sizes(robot)
    return _between(reference_width, (r.width, a.width), (r.diameter, a.diameter))


def corridor_width_range(robot: Any = None) -> tuple[float, float]:
    """[m] the corridor's seeded clear width band for ``robot``: w* + g (D - w*)
    with g = 0.578 and 1.524 (the artaban's 0.85-1.2 m): from between the
    corner bound w* and the diameter D to beyond D."""
    r, a = _sizes(robot)
    lo, hi = (_between(w, (r.corner, a.corner), (r.diameter, a.diameter)) for w in CORRIDOR_WIDTH)
    return lo, hi


def slalom_gap_range(robot: Any = None) -> tuple[float, float]:
    """[m] the slalom's seeded gap band: W + f (D - W), f = 0.629 and 0.989 (the artaban's 0.8-1.0 m)."""
    r, a = _sizes(robot)
    lo, hi = (_between(g, (r.width, a.width), (r.diameter, a.diameter)) for g in SLALOM_GAP)
    return lo, hi


def bay_width_range(robot: Any = None) -> tuple[float, float]:
    """[m] the bay's seeded width band: W + f (D - W), f = 0.539 and 0.809 (the artaban's 0.75-0.9 m)."""
    r, a = _sizes(robot)
    lo, hi = (_between(w, (r.width, a.width), (r.diameter, a.diameter)) for w in BAY_WIDTH)
    return lo, hi


def stair_rise_range(robot: Any = None) -> tuple[float, float]:
    """[m] the stairs scene's seeded rise band: (0.08, 0.12) x max_step / 0.15 m."""
    r, a = _sizes(robot)
    lo, hi = (_scaled(h, (r.max_step, a.max_step)) for h in STAIR_RISE)
    return lo, hi


def ramp_slope(reference_slope: float, robot: Any = None) -> float:
    """[rad] a ramp's slope for ``robot``: ``reference_slope`` x max_slope / the reference's (25 deg)."""
    r, a = _sizes(robot)
    return _scaled(reference_slope, (r.max_slope, a.max_slope))


def step_height(reference_height: float, robot: Any = None) -> float:
    """[m] a step's rise for ``robot``: ``reference_height`` x max_step / the reference's (0.15 m)."""
    r, a = _sizes(robot)
    return _scaled(reference_height, (r.max_step, a.max_step))


# ---------------------------------------------------------------------- scenes
#: [m] the doorway's clear width for the artaban: between its width (0.45 m) and
#: its circumscribed diameter (1.006 m); other robots get :func:`door_width`.
DOOR_WIDTH = 0.70


def doorway(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    door = door_width(robot, DOOR_WIDTH)
    wall_x, height = 3.0, 1.2
    door_y = float(rng.uniform(-1.0, 1.0))
    ymin, ymax, xmin, xmax = -3.5, 3.5, -1.0, 9.0
    boxes = [
        _wall("wall_door_a", wall_x, ymin, wall_x, door_y - 0.5 * door, height),
        _wall("wall_door_b", wall_x, door_y + 0.5 * door, wall_x, ymax, height),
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
        floor_center=(0.5 * (xmin + xmax), 0.0), robot=_robot_name(robot),
        description=f"wall at x={wall_x} m with a {door:.2f} m door at y={door_y:.2f} m, then scattered boxes",
        extra={"door_y": door_y, "wall_x": wall_x, "door_width": door},
    )


def terrain(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    # the artaban's 0.10 m rise (5 risers) and 0.25 m step (2 rises) reach its 0.5 m platform
    rise, steep = step_height(0.10, robot), step_height(0.25, robot)
    plat_h, plat_x0, plat_x1 = step_height(0.5, robot), 5.0, 7.0
    ymin, ymax, xmin, xmax = -4.0, 4.0, -1.0, 8.0
    slope = ramp_slope(math.radians(15.0), robot)
    ramp_run = plat_h / math.tan(slope)
    # The three approaches, in a seeded order along y (never tuned per planner).
    lanes = [-2.6, 0.0, 2.6]
    order = rng.permutation(3)
    y_ramp, y_easy, y_steep = (lanes[i] for i in order)
    boxes = [
        Box("platform", (0.5 * (plat_x0 + plat_x1), 0.0, 0.5 * plat_h), (0.5 * (plat_x1 - plat_x0), 3.8, 0.5 * plat_h),
            GROUND, rgba=(0.6, 0.62, 0.66, 1.0)),
        _ramp("ramp", plat_x0 - ramp_run, plat_x0, y_ramp, 1.6, 0.0, plat_h),
        # 2/3 of the step limit (0.10 m for the artaban): within it
        *_stairs("stairs_ok", plat_x0 - 4 * 0.30, y_easy, 1.6, rise, 0.30, 4),
        # 5/3 of the step limit (0.25 m): beyond it (only 1 step below the platform)
        *_stairs("stairs_steep", plat_x0 - 0.4, y_steep, 1.6, steep, 0.4, 1),
        _wall("wall_south", xmin, ymin - 0.1, xmax, ymin - 0.1, 1.0),
        _wall("wall_north", xmin, ymax + 0.1, xmax, ymax + 0.1, 1.0),
        _wall("wall_west", xmin - 0.1, ymin, xmin - 0.1, ymax, 1.0),
        _wall("wall_east", xmax + 0.1, ymin, xmax + 0.1, ymax, 1.0),
    ]
    # Rough ground: smooth random bumps, 0..6 cm for the artaban (0.4 of its step limit), before the approaches.
    nr, nc = 41, 41
    raw = rng.normal(size=(nr, nc))
    k = np.ones(5) / 5.0
    sm = np.apply_along_axis(lambda r: np.convolve(r, k, mode="same"), 1, raw)
    sm = np.apply_along_axis(lambda c: np.convolve(c, k, mode="same"), 0, sm)
    sm -= sm.min()
    sm *= step_height(0.06, robot) / max(sm.max(), 1e-9)
    sm[[0, -1], :] = 0.0
    sm[:, [0, -1]] = 0.0
    hf = HeightField("rough", (0.6, 0.0), (1.4, 3.5), sm)
    start = np.array([-0.3, float(rng.uniform(-1.0, 1.0)), 0.0])
    goal = np.array([6.2, float(rng.uniform(-2.0, 2.0)), plat_h])
    return Scene(
        name="terrain", seed=seed, boxes=boxes, heightfield=hf, start=start, goal=goal, start_heading=0.0,
        goal_heading=0.0, sensor_poses=_grid_poses([-0.5, 2.5, 6.0], [-2.5, 0.0, 2.5], 1.8),
        floor_half_extent=(0.5 * (xmax - xmin) + 0.5, 0.5 * (ymax - ymin) + 0.5),
        floor_center=(0.5 * (xmin + xmax), 0.0), robot=_robot_name(robot),
        description=(f"rough ground, a {math.degrees(slope):.3g} deg ramp (y={y_ramp}), {rise:.2f} m stairs "
                     f"(y={y_easy}) and a {steep:.2f} m step (y={y_steep}) up to a {plat_h:.3g} m platform"),
        extra={"y_ramp": y_ramp, "y_easy": y_easy, "y_steep": y_steep, "platform_height": plat_h,
               "ramp_slope": slope, "rise": rise, "steep_rise": steep},
    )


def multilevel(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    deck_h, deck_half_x, deck_half_y = 0.9, 1.5, 0.8
    slope = ramp_slope(math.radians(14.0), robot)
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
        floor_half_extent=(0.5 * (xmax - xmin) + 0.5, 0.5 * (ymax - ymin) + 0.5), robot=_robot_name(robot),
        description=(f"a {deck_h} m bridge deck with {math.degrees(slope):.3g} deg ramps over a 2.0 m passage; "
                     "goal on the deck"),
        extra={"deck_height": deck_h, "ramp_slope": slope},
    )


def drone(seed: int = 0, robot: Any = None) -> Scene:
    r, ref = _sizes(robot, REFERENCE_DRONE)
    if not r.aerial:
        raise ValueError(f"the drone scene needs an aerial robot profile, got {r.name!r}")
    rng = np.random.default_rng(seed)
    xmin, xmax, ymin, ymax, ceil = -1.0, 11.0, -3.0, 3.0, 4.0
    cross_x = 5.0
    win_y = float(rng.uniform(-1.5, 1.5))
    # [m] 1.4 m for the x3 (0.66 m diameter): 2.1 diameters
    win_z0, win_z1, win_w = 2.1, 3.3, _scaled(1.4, (r.diameter, ref.diameter))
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
        floor_center=(0.5 * (xmin + xmax), 0.0), robot=r.name, goal_tolerance=0.4,
        description=f"room with columns and beams; cross wall at x={cross_x} m with a window "
                    f"z in [{win_z0}, {win_z1}] m at y={win_y:.2f} m",
        extra={"window_y": win_y, "window_z": (win_z0, win_z1), "cross_x": cross_x, "window_width": win_w},
    )


# ------------------------------------------------------------- narrow passages
#: [m] the slabs' thickness in the scenes below; the clear widths are between faces.
WALL_T = 0.2
#: Seeded ranges [m] of the scenes below (inclusive), for the artaban; other robots get
#: :func:`corridor_width_range`, :func:`slalom_gap_range`, :func:`bay_width_range` and
#: :func:`stair_rise_range`.
CORRIDOR_WIDTH = (0.85, 1.2)
SLALOM_GAP = (0.8, 1.0)
SLALOM_SPACING = (1.8, 2.2)
BAY_WIDTH = (0.75, 0.9)
STAIR_RISE = (0.08, 0.12)
STAIR_TREAD = (0.28, 0.34)


def _enclosure(xmin: float, xmax: float, ymin: float, ymax: float, height: float = 1.0) -> list[Box]:
    """Four walls whose inner faces bound the rectangle [xmin, xmax] x [ymin, ymax] [m]."""
    h = 0.5 * WALL_T
    return [
        _wall("wall_south", xmin - WALL_T, ymin - h, xmax + WALL_T, ymin - h, height),
        _wall("wall_north", xmin - WALL_T, ymax + h, xmax + WALL_T, ymax + h, height),
        _wall("wall_west", xmin - h, ymin, xmin - h, ymax, height),
        _wall("wall_east", xmax + h, ymin, xmax + h, ymax, height),
    ]


def _mirrored_wall(name: str, x0: float, y0: float, x1: float, y1: float, side: int, height: float) -> Box:
    """:func:`_wall` with y multiplied by ``side`` (+1 or -1)."""
    return _wall(name, x0, side * y0, x1, side * y1, height, thickness=WALL_T)


def _floor_of(xmin: float, xmax: float, ymin: float, ymax: float) -> dict[str, Any]:
    """Scene keyword arguments of a floor plane covering the rectangle with 0.5 m to spare [m]."""
    return {"floor_half_extent": (0.5 * (xmax - xmin) + 0.5, 0.5 * (ymax - ymin) + 0.5),
            "floor_center": (0.5 * (xmin + xmax), 0.5 * (ymin + ymax))}


def _l_corridor_walls(width: float, leg1: float, leg2: float, side: int, height: float) -> list[Box]:
    """Walls of an L-shaped corridor of clear ``width`` [m]: centre line from
    (0, 0) along +x to the corner (leg1, 0), then along ``side`` * y to
    (leg1, side * leg2); closed 1 m behind the start and 0.6 m past the end."""
    h, t = 0.5 * width, WALL_T
    back, end = -1.0, leg2 + 0.6
    return [
        _mirrored_wall("wall_outer_a", back - t, -h - 0.5 * t, leg1 + h + t, -h - 0.5 * t, side, height),
        _mirrored_wall("wall_outer_b", leg1 + h + 0.5 * t, -h - t, leg1 + h + 0.5 * t, end + t, side, height),
        _mirrored_wall("wall_inner_a", back - t, h + 0.5 * t, leg1 - h, h + 0.5 * t, side, height),
        _mirrored_wall("wall_inner_b", leg1 - h - 0.5 * t, h, leg1 - h - 0.5 * t, end + t, side, height),
        _mirrored_wall("wall_back", back - 0.5 * t, -h, back - 0.5 * t, h, side, height),
        _mirrored_wall("wall_end", leg1 - h, end + 0.5 * t, leg1 + h, end + 0.5 * t, side, height),
    ]


def corridor(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    width = float(rng.uniform(*corridor_width_range(robot)))
    side = int(rng.choice([-1, 1]))  # +1: the corridor turns left, -1: right
    leg1, leg2 = float(rng.uniform(4.0, 5.0)), float(rng.uniform(3.0, 4.0))
    height = 1.2
    boxes = _l_corridor_walls(width, leg1, leg2, side, height)
    poses = [[x, 0.0, 1.5] for x in np.linspace(0.0, leg1, 4)]
    poses += [[leg1, side * y, 1.5] for y in np.linspace(1.5, leg2, 3)]
    return Scene(
        name="corridor", seed=seed, boxes=boxes, start=np.zeros(3), goal=np.array([leg1, side * leg2, 0.0]),
        start_heading=0.0, goal_heading=side * math.pi / 2, sensor_poses=np.array(poses),
        **_floor_of(-1.5, leg1 + 1.0, min(-1.0, side * (leg2 + 1.0)), max(1.0, side * (leg2 + 1.0))),
        robot=_robot_name(robot), lidar_max_range=10.0,
        description=(f"L-shaped corridor {width:.2f} m wide, {leg1:.1f} m then {leg2:.1f} m turning "
                     f"{'left' if side > 0 else 'right'}"),
        extra={"width": width, "side": side, "leg1": leg1, "leg2": leg2},
    )


def slalom(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    lane, height, n = 2.0, 1.2, 4  # [m] clear lane width, wall height; gate count
    side0 = int(rng.choice([-1, 1]))
    gaps = rng.uniform(*slalom_gap_range(robot), size=n)
    gate_x = 2.0 + np.concatenate([[0.0], np.cumsum(rng.uniform(*SLALOM_SPACING, size=n - 1))])
    xmax = float(gate_x[-1]) + 2.5
    boxes = _enclosure(-1.0, xmax, -0.5 * lane, 0.5 * lane, height)
    sides = [side0 * (-1) ** k for k in range(n)]
    for k, (x, g, s) in enumerate(zip(gate_x, gaps, sides)):
        # a slab from the side wall at y = s*lane/2 to y = s*(g - lane/2): the gap g is on the -s side
        boxes.append(_wall(f"gate{k}", float(x), s * 0.5 * lane, float(x), s * (float(g) - 0.5 * lane), height,
                           thickness=WALL_T))
    goal = np.array([xmax - 1.0, 0.0, 0.0])
    return Scene(
        name="slalom", seed=seed, boxes=boxes, start=np.zeros(3), goal=goal, start_heading=0.0, goal_heading=0.0,
        sensor_poses=_grid_poses(np.linspace(0.0, xmax - 0.5, 6), [0.0], 1.7),
        **_floor_of(-1.0, xmax, -0.5 * lane, 0.5 * lane), robot=_robot_name(robot),
        description=(f"{lane} m lane, {n} walls from alternating sides at x = "
                     + ", ".join(f"{x:.2f}" for x in gate_x) + " m with gaps "
                     + ", ".join(f"{g:.2f}" for g in gaps) + " m"),
        extra={"lane_width": lane, "gate_x": [float(x) for x in gate_x], "gaps": [float(g) for g in gaps],
               "gate_sides": sides},
    )


def _bay_walls(xb: float, width: float, depth: float, lane: float, side: int, height: float) -> list[Box]:
    """The lane's ``side`` wall with an opening of ``width`` [m] at x = xb, and
    the bay behind it: two side slabs and a back wall, ``depth`` [m] deep."""
    h, t, y0 = 0.5 * width, WALL_T, 0.5 * lane
    return [
        _mirrored_wall("bay_side_a", xb - h - 0.5 * t, y0, xb - h - 0.5 * t, y0 + depth + t, side, height),
        _mirrored_wall("bay_side_b", xb + h + 0.5 * t, y0, xb + h + 0.5 * t, y0 + depth + t, side, height),
        _mirrored_wall("bay_back", xb - h, y0 + depth + 0.5 * t, xb + h, y0 + depth + 0.5 * t, side, height),
    ]


def bay(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    r, ref = _sizes(robot)
    lane, height, xmin, xmax = 2.2, 1.2, -1.0, 8.0  # [m]
    side = int(rng.choice([-1, 1]))  # +1: the bay opens off the lane's +y side
    xb, width = float(rng.uniform(4.0, 5.5)), float(rng.uniform(*bay_width_range(robot)))
    depth = float(rng.uniform(1.2, 1.5))
    h, t, y0 = 0.5 * width, WALL_T, 0.5 * lane
    near = _mirrored_wall("wall_bay_side", xmin - t, y0 + 0.5 * t, xb - h, y0 + 0.5 * t, side, height)
    far = _mirrored_wall("wall_bay_side_far", xb + h, y0 + 0.5 * t, xmax + t, y0 + 0.5 * t, side, height)
    other = _mirrored_wall("wall_other_side", xmin - t, -y0 - 0.5 * t, xmax + t, -y0 - 0.5 * t, side, height)
    ends = [_wall("wall_west", xmin - 0.5 * t, -y0, xmin - 0.5 * t, y0, height, WALL_T),
            _wall("wall_east", xmax + 0.5 * t, -y0, xmax + 0.5 * t, y0, height, WALL_T)]
    boxes = [near, far, other, *ends, *_bay_walls(xb, width, depth, lane, side, height)]
    back = 0.6 + 0.5 * (r.length - ref.length)  # [m] goal to back wall: the body's front 0.15 m from it
    goal = np.array([xb, side * (y0 + depth - back), 0.0])
    # the lane from three poses; the bay, whose walls hide it from the lane, from two above it
    poses = [[x, 0.0, 1.6] for x in (0.0, 3.0, 6.0)] + [[xb, side * (y0 + f * depth), 1.6] for f in (0.25, 0.75)]
    return Scene(
        name="bay", seed=seed, boxes=boxes, start=np.array([0.0, float(rng.uniform(-0.5, 0.5)), 0.0]), goal=goal,
        start_heading=0.0, goal_heading=side * math.pi / 2, sensor_poses=np.array(poses),
        **_floor_of(xmin, xmax, min(-y0, side * (y0 + depth)), max(y0, side * (y0 + depth))),
        robot=_robot_name(robot),
        description=(f"{lane} m lane with a {width:.2f} m x {depth:.2f} m bay at x={xb:.2f} m on the "
                     f"{'left' if side > 0 else 'right'}; goal inside, heading into the bay"),
        extra={"bay_width": width, "bay_depth": depth, "bay_x": xb, "side": side, "lane_width": lane},
    )


def stairs(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    rise, tread = float(rng.uniform(*stair_rise_range(robot))), float(rng.uniform(*STAIR_TREAD))
    n = int(rng.integers(4, 7))  # risers, the last onto the landing
    x0, y_flight, width = float(rng.uniform(2.0, 3.0)), float(rng.uniform(-0.6, 0.6)), 1.6  # [m]
    top = n * rise
    xl = x0 + (n - 1) * tread  # [m] front edge of the landing
    xmin, xmax, ymin, ymax = -1.0, xl + 2.5, -2.5, 2.5
    landing = Box("landing", (0.5 * (xl + xmax), 0.0, 0.5 * top), (0.5 * (xmax - xl), 0.5 * (ymax - ymin), 0.5 * top),
                  GROUND, rgba=(0.6, 0.62, 0.66, 1.0))
    boxes = [*_stairs("step", x0, y_flight, width, rise, tread, n - 1), landing, *_enclosure(xmin, xmax, ymin, ymax)]
    goal = np.array([xl + 1.2, float(rng.uniform(-0.5, 0.5)), top])
    poses = np.vstack([_grid_poses([-0.5, x0 - 0.5], [-1.2, 1.2], 1.6),
                       _grid_poses([xl + 1.2], [-1.2, 1.2], top + 1.6)])
    return Scene(
        name="stairs", seed=seed, boxes=boxes, start=np.array([0.0, float(rng.uniform(-0.8, 0.8)), 0.0]), goal=goal,
        start_heading=0.0, goal_heading=0.0, sensor_poses=poses, **_floor_of(xmin, xmax, ymin, ymax),
        robot=_robot_name(robot),
        description=(f"{n} risers of {rise:.3f} m on {tread:.2f} m treads (y={y_flight:.2f} m, {width} m wide) "
                     f"up to a {top:.2f} m landing that holds the goal"),
        extra={"rise": rise, "tread": tread, "risers": n, "flight_y": y_flight, "flight_x": x0,
               "landing_x": xl, "landing_height": top},
    )


# ------------------------------------------------------------- changed worlds
#: [m] clear width of both doors of ``unknown_door``.
UNKNOWN_DOOR_WIDTH = 1.0
#: [m] range of the onboard LiDAR that the changed-world scenes are laid out for
#: (``mmnav.sim.lidar.onboard_config``): the change is farther than this from the start.
ONBOARD_RANGE = 6.0


def unknown_door(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    door = door_width(robot, UNKNOWN_DOOR_WIDTH)
    xmin, xmax, ymin, ymax, height = -1.0, 14.0, -4.5, 4.5, 1.2  # [m]
    wall_x = float(rng.uniform(8.5, 9.5))
    near_y = float(rng.uniform(-0.8, 0.8))
    side = int(rng.choice([-1, 1]))  # the open door is on this side of the closed one
    far_y = near_y + side * float(rng.uniform(2.6, 3.0))
    h, t = 0.5 * door, WALL_T
    lo, hi = sorted((near_y, far_y))
    boxes = [
        _wall("wall_door_a", wall_x, ymin, wall_x, lo - h, height, t),
        _wall("wall_door_mid", wall_x, lo + h, wall_x, hi - h, height, t),
        _wall("wall_door_b", wall_x, hi + h, wall_x, ymax, height, t),
        _wall("door_closed", wall_x, near_y - h, wall_x, near_y + h, height, t),
        *_enclosure(xmin, xmax, ymin, ymax, height),
    ]
    start = np.array([0.0, float(rng.uniform(-0.5, 0.5)), 0.0])
    goal = np.array([wall_x + 3.5, near_y + float(rng.uniform(-0.5, 0.5)), 0.0])
    poses = _grid_poses([0.0, 4.0, wall_x - 1.5, wall_x + 2.0, xmax - 1.0], [-2.0, 2.0], 1.6)
    return Scene(
        name="unknown_door", seed=seed, boxes=boxes, start=start, goal=goal, start_heading=0.0, goal_heading=None,
        sensor_poses=poses, **_floor_of(xmin, xmax, ymin, ymax), robot=_robot_name(robot),
        description=(f"hall with a wall at x={wall_x:.2f} m and two {round(door, 3)} m doors: the nearer "
                     f"(y={near_y:.2f} m) closed since the survey, the other open (y={far_y:.2f} m)"),
        extra={"wall_x": wall_x, "closed_door_y": near_y, "open_door_y": far_y, "door_width": door},
        appeared=("door_closed",),
    )


def boxes_dropped(seed: int = 0, robot: Any = None) -> Scene:
    rng = np.random.default_rng(seed)
    r, ref = _sizes(robot)
    free_side = _scaled(1.6, (r.diameter, ref.diameter))  # [m] at least this much free beside each dropped box
    xmin, xmax, ymin, ymax, height = -1.0, 15.0, -2.5, 2.5, 1.2  # [m]
    start = np.array([0.0, float(rng.uniform(-0.5, 0.5)), 0.0])
    goal = np.array([13.0, float(rng.uniform(-0.8, 0.8)), 0.0])
    n = int(rng.integers(2, 4))
    xs = np.sort(rng.uniform(ONBOARD_RANGE + 1.5, 11.0, size=n))
    for k in range(1, n):  # at least 1.8 m between consecutive boxes along x
        xs[k] = max(xs[k], xs[k - 1] + 1.8)
    boxes = _enclosure(xmin, xmax, ymin, ymax, height)
    names = []
    for k, x in enumerate(xs):
        if x > goal[0] - 1.2:
            break
        y_route = start[1] + (goal[1] - start[1]) * (x - start[0]) / (goal[0] - start[0])
        hx, hy = (float(v) for v in rng.uniform(0.3, 0.45, size=2))
        y = float(np.clip(y_route + rng.uniform(-0.3, 0.3), ymin + free_side + hy, ymax - free_side - hy))
        hz = float(rng.uniform(0.25, 0.4))
        names.append(f"dropped{k}")
        boxes.append(Box(names[-1], (float(x), y, hz), (hx, hy, hz), OBSTACLE,
                         yaw=float(rng.uniform(-0.4, 0.4)), rgba=(0.8, 0.55, 0.25, 1.0)))
    gone_side = int(rng.choice([-1, 1]))
    gone = Box("crate_gone", (float(rng.uniform(3.0, 5.0)), gone_side * (ymax - 0.6), 0.35), (0.35, 0.35, 0.35),
               OBSTACLE, rgba=(0.5, 0.5, 0.8, 1.0))
    poses = _grid_poses([0.0, 4.0, 8.0, 12.0], [-1.2, 1.2], 1.6)
    return Scene(
        name="boxes_dropped", seed=seed, boxes=boxes, start=start, goal=goal, start_heading=0.0, goal_heading=None,
        sensor_poses=poses, **_floor_of(xmin, xmax, ymin, ymax), robot=_robot_name(robot),
        description=(f"{ymax - ymin:.0f} m hall; {len(names)} boxes dropped on the route at x = "
                     + ", ".join(f"{b.center[0]:.2f}" for b in boxes if b.name in names)
                     + f" m after the survey; a crate the survey saw at x={gone.center[0]:.2f} m is gone"),
        extra={"dropped": names, "gone": gone.name, "gone_center": gone.center},
        appeared=tuple(names), vanished=(gone,),
    )


_FACTORIES = {"doorway": doorway, "terrain": terrain, "multilevel": multilevel, "drone": drone,
              "corridor": corridor, "slalom": slalom, "bay": bay, "stairs": stairs,
              "unknown_door": unknown_door, "boxes_dropped": boxes_dropped}


def make_scene(name: str, seed: int = 0, robot: Any = None) -> Scene:
    """The scene ``name`` (one of :data:`SCENE_NAMES`) for ``seed``, sized for ``robot``.

    ``robot``: an ``mmnav.RobotProfile``, a built-in profile name or a profile
    YAML path; None is the scene's own robot (the artaban; the x3 for
    ``"drone"``), whose scenes are the ones of the published tables.  The
    sizes that give a scene its meaning (doors, gaps, widths, rises, slopes)
    follow the robot (docs/scenes.md, "Sizing"); the layout and the seeded
    draws do not.  An unknown name, a negative seed or a bad robot raises
    ``ValueError`` naming it; so does a ground robot for ``"drone"``.
    """
    if name not in _FACTORIES:
        raise ValueError(f"scene must be one of {list(SCENE_NAMES)}, got {name!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return _FACTORIES[name](int(seed), robot)
