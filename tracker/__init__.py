"""The system under test: the voxel-based tracker of Mikić et al.

It sees only voxel grids and their geometry (and, for the visual hull, silhouettes and
calibrations); it never imports ``bench``, ``mujoco`` or ``mitsuba`` and never reads
ground truth.
"""

from .config import TrackerConfig
from .tracker import Estimate, Tracker

__all__ = ["Tracker", "Estimate", "TrackerConfig"]
