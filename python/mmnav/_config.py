"""Mirroring plain C++ config structs as Python dataclasses.

The defaults live in one place, the C++ struct's default member values; the
dataclasses read them from a default-constructed core object.  Validation
also lives in one place, the struct's ``validate()`` in C++, which raises
``ValueError`` naming the field, the bound and the value.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

T = TypeVar("T")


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


def from_core(core: Any, cls: type[T], **extra: Any) -> T:
    """Build dataclass ``cls`` from the fields of a core struct."""
    kwargs = {f.name: getattr(core, f.name) for f in dataclasses.fields(cls) if hasattr(core, f.name)}
    kwargs.update(extra)
    return cls(**kwargs)
