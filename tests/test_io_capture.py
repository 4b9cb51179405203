"""Capture folders: native, NeRF transforms.json, COLMAP text/binary; validation; conventions."""

import json
import shutil
import struct

import numpy as np
import pytest
from helpers import write_native_capture

from strandcap.core import CaptureError
from strandcap.core.conventions import GL_TO_CV
from strandcap.io import load_capture, read_image, validate_capture, write_capture, write_image
from strandcap.io.camera_records import ViewRecord
from strandcap.io.colmap import write_colmap_text
from strandcap.io.nerf import write_transforms

KNOWN_POINT = np.array([12.0, -7.0, 30.0])  # mm, world


def expected_pixels(cams):
    return cams.project(KNOWN_POINT[None])[0][:, 0]


def test_native_capture_loads_in_mm(tmp_path):
    cams = write_native_capture(tmp_path / "cap", unit_mm=10.0)  # stored in cm
    cap = load_capture(tmp_path / "cap")
    assert len(cap) == 4 and cap.regions == ("eyebrow",) and cap.unit_mm == 10.0
    np.testing.assert_allclose(cap.cameras.viewmats, cams.viewmats, atol=1e-9)
    # mesh radius 100 mm after conversion from cm
    np.testing.assert_allclose(np.linalg.norm(cap.mesh.vertices, axis=1).max(), 100.0, rtol=1e-5)
    assert cap.views[0].image.shape == (48, 64, 3) and cap.views[0].mattes["eyebrow"].max() == 1.0
    np.testing.assert_allclose(cap.gravity, [0, -1, 0])


def test_write_capture_round_trip(tmp_path):
    write_native_capture(tmp_path / "a")
    cap = load_capture(tmp_path / "a")
    write_capture(cap, tmp_path / "b")
    cap2 = load_capture(tmp_path / "b")
    assert cap2.cameras.allclose(cap.cameras)
    assert cap2.mesh.allclose(cap.mesh, atol=1e-4)
    np.testing.assert_allclose(cap2.views[1].image, cap.views[1].image, atol=1 / 255)
    with pytest.raises(Exception, match="already exists"):
        write_capture(cap, tmp_path / "b")


def _records_from(cap):
    return [
        ViewRecord(
            v.name,
            str(tmp),
            cap.cameras.Ks[i],
            cap.cameras.viewmats[i],
            int(cap.cameras.widths[i]),
            int(cap.cameras.heights[i]),
        )
        for i, (v, tmp) in enumerate((v, v.image_path) for v in cap.views)
    ]


def make_nerf(tmp_path, unit_mm=1000.0):
    """The same rig as a NeRF folder in metres (no unit in the file)."""
    write_native_capture(tmp_path / "native")
    cap = load_capture(tmp_path / "native")
    root = tmp_path / "nerf"
    shutil.copytree(tmp_path / "native" / "images", root / "images")
    shutil.copytree(tmp_path / "native" / "mattes", root / "mattes")
    (root / "head.obj").write_text((tmp_path / "native" / "head.obj").read_text())
    recs = _records_from(cap)
    for r in recs:
        r.image_path = str(root / "images" / f"{r.name}.png")
    write_transforms(root / "transforms.json", recs, unit_mm=unit_mm)
    return cap, root


def test_all_three_camera_loaders_project_a_known_point_to_the_same_pixel(tmp_path):
    cap, nerf_root = make_nerf(tmp_path)
    want = expected_pixels(cap.cameras)
    # NeRF: metres in the file, mesh in mm
    nerf = load_capture(nerf_root, unit_mm="m", mesh_unit_mm=1.0)
    np.testing.assert_allclose(expected_pixels(nerf.cameras), want, atol=1e-6)
    # COLMAP text and binary
    for binary in (False, True):
        root = tmp_path / f"colmap{int(binary)}"
        shutil.copytree(nerf_root / "images", root / "images")
        shutil.copytree(nerf_root / "mattes", root / "mattes")
        (root / "head.obj").write_text((nerf_root / "head.obj").read_text())
        (root / "sparse" / "0").mkdir(parents=True)
        recs = _records_from(cap)
        for r in recs:
            r.viewmat = r.viewmat.copy()
            r.viewmat[:3, 3] /= 1000.0
        write_colmap_text(root / "sparse" / "0", recs)
        if binary:
            _text_to_binary(root / "sparse" / "0")
        col = load_capture(root, unit_mm=1000.0, mesh_unit_mm=1.0)
        np.testing.assert_allclose(expected_pixels(col.cameras), want, atol=1e-6)
        assert [v.name for v in col.views] == [v.name for v in cap.views]


