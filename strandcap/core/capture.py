"""The ``Capture`` container: photographs, mattes, cameras, head mesh, units and gravity."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from strandcap.core.cameras import Cameras
from strandcap.core.errors import CaptureError
from strandcap.core.mesh import HeadMesh


@dataclass
class View:
    """One calibrated photograph.

    Attributes:
        name: view name (unique in the capture).
        image: ``(H, W, 3)`` float32 RGB in [0, 1] (sRGB as stored).
        mattes: region name -> ``(H, W)`` float32 alpha matte in [0, 1].
        image_path: where the image came from (for messages), if from a file.
    """

    name: str
    image: np.ndarray
    mattes: dict[str, np.ndarray] = field(default_factory=dict)
    image_path: str | None = None

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])


@dataclass
class Capture:
    """A multi-view facial-hair capture, in millimetres.

    Attributes:
        views: the photographs, in the same order as ``cameras``.
        cameras: one camera per view.
        mesh: the tracked head mesh (with UVs for grounding).
        gravity: ``(3,)`` unit world-space gravity direction.
        regions: hair regions the capture has mattes for (e.g. ``("eyebrow",)``).
        unit_mm: millimetres per unit of the source files (already applied; kept for export).
        root: folder the capture was loaded from, if any.
    """

    views: list[View]
    cameras: Cameras
    mesh: HeadMesh
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, -1.0, 0.0]))
    regions: tuple[str, ...] = ()
    unit_mm: float = 1.0
    root: str | None = None

    def __post_init__(self):
        problems = []
        if len(self.views) != len(self.cameras):
            problems.append(f"capture has {len(self.views)} views but {len(self.cameras)} cameras")
        g = np.asarray(self.gravity, dtype=np.float64).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-9:
            problems.append("capture gravity must be a finite non-zero 3-vector")
        else:
            self.gravity = g / np.linalg.norm(g)
        names = [v.name for v in self.views]
        if len(set(names)) != len(names):
            problems.append("capture view names are not unique")
        for v, i in zip(self.views, range(len(self.cameras)), strict=False):
            h, w = self.cameras.heights[i], self.cameras.widths[i]
            if v.image.shape[:2] != (h, w):
                problems.append(
                    f"view {v.name}: image is {v.image.shape[1]}x{v.image.shape[0]} but its camera is {w}x{h}"
                )
        self.regions = tuple(self.regions)
        if problems:
            raise CaptureError(problems)

    def __len__(self) -> int:
        return len(self.views)

    def mattes(self, region: str) -> np.ndarray:
        """All views' mattes for ``region`` stacked ``(C, H, W)`` (views must share a size)."""
        missing = [v.name for v in self.views if region not in v.mattes]
        if missing:
            raise CaptureError(f"region {region!r} has no matte in view {missing[0]}")
        return np.stack([v.mattes[region] for v in self.views])

    def images(self) -> np.ndarray:
        """All images stacked ``(C, H, W, 3)`` (views must share a size)."""
        return np.stack([v.image for v in self.views])
