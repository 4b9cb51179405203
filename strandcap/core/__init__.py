"""Core containers and conventions. Imports no file format and no algorithm."""

from strandcap.core.cameras import Cameras
from strandcap.core.capture import Capture, View
from strandcap.core.conventions import HAIR_REGIONS, region_code
from strandcap.core.errors import CaptureError, FormatError, StrandcapError
from strandcap.core.gaussians import GaussianSet
from strandcap.core.mesh import HeadMesh
from strandcap.core.strands import Strands

__all__ = [
    "HAIR_REGIONS",
    "Cameras",
    "Capture",
    "CaptureError",
    "FormatError",
    "GaussianSet",
    "HeadMesh",
    "StrandcapError",
    "Strands",
    "View",
    "region_code",
]
