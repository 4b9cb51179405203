"""The ``strandcap`` command line."""

from __future__ import annotations

import dataclasses
import inspect
import logging
import math
import os
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from strandcap import __version__
from strandcap.core.errors import CaptureError, FormatError, StrandcapError

log = logging.getLogger("strandcap.cli")

app = typer.Typer(
    name="strandcap",
    help="Strand-level facial hair capture: multi-view photographs + head mesh -> groom.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_DEBUG = {"on": False}


@app.callback()
def _main(
    verbose: Annotated[int, typer.Option("--verbose", "-v", count=True, help="More log output.")] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only warnings and errors.")] = False,
    debug: Annotated[bool, typer.Option(help="Show tracebacks of unexpected errors.")] = False,
):
    from strandcap.logging_utils import setup_logging

    _DEBUG["on"] = debug
    setup_logging(verbose, quiet)


@app.command()
def version():
    """Print strandcap's version."""
    typer.echo(f"strandcap {__version__}")


def _kind_of(path: Path) -> str:
    """Guess what a file holds: strands, gaussians or mesh (PLY needs a look at its header)."""
    ext = path.suffix.lower()
    if ext == ".ply" and path.is_file():
        head = path.open("rb").read(4096).split(b"end_header")[0]
        if b"element edge" in head:
            return "strands"
        if b"f_dc_0" in head or b"rot_0" in head:
            return "gaussians"
        return "mesh" if b"element face" in head else "strands"
    if ext == ".npz" and path.is_file():
        import numpy as np

        try:
            with np.load(path, allow_pickle=False) as z:
                tag = str(z["format"]) if "format" in z.files else ""
        except Exception:  # noqa: BLE001 - the reader reports the real problem
            tag = ""
        return "gaussians" if tag.startswith("strandcap.gaussians") else "strands"
    if ext == ".obj" and path.is_file():
        return "mesh" if _obj_has_faces(path) else "strands"
    from strandcap.io import registry

    kinds = {f.kind for f in registry.formats() if ext in f.extensions}
    return "mesh" if kinds == {"mesh"} else "strands"  # .off, .stl, .glb: only a mesh reads them


def _obj_has_faces(path: Path, chunk: int = 1 << 22) -> bool:
    """Whether an OBJ file has a face ('f') record: a mesh, not polylines. Streams the file, so a
    mesh whose vertices fill the first megabytes is still told apart."""
    tail = b"\n"
    with path.open("rb") as f:
        while block := f.read(chunk):
            data = tail + block
            if b"\nf " in data or b"\nf\t" in data:
                return True
            tail = data[-1:]
    return False


def _why_no_strands(path, g, head, query, unit_mm: float, filter_cfg=None) -> str:
    """One sentence on why ``trace`` found no strands, with the figures that point at the
    usual causes: Gaussians that filtering drops (each test's count, with ``filter_cfg``), in
    another unit (their extent against the mesh's) or another frame (their distance from it)."""
    import numpy as np

    if filter_cfg is not None:
        from strandcap.stages.tracing.filtering import filter_mask, filter_test_words, filter_tests

        fails = filter_tests(g, filter_cfg)
        if not filter_mask(g, filter_cfg, None, fails).any():
            why = ", ".join(
                f"{int(m.sum())} {filter_test_words(test, filter_cfg)}"
                for test, m in fails.items()
                if m.any()
            )
            return (
                f"{path}: no strands could be traced; none of its {len(g)} Gaussians passes stage "
                f"II's filter ({why}; read at --unit {unit_mm:g} mm per unit)"
            )
    means = np.asarray(g.means, np.float64)
    pick = np.random.default_rng(0).choice(len(means), size=min(len(means), 2000), replace=False)
    dist = float(np.median(query.closest(means[pick]).distance))
    span = float(np.linalg.norm(np.ptp(means, axis=0)))
    size = float(np.linalg.norm(np.ptp(np.asarray(head.vertices, np.float64), axis=0)))
    return (
        f"{path}: no strands could be traced; its Gaussians span {span:.3g} mm and lie a median "
        f"{dist:.3g} mm from the mesh, which spans {size:.3g} mm (read at --unit {unit_mm:g} mm per "
        "unit): are they hair needles in the mesh's frame and unit?"
    )


def _check_picture_path(path: Path, overwrite: bool) -> None:
    """A ``--preview`` path a picture can be written to, checked before any work is done."""
    if path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise StrandcapError(f"{path}: --preview must be a .png or .jpg picture")
    if not path.parent.is_dir():
        raise StrandcapError(f"{path.parent}: --preview folder does not exist")
    if path.exists() and not overwrite:
        raise StrandcapError(f"{path}: already exists (pass --overwrite to replace it)")


def _loss_picture(pred, gt, mesh: Path, threshold, path: Path, record: dict) -> None:
    """``eval --preview``: the loss picture at ``threshold`` ``(d mm, a deg)``, or each region
    at its own where None, written to ``path`` and named in ``record``."""
    from strandcap.io import read_mesh
    from strandcap.io.images import write_image
    from strandcap.report import loss_preview

    d, a = threshold if threshold is not None else (None, None)
    write_image(path, loss_preview(pred, gt, read_mesh(mesh), d, a))
    at = f"{d:g} mm / {a:g} deg" if threshold is not None else "each region's loosest threshold"
    typer.echo(f"where SC is lost at {at}: {path}")
    record["preview"] = str(path)


def _head_mesh_option(wfmt, dst: Path, mesh: Path | None, mesh_unit: str) -> dict:
    """The writer option that embeds the head mesh file ``mesh`` in ``dst`` (none for None)."""
    if mesh is None:
        return {}
    from strandcap.core.conventions import parse_unit_mm
    from strandcap.io import registry

    if "mesh" not in inspect.signature(wfmt.writer).parameters:
        raise StrandcapError(f"{dst}: format {wfmt.name} cannot hold a head mesh")
    return {"mesh": registry.read_mesh(mesh, unit_mm=parse_unit_mm(mesh_unit))}


def _with_unit(fn, unit, drop_invalid: bool = False):
    """The reader/writer options ``fn`` takes: ``unit_mm`` where given, ``drop_invalid`` (the
    Gaussian readers') where set."""
    params = inspect.signature(fn).parameters
    opts = {"unit_mm": unit} if unit is not None and "unit_mm" in params else {}
    if drop_invalid and "drop_invalid" in params:
        opts["drop_invalid"] = True
    return opts


#: the option that lets a Gaussian file with a few broken Gaussians be read
DROP_INVALID_HELP = (
    "Leave out Gaussians with NaN or infinite values or zero-length rotations (a warning counts "
    "them) instead of refusing the file."
)


@app.command()
def convert(
    src: Annotated[Path, typer.Argument(help="Input strand (or 3DGS .ply/.npz) file.")],
    dst: Annotated[Path, typer.Argument(help="Output file; format chosen by extension.")],
    in_unit: Annotated[
        str | None, typer.Option(help="Input unit for unitless formats (mm per unit or m/cm/mm).")
    ] = None,
    out_unit: Annotated[str | None, typer.Option(help="Output unit for unitless formats.")] = None,
    mesh: Annotated[Path | None, typer.Option(help="Head mesh to embed (USD output).")] = None,
    mesh_unit: Annotated[str, typer.Option(help="Unit of --mesh.")] = "mm",
    overwrite: Annotated[bool, typer.Option(help="Replace DST if it exists.")] = False,
    drop_invalid: Annotated[bool, typer.Option(help=DROP_INVALID_HELP)] = False,
):
    """Convert strands between .npz .usd/.usda/.usdc .hair .data .ply .obj (or Gaussians
    between 3DGS .ply and .npz)."""
    from strandcap.core.conventions import parse_unit_mm
    from strandcap.io import registry

    def run():
        if dst.exists() and not overwrite:
            raise StrandcapError(f"{dst}: already exists (pass --overwrite to replace it)")
        kind = _kind_of(src)
        rfmt = registry.format_for(src, kind, "read")
        wfmt = registry.format_for(dst, kind, "write")
        iu = parse_unit_mm(in_unit) if in_unit else None
        ou = parse_unit_mm(out_unit) if out_unit else None
        obj = registry.guarded_read(src, rfmt.reader, **_with_unit(rfmt.reader, iu, drop_invalid))
        opts = {**_with_unit(wfmt.writer, ou), **_head_mesh_option(wfmt, dst, mesh, mesh_unit)}
        t = time.perf_counter()
        wfmt.writer(obj, dst, **opts)
        log.info("wrote %s (%s) in %.2f s", dst, obj, time.perf_counter() - t)

    _guard(run)


def _joined_strands(parts, paths):
    """``Strands.concatenate`` of ``parts``, keeping per-point widths where only some parts have
    them (the others get the width the USD writer would give them) and saying what is dropped."""
    import numpy as np

    from strandcap.core import Strands
    from strandcap.io.usd import DEFAULT_WIDTH_MM

    lacking = [p for p, s in zip(paths, parts, strict=True) if s.widths is None]
    if lacking and len(lacking) < len(parts):
        log.info("%s: no widths; its strands get %.2f mm in the merged groom", lacking[0], DEFAULT_WIDTH_MM)
        parts = [
            s if s.widths is not None else s.replace(widths=np.full(s.n_points, DEFAULT_WIDTH_MM, np.float32))
            for s in parts
        ]
    no_colors = [p for p, s in zip(paths, parts, strict=True) if s.colors is None]
    if no_colors and len(no_colors) < len(parts):
        log.warning("%s: no colours, so the merged groom has none", no_colors[0])
    return Strands.concatenate(parts)


@app.command()
def merge(
    inputs: Annotated[
        list[Path],
        typer.Argument(help="Two or more strand files (or 3DGS .ply/.npz Gaussian files) to join."),
    ],
    out: Annotated[Path, typer.Option(help="Output file; format chosen by extension.")],
    in_unit: Annotated[
        str | None, typer.Option(help="Input unit for unitless formats (mm per unit or m/cm/mm).")
    ] = None,
    mesh: Annotated[Path | None, typer.Option(help="Head mesh to embed (USD output).")] = None,
    mesh_unit: Annotated[str, typer.Option(help="Unit of --mesh.")] = "mm",
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
    drop_invalid: Annotated[bool, typer.Option(help=DROP_INVALID_HELP)] = False,
):
    """Join strand files into one groom (each strand keeps its region, root and widths: e.g.
    lashes, brows and beard traced apart), or Gaussian files into one set (e.g. stage I run per
    region, for `trace --region auto`)."""
    from strandcap.core import GaussianSet
    from strandcap.core.conventions import parse_unit_mm
    from strandcap.io import registry

    def run():
        if len(inputs) < 2:
            raise StrandcapError("merge: give two or more input files (convert copies one)")
        if out.exists() and not overwrite:
            raise StrandcapError(f"{out}: already exists (pass --overwrite to replace it)")
        if out.resolve() in {p.resolve() for p in inputs}:
            raise StrandcapError(f"{out}: is also an input; write the merge to a new file")
        for p in inputs:
            registry.require_file(p)
        kinds = [_kind_of(p) for p in inputs]
        first = inputs[0]
        for p, k in zip(inputs, kinds, strict=True):
            if k == "mesh":
                raise StrandcapError(f"{p}: holds a mesh; merge joins strand files or Gaussian files")
            if k != kinds[0]:
                raise StrandcapError(
                    f"{p}: holds {k}, but {first} holds {kinds[0]}; merge joins files of one kind"
                )
        kind = kinds[0]
        wfmt = registry.format_for(out, kind, "write")
        opts = _head_mesh_option(wfmt, out, mesh, mesh_unit)
        unit = parse_unit_mm(in_unit) if in_unit else None
        parts = []
        for p in inputs:
            rfmt = registry.format_for(p, kind, "read")
            parts.append(registry.guarded_read(p, rfmt.reader, **_with_unit(rfmt.reader, unit, drop_invalid)))
        if kind == "gaussians":
            for p, g in zip(inputs, parts, strict=True):
                if g.sh_degree != parts[0].sh_degree:
                    raise StrandcapError(
                        f"{p}: spherical harmonics of degree {g.sh_degree}, but {first} has degree "
                        f"{parts[0].sh_degree}; merge joins Gaussians of one degree"
                    )
            joined = GaussianSet.concatenate(parts)
        else:
            joined = _joined_strands(parts, inputs)
        t = time.perf_counter()
        wfmt.writer(joined, out, **opts)
        log.info("merged %d files into %s (%s) in %.2f s", len(inputs), out, joined, time.perf_counter() - t)

    _guard(run)


def _describe_gaussians(g) -> None:
    """``info`` on Gaussians: extent, opacity, needle shape and what stage II's filter and
    memory check make of them at the default filter (file units read as mm)."""
    import numpy as np

    from strandcap.resources import trace_peak_bytes
    from strandcap.stages.tracing import FilterConfig
    from strandcap.stages.tracing.filtering import filter_mask, filter_tests, needle_span_mm, split_counts

    cfg = FilterConfig()
    lo, hi = np.min(g.means, 0), np.max(g.means, 0)
    span = needle_span_mm(g, cfg)
    op = np.asarray(g.opacities, np.float64)
    fails = filter_tests(g, cfg)

    def xyz(v):
        return "(" + ", ".join(f"{float(x):.4g}" for x in v) + ")"

    typer.echo(
        "  extent (file units): "
        + " x ".join(f"{float(v):.4g}" for v in hi - lo)
        + f" from {xyz(lo)} to {xyz(hi)}"
    )
    typer.echo(
        f"  opacity: median {np.median(op):.3g}, {100 * np.mean(~fails['opacity']):.1f}% above "
        f"{cfg.min_opacity:g}; needles (effective rank < {cfg.max_erank:g}): "
        f"{100 * np.mean(~fails['rank']):.1f}%; "
        f"span median {np.median(span):.3g}, longest {span.max():.3g}"
    )
    keep = filter_mask(g, cfg, None, fails)
    points = int(split_counts(g.subset(keep), cfg).sum()) if keep.any() else 0
    typer.echo(
        f"  stage II (mm, before the inside-mesh test): {int(keep.sum())} pass the filter, "
        f"{points} split points, about {trace_peak_bytes(points) / 2**30:.2f} GB for stages II+III"
    )


@app.command()
def info(path: Annotated[Path, typer.Argument(help="Strand, Gaussian, mesh file or capture folder.")]):
    """Describe a strand/Gaussian/mesh file or a capture folder."""
    import numpy as np

    from strandcap.io import load_capture, registry

    def run():
        if path.is_dir() or path.name.endswith(".json"):
            cap = load_capture(path)
            typer.echo(
                f"capture {path}: {len(cap)} views, regions {', '.join(cap.regions) or '-'}, "
                f"{cap.mesh}, gravity {np.round(cap.gravity, 3).tolist()}"
            )
            return
        kind = _kind_of(path)
        obj = registry.read(kind, path)
        typer.echo(f"{path}: {obj}")
        if kind == "gaussians" and len(obj):
            _describe_gaussians(obj)
        if kind == "strands" and obj.n_strands:
            from strandcap.core.conventions import HAIR_REGIONS

            L = obj.arc_lengths()
            typer.echo(
                f"  length mm: min {L.min():.3g}  median {np.median(L):.3g}  max {L.max():.3g}"
                f"; points per strand: median {int(np.median(obj.counts))}"
            )
            if obj.widths is not None:
                w = np.asarray(obj.widths, np.float64)
                typer.echo(
                    f"  widths mm: root median {np.median(w[obj.offsets[:-1]]):.3g}, "
                    f"tip median {np.median(w[obj.offsets[1:] - 1]):.3g}"
                )
            codes = np.asarray(obj.region, np.int64)
            if len(np.unique(codes)) > 1 or codes[0] != 0:
                for c in np.unique(codes):
                    m = codes == c
                    name = HAIR_REGIONS[c] if 0 <= c < len(HAIR_REGIONS) else f"region {c}"
                    typer.echo(
                        f"  {name}: {int(m.sum())} strands, length median {np.median(L[m]):.3g} mm, "
                        f"{int(obj.grounded[m].sum())} rooted"
                    )
            if obj.grounded.any():
                uv = np.asarray(obj.root_uv)[obj.grounded]
                with_uv = int(np.isfinite(uv).all(1).sum())
                typer.echo(
                    f"  roots: {int(obj.grounded.sum())} on the skin, {with_uv} with a UV"
                    + ("" if with_uv == len(uv) else " (the rest were grounded on a mesh without UVs)")
                )

    _guard(run)


@app.command()
def formats():
    """List the file formats strandcap reads and writes."""
    from strandcap.io import formats as all_formats

    for f in all_formats():
        rw = ("r" if f.reader else "-") + ("w" if f.writer else "-")
        typer.echo(f"{f.kind:10s} {rw}  {' '.join(f.extensions):22s} {f.description}")


@app.command()
def validate(
    capture: Annotated[
        Path, typer.Argument(help="Capture folder (capture.json, transforms.json or COLMAP).")
    ],
    unit_mm: Annotated[str | None, typer.Option(help="Millimetres per capture unit (or m/cm/mm).")] = None,
    mesh: Annotated[Path | None, typer.Option(help="Head mesh, if not in the capture.")] = None,
    region: Annotated[list[str] | None, typer.Option(help="Region(s) whose mattes to check.")] = None,
):
    """Check a capture folder and report every problem found (exit 1 if any)."""
    from strandcap.io import CaptureOptions, validate_capture

    def run():
        opts = CaptureOptions(
            unit_mm=unit_mm, mesh=str(mesh) if mesh else None, regions=tuple(region) if region else None
        )
        problems, warnings = validate_capture(capture, opts)
        for w in warnings:
            log.warning(w)
        if problems:
            raise CaptureError(problems) if len(problems) == 1 else _Many(problems)
        typer.echo(f"{capture}: OK")

    _guard(run)


@app.command()
def synth(
    out: Annotated[Path, typer.Option("--out", help="Capture folder to write.")],
    region: Annotated[
        str, typer.Option(help="Groom: eyebrow, eyelash, mustache, stubble, beard, long_beard.")
    ] = "eyebrow",
    views: Annotated[int, typer.Option(help="Number of cameras (the paper uses 20).")] = 20,
    res: Annotated[int, typer.Option(help="Image width = height in pixels.")] = 512,
    seed: Annotated[int, typer.Option(help="Groom and rig seed.")] = 0,
    spp: Annotated[int, typer.Option(help="Mitsuba samples per pixel.")] = 16,
    count: Annotated[int | None, typer.Option(help="Strand count (default: the style's).")] = None,
    patch: Annotated[
        str | None,
        typer.Option(
            help="'X Y Z R' (mm): keep the strands rooted within R of that head point and frame the "
            "cameras on them; 'brow', 'glabella', 'chin' or 'lid' for the demos' patches; 'none' "
            "(default) for the whole region."
        ),
    ] = None,
    gaussians: Annotated[bool, typer.Option(help="Also write stage-I-like gaussians.ply.")] = True,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
):
    """Render a synthetic capture with ground-truth strands (gt_strands.usdc/.npz) and maps."""
    from strandcap.logging_utils import progress

    def run():
        from strandcap.io import write_gaussians
        from strandcap.synth.capture import SynthConfig, synthesize, write_synth_capture
        from strandcap.synth.gaussians import gaussians_from_strands
        from strandcap.synth.render import RenderConfig

        if out.exists() and not overwrite:
            raise StrandcapError(f"{out}: already exists (pass --overwrite to replace it)")
        where = _parse_patch(patch) if patch is not None else None
        cfg = SynthConfig(
            groom=region,
            views=views,
            resolution=res,
            seed=seed,
            count=count,
            patch=where,
            render=RenderConfig(spp=spp),
        )
        try:
            with progress(total=views, desc=f"rendering {region}", unit="view") as bar:
                sc = synthesize(cfg, progress=lambda i: bar.update(1))
        except ValueError as exc:
            raise StrandcapError(str(exc)) from None
        path = write_synth_capture(sc, out, overwrite=overwrite)
        if gaussians:
            write_gaussians(
                gaussians_from_strands(sc.strands, sc.capture.mesh, seed=seed), path / "gaussians.ply"
            )
        log.info("wrote %s: %d views, %s; %.1f s", path, views, sc.strands, sc.timings["total_s"])

    _guard(run)


@app.command()
def orient(
    capture: Annotated[Path, typer.Argument(help="Capture folder.")],
    out: Annotated[
        Path | None, typer.Option(help="Folder for the maps (default CAPTURE/orientation).")
    ] = None,
    orientations: Annotated[int, typer.Option(help="Number of Gabor orientations over 180 deg.")] = 180,
    unit_mm: Annotated[str | None, typer.Option(help="Millimetres per capture unit (or m/cm/mm).")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace existing maps.")] = False,
):
    """Stage 0: Gabor orientation maps (angle, confidence) per view, with preview PNGs."""
    from strandcap.logging_utils import progress

    def run():
        import numpy as np

        from strandcap.io import CaptureOptions, load_capture
        from strandcap.io.images import write_image
        from strandcap.pipeline import orientation_stage
        from strandcap.stages.orientation import OrientationConfig, orientation_preview

        if orientations < 2:
            raise StrandcapError(f"--orientations must be at least 2, got {orientations}")
        cap = load_capture(capture, CaptureOptions(unit_mm=unit_mm))
        folder = out or (capture / "orientation")
        targets = [folder / f"{v.name}.npz" for v in cap.views]
        if not overwrite and any(t.exists() for t in targets):
            raise StrandcapError(
                f"{folder}: orientation maps already exist (pass --overwrite to replace them)"
            )
        (folder / "preview").mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        with progress(total=len(cap.views), desc="orientation maps", unit="view") as bar:
            maps = orientation_stage(
                cap, folder, OrientationConfig(n_orientations=orientations), False, lambda _: bar.update(1)
            )
        for v, (angle, conf) in zip(cap.views, maps, strict=True):
            matte = np.max(np.stack(list(v.mattes.values())), axis=0) if v.mattes else None
            write_image(folder / "preview" / f"{v.name}.png", orientation_preview(angle, conf, matte))
        log.info("wrote %d orientation maps to %s in %.1f s", len(targets), folder, time.perf_counter() - t0)

    _guard(run)


@app.command()
def gaussians(
    capture: Annotated[Path, typer.Argument(help="Capture folder with mattes for the region.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (gaussians.ply, stage1.json, checkpoint).")],
    region: Annotated[str, typer.Option(help="eyelash, eyebrow, mustache, stubble or beard.")] = "eyebrow",
    iterations: Annotated[
        int | None, typer.Option(help="Optimisation steps (default: the preset's).")
    ] = None,
    gate: Annotated[bool, typer.Option(help="Depth gating (--no-gate: plain 3DGS, the ablation).")] = True,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda.")] = "auto",
    seed: Annotated[int, typer.Option(help="Initialisation and view-order seed.")] = 0,
    unit_mm: Annotated[str | None, typer.Option(help="Millimetres per capture unit (or m/cm/mm).")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace a finished run in OUT.")] = False,
):
    """Stage I: depth-gated Gaussians for one region (resumes from OUT's checkpoint if there)."""
    import dataclasses
    import json

    from strandcap.logging_utils import progress

    def run():
        import numpy as np

        from strandcap.geometry import MeshQuery
        from strandcap.io import CaptureOptions, load_capture, write_gaussians
        from strandcap.io.atomic import write_text_atomic
        from strandcap.pipeline import orientation_stage
        from strandcap.stages.gaussians import (
            evaluate_views,
            pick_device,
            prepare_views,
            preset,
            train_gaussians,
        )
        from strandcap.stages.orientation import OrientationConfig

        try:
            changes = {"gate": gate, "seed": seed, "device": device}
            if iterations is not None:
                changes["iterations"] = iterations
            cfg = preset(region, **changes)
            dev = pick_device(cfg.device)
        except ValueError as exc:
            raise StrandcapError(str(exc)) from None
        if cfg.iterations < 1:
            raise StrandcapError(f"--iterations must be at least 1, got {cfg.iterations}")
        target = out / "gaussians.ply"
        if target.exists() and not overwrite:
            raise StrandcapError(f"{target}: already exists (pass --overwrite to replace it)")
        cap = load_capture(capture, CaptureOptions(unit_mm=unit_mm, regions=(region,)))
        out.mkdir(parents=True, exist_ok=True)
        if overwrite and (out / "stage1.ckpt").exists() and target.exists():
            (out / "stage1.ckpt").unlink()
        q = MeshQuery(cap.mesh)
        depth = [q.depth_map(cap.cameras, i) for i in range(len(cap.views))]
        with progress(total=len(cap.views), desc="orientation maps", unit="view") as bar:
            ori = orientation_stage(
                cap, out / "orientation", OrientationConfig(), True, lambda _: bar.update(1)
            )
        try:
            views = prepare_views(cap, region, ori, depth, dev)
        except ValueError as exc:
            raise StrandcapError(f"{capture}: {exc}") from None
        with progress(total=cfg.iterations, desc=f"stage I {region}", unit="it", delay=0.0) as bar:

            def tick(it, st):
                if bar.n == 0 and it > 0:
                    bar.update(it)  # resumed
                bar.update(1)
                if it % 10 == 0:
                    bar.set_postfix(loss=f"{st['loss']:.4f}", psnr=f"{st['psnr']:.1f}", gaussians=st["count"])

            try:
                g, hist = train_gaussians(cap, views, cfg, depth, run_dir=out, on_iteration=tick)
            except ValueError as exc:
                raise StrandcapError(f"{capture}: {exc}") from None
        held = [i for i in range(len(views)) if cfg.holdout_every and i % cfg.holdout_every == 0]
        scores = evaluate_views(hist["params"], views, cfg, held)
        write_gaussians(g, target)
        record = {
            "capture": str(capture),
            "config": dataclasses.asdict(cfg),
            "device": str(dev),
            "gaussians": len(g),
            "seconds": round(hist["seconds"], 2),
            "final_loss": hist["loss"][-1] if hist["loss"] else None,
            "heldout": scores,
            "heldout_mean_iou": float(np.mean([r["iou"] for r in scores])) if scores else None,
            "heldout_mean_psnr": float(np.mean([r["psnr"] for r in scores])) if scores else None,
        }
        write_text_atomic(out / "stage1.json", json.dumps(record, indent=1))
        log.info(
            "wrote %s: %d Gaussians in %.0f s; held-out IoU %s",
            target,
            len(g),
            hist["seconds"],
            f"{record['heldout_mean_iou']:.3f}" if scores else "n/a",
        )

    _guard(run)


def _stage_progress(iterations: int):
    """A progress callback for :func:`strandcap.pipeline.reconstruct`: a bar per stage with its
    own figures (views for stage 0; loss, PSNR and Gaussian count for stage I)."""
    from strandcap.logging_utils import progress

    bars = {}

    def cb(stage, info):
        if stage == "orientation":
            if stage not in bars:
                bars[stage] = progress(desc="stage 0 orientation", unit="view")
            bars[stage].update(1)
        elif stage == "gaussians":
            it, st = info
            if "orientation" in bars:
                bars.pop("orientation").close()
            bar = bars.get(stage)
            if bar is None:
                bar = bars[stage] = progress(total=iterations, desc="stage I gaussians", unit="it", delay=0.0)
                bar.update(it)
            bar.update(1)
            if it % 10 == 0:
                bar.set_postfix(
                    loss=f"{st['loss']:.4f}", psnr=f"{st['psnr']:.1f}", gaussians=str(st["count"])
                )
        elif stage == "strands":
            name, what = info
            if "gaussians" in bars:
                bars.pop("gaussians").close()
            if stage not in bars:
                from strandcap.stages.tracing import TRACE_STEPS

                total = len(TRACE_STEPS) + 2  # and grounding, smoothing
                bars[stage] = progress(total=total, desc="stages II+III strands", unit="step", delay=0.0)
            bars[stage].update(1)
            bars[stage].set_postfix_str(f"{name}: {what}")
        elif stage == "report":
            for b in list(bars.values()):
                b.close()
            bars.clear()

    def close():
        for b in bars.values():
            b.close()

    return cb, close


def _reconstruct_config(region, iterations, gate, device, seed, checkpoint_every=None, adapt=True, sets=()):
    from strandcap.pipeline import ReconstructConfig
    from strandcap.stages.gaussians import preset

    changes = {"gate": gate, "device": device, "seed": seed}
    if checkpoint_every is not None:
        changes["checkpoint_every"] = max(int(checkpoint_every), 1)
    if iterations is not None:
        if iterations < 1:
            raise StrandcapError(f"--iterations must be at least 1, got {iterations}")
        changes["iterations"] = iterations
    try:
        cfg = ReconstructConfig(region=region, gaussians=preset(region, **changes), adapt_tracing=adapt)
    except ValueError as exc:
        raise StrandcapError(str(exc)) from None
    from strandcap.config_overrides import apply_overrides

    sets = list(sets)
    if _sets_tracing(sets) and not any(x.strip().startswith("adapt_tracing") for x in sets):
        cfg = dataclasses.replace(cfg, adapt_tracing=False)  # stage II values set by hand stay as set
    return apply_overrides(cfg.resolved(), sets)


def _print_summary(summary: dict, out: Path) -> None:
    for stage, rec in summary["stages"].items():
        extra = ", ".join(f"{k} {v}" for k, v in rec.items() if k not in ("seconds", "peak_rss_mb", "steps"))
        typer.echo(f"  {stage:<12} {rec['seconds']:8.1f} s  peak {rec['peak_rss_mb'] / 1024:.2f} GB  {extra}")
    names = ("strands.usdc", "strands.hair", "strands.npz", "gaussians.ply", "summary.json")
    typer.echo("outputs: " + ", ".join(str(out / n) for n in names))
    if (out / "report.html").exists():
        typer.echo(f"report: {out / 'report.html'}")


@app.command()
def reconstruct(
    capture: Annotated[Path, typer.Argument(help="Capture folder.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (created; rerunning resumes).")],
    region: Annotated[
        str, typer.Option(help="eyelash, eyebrow, mustache, stubble, beard, or all.")
    ] = "eyebrow",
    iterations: Annotated[int | None, typer.Option(help="Stage I steps (default: the preset's).")] = None,
    gate: Annotated[bool, typer.Option(help="Depth gating in stage I (--no-gate: the ablation).")] = True,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda.")] = "auto",
    seed: Annotated[int, typer.Option(help="Stage I seed.")] = 0,
    checkpoint_every: Annotated[
        int | None, typer.Option(help="Stage I checkpoint interval (iterations).")
    ] = None,
    unit_mm: Annotated[str | None, typer.Option(help="Millimetres per capture unit (or m/cm/mm).")] = None,
    adapt_tracing: Annotated[
        bool, typer.Option(help="Scale stage II's spatial parameters with the capture's pixel footprint.")
    ] = True,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Override any configuration field by its path in config.json, e.g. "
            "--set tracing.trace.radius_mm=0.4 --set gaussians.densify.max_gaussians=200000 "
            "(repeatable; setting a tracing field turns the footprint adaptation off).",
        ),
    ] = None,
):
    """Stages 0 -> I -> II -> III into OUT: strands.usdc/.hair/.npz, gaussians.ply, summary.json.
    Rerunning the same command skips finished stages and resumes stage I from its checkpoint.
    With --region all, each region into OUT/REGION, and all their strands in one groom in OUT."""

    def run():
        from strandcap.io import CaptureOptions, load_capture
        from strandcap.pipeline import reconstruct as run_reconstruct

        regions = [region]
        if region == "all":
            cap = load_capture(capture, CaptureOptions(unit_mm=unit_mm))
            regions = list(cap.regions)
            if not regions:
                raise StrandcapError(f"{capture}: has no mattes for any hair region")
        for r in regions:
            cfg = _reconstruct_config(
                r, iterations, gate, device, seed, checkpoint_every, adapt_tracing, set_ or ()
            )
            target = out if len(regions) == 1 else out / r
            cb, close = _stage_progress(cfg.gaussians.iterations)
            try:
                summary = run_reconstruct(capture, target, cfg, unit_mm=unit_mm, progress=cb)
            finally:
                close()
            typer.echo(f"{r}: reconstructed into {target}")
            _print_summary(summary, target)
        if len(regions) > 1:
            from strandcap.pipeline import GROOM_FILES, combine_regions

            record = combine_regions(out, regions, cap, report=cfg.report)
            each = ", ".join(f"{r} {n}" for r, n in record["regions"].items())
            typer.echo(
                f"all regions: {record['strands']} strands ({each}) in "
                + ", ".join(str(out / n) for n in GROOM_FILES)
            )

    _guard(run)


@app.command()
def demo(
    region: Annotated[
        str,
        typer.Option(
            help="eyebrow (a patch of the left brow), beard (a patch on the chin) or eyelash (the "
            "left upper lid's lashes)."
        ),
    ] = "eyebrow",
    patch: Annotated[
        str | None,
        typer.Option(
            help="What the cameras frame: 'X Y Z R' (mm, the strands rooted within R of that head "
            "point), 'brow', 'glabella' (the brow's inner end), 'chin' or 'lid', or 'none' for the "
            "whole region (both brows, the whole beard or all four lids; coarser pixels). Default: "
            "'brow' for the eyebrow, 'chin' for the beard, 'lid' for the eyelash."
        ),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Folder (default ./strandcap-demo-REGION).")] = None,
    views: Annotated[int, typer.Option(help="Synthetic cameras (the paper uses 20).")] = 20,
    res: Annotated[
        int | None,
        typer.Option(help="Image size in pixels (default 512 for the eyebrow, 256 for the beard patch)."),
    ] = None,
    iterations: Annotated[
        int, typer.Option(help="Stage I steps; stage I is most of the demo's time.")
    ] = 1500,
    seed: Annotated[int, typer.Option(help="Groom, rig and stage I seed.")] = 0,
    spp: Annotated[
        int, typer.Option(help="Path-tracing samples per pixel of the synthetic photographs.")
    ] = 32,
):
    """Synthesize a small capture, reconstruct it, score it against the ground truth, and write
    the report (RUN/report.html)."""
    import json

    def run():
        from strandcap.eval import format_table
        from strandcap.eval.metrics import Evaluation
        from strandcap.io.atomic import write_text_atomic
        from strandcap.io.json_records import read_json_object
        from strandcap.pipeline import reconstruct as run_reconstruct
        from strandcap.synth.capture import SynthConfig, synthesize, write_synth_capture
        from strandcap.synth.render import RenderConfig

        default_patch = {"eyebrow": "brow", "beard": "chin", "eyelash": "lid"}
        if region not in default_patch:
            raise StrandcapError(f"unknown demo region {region!r}; use eyebrow, beard or eyelash")
        where = _parse_patch(patch if patch is not None else default_patch[region])
        if spp < 1:
            raise StrandcapError(f"--spp {spp}: expected at least 1 sample per pixel")
        folder = out or Path(f"strandcap-demo-{region}")
        cap_dir = folder / "capture"
        t0 = time.perf_counter()
        size = res or (256 if region == "beard" else 512)
        if size < 16:
            raise StrandcapError(f"--res {size}: expected at least 16 pixels")
        # a rerun reuses the capture (and resumes the run) only when it was made this way
        made_as = {"region": region, "views": views, "res": size, "seed": seed, "spp": spp}
        made_as["patch"] = list(where) if where is not None else None
        record = folder / "demo_capture.json"
        have_capture = (cap_dir / "gt_strands.npz").exists()
        # the record is written before the capture: a capture without one is an older demo's
        made_before = None
        if record.exists():
            try:
                made_before = read_json_object(record)
            except FormatError as exc:
                raise StrandcapError(
                    f"{record}: is not a readable demo record ({exc.problem}); remove the folder "
                    "or pass another --out"
                ) from None
        if (made_before is not None and made_before != made_as) or (have_capture and made_before is None):
            raise StrandcapError(
                f"{folder}: holds a demo made with other options (or by an older strandcap); "
                "pass another --out or remove the folder"
            )
        if not have_capture:
            # the demos are patches of full-density grooms seen closely (brow 0.11 mm per pixel
            # at 512 px, chin 0.22 mm at 256 px): whole regions at demo image sizes give pixels
            # of 0.3-0.8 mm, which hold several hairs each
            sc_cfg = SynthConfig(
                groom=region,
                views=views,
                resolution=size,
                seed=seed,
                patch=where,
                render=RenderConfig(spp=spp),
            )
            what = f"{region} patch" if where is not None else f"whole-{region}"
            typer.echo(f"synthesizing a {views}-view {size}x{size} {what} capture into {cap_dir} ...")
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StrandcapError(f"{folder}: cannot create it ({exc.strerror or exc})") from None
            write_text_atomic(record, json.dumps(made_as, indent=1))
            write_synth_capture(synthesize(sc_cfg), cap_dir, overwrite=True)
        cfg = _reconstruct_config(region, iterations, True, "auto", seed)
        cb, close = _stage_progress(cfg.gaussians.iterations)
        try:
            summary = run_reconstruct(cap_dir, folder / "run", cfg, progress=cb)
        finally:
            close()
        run_dir = folder / "run"
        metrics = read_json_object(run_dir / "metrics.json")
        ev = Evaluation.from_dict(metrics)
        typer.echo(format_table(ev, f"{region} demo: reconstructed vs ground truth"))
        if "support" in metrics:
            from strandcap.eval.support import SupportBound

            typer.echo("stage I " + SupportBound.from_dict(metrics["support"]).summary())
        if "doubling" in metrics:
            from strandcap.eval import Doubling

            typer.echo(Doubling.from_dict(metrics["doubling"]).summary())
        _print_summary(summary, run_dir)
        typer.echo(f"total {time.perf_counter() - t0:.0f} s")

    _guard(run)


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="A run folder written by reconstruct or demo.")],
    capture: Annotated[
        Path | None, typer.Option(help="Capture folder (default: the one in RUN/summary.json).")
    ] = None,
    views: Annotated[int, typer.Option(help="Camera views with a row of pictures.")] = 4,
):
    """(Re)write RUN/report.html: photographs next to strand renders, orientation maps, Gaussians
    before/after filtering, strands by direction and root status, UV roots, timings, metrics."""

    def run():
        from strandcap.report import ReportConfig, write_report

        if views < 1:
            raise StrandcapError(f"--views must be at least 1, got {views}")
        path = write_report(run_dir, capture, ReportConfig(views=views))
        typer.echo(f"report: {path}")

    _guard(run)


