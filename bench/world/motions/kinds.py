"""Imports every motion kind module so that each registers itself."""

from . import static, gait, jump, sit, dance, bvh_clip, posture  # noqa: F401
