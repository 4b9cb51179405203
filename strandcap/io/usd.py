"""USD BasisCurves (``.usda`` text / ``.usdc`` crate / ``.usd``) via usd-core.

strandcap writes, under ``/Groom`` (the default prim):

- ``/Groom/strands``: ``BasisCurves``, type ``linear``, ``curveVertexCounts``, ``points``,
  ``widths`` (vertex interpolation), ``extent``; per-curve (uniform) primvars ``root_uv``
  (texCoord2f), ``region`` (int, index into ``customData.hair_regions``), ``root_face`` (int),
  ``root_bary`` (float3), ``grounded`` (bool); ``displayColor`` (vertex) when colours exist.
- ``/Groom/head``: the head mesh as ``Mesh`` with ``primvars:st`` (faceVarying, indexed), when
  given.

The stage declares ``metersPerUnit = 0.001`` (millimetres) and ``upAxis = Y``; readers convert
from whatever ``metersPerUnit`` a file declares.
"""

from __future__ import annotations

import numpy as np

from strandcap import __version__
from strandcap.core import HeadMesh, Strands
from strandcap.core.conventions import HAIR_REGIONS
from strandcap.core.errors import FormatError
from strandcap.io.atomic import atomic_path
from strandcap.io.registry import Format, register

DEFAULT_WIDTH_MM = 0.08
CURVES_PATH = "/Groom/strands"
MESH_PATH = "/Groom/head"


def _pxr():
    try:
        from pxr import Sdf, Usd, UsdGeom, Vt
    except ImportError as exc:  # soft dependency: fail only when USD is used
        raise FormatError(None, f"USD support needs usd-core ({exc})") from None
    return Sdf, Usd, UsdGeom, Vt


def write_usd(
    strands: Strands, path, mesh: HeadMesh | None = None, default_width: float = DEFAULT_WIDTH_MM
) -> None:
    """Write ``strands`` (and optionally the head ``mesh``) to a USD file, atomically."""
    Sdf, Usd, UsdGeom, Vt = _pxr()
    with atomic_path(path) as tmp:
        layer = Sdf.Layer.CreateNew(str(tmp))
        if layer is None:
            raise FormatError(path, "cannot create a USD layer here")
        stage = Usd.Stage.Open(layer)
        UsdGeom.SetStageMetersPerUnit(stage, 0.001)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        root = UsdGeom.Xform.Define(stage, "/Groom")
        stage.SetDefaultPrim(root.GetPrim())
        layer.customLayerData = {"strandcap": {"version": __version__, "unit": "mm"}}

        curves = UsdGeom.BasisCurves.Define(stage, CURVES_PATH)
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
        curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(strands.counts.astype(np.int32)))
        pts = np.ascontiguousarray(strands.points, dtype=np.float32)
        curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
        widths = (
            strands.widths
            if strands.widths is not None
            else np.full(strands.n_points, default_width, np.float32)
        )
        curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.ascontiguousarray(widths, np.float32)))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
        if strands.n_points:
            pad = float(widths.max()) / 2
            ext = np.stack([pts.min(0) - pad, pts.max(0) + pad]).astype(np.float32)
            curves.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(ext))
        api = UsdGeom.PrimvarsAPI(curves.GetPrim())
        T = Sdf.ValueTypeNames
        uni = UsdGeom.Tokens.uniform
        api.CreatePrimvar("root_uv", T.TexCoord2fArray, uni).Set(
            Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(strands.root_uv, np.float32))
        )
        api.CreatePrimvar("region", T.IntArray, uni).Set(
            Vt.IntArray.FromNumpy(strands.region.astype(np.int32))
        )
        api.CreatePrimvar("root_face", T.IntArray, uni).Set(
            Vt.IntArray.FromNumpy(strands.root_face.astype(np.int32))
        )
        api.CreatePrimvar("root_bary", T.Float3Array, uni).Set(
            Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(strands.root_bary, np.float32))
        )
        api.CreatePrimvar("grounded", T.BoolArray, uni).Set(Vt.BoolArray(strands.grounded.tolist()))
        if strands.colors is not None:
            pv = curves.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
            pv.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(strands.colors, np.float32)))
        curves.GetPrim().SetCustomDataByKey("hair_regions", Vt.StringArray(list(HAIR_REGIONS)))
        if mesh is not None:
            _define_mesh(stage, mesh, Sdf, UsdGeom, Vt)
        layer.Save()
        del stage, layer


def _define_mesh(stage, mesh: HeadMesh, Sdf, UsdGeom, Vt) -> None:
    m = UsdGeom.Mesh.Define(stage, MESH_PATH)
    verts = np.ascontiguousarray(mesh.vertices, np.float32)
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(verts))
    m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(mesh.n_faces, 3, np.int32)))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.faces.reshape(-1).astype(np.int32)))
    m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    m.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    if mesh.n_vertices:
        m.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(mesh.bounds().astype(np.float32)))
    if mesh.has_uvs:
        st = UsdGeom.PrimvarsAPI(m.GetPrim()).CreatePrimvar(
            "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying
        )
        st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(mesh.uvs, np.float32)))
        st.SetIndices(Vt.IntArray.FromNumpy(mesh.face_uvs.reshape(-1).astype(np.int32)))


