"""Capture folders: strandcap's native ``capture.json``, NeRF ``transforms.json``, COLMAP.

:func:`load_capture` returns a validated :class:`~strandcap.core.Capture` in millimetres or
raises :class:`~strandcap.core.CaptureError`; :func:`validate_capture` runs the same checks and
returns every problem found instead of stopping at the first. See docs/capture-format.md.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from strandcap.core import Cameras, Capture, HeadMesh, View
from strandcap.core.cameras import camera_problems
from strandcap.core.conventions import HAIR_REGIONS, parse_unit_mm
from strandcap.core.errors import CaptureError, FormatError, StrandcapError
from strandcap.io.camera_records import ViewRecord
from strandcap.io.images import read_image, read_matte, undistort, write_image
from strandcap.io.registry import read_mesh, write_mesh

log = logging.getLogger(__name__)

CAPTURE_FILE = "capture.json"
FORMAT_TAG = "strandcap-capture"
#: A camera must see at least this fraction of the mesh's vertices inside its image.
MIN_VISIBLE_FRACTION = 0.01


@dataclass
class CaptureOptions:
    """What a capture folder may leave out, given on the command line instead.

    Attributes:
        unit_mm: millimetres per unit of the cameras and mesh; required unless capture.json
            has it (NeRF and COLMAP files carry no unit).
        mesh: path of the head mesh; default capture.json's ``mesh`` or ``head.obj``.
        gravity: world-space gravity; default capture.json's, else (0, -1, 0) with a warning.
        regions: hair regions to load mattes for; default all listed or found.
        mesh_unit_mm: the mesh's own unit if it differs from the cameras'.
    """

    unit_mm: float | str | None = None
    mesh: str | None = None
    gravity: tuple[float, float, float] | None = None
    regions: tuple[str, ...] | None = None
    mesh_unit_mm: float | str | None = None


@dataclass
class _Report:
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def add(self, path, problem: str) -> None:
        self.problems.append(f"{path}: {problem}" if path else problem)

    def error(self, exc: StrandcapError) -> None:
        if isinstance(exc, CaptureError):
            self.problems.extend(exc.problems)
        else:
            self.problems.append(str(exc))


# ---------------------------------------------------------------------------- public API
def load_capture(path: str | os.PathLike, options: CaptureOptions | None = None, **kw) -> Capture:
    """Load and validate a capture folder (native, NeRF or COLMAP); everything ends in mm.

    Raises:
        CaptureError: listing every problem found (the message shows the first).
    """
    report = _Report()
    capture = _read(Path(path), options or CaptureOptions(**kw), report)
    for w in report.warnings:
        log.warning(w)
    if report.problems or capture is None:
        raise CaptureError(report.problems or [f"{path}: cannot be loaded"])
    return capture


def validate_capture(path, options: CaptureOptions | None = None, **kw):
    """Every problem (and warning) with a capture: ``(problems, warnings)`` lists of sentences."""
    report = _Report()
    _read(Path(path), options or CaptureOptions(**kw), report)
    return report.problems, report.warnings


def detect_layout(path: Path) -> tuple[str, Path]:
    """``(kind, root folder)`` with kind in native / nerf / colmap."""
    if path.is_file():
        if path.name == "transforms.json" or (
            path.suffix == ".json" and path.name != CAPTURE_FILE and _looks_like_nerf(path)
        ):
            return "nerf", path.parent
        if path.suffix == ".json":
            return "native", path.parent
    if not path.is_dir():
        raise FormatError(path, "capture folder not found")
    if (path / CAPTURE_FILE).is_file():
        return "native", path
    if (path / "transforms.json").is_file():
        return "nerf", path
    for sub in (path / "sparse" / "0", path / "sparse", path):
        if (sub / "cameras.bin").is_file() or (sub / "cameras.txt").is_file():
            return "colmap", path
    raise FormatError(path, f"holds no {CAPTURE_FILE}, transforms.json or COLMAP sparse model")


def _looks_like_nerf(path: Path) -> bool:
    try:
        return "frames" in json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, TypeError):
        return False


# ---------------------------------------------------------------------------- reading
def _read(path: Path, opts: CaptureOptions, report: _Report) -> Capture | None:
    try:
        kind, root = detect_layout(path)
    except StrandcapError as exc:
        report.error(exc)
        return None
    meta: dict = {}
    meta_path = path if (path.is_file() and kind == "native") else root / CAPTURE_FILE
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            report.add(meta_path, f"is not valid JSON ({exc})")
            return None
        if not isinstance(meta, dict):
            report.add(meta_path, "must hold a JSON object")
            return None
        if meta.get("format", FORMAT_TAG) != FORMAT_TAG:
            report.add(meta_path, f"format is {meta.get('format')!r}, expected {FORMAT_TAG!r}")
    where = meta_path if meta else root

    # units
    unit_src = opts.unit_mm if opts.unit_mm is not None else meta.get("unit_mm", meta.get("unit"))
    if unit_src is None:
        report.add(
            where,
            "the capture's unit is unknown; set unit_mm in capture.json or pass "
            "--unit-mm (millimetres per unit, e.g. 1000 for metres)",
        )
        unit_mm = None
    else:
        try:
            unit_mm = parse_unit_mm(unit_src)
        except ValueError as exc:
            if opts.unit_mm is not None:  # the caller's unit (--unit-mm), not the capture's
                report.add(None, f"--unit-mm: {exc}")
            else:
                report.add(where, str(exc))
            unit_mm = None

    # cameras
    records = _read_records(kind, root, meta, meta_path, report)
    if records is None:
        return None

    # gravity
    gravity = opts.gravity if opts.gravity is not None else meta.get("gravity")
    if gravity is None:
        report.warnings.append(f"{where}: no gravity given; assuming (0, -1, 0) (world -Y)")
        gravity = (0.0, -1.0, 0.0)
    g = np.asarray(gravity, dtype=np.float64).reshape(-1) if _numeric(gravity) else None
    if g is None or g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-9:
        report.add(where, f"gravity must be three finite numbers, not all zero (got {gravity!r})")
        g = None

    # regions
    regions = _regions(opts, meta, root, records, where, report)

    # mesh
    mesh = _read_head_mesh(opts, meta, root, unit_mm, report)

    # images and mattes
    views = _read_views(records, regions, root, report)

    cam_file = {"native": meta_path, "nerf": path if path.is_file() else root / "transforms.json"}.get(
        kind, root
    )
    cams = _cameras(records, unit_mm or 1.0, report, cam_file)
    if unit_mm is None or g is None or views is None or cams is None:
        return None
    if mesh is not None:
        _check_visibility(cams, mesh, report)
    for region in regions:
        if all(not np.any(v.mattes.get(region, np.zeros(1)) > 0) for v in views):
            report.add(root / "mattes" / region, f"every matte of region {region!r} is empty")
    if report.problems or mesh is None:
        return None
    try:
        return Capture(views, cams, mesh, gravity=g, regions=tuple(regions), unit_mm=unit_mm, root=str(root))
    except CaptureError as exc:
        report.error(exc)
        return None


def _numeric(x) -> bool:
    try:
        np.asarray(x, dtype=np.float64)
        return True
    except (TypeError, ValueError):
        return False


def _read_records(kind, root, meta, meta_path, report) -> list[ViewRecord] | None:
    from strandcap.io.colmap import read_colmap
    from strandcap.io.nerf import read_transforms

    try:
        cam_meta = meta.get("cameras") or {}
        if kind == "nerf" or cam_meta.get("format") == "nerf":
            records = read_transforms(root / cam_meta.get("path", "transforms.json"))
        elif kind == "colmap" or cam_meta.get("format") == "colmap":
            model = (
                root / cam_meta["path"]
                if "path" in cam_meta
                else next(
                    s
                    for s in (root / "sparse" / "0", root / "sparse", root)
                    if (s / "cameras.bin").is_file() or (s / "cameras.txt").is_file()
                )
            )
            records = read_colmap(model, root / cam_meta.get("images", "images"))
        else:
            records = _native_records(meta, root, meta_path)
    except StrandcapError as exc:
        report.error(exc)
        return None
    except StopIteration:
        report.add(root, "holds no COLMAP cameras file")
        return None
    # Views listed in capture.json may add explicit matte paths to NeRF/COLMAP records.
    extra = {v.get("name"): v for v in meta.get("views", []) if isinstance(v, dict)}
    for r in records:
        for region, p in (extra.get(r.name, {}).get("mattes") or {}).items():
            r.mattes[region] = str(root / p)
    if not records:
        report.add(meta_path, "lists no views")
        return None
    return records


def _native_records(meta, root: Path, meta_path) -> list[ViewRecord]:
    views = meta.get("views")
    if not isinstance(views, list) or not views:
        raise FormatError(meta_path, "has no 'views' list")
    out = []
    for i, v in enumerate(views):
        name = v.get("name", f"view{i:03d}") if isinstance(v, dict) else None
        if name is None:
            raise FormatError(meta_path, f"views[{i}] must be an object")
        try:
            K = np.asarray(v["K"], np.float64)
            vm = np.asarray(v["viewmat"], np.float64)
            w, h = int(v["width"]), int(v["height"])
            image = str(root / v["image"])
        except KeyError as exc:
            raise FormatError(meta_path, f"view {name} lacks {exc.args[0]!r}") from None
        except (TypeError, ValueError):
            raise FormatError(meta_path, f"view {name} has a non-numeric K, viewmat or size") from None
        if K.shape != (3, 3) or vm.shape != (4, 4):
            raise FormatError(meta_path, f"view {name}: K must be 3x3 and viewmat 4x4")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(vm))):
            raise FormatError(meta_path, f"view {name}: K or viewmat holds NaN or inf")
        dist = np.asarray(v.get("dist", []), np.float64)
        mattes = {str(k): str(root / p) for k, p in (v.get("mattes") or {}).items()}
        out.append(ViewRecord(str(name), image, K, vm, w, h, dist, mattes))
    return out


def _regions(opts, meta, root, records, where, report) -> list[str]:
    if opts.regions:
        regions = list(opts.regions)
    elif meta.get("regions"):
        regions = list(meta["regions"])
    else:
        found = {k for r in records for k in r.mattes}
        mdir = root / "mattes"
        if mdir.is_dir():
            found |= {p.name for p in mdir.iterdir() if p.is_dir()}
        regions = sorted(found)
    for r in regions:
        if r not in HAIR_REGIONS[1:]:
            report.add(where, f"unknown region {r!r}; expected one of {', '.join(HAIR_REGIONS[1:])}")
    return [r for r in regions if r in HAIR_REGIONS]


def _read_head_mesh(opts, meta, root, unit_mm, report) -> HeadMesh | None:
    rel = opts.mesh or meta.get("mesh") or "head.obj"
    path = Path(rel) if Path(rel).is_absolute() or opts.mesh else root / rel
    mesh_unit = opts.mesh_unit_mm if opts.mesh_unit_mm is not None else meta.get("mesh_unit_mm")
    try:
        scale = parse_unit_mm(mesh_unit) if mesh_unit is not None else unit_mm
    except ValueError as exc:
        report.add(path, str(exc))
        return None
    if not path.is_file():
        report.add(path, "head mesh not found")
        return None
    try:
        mesh = read_mesh(path, unit_mm=scale or 1.0)
    except StrandcapError as exc:
        report.error(exc)
        return None
    except ValueError as exc:
        report.add(path, str(exc))
        return None
    if not mesh.has_uvs:
        report.add(path, "head mesh has no UVs (strand roots are addressed by UV)")
    if mesh.n_faces and np.count_nonzero(mesh.face_areas() <= 0) == mesh.n_faces:
        report.add(path, "head mesh has only degenerate faces")
    return mesh


def _read_views(records, regions, root: Path, report) -> list[View] | None:
    def one(r: ViewRecord):
        problems, mattes, image = [], {}, None
        try:
            image = read_image(r.image_path)
            if image.shape[:2] != (r.height, r.width):
                problems.append(
                    f"{r.image_path}: image is {image.shape[1]}x{image.shape[0]} "
                    f"but its camera says {r.width}x{r.height}"
                )
        except StrandcapError as exc:
            problems.append(str(exc))
        for region in regions:
            mp = r.mattes.get(region) or _default_matte(root, region, r)
            if mp is None:
                problems.append(f"{root / 'mattes' / region}: no matte for view {r.name} (region {region!r})")
                continue
            try:
                m = read_matte(mp)
            except StrandcapError as exc:
                problems.append(str(exc))
                continue
            if image is not None and m.shape != image.shape[:2]:
                problems.append(
                    f"{mp}: matte is {m.shape[1]}x{m.shape[0]} but the image is "
                    f"{image.shape[1]}x{image.shape[0]}"
                )
                continue
            if m.min() < 0 or m.max() > 1:
                problems.append(f"{mp}: matte values lie in [{m.min():.3g}, {m.max():.3g}], outside [0, 1]")
                continue
            mattes[region] = m
        if image is not None and len(r.dist):
            image = undistort(image, r.K, r.dist)
            mattes = {k: np.clip(undistort(m, r.K, r.dist), 0, 1) for k, m in mattes.items()}
        return View(r.name, image, mattes, r.image_path) if image is not None else None, problems

    with ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1)) as pool:
        results = list(pool.map(one, records))
    ok = True
    for view, problems in results:
        report.problems.extend(problems)
        ok &= view is not None and not problems
    return [v for v, _ in results] if ok else None


def _default_matte(root: Path, region: str, r: ViewRecord) -> str | None:
    stem = Path(r.image_path).stem
    for name in (stem, r.name):
        for ext in (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr"):
            p = root / "mattes" / region / f"{name}{ext}"
            if p.is_file():
                return str(p)
    return None


def _cameras(records, unit_mm, report, source) -> Cameras | None:
    """Cameras of the records; every problem is reported against ``source`` (the file)."""
    vms = np.stack([r.viewmat for r in records]).copy()
    vms[:, :3, 3] *= unit_mm
    Ks = np.stack([r.K for r in records])
    widths = np.array([r.width for r in records])
    heights = np.array([r.height for r in records])
    names = [r.name for r in records]
    problems = camera_problems(vms, Ks, widths, heights, names)
    for r, K in zip(records, Ks, strict=True):
        if not (0 < K[0, 2] < r.width and 0 < K[1, 2] < r.height):
            problems.append(
                f"camera {r.name}: principal point ({K[0, 2]:g}, {K[1, 2]:g}) "
                f"lies outside its {r.width}x{r.height} image"
            )
    if problems:
        report.problems.extend(f"{source}: {p}" for p in problems)
        return None
    return Cameras(vms, Ks, widths, heights, names)


def _check_visibility(cams: Cameras, mesh: HeadMesh, report) -> None:
    pix, z = cams.project(mesh.vertices)
    inside = (z > 0) & (pix[..., 0] >= 0) & (pix[..., 1] >= 0)
    inside &= (pix[..., 0] < cams.widths[:, None]) & (pix[..., 1] < cams.heights[:, None])
    frac = inside.mean(axis=1)
    for i in np.flatnonzero(frac < MIN_VISIBLE_FRACTION):
        behind = np.mean(z[i] <= 0)
        why = "the mesh is behind it" if behind > 0.99 else "the mesh projects outside its image"
        report.add(
            None,
            f"camera {cams.names[i]} does not see the head mesh ({why}; "
            f"{100 * frac[i]:.1f}% of vertices visible)",
        )


# ---------------------------------------------------------------------------- writing
def write_capture(capture: Capture, folder: str | os.PathLike, overwrite: bool = False, extra=None) -> Path:
    """Write ``capture`` as a native capture folder (PNG images and mattes, head.obj, mm).

    The folder is assembled beside the target and renamed into place, so a crash leaves
    either the old folder or the complete new one. ``extra(tmp_folder)`` may add files to the
    folder before it is moved into place.
    """
    folder = Path(folder)
    if folder.exists() and not overwrite:
        raise FormatError(folder, "already exists (pass overwrite=True to replace it)")
    parent = folder.parent if str(folder.parent) else Path(".")
    if not parent.is_dir():
        raise FormatError(folder, "cannot write: its parent folder does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=parent))
    try:
        views = []
        (tmp / "images").mkdir()
        for v, i in zip(capture.views, range(len(capture.cameras)), strict=True):
            write_image(tmp / "images" / f"{v.name}.png", v.image)
            mattes = {}
            for region, m in v.mattes.items():
                (tmp / "mattes" / region).mkdir(parents=True, exist_ok=True)
                write_image(tmp / "mattes" / region / f"{v.name}.png", m)
                mattes[region] = f"mattes/{region}/{v.name}.png"
            views.append(
                {
                    "name": v.name,
                    "image": f"images/{v.name}.png",
                    "mattes": mattes,
                    "K": capture.cameras.Ks[i].tolist(),
                    "viewmat": capture.cameras.viewmats[i].tolist(),
                    "width": int(capture.cameras.widths[i]),
                    "height": int(capture.cameras.heights[i]),
                }
            )
        write_mesh(capture.mesh, tmp / "head.obj")
        meta = {
            "format": FORMAT_TAG,
            "version": 1,
            "unit_mm": 1.0,
            "gravity": [float(x) for x in capture.gravity],
            "regions": list(capture.regions),
            "mesh": "head.obj",
            "views": views,
        }
        (tmp / CAPTURE_FILE).write_text(json.dumps(meta, indent=1), encoding="utf-8")
        if extra is not None:
            extra(tmp)
        if folder.exists():
            old = folder.with_name(f".{folder.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(folder, old)
            os.replace(tmp, folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder
