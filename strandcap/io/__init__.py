"""Readers and writers behind one format registry (strands, Gaussians, meshes, captures)."""

# Importing the format modules registers them.
from strandcap.io import (  # noqa: F401
    gaussians_ply,
    hair_yuksel,
    lines_ply_obj,
    mesh_io,
    strands_npz,
    usc_data,
    usd,
)
from strandcap.io.capture import CaptureOptions, load_capture, validate_capture, write_capture
from strandcap.io.images import read_image, read_matte, write_image
from strandcap.io.registry import (
    formats,
    read_gaussians,
    read_mesh,
    read_strands,
    write_gaussians,
    write_mesh,
    write_strands,
)

__all__ = [
    "CaptureOptions",
    "formats",
    "load_capture",
    "read_gaussians",
    "read_image",
    "read_matte",
    "read_mesh",
    "read_strands",
    "validate_capture",
    "write_capture",
    "write_gaussians",
    "write_image",
    "write_mesh",
    "write_strands",
]
