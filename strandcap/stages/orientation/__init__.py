"""Stage 0: 2D orientation maps (angle and confidence per pixel) from a Gabor filter bank."""

from strandcap.stages.orientation.gabor import (
    OrientationConfig,
    gabor_kernels,
    orientation_map,
    orientation_map_reference,
)
from strandcap.stages.orientation.maps import (
    OrientationMaps,
    load_orientations,
    orientation_preview,
    save_orientations,
)

__all__ = [
    "OrientationConfig",
    "OrientationMaps",
    "gabor_kernels",
    "load_orientations",
    "orientation_map",
    "orientation_map_reference",
    "orientation_preview",
    "save_orientations",
]
