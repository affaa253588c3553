"""Imports every motion kind module so that each registers itself."""

from . import static, gait  # noqa: F401