def _open(path, Usd):
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # noqa: BLE001 - pxr raises Tf.ErrorException
        msg = str(exc).strip().splitlines()
        raise FormatError(path, f"is not a readable USD file ({msg[-1] if msg else exc})") from None
    if stage is None:
        raise FormatError(path, "is not a readable USD file")
    return stage


def _unit_scale(stage, UsdGeom) -> float:
    return float(UsdGeom.GetStageMetersPerUnit(stage)) * 1000.0


def read_usd(path, prim_path: str | None = None) -> Strands:
    """Read the first ``BasisCurves`` prim (or ``prim_path``) as Strands, in mm."""
    Sdf, Usd, UsdGeom, Vt = _pxr()
    stage = _open(path, Usd)
    prim = stage.GetPrimAtPath(prim_path) if prim_path else None
    if prim is None or not prim.IsValid():
        prim = next((p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)), None)
    if prim is None:
        raise FormatError(path, "holds no BasisCurves prim")
    curves = UsdGeom.BasisCurves(prim)
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get() or [], np.int64)
    pts = np.asarray(curves.GetPointsAttr().Get() or [], np.float64).reshape(-1, 3)
    if counts.sum() != len(pts):
        raise FormatError(path, f"curveVertexCounts add up to {counts.sum()} but there are {len(pts)} points")
    scale = _unit_scale(stage, UsdGeom)
    offsets = np.zeros(counts.size + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    s = counts.size
    kw = {}
    w = curves.GetWidthsAttr().Get()
    if w is not None and len(w):
        w = np.asarray(w, np.float64)
        interp = curves.GetWidthsInterpolation()
        if len(w) == len(pts):
            kw["widths"] = w * scale
        elif len(w) == s and interp == UsdGeom.Tokens.uniform:
            kw["widths"] = np.repeat(w, counts) * scale
        elif len(w) == 1:
            kw["widths"] = np.full(len(pts), w[0] * scale)
    api = UsdGeom.PrimvarsAPI(prim)

    def primvar(name, width):
        pv = api.GetPrimvar(name)
        if not pv or not pv.HasValue():
            return None
        v = np.asarray(pv.ComputeFlattened(), dtype=np.float64 if width else None)
        if len(v) != s:
            raise FormatError(path, f"primvar {name} has {len(v)} values for {s} curves")
        return v.reshape(s, width) if width > 1 else v

    kw["root_uv"] = primvar("root_uv", 2)
    kw["root_bary"] = primvar("root_bary", 3)
    kw["root_face"] = primvar("root_face", 1)
    kw["region"] = primvar("region", 1)
    g = primvar("grounded", 1)
    kw["grounded"] = None if g is None else np.asarray(g, bool)
    dc = curves.GetDisplayColorPrimvar()
    if dc and dc.HasValue():
        c = np.asarray(dc.ComputeFlattened(), np.float32).reshape(-1, 3)
        if len(c) == len(pts):
            kw["colors"] = c
    return Strands(pts * scale, offsets, **kw)


def read_usd_mesh(path, prim_path: str | None = None) -> HeadMesh:
    """Read the first triangle/polygon ``Mesh`` prim (or ``prim_path``) as a HeadMesh, in mm."""
    Sdf, Usd, UsdGeom, Vt = _pxr()
    stage = _open(path, Usd)
    prim = stage.GetPrimAtPath(prim_path) if prim_path else None
    if prim is None or not prim.IsValid():
        prim = next((p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)), None)
    if prim is None:
        raise FormatError(path, "holds no Mesh prim")
    m = UsdGeom.Mesh(prim)
    verts = np.asarray(m.GetPointsAttr().Get(), np.float64) * _unit_scale(stage, UsdGeom)
    counts = np.asarray(m.GetFaceVertexCountsAttr().Get(), np.int64)
    idx = np.asarray(m.GetFaceVertexIndicesAttr().Get(), np.int64)
    if np.any(counts != 3):
        raise FormatError(path, "mesh has non-triangle faces; triangulate it first")
    faces = idx.reshape(-1, 3)
    uvs = face_uvs = None
    st = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
    if st and st.HasValue():
        vals = np.asarray(st.Get(), np.float64)
        ind = st.GetIndices()
        if st.GetInterpolation() == UsdGeom.Tokens.faceVarying:
            face_uvs = (np.asarray(ind, np.int64) if ind else np.arange(len(vals))).reshape(-1, 3)
        else:  # vertex / varying
            face_uvs = np.asarray(ind, np.int64)[faces] if ind else faces
        uvs = vals
    return HeadMesh(verts, faces, uvs, face_uvs)


register(
    Format(
        "usd",
        "strands",
        (".usd", ".usda", ".usdc"),
        read_usd,
        write_usd,
        "USD BasisCurves with root UV/region primvars (+ head Mesh)",
    )
)
register(Format("usd", "mesh", (".usd", ".usda", ".usdc"), read_usd_mesh, None, "USD Mesh with st UVs"))
