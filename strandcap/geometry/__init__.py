"""Geometry on the head mesh and on strands: mesh queries, root frames, curve utilities."""

from strandcap.core.polyline import (
    cumulative_arc_length,
    resample_count,
    resample_spacing,
    strand_arc_lengths,
    tangents,
)
from strandcap.geometry.frames import face_uv_tangents, root_frames, vertex_normals
from strandcap.geometry.mesh_query import ClosestPoints, MeshQuery

__all__ = [
    "ClosestPoints",
    "MeshQuery",
    "cumulative_arc_length",
    "face_uv_tangents",
    "resample_count",
    "resample_spacing",
    "root_frames",
    "strand_arc_lengths",
    "tangents",
    "vertex_normals",
]