def test_nerf_c2w_opengl_converts_to_opencv(tmp_path):
    # a camera at (0, 0, 5) looking down -z in OpenGL: the world origin is straight ahead (z > 0)
    c2w = np.eye(4)
    c2w[2, 3] = 5.0
    root = tmp_path / "n"
    root.mkdir()
    write_image(root / "a.png", np.zeros((10, 20, 3)))
    (root / "transforms.json").write_text(
        json.dumps(
            {
                "camera_angle_x": 2 * np.arctan(10 / 20),
                "frames": [{"file_path": "a", "transform_matrix": c2w.tolist()}],
            }
        )
    )
    from strandcap.io.nerf import read_transforms

    (r,) = read_transforms(root / "transforms.json")
    assert (r.width, r.height) == (20, 10) and r.K[0, 0] == pytest.approx(20.0)
    np.testing.assert_allclose(r.viewmat, np.linalg.inv(c2w @ GL_TO_CV))
    p = r.viewmat @ [0, 1, 0, 1]  # world +y (up) is image -y (up) in OpenCV
    assert p[2] == pytest.approx(5.0) and p[1] < 0


def _text_to_binary(folder):
    cams = [ln.split() for ln in open(folder / "cameras.txt") if ln[0] != "#"]
    with open(folder / "cameras.bin", "wb") as f:
        f.write(struct.pack("<Q", len(cams)))
        for c in cams:
            model = {"PINHOLE": 1, "OPENCV": 4}[c[1]]
            f.write(struct.pack("<iiQQ", int(c[0]), model, int(c[2]), int(c[3])))
            f.write(struct.pack(f"<{len(c) - 4}d", *map(float, c[4:])))
    imgs = [ln.split() for ln in open(folder / "images.txt") if ln.strip() and ln[0] != "#"]
    with open(folder / "images.bin", "wb") as f:
        f.write(struct.pack("<Q", len(imgs)))
        for t in imgs:
            f.write(struct.pack("<i7di", int(t[0]), *map(float, t[1:8]), int(t[8])))
            f.write(t[9].encode() + b"\0")
            f.write(struct.pack("<Q", 1) + struct.pack("<ddq", 1.0, 2.0, -1))
    (folder / "cameras.txt").unlink()
    (folder / "images.txt").unlink()


def test_colmap_opencv_distortion_is_undistorted_on_load(tmp_path):
    cap, nerf_root = make_nerf(tmp_path)
    root = tmp_path / "dist"
    (root / "sparse" / "0").mkdir(parents=True)
    (root / "images").mkdir()
    (root / "head.obj").write_text((nerf_root / "head.obj").read_text())
    shutil.copytree(nerf_root / "mattes", root / "mattes")
    recs = _records_from(cap)
    dist = np.array([-0.8, 0.3, 0.002, -0.002])
    # a checkerboard distorted with OpenCV's model must come back straight
    import cv2

    h, w = 48, 64
    yy, xx = np.mgrid[0:h, 0:w]
    board = (0.5 + 0.5 * np.sin(2 * np.pi * xx / 12) * np.sin(2 * np.pi * yy / 12)).astype(np.float32)
    K = recs[0].K
    k_cv = K.copy()
    k_cv[:2, 2] -= 0.5
    # distort: for each distorted pixel, sample the undistorted board at its undistorted position
    pts = np.stack([xx.ravel(), yy.ravel()], 1).astype(np.float64)[:, None]
    und = cv2.undistortPoints(pts, k_cv, dist, P=k_cv).reshape(h, w, 2).astype(np.float32)
    distorted = cv2.remap(board, und[..., 0], und[..., 1], cv2.INTER_LINEAR)
    for r in recs:
        r.dist = dist
        r.viewmat = r.viewmat.copy()
        write_image(root / "images" / f"{r.name}.png", np.repeat(distorted[..., None], 3, 2), bits=16)
        r.image_path = str(root / "images" / f"{r.name}.png")
    write_colmap_text(root / "sparse" / "0", recs)
    col = load_capture(root, unit_mm=1.0)
    got = col.views[0].image[..., 0]
    inner = (slice(2, -2), slice(2, -2))
    err_undistorted = np.abs(got - board)[inner].mean()
    err_raw = np.abs(distorted - board)[inner].mean()
    assert err_undistorted < 0.03 and err_raw > 0.1, (err_undistorted, err_raw)


def test_colmap_unsupported_model_is_refused(tmp_path):
    root = tmp_path / "c"
    (root / "sparse" / "0").mkdir(parents=True)
    (root / "sparse" / "0" / "cameras.txt").write_text("1 OPENCV_FISHEYE 64 48 50 50 32 24 0 0 0 0\n")
    (root / "sparse" / "0" / "images.txt").write_text("1 1 0 0 0 0 0 0 1 a.png\n\n")
    problems, _ = validate_capture(root, unit_mm=1)
    assert any("OPENCV_FISHEYE" in p and "undistort" in p for p in problems)


# ------------------------------------------------------------------ validation: every problem
def broken(tmp_path, name, edit):
    root = tmp_path / name
    write_native_capture(root)
    meta = json.loads((root / "capture.json").read_text())
    edit(root, meta)
    (root / "capture.json").write_text(json.dumps(meta))
    return root


