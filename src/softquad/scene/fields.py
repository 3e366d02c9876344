"""Validation of scene values: every field carries its unit and range, every error its key.

Each reader takes the TOML table, the key, where the table sits (``material[1]``) and a Field
(unit, range, default) and returns a clean Python value or raises SceneError whose message
starts with the key (with its ordinal for arrays of tables) and ends with the fix. Unknown keys
are refused with the closest valid key suggested (case-insensitive).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from softquad.errors import SceneError

__all__ = ["MISSING", "Field", "check_keys", "fail", "key_label", "missing"]

MISSING: Any = ...


@dataclass(frozen=True)
class Field:
    """A scene value's metadata: unit (for messages and docs), bounds, default."""

    unit: str = ""
    minimum: float | None = None  # inclusive
    maximum: float | None = None  # inclusive
    exclusive_minimum: bool = False
    default: Any = MISSING

    def check(self, v: float, key: str) -> float:
        lo, hi = self.minimum, self.maximum
        unit = f" {self.unit}" if self.unit else ""
        if lo is not None and (v < lo or (self.exclusive_minimum and v == lo)):
            rel = ">" if self.exclusive_minimum else ">="
            raise fail(
                key_label(key), f"must be {rel} {lo:g}{unit}, got {v:g}", f"give a value {rel} {lo:g}{unit}"
            )
        if hi is not None and v > hi:
            raise fail(key_label(key), f"must be <= {hi:g}{unit}, got {v:g}", f"give a value <= {hi:g}{unit}")
        return v


POSITIVE = Field(minimum=0.0, exclusive_minimum=True)


def _ordinal(i: int) -> str:
    n = i + 1
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def fail(key: str, problem: str, fix: str) -> SceneError:
    return SceneError(f"{key}: {problem}. Fix: {fix}")


def key_label(key: str) -> str:
    """'material[1].mu' -> 'material[1].mu (in the 2nd [[material]])'."""
    head, _, _ = key.partition(".")
    if "[" in head:
        name, idx = head[:-1].split("[")
        return f"{key} (in the {_ordinal(int(idx))} [[{name}]])"
    return key


def _suggest(k: str, allowed) -> str | None:
    lower = {a.lower(): a for a in allowed}
    if k.lower() in lower:  # differs only in case (LAW -> law)
        return lower[k.lower()]
    close = difflib.get_close_matches(k.lower(), list(lower), n=1, cutoff=0.5)
    return lower[close[0]] if close else None


def missing(t: dict, name: str, key: str, fix: str) -> SceneError:
    """The error for a required key `name` absent from table `t`. A key that differs only in
    case (``LAW`` for ``law``) is named, since keys are read before the unknown-key check of
    some tables (a [[material]]'s allowed keys depend on its law)."""
    twin = next((k for k in t if isinstance(k, str) and k.lower() == name.lower()), None)
    if twin is not None:
        return fail(
            key_label(key),
            f"is missing; the table has {twin!r} (keys are case-sensitive)",
            f"rename {twin} to {name}",
        )
    return fail(key_label(key), "is missing", fix)


def check_keys(table: dict, allowed, where: str) -> None:
    for k in table:
        if k not in allowed:
            hint = _suggest(k, allowed)
            key = f"{where}.{k}" if where else k
            raise fail(
                key_label(key),
                f"unknown key {k!r}" + (f" (did you mean {hint!r}?)" if hint else ""),
                f"use one of {sorted(allowed)}",
            )


def table(doc: dict, name: str) -> dict | None:
    v = doc.get(name)
    if v is None:
        return None
    if not isinstance(v, dict):
        raise fail(name, f"must be a table [{name}], got {type(v).__name__}", f"write [{name}]")
    return v


ErrorFactory = Callable[[str, str, str], SceneError]


def tables(doc: dict, name: str, fail: ErrorFactory = fail) -> list[tuple[str, dict]]:
    """The array of tables [[name]] as (label, table) pairs; ``fail`` builds the error (the sweep
    files raise their own SceneError subclass through it)."""
    v = doc.get(name)
    if v is None:
        return []
    if isinstance(v, dict):
        raise fail(
            name,
            f"must be an array of tables [[{name}]], found a single table [{name}]",
            f"write [[{name}]] (double brackets), one block per entry",
        )
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise fail(name, "must be an array of tables", f"write [[{name}]] blocks")
    return [(f"{name}[{i}]", t) for i, t in enumerate(v)]


