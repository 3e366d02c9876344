"""Hand validation of TOML tables (like softquad.scene.schema): each error names the key and the fix.

Every helper raises :class:`SweepError` (a SceneError, so every caller that maps bad input to
exit status 2 does so here too) with a message ``<key>: <problem>. Fix: <fix>``.
"""

from __future__ import annotations

import difflib
import math
from typing import Any

from softquad.errors import SceneError
from softquad.scene import fields as scene_fields

__all__ = ["MISSING", "SweepError", "fail"]


class SweepError(SceneError):
    """A sweep file (or a sweep folder given to --resume) is invalid."""


MISSING: Any = object()


def fail(key: str, problem: str, fix: str) -> SweepError:
    return SweepError(f"{key}: {problem}. Fix: {fix}")


def suggestion(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_keys(table: dict, allowed, where: str) -> None:
    for k in table:
        if k not in allowed:
            key = f"{where}.{k}" if where else k
            raise fail(key, f"unknown key {k!r}{suggestion(k, allowed)}", f"use one of {sorted(allowed)}")


def table(doc: dict, name: str, where: str = "", required: bool = False) -> dict | None:
    key = f"{where}.{name}" if where else name
    v = doc.get(name)
    if v is None:
        if required:
            raise fail(key, f"the sweep file has no [{key}] table", f"add a [{key}] table")
        return None
    if not isinstance(v, dict):
        raise fail(key, f"must be a table [{key}], got {type(v).__name__}", f"write [{key}]")
    return v


def tables(doc: dict, name: str) -> list[tuple[str, dict]]:
    return scene_fields.tables(doc, name, fail)


def is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))


def number(t: dict, name: str, where: str, default: Any = MISSING) -> float:
    key = f"{where}.{name}"
    if name not in t:
        if default is MISSING:
            raise fail(key, "is missing", f"add {name} = <number>")
        return default
    v = t[name]
    if not is_number(v):
        raise fail(key, f"must be a finite number, got {v!r}", f"write {name} = 1.0")
    return float(v)


def integer(t: dict, name: str, where: str, minimum: int, default: Any = MISSING) -> int:
    key = f"{where}.{name}"
    if name not in t:
        if default is MISSING:
            raise fail(key, "is missing", f"add {name} = {max(minimum, 1)}")
        return default
    v = t[name]
    if isinstance(v, bool) or not isinstance(v, int):
        raise fail(key, f"must be an integer, got {v!r}", f"write {name} = {max(minimum, 1)}")
    if v < minimum:
        raise fail(key, f"must be >= {minimum}, got {v}", f"use {name} = {minimum} or more")
    return v


def string(t: dict, name: str, where: str, default: Any = MISSING) -> str:
    key = f"{where}.{name}"
    if name not in t:
        if default is MISSING:
            raise fail(key, "is missing", f'add {name} = "..."')
        return default
    v = t[name]
    if not isinstance(v, str) or not v:
        raise fail(key, f"must be a non-empty string, got {v!r}", f'write {name} = "..."')
    return v


def choice(t: dict, name: str, where: str, choices, default: Any = MISSING) -> str:
    v = string(t, name, where, default)
    if v not in choices:
        raise fail(
            f"{where}.{name}", f"unknown value {v!r}{suggestion(v, choices)}", f"use one of {list(choices)}"
        )
    return v


def boolean(t: dict, name: str, where: str, default: bool) -> bool:
    v = t.get(name, default)
    if not isinstance(v, bool):
        raise fail(
            f"{where}.{name}", f"must be true or false, got {v!r}", f"write {name} = {str(default).lower()}"
        )
    return v


def string_list(t: dict, name: str, where: str, default: Any = MISSING) -> tuple[str, ...]:
    key = f"{where}.{name}"
    if name not in t:
        if default is MISSING:
            raise fail(key, "is missing", f'add {name} = ["..."]')
        return default
    v = t[name]
    if not isinstance(v, list) or not v or not all(isinstance(s, str) and s for s in v):
        raise fail(key, f"must be a non-empty list of strings, got {v!r}", f'write {name} = ["a", "b"]')
    if len(set(v)) != len(v):
        dup = sorted({s for s in v if v.count(s) > 1})
        raise fail(key, f"lists {dup} more than once", "give each name once")
    return tuple(v)
