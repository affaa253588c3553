"""The registry of motion kinds: each kind's name, frozen params dataclass and generator
(re-exported by ``bench.world.motions``, whose package import registers every kind)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

__all__ = ["register", "motion_kinds", "params_class", "get_motion", "MotionKind"]


@dataclass(frozen=True)
class MotionKind:
    name: str
    params_cls: type
    generate: Callable
    doc: str


_REGISTRY: dict[str, MotionKind] = {}


def register(name: str, params_cls: type):
    """Returns a decorator registering ``generate`` as motion kind ``name``."""
    def deco(fn):
        _REGISTRY[name] = MotionKind(name, params_cls, fn, (fn.__doc__ or "").strip().splitlines()[0] if fn.__doc__ else "")
        return fn
    return deco


def motion_kinds() -> dict[str, MotionKind]:
    """Returns the registered kinds by name."""
    return dict(_REGISTRY)


def get_motion(name: str) -> MotionKind:
    """Returns the kind registered as name; raises KeyError with the known names."""
    kinds = motion_kinds()
    if name not in kinds:
        raise KeyError(f"unknown motion kind {name!r}; known kinds: {', '.join(sorted(kinds))}")
    return kinds[name]


def params_class(name: str) -> type:
    """Returns the params dataclass of motion kind name."""
    return get_motion(name).params_cls