def _capture_orientation_evidence(cap, folder: Path, region: str):
    """Step II.0's input from a capture's ``orientation/`` maps (``strandcap orient``), or None
    when any view lacks one (stage II then keeps the Gaussians' own axes)."""
    from strandcap.stages.orientation import load_orientations
    from strandcap.stages.tracing import OrientationEvidence

    paths = [folder / f"{v.name}.npz" for v in cap.views]
    if not all(p.exists() for p in paths):
        return None
    maps = [load_orientations(p) for p in paths]
    log.info("stage II.0: directions from the %d orientation maps in %s", len(maps), folder)
    return OrientationEvidence.from_maps(cap, [(m.angle, m.confidence) for m in maps], region)


def _numbers(text: str) -> list[float]:
    """The numbers of ``"1, 2 3"``-style text; empty if any part is not a number."""
    try:
        return [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        return []


def _parse_patch(text: str):
    """``(x, y, z, radius)`` mm from ``'X Y Z R'`` or a name of ``NAMED_PATCHES``; None for
    ``'none'`` (the whole region)."""
    from strandcap.synth.capture import NAMED_PATCHES

    key = text.strip().lower()
    if key == "none":
        return None
    if key in NAMED_PATCHES:
        return NAMED_PATCHES[key]
    v = _numbers(text)
    if len(v) != 4 or not all(math.isfinite(x) for x in v) or v[3] <= 0:
        names = ", ".join(f"'{n}'" for n in NAMED_PATCHES)
        raise StrandcapError(
            f"--patch must be 'X Y Z R' in mm with R above 0, {names} or 'none', got {text!r}"
        )
    return tuple(v)


def _parse_crop(text: str):
    """``trace --crop``: ``("ball", (x, y, z, r))`` from ``'X Y Z R'``, or ``("labels", d)``
    from ``'labels D'``."""
    words = text.replace(",", " ").split()
    if words and words[0].lower() == "labels":
        v = _numbers(" ".join(words[1:])) if len(words) == 2 else []
        if len(v) != 1 or not math.isfinite(v[0]) or v[0] <= 0:
            raise StrandcapError(f"--crop 'labels D' needs one distance D in mm above 0, got {text!r}")
        return ("labels", v[0])
    v = _numbers(text)
    if len(v) != 4 or not all(math.isfinite(x) for x in v) or v[3] <= 0:
        raise StrandcapError(f"--crop must be 'X Y Z R' in mm with R above 0, or 'labels D', got {text!r}")
    return ("ball", tuple(v))


def _cropped(g, gaussians: Path, head, mesh: Path, region: str, spec):
    """``trace --crop``: the Gaussians of ``g`` inside the crop ``spec`` (:func:`_parse_crop`),
    or one sentence when none is."""
    import numpy as np

    from strandcap.core import HAIR_REGIONS
    from strandcap.geometry.hair_regions import face_hair_codes
    from strandcap.stages.grounding import GROUNDING_REGIONS
    from strandcap.stages.tracing.crop import ball_mask, near_region_mask, region_faces

    kind, value = spec
    if kind == "ball":
        keep = ball_mask(g.means, value[:3], value[3])
        where = f"within {value[3]:g} mm of ({value[0]:g}, {value[1]:g}, {value[2]:g})"
    else:
        regions = GROUNDING_REGIONS if region == "auto" else (region,)
        if not region_faces(head, regions).any():
            codes = {int(c) for c in np.unique(face_hair_codes(head)) if c}
            has = ", ".join(HAIR_REGIONS[c] for c in sorted(codes)) or "no hair region"
            raise StrandcapError(
                f"{mesh}: --crop labels needs faces labelled {' or '.join(regions)}; its labels name {has}"
            )
        keep = near_region_mask(g.means, head, regions, value)
        where = f"within {value:g} mm of the faces labelled {' or '.join(regions)}"
    if not keep.any():
        raise StrandcapError(f"{gaussians}: no Gaussian lies {where} (--crop)")
    log.info("crop: %d of %d Gaussians lie %s", int(keep.sum()), len(g), where)
    return g.subset(keep)


def _parse_vector(text: str, what: str):
    v = _numbers(text)
    if len(v) != 3 or not all(map(lambda x: x == x and abs(x) != float("inf"), v)) or not any(v):
        raise StrandcapError(f"{what} must be three numbers like 0,-1,0, got {text!r}")
    return tuple(v)


@app.command(name="trace")
def trace_cmd(
    gaussians: Annotated[Path, typer.Argument(help="Stage I Gaussians: 3DGS .ply or .npz.")],
    mesh: Annotated[Path, typer.Option(help="Head mesh file (.obj/.ply/.usd), or a capture folder.")],
    out: Annotated[Path, typer.Option("--out", help="Strands to write (.usdc .usda .hair .npz ...).")],
    region: Annotated[
        str,
        typer.Option(
            help="eyelash, eyebrow, mustache, stubble, beard, or auto: each region of the mesh's "
            "labels traced and grounded with its own preset (a full-face capture)."
        ),
    ] = "beard",
    unit: Annotated[
        str, typer.Option(help="Unit of the Gaussians and mesh files (mm per unit or m/cm/mm).")
    ] = "mm",
    gravity: Annotated[
        str | None,
        typer.Option(help="Gravity in the mesh frame, e.g. 0,-1,0 (default: the capture's, else -Y)."),
    ] = None,
    ground: Annotated[
        bool, typer.Option(help="Run stage III (grounding); off leaves raw traced strands.")
    ] = True,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Override a stage II or III field by its path in the OUT.json record, e.g. --set "
            "tracing.trace.cylinder_mm=0.2 --set grounding.beard.use_gravity=false (repeatable).",
        ),
    ] = None,
    preview: Annotated[
        Path | None,
        typer.Option(
            help="Also write a picture of the strands over the mesh (.png or .jpg): three views "
            "by direction and one by region or root status."
        ),
    ] = None,
    crop: Annotated[
        str | None,
        typer.Option(
            help="Trace only part of the Gaussians: 'X Y Z R' keeps those within R mm of (X, Y, Z) "
            "in the mesh's frame and mm; 'labels D' those within D mm of the faces the mesh labels "
            "with --region (any hair region with --region auto)."
        ),
    ] = None,
    drop_invalid: Annotated[bool, typer.Option(help=DROP_INVALID_HELP)] = False,
    adapt_tracing: Annotated[
        bool | None,
        typer.Option(
            "--adapt-tracing/--no-adapt-tracing",
            help="Scale stage II's parameters with the pixel footprint at the hair, as reconstruct "
            "does: measured from the cameras of a capture folder given as --mesh, or given by "
            "--footprint-mm (default: on where there is one, unless --set sets a tracing field).",
        ),
    ] = None,
    footprint_mm: Annotated[
        float | None,
        typer.Option(
            help="Pixel footprint at the hair, mm per pixel, of the images the Gaussians were "
            "fitted to (e.g. depth / focal length in pixels), for Gaussians from a capture "
            "strandcap has no cameras for; overrides what a capture folder's cameras give."
        ),
    ] = None,
):
    """Stages II+III: trace strands from Gaussians and ground them on the head mesh."""
    import dataclasses
    import json

    def run():
        import numpy as np

        from strandcap.core.conventions import parse_unit_mm
        from strandcap.geometry import MeshQuery
        from strandcap.io import registry
        from strandcap.io.atomic import write_text_atomic
        from strandcap.logging_utils import progress
        from strandcap.resources import MemoryLimitError
        from strandcap.stages.grounding import GROUNDING_REGIONS
        from strandcap.stages.grounding import ground as ground_strands
        from strandcap.stages.tracing import (
            TRACE_STEPS,
            smooth_after_grounding,
            trace_gaussians,
        )

        if region != "auto" and region not in GROUNDING_REGIONS:
            raise StrandcapError(
                f"unknown region {region!r}; use auto or one of {', '.join(GROUNDING_REGIONS)}"
            )
        if out.exists() and not overwrite:
            raise StrandcapError(f"{out}: already exists (pass --overwrite to replace it)")
        wfmt = registry.format_for(out, "strands", "write")
        if not out.parent.is_dir():
            raise StrandcapError(f"{out.parent}: output folder does not exist")
        if preview is not None:
            _check_picture_path(preview, overwrite)
        unit_mm = parse_unit_mm(unit)
        g_vec = _parse_vector(gravity, "--gravity") if gravity else None
        crop_spec = _parse_crop(crop) if crop is not None else None
        # the cheap checks first: a wrong Gaussians path or --set fails before the mesh is read
        rfmt = registry.format_for(gaussians, "gaussians", "read")
        registry.require_file(gaussians)
        tcfg, gcfg = _trace_config(region, set_ or ())
        if footprint_mm is not None and not (np.isfinite(footprint_mm) and footprint_mm > 0):
            raise StrandcapError(f"--footprint-mm {footprint_mm}: must be a positive number of mm per pixel")
        if adapt_tracing and not mesh.is_dir() and footprint_mm is None:
            raise StrandcapError(
                f"{mesh}: --adapt-tracing needs a capture folder as --mesh (its cameras give the "
                "pixel footprint) or --footprint-mm"
            )
        # as reconstruct: tracing values set by hand stay as set unless asked otherwise
        adapt = adapt_tracing if adapt_tracing is not None else not _sets_tracing(set_ or ())
        evidence = None
        if mesh.is_dir():
            from strandcap.io import CaptureOptions, load_capture

            cap = load_capture(mesh, CaptureOptions(unit_mm=unit))
            head = cap.mesh
            g_vec = g_vec or tuple(cap.gravity)
            evidence = _capture_orientation_evidence(cap, mesh / "orientation", region)
        else:
            head = registry.read_mesh(mesh, unit_mm=unit_mm)
        g_vec = g_vec or (0.0, -1.0, 0.0)
        if ground and not head.has_uvs:
            log.warning(
                "%s has no UV coordinates: the roots get their mesh face and barycentric "
                "coordinates, but root_uv is NaN (give a mesh with UVs for UV-addressed roots)",
                mesh,
            )
        if region == "auto" and (head.face_regions is None or not head.region_names):
            raise StrandcapError(f"{mesh}: --region auto needs a head mesh with region labels")
        g = registry.guarded_read(gaussians, rfmt.reader, **_with_unit(rfmt.reader, unit_mm, drop_invalid))
        if len(g) == 0:
            raise StrandcapError(f"{gaussians}: holds no Gaussians")
        read_count = len(g)
        if crop_spec is not None:
            g = _cropped(g, gaussians, head, mesh, region, crop_spec)
        footprint = float("nan") if footprint_mm is None else float(footprint_mm)
        if mesh.is_dir() and footprint_mm is None:
            from strandcap.stages.tracing import footprint_mm_per_px

            footprint = footprint_mm_per_px(g, cap.cameras)
        if adapt and np.isfinite(footprint):
            from strandcap.pipeline import stage_two_tracing

            tcfg = stage_two_tracing(tcfg, footprint)
            log.info("stage II parameters for the %.3f mm pixel footprint", footprint)
        steps = list(TRACE_STEPS) + (["ground", "smooth"] if ground else ["smooth"])
        timings = {}
        t0 = time.perf_counter()
        with progress(total=len(steps), desc="stage II+III", unit="step", delay=0.0) as bar:

            def on_step(name, seconds, summary):
                timings[name] = round(seconds, 3)
                bar.set_postfix_str(f"{name}: {summary}")
                bar.update(1)

            query = MeshQuery(head)
            if evidence is not None:
                evidence.mesh_depths = [query.depth_map(cap.cameras, i) for i in range(len(cap.views))]
            try:
                s = trace_gaussians(
                    g,
                    head,
                    tcfg,
                    query,
                    on_step,
                    evidence=evidence,
                    on_progress=lambda name, text: bar.set_postfix_str(f"{name}: {text}"),
                )
            except MemoryLimitError as e:
                raise StrandcapError(f"{gaussians}: {e}") from None
            if ground:
                t = time.perf_counter()
                s = ground_strands(s, head, g_vec, gcfg, query)
                on_step("ground", time.perf_counter() - t, f"{int(s.grounded.sum())} of {s.n_strands} rooted")
            s = smooth_after_grounding(s, tcfg, on_step)
        if s.n_strands == 0:
            why = _why_no_strands(gaussians, g, head, query, unit_mm, tcfg.with_presets().filter)
            raise StrandcapError(why)
        picture = None
        if preview is not None:  # drawn before anything is written: no partial output
            from strandcap.report import groom_preview

            t = time.perf_counter()
            picture = groom_preview(s, head, up=-np.asarray(g_vec, np.float64), query=query)
            log.info("preview drawn in %.1f s", time.perf_counter() - t)
        opts = {"mesh": head} if "mesh" in inspect.signature(wfmt.writer).parameters else {}
        wfmt.writer(s, out, **opts)
        record = {
            "input": str(gaussians),
            "mesh": str(mesh),
            "gravity": list(g_vec),
            "unit_mm": unit_mm,
            "tracing": dataclasses.asdict(tcfg.with_presets()),
            "trace_preset": dataclasses.asdict(tcfg.trace_config())
            if tcfg.region != "auto"
            else {r: dataclasses.asdict(c.trace_config()) for r, c in tcfg.presets_by_region().items()},
            "grounding": dataclasses.asdict(gcfg) if ground else None,
            "gaussians": len(g),
            "gaussians_read": read_count,
            "drop_invalid": drop_invalid,
            "crop": crop,
            "footprint_mm_per_px": round(footprint, 4) if np.isfinite(footprint) else None,
            "adapt_tracing": bool(adapt and np.isfinite(footprint)),
            "strands": s.n_strands,
            "grounded": int(np.sum(s.grounded)),
            "timings_s": timings,
            "total_s": round(time.perf_counter() - t0, 3),
        }
        if picture is not None:
            from strandcap.io.images import write_image

            write_image(preview, picture)
            record["preview"] = str(preview)
        write_text_atomic(out.with_name(out.name + ".json"), json.dumps(record, indent=1))
        log.info(
            "wrote %s: %s in %.1f s (%s)%s",
            out,
            s,
            record["total_s"],
            ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()),
            f"; picture {preview}" if picture is not None else "",
        )

    _guard(run)


