"""The ``Strands`` container: ragged polylines with per-strand root attributes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from strandcap.core import polyline
from strandcap.core._checks import as_array, check_len
from strandcap.core.conventions import HAIR_REGIONS

_PER_STRAND = ("root_uv", "root_face", "root_bary", "region", "grounded")


class Strands:
    """A set of hair strands as ragged polylines, in millimetres.

    Args:
        points: ``(P, 3)`` float32 vertex positions, strand after strand.
        offsets: ``(S + 1,)`` int64; strand ``i`` is ``points[offsets[i]:offsets[i + 1]]``.
            ``offsets[0] == 0``, ``offsets[-1] == P``, every strand has at least one point.
        root_uv: ``(S, 2)`` float32 UV of the root on the head mesh; NaN where unknown.
        root_face: ``(S,)`` int64 mesh face holding the root; -1 where unknown.
        root_bary: ``(S, 3)`` float32 barycentric coordinates of the root in ``root_face``;
            NaN where unknown.
        region: ``(S,)`` int8 index into :data:`strandcap.core.conventions.HAIR_REGIONS`.
        grounded: ``(S,)`` bool; true once stage III has put the root first and on the mesh.
        widths: optional ``(P,)`` float32 strand diameter at each point, mm.
        colors: optional ``(P, 3)`` float32 linear RGB in [0, 1] at each point.

    Before grounding the point order of a strand is arbitrary; after it, the first point is
    the root (paper section 3.3).
    """

    __slots__ = ("points", "offsets", *_PER_STRAND, "widths", "colors")

    def __init__(
        self,
        points,
        offsets,
        *,
        root_uv=None,
        root_face=None,
        root_bary=None,
        region=None,
        grounded=None,
        widths=None,
        colors=None,
    ):
        own = "Strands"
        self.points = as_array("points", points, np.float32, (None, 3), owner=own)
        self.offsets = as_array("offsets", offsets, np.int64, (None,), owner=own)
        p = self.points.shape[0]
        o = self.offsets
        if o.size == 0 or o[0] != 0:
            raise ValueError("Strands.offsets must start with 0")
        if o[-1] != p:
            raise ValueError(f"Strands.offsets ends at {o[-1]} but there are {p} points")
        if o.size > 1 and np.any(np.diff(o) < 1):
            bad = int(np.argmax(np.diff(o) < 1))
            raise ValueError(f"Strands.offsets: strand {bad} has no points (offsets must increase)")
        s = o.size - 1
        self.root_uv = self._per_strand("root_uv", root_uv, np.float32, (None, 2), s, np.nan)
        self.root_face = self._per_strand("root_face", root_face, np.int64, (None,), s, -1)
        self.root_bary = self._per_strand("root_bary", root_bary, np.float32, (None, 3), s, np.nan)
        self.region = self._per_strand("region", region, np.int8, (None,), s, 0)
        self.grounded = self._per_strand("grounded", grounded, bool, (None,), s, False)
        if s and (self.region.min() < 0 or self.region.max() >= len(HAIR_REGIONS)):
            raise ValueError(f"Strands.region must index HAIR_REGIONS (0..{len(HAIR_REGIONS) - 1})")
        if np.any(self.root_face < -1):
            raise ValueError("Strands.root_face must be a face index or -1")
        self.widths = None
        if widths is not None:
            self.widths = as_array("widths", widths, np.float32, (None,), owner=own)
            check_len("widths", self.widths, p, "points", own)
            if np.any(self.widths < 0):
                raise ValueError("Strands.widths must be non-negative")
        self.colors = None
        if colors is not None:
            self.colors = as_array("colors", colors, np.float32, (None, 3), owner=own)
            check_len("colors", self.colors, p, "points", own)

    @staticmethod
    def _per_strand(name, value, dtype, shape, s, fill):
        if value is None:
            return np.full((s, *shape[1:]), fill, dtype=dtype)
        arr = as_array(name, value, dtype, shape, finite=False, owner="Strands")
        check_len(name, arr, s, "strands", "Strands")
        return arr

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_list(cls, polylines: Sequence[np.ndarray], **attributes) -> Strands:
        """Build from a list of ``(n_i, 3)`` arrays (each with at least one point)."""
        polylines = [np.asarray(p, dtype=np.float32).reshape(-1, 3) for p in polylines]
        counts = np.array([len(p) for p in polylines], dtype=np.int64)
        offsets = np.zeros(len(polylines) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        pts = np.concatenate(polylines) if polylines else np.zeros((0, 3), np.float32)
        return cls(pts, offsets, **attributes)

    @classmethod
    def from_fixed(cls, points: np.ndarray, **attributes) -> Strands:
        """Build from a dense ``(S, n, 3)`` array of strands with ``n`` points each."""
        points = np.asarray(points)
        if points.ndim != 3 or points.shape[2] != 3:
            raise ValueError(f"from_fixed needs an (S, n, 3) array, got shape {points.shape}")
        s, n = points.shape[:2]
        return cls(points.reshape(-1, 3), np.arange(s + 1, dtype=np.int64) * n, **attributes)

    @classmethod
    def empty(cls) -> Strands:
        return cls(np.zeros((0, 3), np.float32), np.zeros(1, np.int64))

    @classmethod
    def concatenate(cls, parts: Sequence[Strands]) -> Strands:
        """Join strand sets. An optional per-point attribute survives only if all parts have it."""
        parts = list(parts)
        if not parts:
            return cls.empty()
        counts = np.concatenate([np.diff(p.offsets) for p in parts])
        offsets = np.zeros(counts.size + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        kw = {k: np.concatenate([getattr(p, k) for p in parts]) for k in _PER_STRAND}
        for k in ("widths", "colors"):
            if all(getattr(p, k) is not None for p in parts):
                kw[k] = np.concatenate([getattr(p, k) for p in parts])
        return cls(np.concatenate([p.points for p in parts]), offsets, **kw)

    def replace(self, **changes) -> Strands:
        """A copy with some fields replaced (arrays are shared, not copied)."""
        kw = {k: getattr(self, k) for k in self.__slots__}
        kw.update(changes)
        return Strands(kw.pop("points"), kw.pop("offsets"), **kw)

    # ------------------------------------------------------------------ sizes & access
    @property
    def n_strands(self) -> int:
        return self.offsets.size - 1

    @property
    def n_points(self) -> int:
        return self.points.shape[0]

    def __len__(self) -> int:
        return self.n_strands

    @property
    def counts(self) -> np.ndarray:
        """Points per strand ``(S,)``."""
        return np.diff(self.offsets)

    @property
    def roots(self) -> np.ndarray:
        """First point of every strand ``(S, 3)`` (the root once grounded)."""
        return self.points[self.offsets[:-1]]

    @property
    def tips(self) -> np.ndarray:
        """Last point of every strand ``(S, 3)``."""
        return self.points[self.offsets[1:] - 1]

    @property
    def region_names(self) -> list[str]:
        return [HAIR_REGIONS[i] for i in self.region]

    def strand(self, i: int) -> np.ndarray:
        """Points of strand ``i`` as a ``(n_i, 3)`` view."""
        if not -self.n_strands <= i < self.n_strands:
            raise IndexError(f"strand {i} out of range for {self.n_strands} strands")
        i %= self.n_strands
        return self.points[self.offsets[i] : self.offsets[i + 1]]

    def __iter__(self):
        for i in range(self.n_strands):
            yield self.strand(i)

    def __getitem__(self, key) -> Strands:
        """Subset by int, slice, index array or boolean mask; always returns ``Strands``."""
        if isinstance(key, (int, np.integer)):
            if not -self.n_strands <= key < self.n_strands:
                raise IndexError(f"strand {key} out of range for {self.n_strands} strands")
            idx = np.array([key % self.n_strands])
        elif isinstance(key, slice):
            idx = np.arange(self.n_strands)[key]
        else:
            key = np.asarray(key)
            if key.dtype == bool:
                if key.shape != (self.n_strands,):
                    raise IndexError(f"mask of shape {key.shape} for {self.n_strands} strands")
                idx = np.flatnonzero(key)
            else:
                idx = key.astype(np.int64).reshape(-1)
                if idx.size and (idx.max() >= self.n_strands or idx.min() < -self.n_strands):
                    raise IndexError(f"strand index out of range for {self.n_strands} strands")
                idx = idx % max(self.n_strands, 1)
        pidx, offsets = polyline.gather_index(self.offsets, idx)
        kw = {k: getattr(self, k)[idx] for k in _PER_STRAND}
        for k in ("widths", "colors"):
            v = getattr(self, k)
            kw[k] = None if v is None else v[pidx]
        return Strands(self.points[pidx], offsets, **kw)

    # ------------------------------------------------------------------ geometry
    def arc_lengths(self) -> np.ndarray:
        """Length of every strand ``(S,)`` in mm (float64)."""
        return polyline.strand_arc_lengths(self.points, self.offsets)

    def tangents(self) -> np.ndarray:
        """Unit tangent at every point ``(P, 3)``, from root toward tip."""
        return polyline.tangents(self.points, self.offsets)

    def resample(self, n_points: int | None = None, spacing: float | None = None) -> Strands:
        """Resample to ``n_points`` per strand, or to at most ``spacing`` mm between points.

        Exactly one of the two is given. Per-point widths/colors are interpolated; ends kept.
        """
        if (n_points is None) == (spacing is None):
            raise ValueError("give exactly one of n_points or spacing")
        if n_points is not None:
            pts = polyline.resample_count(self.points, self.offsets, int(n_points))
            offsets = np.arange(self.n_strands + 1, dtype=np.int64) * int(n_points)
        else:
            pts, offsets = polyline.resample_spacing(self.points, self.offsets, float(spacing))
        kw = {k: getattr(self, k) for k in _PER_STRAND}
        if self.widths is not None or self.colors is not None:
            # Interpolate point attributes with the same arc-length parameterisation.
            extra = [a for a in (self.widths, self.colors) if a is not None]
            packed = np.concatenate([a.reshape(self.n_points, -1) for a in extra], axis=1)
            res = _resample_attributes(self, packed, offsets, n_points, spacing)
            col = 0
            if self.widths is not None:
                kw["widths"] = res[:, col]
                col += 1
            if self.colors is not None:
                kw["colors"] = res[:, col : col + 3]
        return Strands(pts, offsets, **kw)

    def reverse(self, mask=None) -> Strands:
        """Reverse the point order of the strands in ``mask (S,)`` (all if None).

        Reversed strands lose their root attributes (the root end changed) and become
        ungrounded.
        """
        flip = np.ones(self.n_strands, bool) if mask is None else np.asarray(mask, bool)
        if flip.shape != (self.n_strands,):
            raise ValueError(f"reverse mask has shape {flip.shape}, expected ({self.n_strands},)")
        perm = polyline.reverse_index(self.offsets, flip)
        kw = {k: getattr(self, k).copy() for k in _PER_STRAND}
        kw["root_uv"][flip] = np.nan
        kw["root_bary"][flip] = np.nan
        kw["root_face"][flip] = -1
        kw["grounded"][flip] = False
        for k in ("widths", "colors"):
            v = getattr(self, k)
            kw[k] = None if v is None else v[perm]
        return Strands(self.points[perm], self.offsets, **kw)

    def transformed(self, matrix: np.ndarray) -> Strands:
        """Apply a 4x4 affine transform ``matrix`` to the points (widths scale isotropically)."""
        m = np.asarray(matrix, dtype=np.float64)
        pts = self.points.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        scale = abs(np.linalg.det(m[:3, :3])) ** (1.0 / 3.0)
        widths = None if self.widths is None else self.widths * scale
        return self.replace(points=pts, widths=widths)

    def scaled(self, factor: float) -> Strands:
        """Uniformly scaled copy (e.g. unit conversion to mm)."""
        return self.transformed(np.diag([factor, factor, factor, 1.0]))

    # ------------------------------------------------------------------ comparison
    def allclose(self, other: Strands, atol: float = 1e-6) -> bool:
        """True if both hold the same strands and attributes (NaN equals NaN)."""
        if not isinstance(other, Strands) or not np.array_equal(self.offsets, other.offsets):
            return False
        for k in self.__slots__:
            a, b = getattr(self, k), getattr(other, k)
            if (a is None) != (b is None):
                return False
            if a is None:
                continue
            if a.dtype.kind == "f":
                if not np.allclose(a, b, atol=atol, rtol=0, equal_nan=True):
                    return False
            elif not np.array_equal(a, b):
                return False
        return True

    def __repr__(self) -> str:
        return (
            f"Strands({self.n_strands} strands, {self.n_points} points, {int(self.grounded.sum())} grounded)"
        )


def _resample_attributes(strands, packed, new_offsets, n_points, spacing):
    """Resample per-point attributes ``packed (P, C)`` like the points (by arc length)."""
    c = polyline.cumulative_arc_length(strands.points, strands.offsets)
    lengths = c[strands.offsets[1:] - 1]
    counts = np.diff(new_offsets)
    sid = np.repeat(np.arange(strands.n_strands), counts)
    k = np.arange(new_offsets[-1]) - new_offsets[:-1][sid]
    targets = k / np.maximum(counts[sid] - 1, 1) * lengths[sid]
    # the same global non-decreasing arc-length key as polyline._sample, one np.interp per column
    base = np.zeros(lengths.size)
    np.cumsum(lengths[:-1] + 1.0, out=base[1:])
    key = c + np.repeat(base, strands.counts)
    out = np.empty((targets.size, packed.shape[1]), dtype=np.float32)
    for j in range(packed.shape[1]):
        out[:, j] = np.interp(targets + base[sid], key, packed[:, j])
    return out
