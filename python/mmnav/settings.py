"""Settings of a whole run: the map, graph, planner and controller configs together.

What ``mmnav map`` and ``mmnav plan`` take with ``--config auto|FILE.yaml``
and ``--set key=value``, also usable from Python::

    s = Settings.load("run.yaml", ["planner.heading_weight=2", "voxel_size=0.1"])
    tmap = mmnav.build_map(points, robot, s.map_config(points, robot))

A settings file is a YAML mapping with any of the sections ``map``,
``graph``, ``planner`` and ``controller``, each a mapping of that config's
fields; ``map: auto`` asks for :meth:`~mmnav.TraversabilityConfig.for_cloud`.
A file without sections is read as the ``map`` section (the fields of
:class:`~mmnav.TraversabilityConfig`).  A ``--set`` key is
``section.field``, or a bare field name that only one section has; its
value is read as YAML (``0.1``, ``true``, ``soft``, ``null``).  Every value
passes through the config's own constructor and ``validate()``: a file, a
``--set`` and a Python call are refused with the same message.  Units:
metres, radians, seconds.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy.typing as npt

from ._config import ConfigMixin, read_yaml_mapping
from ._plan_common import PlannerConfig
from .controller import ControllerConfig
from .mapping import TraversabilityConfig
from .planning import GraphConfig
from .robot import RobotProfile

#: Section name -> config class.
SECTIONS: dict[str, type[ConfigMixin]] = {
    "map": TraversabilityConfig,
    "graph": GraphConfig,
    "planner": PlannerConfig,
    "controller": ControllerConfig,
}
AUTO = "auto"


@dataclass
class Settings:
    """Field overrides per section, plus whether the map config is derived from the cloud.

    Only the fields a file or ``--set`` named are stored; :meth:`config`
    builds each config from its defaults (or, for an ``auto`` map, from
    :meth:`~mmnav.TraversabilityConfig.for_cloud`) with them applied.
    """

    overrides: dict[str, dict[str, Any]] = field(default_factory=lambda: {name: {} for name in SECTIONS})
    map_auto: bool = False

    @classmethod
    def load(cls, config: str | os.PathLike[str] | None = None, assignments: Sequence[str] = (),
             sections: Sequence[str] = tuple(SECTIONS)) -> Settings:
        """Settings from ``config`` (None, ``"auto"`` or a YAML file) and ``key=value`` assignments.

        ``sections`` limits the sections a file or key may name (``mmnav map``
        takes only ``map``).  Raises ``FileNotFoundError`` for a missing file
        and ``ValueError`` naming the file or key for anything else.
        """
        s = cls()
        if config is not None and os.fspath(config) == AUTO:
            s.map_auto = True
        elif config is not None:
            s._read_file(os.fspath(config), sections)
        for item in assignments:
            s._assign(item, sections)
        for name in sections:
            if not (name == "map" and s.map_auto):
                s.config(name)  # refuse a bad value now, naming its source
        return s

    def config(self, section: str) -> Any:
        """The config of ``section`` with the overrides applied (``map``: not for ``auto``, see :meth:`map_config`)."""
        if section == "map" and self.map_auto:
            raise ValueError("the map config is 'auto': it needs the cloud, use Settings.map_config(points, robot)")
        return SECTIONS[section].from_dict(self.overrides[section], source=f"{section} settings")

    def map_config(self, points: npt.ArrayLike, robot: RobotProfile | str) -> TraversabilityConfig:
        """The map config for ``points``: derived from them when ``auto``, then the overrides applied."""
        if not self.map_auto:
            return self.config("map")  # type: ignore[no-any-return]
        return TraversabilityConfig.for_cloud(points, robot, **self.overrides["map"])

    def _read_file(self, path: str, sections: Sequence[str]) -> None:
        data = read_yaml_mapping(path, "config")
        where = f"config file '{path}'"
        if not set(data) & set(SECTIONS):
            data = {"map": data}
        unknown = sorted(set(data) - set(sections))
        if unknown:
            raise ValueError(f"{where}: unknown section(s) {unknown}; valid sections: {list(sections)}")
        for name, body in data.items():
            if name == "map" and body == AUTO:
                self.map_auto = True
                continue
            if not isinstance(body, dict):
                raise ValueError(f"{where}: section '{name}' must be a mapping of field: value, got {body!r}")
            SECTIONS[name].from_dict(body, source=f"{where}, section '{name}'")
            self.overrides[name].update(body)

    def _assign(self, item: str, sections: Sequence[str]) -> None:
        import yaml

        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set takes key=value, got {item!r}")
        section, name = _resolve_key(key, sections)
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise ValueError(f"--set {key}: value {text!r} is not a number, true/false or text: {exc}") from None
        SECTIONS[section].from_dict({name: value}, source=f"--set {key}")
        self.overrides[section][name] = value


def add_arguments(parser: argparse.ArgumentParser, sections: Sequence[str] = tuple(SECTIONS)) -> None:
    """Add ``--config auto|FILE.yaml`` and repeatable ``--set key=value`` to a command's parser."""
    names = ", ".join(sections)
    parser.add_argument(
        "--config", metavar="auto|FILE.yaml",
        help=f"settings: 'auto' derives the map settings from the cloud's point spacing and the robot "
        f"(TraversabilityConfig.for_cloud); a YAML file holds sections ({names}) of config fields, "
        "lengths in metres and angles in radians (default: the built-in defaults, tuned for dense "
        "ground-robot scans)")
    parser.add_argument(
        "--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
        help="override one setting, e.g. --set voxel_size=0.1"
        + (" or --set planner.heading_weight=2" if "planner" in sections else "")
        + " (repeatable; applied after --config; an unknown key lists the valid ones)")


def from_args(args: argparse.Namespace, sections: Sequence[str] = tuple(SECTIONS)) -> Settings:
    """The :class:`Settings` of the options :func:`add_arguments` added."""
    return Settings.load(args.config, args.settings, sections)


def valid_keys(sections: Sequence[str] = tuple(SECTIONS)) -> list[str]:
    """Every ``section.field`` key of the given sections."""
    return [f"{s}.{f}" for s in sections for f in SECTIONS[s].field_names()]


def _resolve_key(key: str, sections: Sequence[str]) -> tuple[str, str]:
    """(section, field) of a ``--set`` key; ``ValueError`` listing the valid keys."""
    if "." in key:
        section, _, name = key.partition(".")
        if section in sections and name in SECTIONS[section].field_names():
            return section, name
    else:
        owners = [s for s in sections if key in SECTIONS[s].field_names()]
        if len(owners) == 1:
            return owners[0], key
        if len(owners) > 1:
            raise ValueError(f"--set {key}: ambiguous, it is a field of {owners}; write "
                             + " or ".join(f"{s}.{key}" for s in owners))
    raise ValueError(f"--set {key}: unknown key; valid keys: {', '.join(valid_keys(sections))}")


__all__ = ["AUTO", "SECTIONS", "Settings", "add_arguments", "from_args", "valid_keys"]
