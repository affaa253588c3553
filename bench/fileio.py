"""Atomic file writes: a result is either whole or absent, never half-written.

Every writer goes through a temporary file in the target's folder and a rename. The
temporary name keeps the target's suffix (``.points.k2x9.c3d``: ezc3d, matplotlib and numpy
append their own suffix to a name without it), the file gets the mode a plain ``open()``
would give (an existing target's mode, else 0666 less the umask: not mkstemp's 0600), and an
OS error names the target, never the temporary name, whose file is removed.

``check_out_dir`` / ``check_out_file`` refuse, with one line, an output path that cannot be
one (a folder that is a file or lies below one, a file that is a folder) before any work.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Mapping

import numpy as np

from bench.errors import InputError

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_path", "jsonable", "write_json_atomic",
           "check_out_dir", "check_out_file", "new_file_mode", "read_json", "read_parquet"]


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def new_file_mode(path) -> int:
    """Returns the mode ``open(path, "w")`` leaves path with: its own when it exists, else
    0666 less the process's umask."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return 0o666 & ~_umask()


def _os_error(e: OSError, path: Path) -> OSError:
    """Returns e re-made to name path (the target) instead of a temporary file."""
    return OSError(e.errno, e.strerror or str(e), str(path))


class atomic_path:
    """Context manager yielding a temporary path next to ``path``, renamed onto it on success.

    For writers that take a file name (pandas, matplotlib, numpy, ezc3d)::

        with atomic_path(out / "truth.parquet") as tmp:
            df.to_parquet(tmp)

    The temporary name ends with path's suffix, or with ``suffix`` when given (a writer that
    appends its own suffix to any other name, ezc3d's ``.c3d``, writes where asked only then).
    """

    def __init__(self, path, suffix: str | None = None):
        self.path = Path(path)
        self.suffix = suffix

    def __enter__(self) -> Path:
        if self.path.is_dir():
            raise InputError(f"expected a file to write, got a folder: {self.path}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.",
                                       suffix=self.suffix or self.path.suffix or ".tmp")
            os.close(fd)
        except FileExistsError:
            raise InputError(f"cannot write {self.path}: a part of its folder is a file") from None
        except NotADirectoryError:
            raise InputError(f"cannot write {self.path}: a part of its folder is a file") from None
        except OSError as e:
            raise _os_error(e, self.path) from None
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            try:
                os.chmod(self.tmp, new_file_mode(self.path))
                os.replace(self.tmp, self.path)
            except OSError as e:
                self.tmp.unlink(missing_ok=True)
                raise _os_error(e, self.path) from None
            return False
        self.tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.errno is not None and (
                exc.filename is None or Path(exc.filename) == self.tmp):
            raise _os_error(exc, self.path) from None      # e.g. ENOSPC from write(): name the target
        return False


def atomic_write_bytes(path, data: bytes) -> None:
    """Writes data to path through a temporary file in the same folder and a rename."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def atomic_write_text(path, text: str) -> None:
    """Writes text (UTF-8) to path atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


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


# ----------------------------------------------------------------------------- output paths

def _file_above(path: Path) -> Path | None:
    """Returns the first existing ancestor of path that is not a folder, or None."""
    for p in [path, *path.parents]:
        if p.exists():
            return None if p.is_dir() else p
    return None


def check_out_dir(path, what: str = "--out") -> Path:
    """Returns path when it can be an output folder (absent, or a folder, below no file);
    raises InputError with one line otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{what} must be a folder, got an existing file: {path}")
    f = _file_above(path.parent) if not path.exists() else None
    if f is not None:
        raise InputError(f"{what} must be a folder, got {path}, below the file {f}")
    return path


def check_out_file(path, what: str = "--out") -> Path:
    """Returns path when it can be written as a file (absent or a file, its folder below no
    file); raises InputError with one line otherwise."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} must be a file, got a folder: {path}")
    f = _file_above(path.parent)
    if f is not None:
        raise InputError(f"{what} must be a file in a folder, got {path}, below the file {f}")
    return path


# ----------------------------------------------------------------------------- reading

def read_json(path, what: str, expect: type | None = dict):
    """Returns the JSON of path; a missing, unreadable or malformed file, or one whose top
    level is not ``expect``, raises InputError naming the file and what is wrong."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            obj = json.load(f)
    except FileNotFoundError:
        raise InputError(f"{what} {path} is missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise InputError(f"{what} {path} cannot be read as JSON: {msg}") from None
    if expect is not None and not isinstance(obj, expect):
        names = {dict: "an object", list: "an array"}
        raise InputError(f"{what} {path} must hold a JSON {names.get(expect, expect.__name__)}, got "
                         f"{type(obj).__name__}")
    return obj


def read_parquet(path, what: str, columns=(), rows: int | None = None, numeric=()):
    """Returns the DataFrame of a parquet file; a missing, unreadable or truncated file, one
    without each of ``columns``, one whose ``numeric`` columns hold other than numbers or
    booleans, or, when rows is given, one without exactly that many rows, raises InputError
    naming the file and what is wrong."""
    import pandas as pd    # here: pandas takes ~0.3 s to import, and show, list and humanoid read no table
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} {path} is missing")
    try:
        df = pd.read_parquet(path)
    except Exception as e:     # noqa: BLE001 - pyarrow raises many types for a bad file
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise InputError(f"{what} {path} cannot be read as parquet: {msg[:200]}") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(f"{what} {path} lacks the column{'s' if len(missing) > 1 else ''} "
                         f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}")
    missing = [c for c in numeric if c not in df.columns]
    if missing:
        raise InputError(f"{what} {path} lacks the column {missing[0]}")
    bad = [c for c in numeric if not (pd.api.types.is_numeric_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]))]
    if bad:
        raise InputError(f"{what} {path}: column {bad[0]} must hold numbers, got {df[bad[0]].dtype}")
    if rows is not None and len(df) != rows:
        raise InputError(f"{what} {path} must have {rows} rows, got {len(df)}")
    return df
