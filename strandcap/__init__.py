"""strandcap: strand-level facial hair capture from multi-view photographs and a head mesh.

Conventions (millimetres, OpenCV cameras, wxyz quaternions, root-first strands, undirected
orientation) are defined once in :mod:`strandcap.core.conventions` and docs/conventions.md.
"""

import os as _os

__version__ = "0.1.0"

# numba's TBB layer needs a newer TBB than some wheels bundle; prefer OpenMP, then its own pool.
_os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")

from strandcap.core import (  # noqa: E402
    Cameras,
    Capture,
    CaptureError,
    FormatError,
    GaussianSet,
    HeadMesh,
    StrandcapError,
    Strands,
    View,
)

__all__ = [
    "Cameras",
    "Capture",
    "CaptureError",
    "FormatError",
    "GaussianSet",
    "HeadMesh",
    "StrandcapError",
    "Strands",
    "View",
    "__version__",
]
