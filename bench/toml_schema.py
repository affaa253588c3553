"""TOML files and frozen dataclasses: a file read, ``--set`` overrides applied, a table checked
against a dataclass's fields (names, types, ranges, choices, file paths) and the values written
back as TOML. The scenario's schema is ``bench.scenario``; sweep files use the same reading.

Every error is a ``ScenarioError``: one line naming the file, the key, what was expected and
what came.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Mapping

from bench.errors import InputError

__all__ = ["ScenarioError", "describe", "convert", "validate_dataclass", "read_toml", "parse_set",
           "apply_overrides", "plain", "toml_value"]


class ScenarioError(InputError):
    """A scenario or sweep file is invalid; the message is one line for the user."""


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp)).replace("typing.", "")


def describe(v) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def convert(value, tp, key: str, where: str):
    """Returns value checked and converted to type tp, or raises ScenarioError."""
    origin = typing.get_origin(tp)
    bad = lambda what: ScenarioError(f"{key} must be {what}, got {describe(value)} ({where})")
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return convert(value, args[0], key, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("a number")
        if not math.isfinite(value):
            raise bad("a finite number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad("a list")
        args = typing.get_args(tp)
        elem = args[0]
        return tuple(convert(v, elem, f"{key}[{i}]", where) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise bad("a table")
        _, vt = typing.get_args(tp)
        return {str(k): convert(v, vt, f"{key}.{k}", where) for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise bad("a table")
        return validate_dataclass(tp, value, key, where)
    raise TypeError(f"unsupported field type {tp!r} for {key}")


def validate_dataclass(cls, data: Mapping, prefix: str, where: str, base_dir: Path | None = None):
    """Returns ``cls(**data)`` with every key checked (names, types, ranges, choices).

    A field with metadata ``path`` is a file path: a relative one is made absolute against
    base_dir (the scenario file's folder), so the resolved scenario runs from anywhere.
    """
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    kwargs = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else k
        if k not in known:
            raise ScenarioError(f"unknown key {key!r}; expected one of {sorted(known)} ({where})")
        f = known[k]
        val = convert(v, hints[k], key, where)
        meta = f.metadata
        if "range" in meta and val is not None:
            lo, hi = meta["range"]
            if not (lo <= val <= hi):
                raise ScenarioError(f"{key} must be in [{lo}, {hi}], got {describe(v)} ({where})")
        if "choices" in meta and val not in meta["choices"]:
            raise ScenarioError(f"{key} must be one of {list(meta['choices'])}, got {describe(v)} ({where})")
        if meta.get("path") and val and base_dir is not None and not Path(val).is_absolute():
            val = str((base_dir / val).resolve())
        kwargs[k] = val
    return cls(**kwargs)


def read_toml(path: Path) -> dict:
    """Returns the parsed TOML file, or raises ScenarioError with one line."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ScenarioError(f"file not found: {path}") from None
    except IsADirectoryError:
        raise ScenarioError(f"expected a TOML file, got a directory: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"not valid TOML: {e} ({path})") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"not valid TOML: not UTF-8 text ({path})") from None


def parse_set(item: str) -> tuple[str, Any]:
    """Returns (dotted key, value) of a ``--set key=value``; the value is read as TOML,
    a bare word that is not TOML is taken as a string."""
    if "=" not in item:
        raise ScenarioError(f"--set expects key=value, got {item!r}")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(f"--set expects key=value, got {item!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _set_dotted(d: dict, key: str, value, where: str) -> None:
    parts = key.split(".")
    node = d
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ScenarioError(f"{key}: {p!r} is not a table ({where})")
        node = nxt
    node[parts[-1]] = value


def apply_overrides(d: dict, overrides: Mapping[str, Any], where: str) -> dict:
    """Returns a deep copy of the TOML dict d with dotted-key overrides applied."""
    d = json.loads(json.dumps(d))
    for k, v in overrides.items():
        _set_dotted(d, k, v, where)
    return d


def plain(v):
    if dataclasses.is_dataclass(v):
        return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)
                if not f.metadata.get("internal") and getattr(v, f.name) is not None}
    if isinstance(v, (tuple, list)):
        return [plain(x) for x in v]
    if isinstance(v, dict):
        return {k: plain(x) for k, x in v.items()}
    return v


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")
