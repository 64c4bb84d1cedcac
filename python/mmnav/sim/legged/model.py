"""The vendored Unitree Go2 MJCF, turned into fragments for a scene.

:func:`go2_fragments` reads ``mmnav/sim/models/go2/go2.xml`` (physics only,
see its ``SOURCE.md``) and returns the robot's body tree, placed at a world
pose, plus the raw MJCF that goes after the worldbody (its default classes
and its 12 torque motors), ready for :meth:`mmnav.sim.scenes.Scene.compile`.
Leg order everywhere in :mod:`mmnav.sim.legged` is FL, FR, RL, RR; each leg
has the joints hip (abduction, about body x), thigh and calf (about y).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET

LEGS = ("FL", "FR", "RL", "RR")
JOINTS = ("hip", "thigh", "calf")
MODEL_PATH = os.path.join(os.path.dirname(os.path.dirname(__file__)), "models", "go2", "go2.xml")
TRUNK_GEOMS = ("trunk", "trunk_front", "trunk_head")  # names given to the base body's collision geoms


def _load_tree() -> ET.Element:
    if not os.path.isfile(MODEL_PATH):
        raise FileNotFoundError(f"Go2 model file not found: {MODEL_PATH} (the package is incomplete)")
    return ET.parse(MODEL_PATH).getroot()


def _range_to_degrees(joint: ET.Element) -> None:
    """go2.xml compiles with angle="radian"; a scene compiles with MuJoCo's
    default degrees, so hinge ranges are rewritten in degrees."""
    r = joint.get("range")
    if r is not None and joint.get("type", "hinge") == "hinge":
        joint.set("range", " ".join(f"{math.degrees(float(v)):.6f}" for v in r.split()))


def go2_fragments(position: tuple[float, float, float], yaw: float) -> tuple[str, str]:
    """(body, after_worldbody) MJCF strings for a Go2 whose trunk centre is at
    ``position`` [m, world ENU] with heading ``yaw`` [rad].  The free-joint base
    body is renamed ``base`` (what :class:`mmnav.sim.robots.SimRobot` looks up)
    and its collision geoms are named :data:`TRUNK_GEOMS`."""
    root = _load_tree()
    body = root.find("worldbody/body")
    default = root.find("default")
    actuator = root.find("actuator")
    if body is None or default is None or actuator is None:
        raise ValueError(f"{MODEL_PATH}: expected a worldbody body, a default block and an actuator block")
    body.set("name", "base")
    body.set("pos", f"{position[0]:.6f} {position[1]:.6f} {position[2]:.6f}")
    body.set("quat", f"{math.cos(0.5 * yaw):.9f} 0 0 {math.sin(0.5 * yaw):.9f}")
    for geom, name in zip(body.findall("geom"), TRUNK_GEOMS):
        geom.set("name", name)
    for joint in list(default.iter("joint")) + list(body.iter("joint")):
        _range_to_degrees(joint)
    return ET.tostring(body, encoding="unicode"), ET.tostring(default, encoding="unicode") + "\n" + \
        ET.tostring(actuator, encoding="unicode")
