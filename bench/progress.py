"""Progress reporting: the library calls a callback, the CLI decides what to show.

The library's long functions take ``progress: Progress | None``, a callable
``progress(stage, done, total)`` called as work advances (``done`` from 0 to ``total``).
The library never prints; ``cli_progress()`` returns a callback that draws one tqdm bar
per stage when stderr is a terminal, and None (quiet) otherwise.
"""

from __future__ import annotations

import sys
from typing import Callable, Optional

from tqdm import tqdm

__all__ = ["Progress", "TqdmProgress", "cli_progress", "report"]

#: progress(stage, done, total)
Progress = Callable[[str, int, int], None]


def report(progress: Optional[Progress], stage: str, done: int, total: int) -> None:
    """Calls progress(stage, done, total) when a callback was given."""
    if progress is not None:
        progress(stage, done, total)


class TqdmProgress:
    """One tqdm bar per stage, opened at the stage's first call, closed when done == total."""

    def __init__(self, file=None):
        self._file = file if file is not None else sys.stderr
        self._bars: dict[str, object] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        bar = self._bars.get(stage)
        if bar is None:
            bar = self._bars[stage] = tqdm(total=total, desc=stage, unit="frame", file=self._file,
                                           leave=True, dynamic_ncols=True)
        bar.total = total
        bar.n = done
        bar.refresh()
        if done >= total:
            bar.close()
            del self._bars[stage]

    def close(self) -> None:
        """Closes every bar still open."""
        for bar in self._bars.values():
            bar.close()
        self._bars.clear()


def cli_progress(file=None) -> Optional[TqdmProgress]:
    """Returns a TqdmProgress when the stream (default stderr) is a terminal, else None."""
    stream = file if file is not None else sys.stderr
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    return TqdmProgress(stream) if tty else None
