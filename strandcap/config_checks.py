"""Value checks of the stage configurations, run before a reconstruction starts.

A bad ``--set`` (a negative size, a zero interval, a fraction above 1) would otherwise fail
minutes later, in the stage that first uses it, or not fail at all and give nonsense. Every
number of every stage's configuration (nested dataclasses, numeric tuples included) must be
finite and at least 0; the stage modules name the fields that must be above 0, the
fractions that must be at most 1, and the few signed ones (points and directions, such as
``grounding.eyebrow.front``), which are only checked for finiteness.
"""

from __future__ import annotations

import dataclasses
import math

from strandcap.core.errors import StrandcapError


def tracing_in_force(tracing):
    """``tracing.with_presets()`` (a :class:`~strandcap.stages.tracing.TracingConfig` with its
    region's presets filled in), an unknown region told as one sentence."""
    try:
        return tracing.with_presets()
    except ValueError as exc:
        raise StrandcapError(f"tracing: {exc}") from None


def require_no_problems(problems: list[str]) -> None:
    """Stop with the first of ``problems`` (sentences from :func:`value_problems` and the
    configurations' ``problems()``) before any work or output; nothing when it is empty."""
    if problems:
        raise StrandcapError(f"configuration: {problems[0]}")


def value_problems(
    cfg,
    prefix: str,
    positive: frozenset[str] = frozenset(),
    fractions: frozenset[str] = frozenset(),
    signed: frozenset[str] = frozenset(),
) -> list[str]:
    """One sentence per bad value of the dataclass ``cfg`` (empty when all is well).

    Args:
        cfg: a (nested) configuration dataclass.
        prefix: how its fields are named to the user, e.g. ``"gaussians."``.
        positive: paths relative to ``cfg`` (``"densify.every"``) that must be above 0.
        fractions: paths that must lie in [0, 1].
        signed: paths that may hold any finite value.
    """
    found: list[str] = []
    _walk(cfg, "", prefix, (positive, fractions, signed), found)
    return found


def _walk(obj, rel: str, prefix: str, rules, found: list[str]) -> None:
    positive, fractions, signed = rules
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        path = f"{rel}{f.name}"
        if dataclasses.is_dataclass(v):
            _walk(v, f"{path}.", prefix, rules, found)
            continue
        values = v if isinstance(v, tuple) else (v,)
        if not values or not all(_is_number(x) for x in values):
            continue  # None, strings, flags, empty tuples
        name = f"{prefix}{path}"
        shown = v if isinstance(v, tuple) else values[0]
        if not all(math.isfinite(x) for x in values):
            found.append(f"{name} must be a finite number, got {shown}")
        elif path in signed:
            continue
        elif any(x < 0 for x in values):
            found.append(f"{name} must be a finite number of at least 0, got {shown}")
        elif path in positive and any(x == 0 for x in values):
            found.append(f"{name} must be above 0, got {shown}")
        elif path in fractions and any(x > 1 for x in values):
            found.append(f"{name} must lie between 0 and 1, got {shown}")


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)
