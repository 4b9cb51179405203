"""Stage 0: 2D orientation maps (angle and confidence per pixel) from a Gabor filter bank."""

from strandcap.stages.orientation.gabor import (
    OrientationConfig,
    gabor_kernels,
    orientation_map,
    orientation_map_reference,
)

__all__ = ["OrientationConfig", "gabor_kernels", "orientation_map", "orientation_map_reference"]
