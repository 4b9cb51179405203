import numpy as np
import pytest

from strandcap.core import Cameras, GaussianSet, HeadMesh
from strandcap.core.cameras import look_at
from strandcap.core.gaussians import matrix_to_quat, quat_to_matrix


def test_wxyz_quaternion_rotates_as_expected():
    # 90 degrees about +z: (w, x, y, z) = (cos 45, 0, 0, sin 45) maps x -> y
    q = np.array([[np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]])
    r = quat_to_matrix(q)[0]
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    rng = np.random.default_rng(0)
    qs = rng.normal(size=(100, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    qs *= np.sign(qs[:, :1])
    np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(qs)), qs, atol=1e-9)


def test_gaussian_set_activations_and_principal_axis():
    q = np.array([[np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]])  # local x -> world y
    g = GaussianSet.from_activated([[0, 0, 0]], [[2.0, 0.1, 0.1]], q * 3, [0.8], colors=[[0.2, 0.4, 0.6]])
    np.testing.assert_allclose(g.scales, [[2.0, 0.1, 0.1]], rtol=1e-6)
    np.testing.assert_allclose(g.opacities, [0.8], rtol=1e-6)
    np.testing.assert_allclose(g.colors, [[0.2, 0.4, 0.6]], atol=1e-6)
    np.testing.assert_allclose(np.abs(g.principal_axes()), [[0, 1, 0]], atol=1e-6)
    np.testing.assert_allclose(g.covariances()[0], np.diag([0.01, 4.0, 0.01]), atol=1e-5)
    assert g.sh_degree == 0 and len(g.subset([0, 0])) == 2


def test_gaussian_set_validation():
    z = np.zeros
    with pytest.raises(ValueError, match="zero-length"):
        GaussianSet(z((1, 3)), z((1, 3)), z((1, 4)), z(1))
    with pytest.raises(ValueError, match="rows"):
        GaussianSet(z((2, 3)), z((1, 3)), np.ones((2, 4)), z(2))
    with pytest.raises(ValueError, match=r"\(deg\+1\)\^2"):
        GaussianSet(z((1, 3)), z((1, 3)), np.ones((1, 4)), z(1), z((1, 2, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        GaussianSet([[np.nan, 0, 0]], z((1, 3)), np.ones((1, 4)), z(1))


def test_opencv_projection_of_known_points():
    # camera at the origin looking down +z: a point on the axis lands on the principal point,
    # and +x / +y in camera space go right / down in the image.
    K = np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])
    cams = Cameras(np.eye(4)[None], K[None], [64], [48])
    pix, z = cams.project(np.array([[0, 0, 10.0], [1, 0, 10.0], [0, 1, 10.0], [0, 0, -1.0]]), 0)
    np.testing.assert_allclose(pix[:3], [[32, 24], [42, 24], [32, 34]])
    np.testing.assert_allclose(z[:3], [10, 10, 10])
    assert np.isnan(pix[3]).all()
    back = cams.unproject(pix[:3], z[:3], 0)
    np.testing.assert_allclose(back, [[0, 0, 10], [1, 0, 10], [0, 1, 10]], atol=1e-9)


def test_rays_through_pixel_centres():
    vm = look_at([0, 0, -50], [0, 0, 0])
    cams = Cameras(vm[None], np.array([[[10.0, 0, 2], [0, 10.0, 2], [0, 0, 1]]]), [4], [4])
    o, d, zpu = cams.rays(0)
    assert o.shape == (16, 3)
    np.testing.assert_allclose(o[0], [0, 0, -50])
    # every ray hits the plane z = 0 at the pixel's unprojection
    hit = o + d * (50 / d[:, 2:3])
    pix, _ = cams.project(hit, 0)
    jj, ii = np.mgrid[0:4, 0:4]
    np.testing.assert_allclose(pix, np.stack([ii.ravel() + 0.5, jj.ravel() + 0.5], 1), atol=1e-9)
    np.testing.assert_allclose(zpu, d[:, 2], atol=1e-12)


@pytest.mark.parametrize(
    "bad, msg",
    [
        ("rot", "orthonormal"),
        ("fx", "fx > 0"),
        ("size", "positive"),
        ("nan", "non-finite"),
    ],
)
def test_cameras_reject_degenerate(bad, msg):
    vm = np.eye(4)[None].copy()
    K = np.array([[[10.0, 0, 2], [0, 10.0, 2], [0, 0, 1]]])
    w = [4]
    if bad == "rot":
        vm[0, 0, 0] = 2
    elif bad == "fx":
        K[0, 0, 0] = 0
    elif bad == "size":
        w = [0]
    else:
        vm[0, 0, 3] = np.nan
    with pytest.raises(ValueError, match=msg):
        Cameras(vm, K, w, [4])


def test_head_mesh_interpolation_and_validation():
    m = HeadMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], [[0, 0], [1, 0], [0, 1]], [[0, 1, 2]])
    np.testing.assert_allclose(m.face_normals(), [[0, 0, 1]])
    np.testing.assert_allclose(m.uv_at([0], [[0.2, 0.3, 0.5]]), [[0.3, 0.5]])
    np.testing.assert_allclose(m.point_at([0], [[0.2, 0.3, 0.5]]), [[0.3, 0.5, 0]])
    np.testing.assert_allclose(m.vertex_normals, np.tile([0, 0, 1], (3, 1)))
    with pytest.raises(ValueError, match="outside"):
        HeadMesh([[0, 0, 0]], [[0, 1, 2]])
    with pytest.raises(ValueError, match="both"):
        HeadMesh(np.eye(3), [[0, 1, 2]], uvs=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        HeadMesh([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
