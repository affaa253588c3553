"""Atomic file writes: a result is either whole or absent, never half-written."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_path", "jsonable", "write_json_atomic"]


def atomic_write_bytes(path, data: bytes) -> None:
    """Writes data to path through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> None:
    """Writes text (UTF-8) to path atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


class atomic_path:
    """Context manager yielding a temporary path next to ``path``, renamed onto it on success.

    For writers that take a file name (pandas, matplotlib, numpy)::

        with atomic_path(out / "truth.parquet") as tmp:
            df.to_parquet(tmp)
    """

    def __init__(self, path):
        self.path = Path(path)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=self.path.suffix)
        os.close(fd)
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            os.replace(self.tmp, self.path)
        elif self.tmp.exists():
            self.tmp.unlink()
        return False


def jsonable(v):
    """Returns v with NaN/inf replaced by None, numpy scalars as Python numbers, keys as str."""
    if isinstance(v, Mapping):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_json_atomic(path, obj) -> None:
    """Writes jsonable(obj) as JSON to path atomically."""
    atomic_write_text(path, json.dumps(jsonable(obj), indent=1, allow_nan=False) + "\n")