def _drop_unit(root, m):
    del m["unit_mm"]


def _bad_unit(root, m):
    m["unit_mm"] = "furlong"


def _missing_image(root, m):
    (root / "images" / "cam01.png").unlink()


def _corrupt_image(root, m):
    (root / "images" / "cam02.png").write_bytes(b"\x89PNG garbage")


def _wrong_size(root, m):
    write_image(root / "images" / "cam00.png", np.zeros((10, 10, 3)))


def _empty_mattes(root, m):
    for p in (root / "mattes" / "eyebrow").iterdir():
        write_image(p, np.zeros((48, 64)))


def _out_of_range_matte(root, m):
    import cv2

    p = root / "mattes" / "eyebrow" / "cam00.tiff"
    cv2.imwrite(str(p), np.full((48, 64), 2.0, np.float32))
    m["views"][0]["mattes"] = {"eyebrow": "mattes/eyebrow/cam00.tiff"}


def _nan_camera(root, m):
    m["views"][0]["viewmat"][0][3] = float("nan")


def _degenerate_camera(root, m):
    m["views"][1]["viewmat"][0][0] = 3.0


def _blind_camera(root, m):
    vm = np.asarray(m["views"][2]["viewmat"])
    m["views"][2]["viewmat"] = (np.diag([-1.0, 1, -1, 1]) @ vm).tolist()  # same centre, turned away


def _mesh_no_uv(root, m):
    text = [ln for ln in (root / "head.obj").read_text().splitlines() if not ln.startswith("vt")]
    (root / "head.obj").write_text(
        "\n".join(" ".join(t.split("/")[0] for t in ln.split()) if ln.startswith("f") else ln for ln in text)
    )


def _mesh_nan(root, m):
    text = (root / "head.obj").read_text().replace("v 0 100 0", "v nan 100 0", 1)
    (root / "head.obj").write_text(text)


def _no_matte_for_region(root, m):
    m["regions"] = ["beard"]


def _unknown_region(root, m):
    m["regions"] = ["scalp"]


def _missing_mesh(root, m):
    (root / "head.obj").unlink()


def _bad_json(root, m):
    m["__break__"] = True


def _pp_outside(root, m):
    m["views"][3]["K"][0][2] = 500.0


CASES = {
    "no unit": (_drop_unit, "unit is unknown"),
    "bad unit": (_bad_unit, "unknown unit"),
    "missing image": (_missing_image, "image file not found"),
    "corrupt image": (_corrupt_image, "cannot be decoded"),
    "wrong size": (_wrong_size, "10x10 but its camera says 64x48"),
    "empty mattes": (_empty_mattes, "is empty"),
    "matte range": (_out_of_range_matte, "outside [0, 1]"),
    "nan camera": (_nan_camera, "NaN or inf"),
    "degenerate camera": (_degenerate_camera, "not orthonormal"),
    "blind camera": (_blind_camera, "does not see the head mesh"),
    "mesh without uv": (_mesh_no_uv, "has no UVs"),
    "mesh nan": (_mesh_nan, "non-finite"),
    "region without matte": (_no_matte_for_region, "no matte for view"),
    "unknown region": (_unknown_region, "unknown region"),
    "missing mesh": (_missing_mesh, "head mesh not found"),
    "principal point": (_pp_outside, "principal point"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_broken_capture_is_reported(tmp_path, case):
    edit, msg = CASES[case]
    root = broken(tmp_path, case.replace(" ", "_"), edit)
    problems, _ = validate_capture(root)
    assert any(msg in p for p in problems), problems
    with pytest.raises(CaptureError) as e:
        load_capture(root)
    assert "\n" not in str(e.value)


def test_validation_reports_every_problem_at_once(tmp_path):
    def many(root, m):
        _missing_image(root, m)
        _degenerate_camera(root, m)
        _mesh_no_uv(root, m)

    problems, _ = validate_capture(broken(tmp_path, "many", many))
    assert len(problems) >= 3
    assert any("not found" in p for p in problems) and any("UVs" in p for p in problems)
    assert any("orthonormal" in p for p in problems)


def test_not_a_capture(tmp_path):
    problems, _ = validate_capture(tmp_path)
    assert "holds no capture.json" in problems[0]
    (tmp_path / "capture.json").write_text("{ not json")
    problems, _ = validate_capture(tmp_path)
    assert "not valid JSON" in problems[0]


def test_images_are_float_rgb_in_unit_range(tmp_path):
    import cv2

    img = np.zeros((4, 5, 3), np.uint16)
    img[..., 2] = 65535  # OpenCV stores BGR: this is red
    cv2.imwrite(str(tmp_path / "r.png"), img)
    got = read_image(tmp_path / "r.png")
    assert got.dtype == np.float32 and got.shape == (4, 5, 3)
    np.testing.assert_allclose(got[0, 0], [1, 0, 0])
