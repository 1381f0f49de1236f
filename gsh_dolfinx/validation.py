"""Checked settings: a dataclass field carries its allowed range, and a bad value gets one line.

Used by the material parameters and by every scene's options, so that all input is
rejected the same way: naming the setting, its value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Mapping

INF = math.inf


class ParameterError(ValueError):
    """A parameter or option is unknown, of the wrong type, or out of its allowed range."""


def setting(default: Any, doc: str, lo: float = -INF, hi: float = INF, lo_open: bool = False,
            hi_open: bool = False, choices: tuple | None = None, **extra: Any) -> Any:
    """A dataclass field with its allowed range (numbers) or choices (strings)."""
    return dataclasses.field(default=default, metadata=dict(
        doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=choices, **extra))


def allowed(name: str, meta: Mapping[str, Any]) -> str:
    """Human-readable allowed range, e.g. '0 <= alpha_bar < 1'."""
    if meta.get("choices"):
        return f"{name} one of {', '.join(map(str, meta['choices']))}"
    lo, hi = meta["lo"], meta["hi"]
    left = "" if lo == -INF else f"{lo:g} {'<' if meta['lo_open'] else '<='} "
    right = "" if hi == INF else f" {'<' if meta['hi_open'] else '<='} {hi:g}"
    return f"{left}{name}{right}" if (left or right) else f"{name} finite"


def check(name: str, value: Any, kind: type, meta: Mapping[str, Any]) -> None:
    """Raise ParameterError unless value has the declared kind and lies in the allowed range."""
    if meta.get("choices"):
        if value not in meta["choices"]:
            raise ParameterError(f"'{name}' = {value!r} is not allowed (allowed: {allowed(name, meta)})")
        return
    if kind is str:
        if not isinstance(value, str):
            raise ParameterError(f"'{name}' = {value!r} must be text")
        return
    numeric = numbers.Integral if kind is int else numbers.Real
    if isinstance(value, bool) or not isinstance(value, numeric):
        raise ParameterError(f"'{name}' = {value!r} must be {'an integer' if kind is int else 'a number'} "
                             f"(allowed: {allowed(name, meta)})")
    lo, hi = meta["lo"], meta["hi"]
    ok = math.isfinite(value)
    ok = ok and (value > lo if meta["lo_open"] else value >= lo)
    ok = ok and (value < hi if meta["hi_open"] else value <= hi)
    if not ok:
        raise ParameterError(f"'{name}' = {value!r} is out of range (allowed: {allowed(name, meta)})")


def check_all(obj: Any) -> None:
    """Check every field of a dataclass instance built with `setting`."""
    for f in dataclasses.fields(obj):
        check(f.name, getattr(obj, f.name), _kind(f), f.metadata)


def _kind(f: dataclasses.Field) -> type:
    return {"int": int, "float": float, "str": str, "bool": bool}.get(str(f.type), float)


def parse(cls: type, name: str, text: Any) -> Any:
    """Convert a command-line string (or a TOML value) to the declared type of field `name`."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    kind = _kind(f)
    if not isinstance(text, str):
        if kind is float and isinstance(text, int) and not isinstance(text, bool):
            return float(text)
        return text
    try:
        if kind is int:
            return int(text)
        if kind is float:
            return float(text)
        if kind is bool:
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return text.lower() in ("true", "1", "yes")
        return text
    except ValueError:
        raise ParameterError(f"'{name}' = {text!r} must be {kind.__name__} "
                             f"(allowed: {allowed(name, f.metadata)})") from None


def replace(obj: Any, changes: Mapping[str, Any]) -> Any:
    """A validated copy of a dataclass instance with some fields changed (strings are parsed)."""
    known = [f.name for f in dataclasses.fields(obj)]
    for name in changes:
        if name not in known:
            raise ParameterError(f"unknown name '{name}' (known: {', '.join(known)})")
    return dataclasses.replace(obj, **{k: parse(type(obj), k, v) for k, v in changes.items()})
