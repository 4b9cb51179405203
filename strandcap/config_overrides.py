"""``--set path.to.field=value`` overrides of nested config dataclasses.

A path names fields as they appear in the run's ``config.json`` (``tracing.trace.radius_mm``,
``gaussians.densify.max_gaussians``). The value is parsed for the field's declared type: bool
(true/false/1/0/yes/no/on/off), int, float, str, or None for optional fields ("none"/"null").
A field that is ``None`` until resolved (e.g. ``tracing.trace`` before its region preset) is
filled with its preset first, so its fields can be set too. Unknown paths and unparsable values
raise :class:`~strandcap.core.errors.StrandcapError` naming the override.
"""

from __future__ import annotations

import dataclasses
import types
import typing

from strandcap.core.errors import StrandcapError

_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}


def _parse(text: str, tp, where: str):
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if text.strip().lower() in ("none", "null") and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _parse(text, a, where)
            except StrandcapError as exc:
                errors.append(str(exc))
        raise StrandcapError(errors[0] if errors else f"--set {where}: cannot parse {text!r}")
    t = text.strip()
    try:
        if tp is bool:
            if t.lower() in _TRUE:
                return True
            if t.lower() in _FALSE:
                return False
            raise ValueError
        if tp is int:
            return int(t)
        if tp is float:
            v = float(t)
            if v != v:
                raise ValueError
            return v
        if tp is str:
            return t
        if origin is tuple:
            parts = [p for p in t.strip("()[]").split(",") if p.strip()]
            inner = args[0] if args else str
            return tuple(_parse(p, inner, where) for p in parts)
    except ValueError:
        name = getattr(tp, "__name__", str(tp))
        raise StrandcapError(f"--set {where}: {text!r} is not a valid {name}") from None
    raise StrandcapError(f"--set {where}: fields of type {tp} cannot be set from the command line")


def _set(obj, path: list[str], text: str, where: str):
    if not dataclasses.is_dataclass(obj):
        raise StrandcapError(f"--set {where}: {'.'.join(path)} is not a configuration group")
    hints = typing.get_type_hints(type(obj))
    name = path[0]
    if name not in {f.name for f in dataclasses.fields(obj)}:
        known = ", ".join(f.name for f in dataclasses.fields(obj))
        raise StrandcapError(f"--set {where}: unknown field {name!r} (known here: {known})")
    if len(path) == 1:
        current = getattr(obj, name)
        if dataclasses.is_dataclass(current):
            raise StrandcapError(f"--set {where}: {name} is a group; set one of its fields")
        return dataclasses.replace(obj, **{name: _parse(text, hints[name], where)})
    child = getattr(obj, name)
    if child is None:
        child = _default_for(obj, name, hints[name], where)
    return dataclasses.replace(obj, **{name: _set(child, path[1:], text, where)})


def _default_for(obj, name: str, tp, where: str):
    """The value an unresolved (None) group takes: its preset when the owner has one."""
    if hasattr(obj, f"{name}_config"):  # e.g. TracingConfig.trace -> trace_config()
        return getattr(obj, f"{name}_config")()
    for a in typing.get_args(tp):
        if dataclasses.is_dataclass(a):
            return a()
    raise StrandcapError(f"--set {where}: {name} has no default to change")


def apply_overrides(cfg, overrides) -> object:
    """``cfg`` (a dataclass) with each ``"a.b.c=value"`` of ``overrides`` applied in order."""
    for item in overrides or ():
        if "=" not in item:
            raise StrandcapError(f"--set {item!r}: expected path=value, e.g. tracing.trace.radius_mm=0.4")
        key, text = item.split("=", 1)
        key = key.strip()
        if not key:
            raise StrandcapError(f"--set {item!r}: the path before '=' is empty")
        cfg = _set(cfg, key.split("."), text, key)
    return cfg