@dataclasses.dataclass
class TraceCommandConfig:
    """What ``strandcap trace`` runs, as ``--set`` addresses it.

    Attributes:
        tracing: stage II (the region's presets where a group is None).
        grounding: stage III.
    """

    tracing: object
    grounding: object


def _sets_tracing(sets) -> bool:
    """Whether any ``--set`` sets a stage II field (``tracing.``): then the footprint adaptation
    is off unless asked for, so that values set by hand stay as set."""
    return any(x.strip().startswith("tracing.") for x in sets)


def _trace_config(region: str, sets) -> tuple:
    """Stage II and III configurations for ``trace``: the region's, with ``--set`` applied and
    checked before any work (one sentence on a bad path or value)."""
    from strandcap.config_checks import require_no_problems, tracing_in_force
    from strandcap.config_overrides import apply_overrides
    from strandcap.stages.grounding import GroundingConfig
    from strandcap.stages.tracing import TracingConfig

    tracing = TracingConfig(region=region)
    cfg = apply_overrides(TraceCommandConfig(tracing, GroundingConfig(region=region)), sets)
    tcfg = tracing_in_force(cfg.tracing)
    require_no_problems([*tcfg.problems(), *cfg.grounding.problems()])
    return tcfg, cfg.grounding


@app.command(name="eval")
def eval_cmd(
    pred: Annotated[Path, typer.Argument(help="Predicted strands (any strand format).")],
    gt: Annotated[Path, typer.Argument(help="Ground-truth strands.")],
    region: Annotated[
        str,
        typer.Option(
            help="Threshold preset: eyebrow, eyelash, mustache, stubble, beard; or auto: a table "
            "per region of a full-face groom (the strands' own regions; beard, mustache and "
            "stubble score one another)."
        ),
    ] = "beard",
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the scores as JSON here.")] = None,
    explain: Annotated[
        bool,
        typer.Option(
            "--explain",
            help="Also show where SC is lost: each GT strand's stretches its best strand misses, "
            "at the root, the tip or inside, and whether another strand traces them, only "
            "neighbouring strands pass, or nothing.",
        ),
    ] = False,
    doubling_share: Annotated[
        bool,
        typer.Option(
            "--doubling",
            help="Also give the share of the GT length traced for its own hair by one or more "
            "strands, and by two or more (strandcap.eval.doubling): a hair drawn twice, which "
            "neither F1 nor SC sees.",
        ),
    ] = False,
    gaussians: Annotated[
        Path | None,
        typer.Option(
            help="Stage I's Gaussians (.ply): also give the support bound, the scores of the "
            "ground truth cut to where these Gaussians are (after stage II's filtering): the most "
            "a stage II that bridges every gap and extends nothing reaches from them.",
        ),
    ] = None,
    mesh: Annotated[
        Path | None,
        typer.Option(
            help="Head mesh: for --gaussians, Gaussians inside it are left out, as stage II does; "
            "--preview draws over it."
        ),
    ] = None,
    preview: Annotated[
        Path | None,
        typer.Option(
            help="Also write a picture (.png or .jpg; needs --mesh) of where SC is lost at the "
            "loosest threshold (with --region auto, each region's): the ground truth coloured "
            "point by point (covered; lost to another strand, near only neighbours, or with "
            "nothing near) from three views, and the predicted strands."
        ),
    ] = None,
    support_mm: Annotated[
        float,
        typer.Option(
            help="For --gaussians: a needle within this many mm of the hair supports it. Stage I "
            "cannot place needles finer than its pixels: use the pixel footprint where it is "
            "coarser (reconstruct does)."
        ),
    ] = 0.08,
):
    """Score predicted strands against ground truth: precision, recall, F1, SC, root accuracy."""

    def run():
        import json

        from strandcap.eval import THRESHOLDS, evaluate, format_table
        from strandcap.io import read_strands
        from strandcap.io.atomic import write_text_atomic

        if region not in THRESHOLDS and region != "auto":
            raise StrandcapError(
                f"unknown region {region!r}; expected auto or one of {', '.join(THRESHOLDS)}"
            )
        if not support_mm > 0:
            raise StrandcapError(f"--support-mm must be positive, got {support_mm}")
        if region == "auto" and (explain or doubling_share or gaussians is not None):
            raise StrandcapError(
                "--explain, --doubling and --gaussians score one region: give it with --region"
            )
        if preview is not None:
            if mesh is None:
                raise StrandcapError("--preview draws the strands over the head mesh: give it with --mesh")
            _check_picture_path(preview, overwrite=True)
        p, g = read_strands(pred), read_strands(gt)
        t = time.perf_counter()
        if region == "auto":
            from strandcap.eval import evaluate_by_region

            by_region = evaluate_by_region(p, g)
            for name, ev in by_region.items():
                typer.echo(format_table(ev, f"{pred} vs {gt}: {name}"))
            typer.echo(f"({time.perf_counter() - t:.1f} s)")
            record = {"regions": {name: ev.to_dict() for name, ev in by_region.items()}}
            if preview is not None:
                _loss_picture(p, g, mesh, None, preview, record)
            if json_out:
                write_text_atomic(json_out, json.dumps(record, indent=1))
            return
        ev = evaluate(p, g, region=region)
        typer.echo(format_table(ev, f"{pred} vs {gt} ({region}, {time.perf_counter() - t:.1f} s)"))
        record = ev.to_dict()
        if explain:
            from strandcap.eval import format_breakdown, sc_breakdown

            rows = sc_breakdown(p, g, region=region)
            typer.echo("")
            typer.echo(format_breakdown(rows))
            record["sc_breakdown"] = [r.to_dict() for r in rows]
        if doubling_share:
            from strandcap.eval import doubling

            dbl = doubling(p, g)
            typer.echo(dbl.summary())
            record["doubling"] = dbl.to_dict()
        if gaussians is not None:
            from strandcap.io import read_gaussians
            from strandcap.pipeline import stage_one_support

            q = None
            if mesh is not None:
                from strandcap.geometry import MeshQuery
                from strandcap.io import read_mesh

                q = MeshQuery(read_mesh(mesh))
            b = stage_one_support(read_gaussians(gaussians), g, region, q, radius_mm=support_mm)
            typer.echo("")
            typer.echo(format_table(b.bound, f"support bound: {gt} cut to where {gaussians}'s Gaussians are"))
            typer.echo(b.summary())
            record["support"] = b.to_dict()
        if preview is not None:
            _loss_picture(p, g, mesh, THRESHOLDS[region][-1], preview, record)
        if json_out:
            write_text_atomic(json_out, json.dumps(record, indent=1))

    _guard(run)


class _Many(StrandcapError):
    def __init__(self, problems):
        self.problems = problems
        super().__init__(f"{len(problems)} problems found")


def _guard(fn) -> None:
    """Run a command body; bad input becomes one sentence on stderr and exit code 1."""
    try:
        fn()
    except _Many as exc:
        for p in exc.problems:
            typer.echo(f"error: {p}", err=True)
        typer.echo(f"{len(exc.problems)} problems found.", err=True)
        raise typer.Exit(1) from None
    except StrandcapError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        raise typer.Exit(130) from None
    except BrokenPipeError:
        # the reader of our stdout went away (`strandcap info F | head`): stop quietly, as
        # shell tools do, and keep Python from reporting the failed flush at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise typer.Exit(141) from None
    except Exception as exc:
        if _DEBUG["on"]:
            raise
        typer.echo(
            f"error: unexpected {type(exc).__name__}: {exc} (rerun with --debug for details)", err=True
        )
        raise typer.Exit(2) from None


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
