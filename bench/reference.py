"""The scenario keys reference: every key of every section with its default, what it accepts
and its doc comment (the ``#:`` lines above each field), generated from the dataclasses so
the README cannot drift from the code (``voxbench show --reference`` prints it)."""

from __future__ import annotations

import dataclasses
import inspect
import re
import types
import typing

from bench.scenario import MotionConfig, Scenario
from bench.world.motions import motion_kinds
from tracker.config import PROFILES, SWITCHES, TrackerConfig

__all__ = ["field_docs", "reference_markdown"]


def field_docs(cls) -> dict[str, str]:
    """Returns {field name: the text of the ``#:`` comment lines just above it}."""
    docs, pending = {}, []
    for line in inspect.getsource(cls).splitlines():
        s = line.strip()
        if s.startswith("#:"):
            pending.append(s[2:].strip())
            continue
        m = re.match(r"(\w+)\s*:", s)
        if m and pending:
            docs[m.group(1)] = " ".join(pending)
        if not s.startswith("#"):
            pending = []
    return docs


def _accepts(f, tp) -> str:
    meta = f.metadata
    if "choices" in meta:
        return " / ".join(f"`{c}`" for c in meta["choices"])
    if "range" in meta:
        lo, hi = meta["range"]
        fmt = (lambda v: str(v)) if isinstance(lo, int) else (lambda v: f"{v:g}")
        return f"{fmt(lo)} .. {fmt(hi)}"
    if meta.get("path"):
        return "file path"
    if typing.get_origin(tp) in (typing.Union, types.UnionType):      # X | None: a profile switch
        tp = next(a for a in typing.get_args(tp) if a is not type(None))
    return getattr(tp, "__name__", str(tp)).replace("typing.", "")


def _literal(v) -> str:
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    return f"`{v}`"


def _default(f, profiles=None):
    if profiles and f.default is None:
        # a switch: None means "as the profile says"
        return ", ".join(f"{p} {_literal(vals[f.name])}" for p, vals in profiles.items())
    if f.default is not dataclasses.MISSING:
        v = f.default
    elif f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
    else:
        return ""
    if isinstance(v, tuple):
        v = list(v) if not v or not isinstance(v[0], tuple) else [list(x) for x in v]
    return _literal(v)


def _rows(cls, prefix: str, skip=()) -> list[str]:
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.name in skip or f.metadata.get("internal") or dataclasses.is_dataclass(hints[f.name]):
            continue
        profiles = PROFILES if cls is TrackerConfig and f.name in SWITCHES else None
        out.append(f"| `{prefix}{f.name}` | {_default(f, profiles)} | {_accepts(f, hints[f.name])} "
                   f"| {docs.get(f.name, '')} |")
    return out


def reference_markdown() -> str:
    """Returns the Markdown reference of every scenario key, section by section."""
    head = ["| key | default | accepts | meaning |", "|---|---|---|---|"]
    parts = ["### Top level", "", *head, *_rows(Scenario, ""), ""]
    hints = typing.get_type_hints(Scenario)
    for f in dataclasses.fields(Scenario):
        cls = hints[f.name]
        if not dataclasses.is_dataclass(cls):
            continue
        parts += [f"### `[{f.name}]`", ""]
        if cls is MotionConfig:
            parts += ["`kind` picks the motion (" + ", ".join(f"`{k}`" for k in sorted(motion_kinds()))
                      + "); the other keys of `[motion]` are the kind's own.", "",
                      *head, *_rows(MotionConfig, "", skip=("kind", "params")), ""]
            for name, kind in sorted(motion_kinds().items()):
                parts += [f"`kind = \"{name}\"`: {kind.doc}", ""]
                rows = _rows(kind.params_cls, "")
                parts += [*head, *rows, ""] if rows else []
            continue
        parts += [*head, *_rows(cls, ""), ""]
    return "\n".join(parts).rstrip() + "\n"
