"""Motions registered by name: each kind has a frozen params dataclass and a generator.

A generator is ``generate(params, ctx) -> MotionSample`` (see ``bench.world.motions.base``)
defined in continuous time and sampled at the scenario's fps. Register a kind with::

    @register("walk", WalkParams)
    def walk(params, ctx): ...

Importing this package registers every kind (``kinds``); ``motion_kinds()`` lists the
names; an unknown name is a clear error listing them.
"""

from ._registry import MotionKind, get_motion, motion_kinds, params_class, register
from . import kinds  # noqa: F401 - importing the kind modules registers them (after register exists)

__all__ = ["register", "motion_kinds", "params_class", "get_motion", "MotionKind"]
