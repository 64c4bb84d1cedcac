"""Mirroring plain C++ config structs as Python dataclasses, and loading them.

The defaults live in one place, the C++ struct's default member values; the
dataclasses read them from a default-constructed core object.  Validation
also lives in one place, the struct's ``validate()`` in C++ (or the
dataclass's own ``validate()`` where there is no C++ mirror), which raises
``ValueError`` naming the field, the bound and the value.

:class:`ConfigMixin` gives every config class the same ``from_dict``,
``from_yaml`` and ``to_dict``, so a YAML file, a ``--set key=value`` on the
command line and a constructor call all pass through the same checks and
give the same messages.  :func:`coerce_config` is the one place where a
function's ``config`` argument is checked.
"""

from __future__ import annotations

import dataclasses
import math
import os
import typing
from typing import TYPE_CHECKING, Any, Mapping, TypeVar

import numpy as np

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T")
D = TypeVar("D", bound="DataclassInstance")
C = TypeVar("C", bound="ConfigMixin")


def core_default(core_cls: type, name: str) -> Any:
    """The default of field ``name`` of the C++ struct bound as ``core_cls``."""
    return getattr(core_cls(), name)


def to_core(obj: Any, core_cls: type[T]) -> T:
    """Copy every dataclass field of ``obj`` onto a new ``core_cls`` instance."""
    core = core_cls()
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        try:
            setattr(core, f.name, value)
        except TypeError as exc:  # pybind11 refuses a wrong type
            raise ValueError(
                f"{type(obj).__name__}.{f.name} has the wrong type: got {value!r} ({type(value).__name__})"
            ) from exc
    return core


def from_core(core: Any, cls: type[D], **extra: Any) -> D:
    """Build dataclass ``cls`` from the fields of a core struct."""
    kwargs = {f.name: getattr(core, f.name) for f in dataclasses.fields(cls) if hasattr(core, f.name)}
    kwargs.update(extra)
    return cls(**kwargs)


def check_field_types(obj: Any, prefix: str) -> None:
    """Type-check and normalise the scalar fields of dataclass ``obj`` in place.

    ``str`` fields must be strings; ``bool`` fields true or false; ``int``
    fields integral numbers; ``float`` fields numbers (made ``float``).
    Fields of other annotated types are left to the class.  Raises
    ``ValueError`` naming ``prefix.field`` and the value.
    """
    kinds = field_kinds(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        kind = kinds[f.name]
        if kind == "str":
            if not isinstance(v, str):
                raise ValueError(f"{prefix}.{f.name} must be a string, got {v!r}")
        elif kind == "bool":
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{prefix}.{f.name} must be true or false, got {v!r}")
            setattr(obj, f.name, bool(v))
        elif kind in ("int", "float"):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"{prefix}.{f.name} must be a number, got {v!r}")
            if kind == "int":
                if not math.isfinite(float(v)) or float(v) != int(v):
                    raise ValueError(f"{prefix}.{f.name} must be an integer, got {v!r}")
                setattr(obj, f.name, int(v))
            else:
                setattr(obj, f.name, float(v))


_FIELD_KINDS: dict[type, dict[str, str]] = {}


def field_kinds(cls: type) -> dict[str, str]:
    """Field name -> ``"str"``, ``"bool"``, ``"int"``, ``"float"`` or ``""`` (other) of dataclass ``cls``.

    A ``Literal`` of strings (a mode name) counts as ``"str"``; its allowed
    values are checked by the config's ``validate()``.  Read once per class.
    """
    if cls in _FIELD_KINDS:
        return _FIELD_KINDS[cls]
    hints = typing.get_type_hints(cls)
    out: dict[str, str] = {}
    for f in dataclasses.fields(cls):
        hint = hints.get(f.name)
        if typing.get_origin(hint) is typing.Literal and all(isinstance(a, str) for a in typing.get_args(hint)):
            out[f.name] = "str"
        else:
            out[f.name] = hint.__name__ if hint in (str, bool, int, float) else ""
    _FIELD_KINDS[cls] = out
    return out


def finite_number(name: str, value: Any) -> float:
    """``value`` as a float; ``ValueError`` naming ``name`` unless it is a finite real number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def coerce_config(config: Any, cls: type[T], what: str = "config") -> T:
    """``cls()`` for None, ``config`` itself when it is a ``cls``; else ``ValueError``."""
    if config is None:
        return cls()
    if not isinstance(config, cls):
        raise ValueError(f"{what} must be an mmnav.{cls.__name__}, got {type(config).__name__}")
    return config


def read_yaml_mapping(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """The top-level mapping of a YAML file; ``what`` names its kind in errors.

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` (naming
    the file) for a directory, text that is not UTF-8 or not YAML, or a
    document that is not a mapping.
    """
    import yaml

    p = os.fspath(path)
    if not os.path.exists(p):
        raise FileNotFoundError(f"{what} file not found: '{p}'")
    if not os.path.isfile(p):
        raise ValueError(f"{what} file '{p}' must be a regular file (a directory or device given)")
    try:
        with open(p, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise ValueError(f"{what} file '{p}': not valid YAML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} file '{p}': not UTF-8 text: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict) or not all(isinstance(k, str) for k in data):
        raise ValueError(f"{what} file '{p}' must hold a YAML mapping of field: value")
    return data


class ConfigMixin:
    """``from_dict`` / ``from_yaml`` / ``to_dict`` for a config dataclass.

    The class's own constructor and ``validate()`` do every check, so a value
    from a file is refused with the same message as one from code.  A field
    whose default is itself a config dataclass takes a nested mapping.
    """

    @classmethod
    def field_names(cls) -> list[str]:
        """The configurable fields, in declaration order."""
        return [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls: type[C], data: Mapping[str, Any], source: str = "") -> C:
        """A config from a mapping of field: value; unknown keys raise ``ValueError`` listing the known ones."""
        where = f"{source}: " if source else ""
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}{cls.__name__} must be a mapping of field: value, got {type(data).__name__}")
        known = cls.field_names()
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f"{where}unknown {cls.__name__} field(s) {unknown}; valid fields: {known}")
        kwargs = {k: _nested_value(cls, k, v, source) for k, v in data.items()}
        try:
            obj = cls(**kwargs)
            getattr(obj, "validate")()
        except ValueError as exc:
            raise ValueError(f"{where}{exc}") from None
        return obj

    @classmethod
    def from_yaml(cls: type[C], path: str | os.PathLike[str]) -> C:
        """A config from a YAML mapping of its fields (lengths in metres, angles in radians)."""
        return cls.from_dict(read_yaml_mapping(path, "config"), source=f"config file '{os.fspath(path)}'")

    def to_dict(self) -> dict[str, Any]:
        """Every field as plain Python values (nested configs as mappings), YAML-ready."""
        return dataclasses.asdict(self)  # type: ignore[call-overload, no-any-return]


def _nested_value(cls: type, name: str, value: Any, source: str) -> Any:
    default = next(f for f in dataclasses.fields(cls) if f.name == name)
    if default.default_factory is not dataclasses.MISSING:
        sub = default.default_factory()
        if isinstance(sub, ConfigMixin) and isinstance(value, Mapping):
            return type(sub).from_dict(value, source)
    return value
