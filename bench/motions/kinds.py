"""Imports every motion kind module so that each registers itself."""
from dataclasses import dataclass, field

from . import register


@dataclass(frozen=True)
class StaticParams:
    """A held pose."""
    pose: str = field(default="acquisition", metadata={"choices": ("acquisition", "t_pose", "stand")})


@register("static", StaticParams)
def static(params, ctx):
    """A held pose (for acquisition tests)."""
    raise NotImplementedError("static motion: to be written (issue 3)")


@dataclass(frozen=True)
class WalkParams:
    """Placeholder until issue 3 lands."""
    speed_mps: float = field(default=1.2, metadata={"range": (0.1, 3.0)})


@register("walk", WalkParams)
def walk(params, ctx):
    """Walking (to be written, issue 3)."""
    raise NotImplementedError("walk motion: to be written (issue 3)")
