"""Robot profiles: body dimensions and mobility limits (mirrors C++ ``mmnav::RobotProfile``)."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

from . import _core
from ._config import core_default, from_core, read_yaml_mapping, to_core

_C = _core.RobotProfile

#: Kinematic model names (paper Sec. 2.3): Eqs. 8-10 and Eqs. 11-13.
UNICYCLE = "unicycle"
OMNI = "omni"


@dataclass
class RobotProfile:
    """Geometry and limits of one robot.  Frames: body x forward, y left, z up.

    Validated on construction (by the C++ core); a bad field raises
    ``ValueError`` naming it, e.g. ``robot.width must be > 0 [m], got -0.1``.
    """

    name: str = core_default(_C, "name")
    length: float = core_default(_C, "length")  # [m] L_robot, body x extent
    width: float = core_default(_C, "width")  # [m] W_robot, body y extent
    height: float = core_default(_C, "height")  # [m] vertical clearance needed above the ground
    max_step: float = core_default(_C, "max_step")  # [m] highest climbable step
    max_slope: float = core_default(_C, "max_slope")  # [rad] steepest traversable slope
    max_speed: float = core_default(_C, "max_speed")  # [m/s] top linear speed
    max_yaw_rate: float = core_default(_C, "max_yaw_rate")  # [rad/s] top yaw rate
    min_turning_radius: float = core_default(_C, "min_turning_radius")  # [m] 0 = turns in place
    unicycle: bool = core_default(_C, "unicycle")  # can follow the unicycle model (Eqs. 8-10)
    omnidirectional: bool = core_default(_C, "omnidirectional")  # omnidirectional model (Eqs. 11-13)
    aerial: bool = core_default(_C, "aerial")  # flies: plans on the 3D aerial graph

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.type in ("float", float):
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ValueError(f"robot.{f.name} must be a number, got {v!r}")
                setattr(self, f.name, float(v))
            elif f.type in ("bool", bool) and not isinstance(v, bool):
                raise ValueError(f"robot.{f.name} must be true or false, got {v!r}")
        self.to_core().validate()

    # ------------------------------------------------------------------ derived
    @property
    def models(self) -> tuple[str, ...]:
        """Kinematic models the robot can use: a subset of ("unicycle", "omni")."""
        out = []
        if self.unicycle:
            out.append(UNICYCLE)
        if self.omnidirectional:
            out.append(OMNI)
        return tuple(out)

    @property
    def circumscribed_radius(self) -> float:
        """[m] r_robot = sqrt((L/2)^2 + (W/2)^2), paper Sec. 2.1."""
        return math.hypot(0.5 * self.length, 0.5 * self.width)

    @property
    def inscribed_radius(self) -> float:
        """[m] half the smaller of length and width."""
        return 0.5 * min(self.length, self.width)

    # ------------------------------------------------------------------ conversion
    def to_core(self) -> Any:
        return to_core(self, _C)

    @classmethod
    def builtin(cls, name: str) -> RobotProfile:
        """A built-in profile: ``"artaban"`` (quadruped) or ``"x3"`` (quadrotor).

        Sources and estimates are documented in ``cpp/src/robot_profile.cpp``
        and ``docs/robots.md``.
        """
        return from_core(_C.builtin(name), cls)

    @staticmethod
    def builtin_names() -> list[str]:
        return list(_C.builtin_names())

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> RobotProfile:
        """Load a profile from YAML.

        Keys are the field names (``length``, ``width``, ``height``,
        ``max_step``, ``max_slope`` [rad] or ``max_slope_deg`` [deg], ...),
        plus optionally ``models: [unicycle, omni]`` and ``base: artaban`` to
        start from a built-in profile.  Unknown keys raise ``ValueError``.
        """
        path = os.fspath(path)
        data = read_yaml_mapping(path, "robot profile")
        data = dict(data)
        base = data.pop("base", None)
        if base is not None and not isinstance(base, str):
            raise ValueError(f"{path}: base must be a built-in profile name {cls.builtin_names()}, got {base!r}")
        kwargs: dict[str, Any] = dataclasses.asdict(cls.builtin(base)) if base is not None else {}
        if "max_slope_deg" in data:
            if "max_slope" in data:
                raise ValueError(f"{path}: give max_slope [rad] or max_slope_deg [deg], not both")
            deg = data.pop("max_slope_deg")
            if isinstance(deg, bool) or not isinstance(deg, (int, float)):
                raise ValueError(f"{path}: max_slope_deg must be a number, got {deg!r}")
            data["max_slope"] = math.radians(deg)
        if "models" in data:
            models = data.pop("models")
            if isinstance(models, str):
                models = [models]
            if not isinstance(models, list) or not all(m in (UNICYCLE, OMNI) for m in models):
                raise ValueError(f"{path}: models must be a list drawn from ['unicycle', 'omni'], got {models!r}")
            data["unicycle"] = UNICYCLE in models
            data["omnidirectional"] = OMNI in models
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{path}: unknown robot profile key(s) {unknown}; known keys: {sorted(known)}")
        kwargs.update(data)
        if "name" not in data:
            kwargs["name"] = os.path.splitext(os.path.basename(path))[0]
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc


def as_robot(robot: RobotProfile | str, what: str = "robot") -> RobotProfile:
    """A :class:`RobotProfile` from a profile, a built-in name or a ``.yaml``/``.yml`` file path.

    Raises ``ValueError`` for anything else (naming ``what``), for an unknown
    built-in name (listing the names) and for a bad profile file.
    """
    if isinstance(robot, RobotProfile):
        return robot
    if isinstance(robot, (str, os.PathLike)):
        name = os.fspath(robot)
        if isinstance(name, str) and name.endswith((".yaml", ".yml")):
            return RobotProfile.from_yaml(name)
        if isinstance(name, str):
            return RobotProfile.builtin(name)
    raise ValueError(f"{what} must be an mmnav.RobotProfile, a built-in name {RobotProfile.builtin_names()} "
                     f"or a profile .yaml file, got {type(robot).__name__}")


def robot_core(robot: RobotProfile | str | Any, what: str = "robot") -> Any:
    """The C++ ``mmnav::RobotProfile`` of ``robot`` (see :func:`as_robot`); a core profile passes through."""
    if isinstance(robot, _C):
        return robot
    return as_robot(robot, what).to_core()
