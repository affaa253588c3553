"""matplotlib for the bench's figures: pyplot with the Agg backend (files, no display)."""

from __future__ import annotations

__all__ = ["pyplot"]


def pyplot():
    """Returns matplotlib.pyplot with the Agg backend selected."""
    # imported on first use: matplotlib takes ~0.5 s to import and only the figures need it
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
