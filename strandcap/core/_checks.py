"""Shape/dtype/finiteness checks shared by the containers' constructors."""

from __future__ import annotations

import numpy as np


def as_array(
    name: str,
    value,
    dtype,
    shape: tuple,
    *,
    finite: bool = True,
    owner: str = "",
) -> np.ndarray:
    """Convert ``value`` to a contiguous array of ``dtype`` and check its shape.

    ``shape`` entries are ints (exact), ``None`` (any) or strings (named sizes that must agree
    across calls through ``_sizes``; the caller compares them). Raises one ValueError sentence.
    """
    where = f"{owner}.{name}" if owner else name
    try:
        arr = np.asarray(value)
    except Exception as exc:  # noqa: BLE001 - anything unconvertible is a user error
        raise ValueError(f"{where} is not an array ({exc})") from None
    if arr.dtype == object:
        raise ValueError(f"{where} is not a numeric array (ragged or mixed input)")
    if (
        np.issubdtype(np.dtype(dtype), np.integer)
        and arr.size
        and not np.issubdtype(arr.dtype, np.integer)
        and arr.dtype != bool
    ):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{where} must hold integers")
    arr = np.ascontiguousarray(arr, dtype=dtype)
    if arr.ndim != len(shape):
        raise ValueError(f"{where} must have {len(shape)} dimension(s) {_fmt(shape)}, got shape {arr.shape}")
    for got, want in zip(arr.shape, shape, strict=True):
        if isinstance(want, int) and got != want:
            raise ValueError(f"{where} must have shape {_fmt(shape)}, got {arr.shape}")
    if finite and np.issubdtype(arr.dtype, np.floating) and arr.size:
        if not np.all(np.isfinite(arr)):
            bad = int(np.count_nonzero(~np.isfinite(arr)))
            raise ValueError(f"{where} holds {bad} non-finite value(s) (NaN or inf)")
    return arr


def check_len(name: str, arr: np.ndarray, n: int, what: str, owner: str = "") -> None:
    where = f"{owner}.{name}" if owner else name
    if arr.shape[0] != n:
        raise ValueError(f"{where} has {arr.shape[0]} rows but there are {n} {what}")


def _fmt(shape: tuple) -> str:
    return "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