def number(t: dict, name: str, where: str, field: Field = Field()) -> Any:
    key = f"{where}.{name}"
    unit = field.unit or "a number"
    if name not in t:
        if field.default is MISSING:
            raise missing(t, name, key, f"add {name} = <number in {unit}>")
        return field.default
    v = t[name]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise fail(key_label(key), f"must be a number ({unit}), got {v!r}", f"write {name} = 1.0")
    v = float(v)
    if not math.isfinite(v):
        raise fail(key_label(key), f"must be finite, got {v}", "give a finite number")
    return field.check(v, key)


def positive(t: dict, name: str, where: str, unit: str, default: Any = MISSING) -> Any:
    return number(t, name, where, Field(unit, 0.0, None, True, default))


def nonnegative(t: dict, name: str, where: str, unit: str, default: Any = MISSING) -> Any:
    return number(t, name, where, Field(unit, 0.0, None, False, default))


def string(t: dict, name: str, where: str, default: Any = MISSING) -> Any:
    key = f"{where}.{name}"
    if name not in t:
        if default is MISSING:
            raise missing(t, name, key, f'add {name} = "..."')
        return default
    v = t[name]
    if not isinstance(v, str) or not v:
        raise fail(key_label(key), f"must be a non-empty string, got {v!r}", f'write {name} = "..."')
    return v


def choice(t: dict, name: str, where: str, choices, default: Any = MISSING) -> Any:
    v = string(t, name, where, default)
    if v is not None and v not in choices:
        hint = _suggest(v, list(choices))
        raise fail(
            key_label(f"{where}.{name}"),
            f"unknown value {v!r}" + (f" (did you mean {hint!r}?)" if hint else ""),
            f"use one of {list(choices)}",
        )
    return v


def vector(t: dict, name: str, where: str, n: int, unit: str, default: Any = MISSING) -> Any:
    key = f"{where}.{name}"
    if name not in t:
        if default is MISSING:
            raise missing(t, name, key, f"add {name} = [{', '.join(['0.0'] * n)}]")
        return default
    v = t[name]
    ok = isinstance(v, list) and len(v) == n
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    if not ok or not all(math.isfinite(float(x)) for x in v):
        raise fail(
            key_label(key),
            f"must be a list of {n} finite numbers ({unit}), got {v!r}",
            f"write {name} = [{', '.join(['0.0'] * n)}]",
        )
    return tuple(float(x) for x in v)


def number_list(t: dict, name: str, where: str, unit: str, default: Any = MISSING) -> Any:
    if name not in t:
        if default is not MISSING:
            return default
        raise missing(t, name, f"{where}.{name}", f"add {name} = [0.0, 1.0]")
    v = t[name]
    ok = isinstance(v, list) and len(v) >= 1
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    if not ok or not all(math.isfinite(float(x)) for x in v):
        raise fail(
            key_label(f"{where}.{name}"),
            f"must be a non-empty list of finite numbers ({unit}), got {v!r}",
            f"write {name} = [0.0, 1.0]",
        )
    return tuple(float(x) for x in v)


def string_list(t: dict, name: str, where: str, default: Any = MISSING) -> Any:
    if name not in t:
        if default is MISSING:
            raise missing(t, name, f"{where}.{name}", f'add {name} = ["..."]')
        return default
    v = t[name]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
        raise fail(
            key_label(f"{where}.{name}"), f"must be a list of names, got {v!r}", f'write {name} = ["a", "b"]'
        )
    return tuple(v)


def integer(t: dict, name: str, where: str, minimum: int, default: int) -> int:
    key = f"{where}.{name}"
    v = t.get(name, default)
    if isinstance(v, bool) or not isinstance(v, int):
        raise fail(key_label(key), f"must be an integer, got {v!r}", f"write {name} = {default}")
    if v < minimum:
        raise fail(key_label(key), f"must be >= {minimum}, got {v}", f"use {name} = {minimum} or more")
    return v


def boolean(t: dict, name: str, where: str, default: bool) -> bool:
    v = t.get(name, default)
    if not isinstance(v, bool):
        raise fail(key_label(f"{where}.{name}"), f"must be true or false, got {v!r}", "write true")
    return v
