"""The depth-gated rasterizer: the numba fast path against the torch reference (forward and
every gradient), finite differences, and the gate's closed-form cases."""

import numpy as np
import pytest
import torch

from strandcap.render.rasterize import rasterize

W, H = 40, 32
K = torch.tensor([[50.0, 0.0, W / 2], [0.0, 50.0, H / 2], [0.0, 0.0, 1.0]], dtype=torch.float64)
VIEW = torch.eye(4, dtype=torch.float64)


def scene(n=60, c=3, seed=0, needles=False):
    g = torch.Generator().manual_seed(seed)
    means = torch.cat(
        [(torch.rand(n, 2, generator=g) - 0.5) * 30, 60 + 20 * torch.rand(n, 1, generator=g)], 1
    )
    quats = torch.randn(n, 4, generator=g)
    log_scales = torch.log(0.3 + 1.5 * torch.rand(n, 3, generator=g))
    if needles:  # hair-like: long along one axis, thin across, at every angle
        log_scales = torch.log(
            torch.cat([1.0 + 2.0 * torch.rand(n, 1, generator=g), torch.full((n, 2), 0.03)], 1)
        )
    opac = 0.1 + 0.85 * torch.rand(n, generator=g)
    feats = torch.rand(n, c, generator=g)
    return [x.double().requires_grad_(True) for x in (means, quats, log_scales, opac, feats)]


def mesh_depth(seed=0):
    g = torch.Generator().manual_seed(seed)
    return (65 + 10 * torch.rand(H, W, generator=g)).double()


def render(params, backend, md=None, **kw):
    return rasterize(*params, VIEW, K, W, H, mesh_depth=md, backend=backend, **kw)


def loss(out, seed=1):
    g = torch.Generator().manual_seed(seed)
    wf = torch.rand(out.features.shape, generator=g).double()
    wa = torch.rand(out.alpha.shape, generator=g).double()
    wd = torch.rand(out.depth.shape, generator=g).double()
    return (out.features * wf).sum() + (out.alpha * wa).sum() + 0.01 * (out.depth * wd).sum()


@pytest.mark.parametrize("gated,needles", [(False, False), (True, False), (True, True)])
def test_fast_path_matches_the_reference_forward_and_gradients(gated, needles):
    """Needles check the fast path's tight per-Gaussian pixel box: the reference tests every
    pixel of every tile."""
    md = mesh_depth() if gated else None
    results = {}
    for backend in ("torch", "numba"):
        params = scene(needles=needles)
        out = render(params, backend, md)
        loss(out).backward()
        results[backend] = (out, [p.grad.clone() for p in params])
    (ref, g_ref), (fast, g_fast) = results["torch"], results["numba"]
    assert ref.alpha.max() > 0.5 and (ref.alpha > 0).float().mean() > 0.3  # a non-trivial scene
    for a, b in ((ref.features, fast.features), (ref.alpha, fast.alpha), (ref.depth, fast.depth)):
        torch.testing.assert_close(b, a, rtol=1e-9, atol=1e-9)
    for name, a, b in zip(
        ("means", "quats", "log_scales", "opacities", "features"), g_ref, g_fast, strict=True
    ):
        assert a.abs().max() > 0, name
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-8 * float(a.abs().max()), msg=name)


def test_gradients_match_finite_differences():
    params = [p.detach().requires_grad_(True) for p in scene(n=12, c=2, seed=3)]
    md = mesh_depth(3)

    def f(*p):
        out = rasterize(*p, VIEW, K, W, H, mesh_depth=md, backend="numba")
        return loss(out, seed=4)

    assert torch.autograd.gradcheck(f, params, eps=1e-6, atol=1e-5, rtol=1e-4)


def test_a_mesh_in_front_of_every_gaussian_renders_empty():
    params = scene()
    front = torch.full((H, W), 10.0, dtype=torch.float64)  # every Gaussian is at z >= 60
    for backend in ("torch", "numba"):
        out = render(params, backend, front)
        assert float(out.alpha.detach().abs().max()) == 0.0
        assert float(out.features.detach().abs().max()) == 0.0
        # the ablation (no gate) renders them
        assert float(render(params, backend, front, gate=False).alpha.detach().max()) > 0.5


def test_tile_culling_changes_nothing():
    params = scene()
    md = mesh_depth()
    a = render(params, "numba", md, tile_cull=True)
    b = render(params, "numba", md, tile_cull=False)
    torch.testing.assert_close(a.features, b.features)
    torch.testing.assert_close(a.alpha, b.alpha)


@pytest.mark.parametrize("blur", [0.3, 0.1])
def test_a_single_gaussian_has_its_closed_form_footprint(blur):
    means = torch.tensor([[0.0, 0.0, 50.0]], dtype=torch.float64)
    quats = torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    s = 2.0  # mm -> sigma = 50 * 2 / 50 = 2 px (plus the blur px^2 low-pass)
    out = rasterize(
        means,
        quats,
        torch.full((1, 3), np.log(s), dtype=torch.float64),
        torch.tensor([0.5], dtype=torch.float64),
        torch.ones(1, 1, dtype=torch.float64),
        VIEW,
        K,
        W,
        H,
        blur=blur,
    )
    y, x = np.mgrid[0:H, 0:W] + 0.5
    var = 4.0 + blur
    want = 0.5 * np.exp(-0.5 * ((x - W / 2) ** 2 + (y - H / 2) ** 2) / var)
    want[want < 1 / 255] = 0
    np.testing.assert_allclose(out.alpha.detach().numpy(), want, atol=1e-12)
    np.testing.assert_allclose(out.depth.detach().numpy(), 50 * want, atol=1e-10)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_reference_runs_on_cuda_and_matches_cpu():
    params = scene()
    cpu = render(params, "torch", mesh_depth())
    cuda_params = [p.detach().cuda() for p in params]
    gpu = rasterize(*cuda_params, VIEW, K, W, H, mesh_depth=mesh_depth().cuda(), backend="auto")
    torch.testing.assert_close(gpu.features.cpu(), cpu.features)
