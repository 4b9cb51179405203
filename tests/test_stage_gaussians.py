"""Stage I on a tiny capture: it fits the matte, gating keeps Gaussians off the skin, and a run
resumed from its checkpoint ends exactly where an uninterrupted one does."""

import numpy as np
import pytest
import torch
from helpers import write_native_capture

from strandcap.geometry import MeshQuery
from strandcap.io import load_capture
from strandcap.stages.gaussians import evaluate_views, prepare_views, preset, train_gaussians
from strandcap.stages.orientation import orientation_map


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("s1")
    write_native_capture(d / "cap", n_views=6, size=(96, 72), hair=True)
    cap = load_capture(d / "cap")
    q = MeshQuery(cap.mesh)
    depth = [q.depth_map(cap.cameras, i) for i in range(len(cap.views))]
    ori = [orientation_map(v.image)[:2] for v in cap.views]
    views = prepare_views(cap, "eyebrow", ori, depth, torch.device("cpu"))
    return cap, views, depth


def small_cfg(**kw):
    kw = {"iterations": 40, "checkpoint_every": 20, "holdout_every": 3, **kw}
    cfg = preset("eyebrow", **kw)
    cfg.init.count = 800
    cfg.densify.start, cfg.densify.every, cfg.densify.stop = 10, 10, 35
    return cfg


def test_stage_one_learns_the_matte(tiny):
    cap, views, depth = tiny
    cfg = small_cfg(iterations=150)
    before = evaluate_views(
        train_gaussians(cap, views, small_cfg(iterations=1), depth)[1]["params"], views, cfg, [0, 3]
    )
    g, hist = train_gaussians(cap, views, cfg, depth)
    after = evaluate_views(hist["params"], views, cfg, [0, 3])
    assert np.mean([r["iou"] for r in after]) > np.mean([r["iou"] for r in before]) + 0.05
    assert hist["loss"][-1] < hist["loss"][0]
    assert len(g) == hist["count"][-1] and np.isfinite(g.means).all()


def test_resuming_from_a_checkpoint_gives_the_uninterrupted_result(tiny, tmp_path):
    cap, views, depth = tiny
    straight, _ = train_gaussians(cap, views, small_cfg(), depth, run_dir=tmp_path / "a")
    (tmp_path / "b").mkdir()
    train_gaussians(cap, views, small_cfg(), depth, run_dir=tmp_path / "b", stop_after=20)  # "killed"
    assert (tmp_path / "b" / "stage1.ckpt").exists()
    resumed, hist = train_gaussians(cap, views, small_cfg(), depth, run_dir=tmp_path / "b")
    assert len(hist["loss"]) == 20  # only the remaining iterations ran
    assert len(resumed) == len(straight)
    # bit for bit: the checkpoint holds everything the schedule depends on (the start's scene
    # extent too; one recomputed from the moved means gave 2.5e-4 differences)
    np.testing.assert_array_equal(resumed.means, straight.means)
    np.testing.assert_array_equal(resumed.opacity_logits, straight.opacity_logits)


def test_hidden_everywhere_is_the_gate_in_every_view():
    from types import SimpleNamespace

    from strandcap.stages.gaussians.train import hidden_everywhere

    K = torch.tensor([[100.0, 0, 32], [0, 100.0, 32], [0, 0, 1]])
    wall = torch.full((64, 64), 50.0)  # skin 50 mm in front of the camera
    v = SimpleNamespace(viewmat=torch.eye(4), K=K, width=64, height=64, mesh_depth=wall)
    means = torch.tensor(
        [
            [0.0, 0.0, 40.0],  # in front of the skin
            [0.0, 0.0, 52.0],  # behind it, within eps
            [0.0, 0.0, 60.0],  # deeper than eps
            [0.0, 0.0, -5.0],  # behind the camera
            [100.0, 0.0, 40.0],  # off screen
        ]
    )
    assert hidden_everywhere(means, [v], eps=3.0).tolist() == [False, False, True, True, True]
    # a second camera on the other side (no skin in its way) sees the deep one and the one
    # behind the first camera
    flip = torch.diag(torch.tensor([-1.0, 1.0, -1.0, 1.0]))
    flip[2, 3] = 100.0  # camera at z = 100 looking back: the point at z = 60 is 40 mm away
    v2 = SimpleNamespace(
        viewmat=flip, K=K, width=64, height=64, mesh_depth=torch.full((64, 64), float("inf"))
    )
    assert hidden_everywhere(means, [v, v2], eps=3.0).tolist() == [False, False, False, False, True]


def test_gated_training_prunes_what_the_gate_hides_from_a_subsurface_start(tiny):
    cap, views, depth = tiny
    q = MeshQuery(cap.mesh)
    deep = {}
    for gate in (True, False):
        cfg = small_cfg(iterations=40, gate=gate)
        cfg.init.subsurface = True
        cfg.init.subsurface_mm = 8.0
        g, _ = train_gaussians(cap, views, cfg, depth)
        sd = q.closest(g.means).signed_distance
        deep[gate] = int((sd < -cfg.gate_eps_mm - 1.0).sum())  # hidden from every view
    assert deep[False] > 20  # the plain-3DGS start puts Gaussians deep under the skin
    assert deep[True] <= deep[False] // 10


def test_subsurface_start_reaches_subsurface_mm_under_the_skin(tiny):
    from strandcap.stages.gaussians.init import init_gaussians

    cap, views, depth = tiny
    q = MeshQuery(cap.mesh)
    mattes = [v.mattes["eyebrow"] for v in cap.views]
    lowest = {}
    for deep in (None, 8.0):
        cfg = preset("eyebrow").init
        cfg.count, cfg.subsurface, cfg.subsurface_mm = 800, True, deep
        p = init_gaussians(cap, mattes, depth, cfg, np.random.default_rng(0))
        lowest[deep] = float(q.closest(p["means"].astype(np.float64)).signed_distance.min())
    assert lowest[None] >= -cfg.max_distance_mm - 1e-3  # bounded by the standoff (2 mm)
    assert lowest[8.0] < -cfg.max_distance_mm - 1.0  # the plain-3DGS start reaches past it


def test_the_start_draws_batches_until_it_holds_count_gaussians(tiny):
    from strandcap.stages.gaussians.init import init_gaussians

    cap, views, depth = tiny
    mattes = [v.mattes["eyebrow"] for v in cap.views]
    cfg = preset("eyebrow").init
    cfg.count, cfg.candidates_factor = 3000, 1  # one batch keeps only part of the count
    one = init_gaussians(cap, mattes, depth, cfg, np.random.default_rng(0))["means"]
    assert 100 <= len(one) < cfg.count
    cfg.max_candidates_factor = 200
    more = init_gaussians(cap, mattes, depth, cfg, np.random.default_rng(0))["means"]
    assert len(more) == cfg.count
    # the same hull: every Gaussian of the larger start lies as near the hair as the first's
    q = MeshQuery(cap.mesh)
    d_one = q.closest(one.astype(np.float64)).signed_distance
    d_more = q.closest(more.astype(np.float64)).signed_distance
    assert d_more.min() >= cfg.min_distance_mm - 1e-4 and d_more.max() <= d_one.max() + 0.5


@pytest.mark.parametrize("box", [(10, 30, 5, 40), (0, 48, 0, 64), (0, 3, 60, 64)])
def test_cropped_separable_d_ssim_matches_the_full_reference(box):
    """Content in a sub-box (interior, everywhere, at a corner): value and gradient agree."""
    from strandcap.stages.gaussians.losses import d_ssim, ssim

    g = torch.Generator().manual_seed(1)
    y0, y1, x0, x1 = box
    a = torch.zeros(48, 64, 3, dtype=torch.float64)
    b = torch.zeros(48, 64, 3, dtype=torch.float64)
    a[y0:y1, x0:x1] = torch.rand(y1 - y0, x1 - x0, 3, generator=g, dtype=torch.float64)
    b[y0 + 2 : y1, x0:x1] = torch.rand(y1 - y0 - 2, x1 - x0, 3, generator=g, dtype=torch.float64)
    a1, a2 = a.clone().requires_grad_(), a.clone().requires_grad_()
    fast, ref = d_ssim(a1, b), 1.0 - ssim(a2, b)
    fast.backward()
    ref.backward()
    assert float(fast.detach()) == pytest.approx(float(ref.detach()), rel=1e-10, abs=1e-12)
    assert torch.allclose(a1.grad, a2.grad, rtol=1e-8, atol=1e-12)
    assert float(d_ssim(torch.zeros(8, 8, 3), torch.zeros(8, 8, 3))) == 0.0


def test_cropped_stage_losses_match_the_full_image_reference():
    from strandcap.stages.gaussians.losses import stage_losses, stage_losses_reference

    g = torch.Generator().manual_seed(2)
    h, w = 40, 56
    rnd = lambda *s: torch.rand(*s, generator=g, dtype=torch.float64)  # noqa: E731
    alpha = torch.zeros(h, w, dtype=torch.float64)
    alpha[8:20, 10:30] = rnd(12, 20)
    rgb = torch.zeros(h, w, 3, dtype=torch.float64)
    rgb[8:20, 10:30] = rnd(12, 20, 3) * alpha[8:20, 10:30, None]
    dirs = torch.zeros(h, w, 2, dtype=torch.float64)
    dirs[8:20, 10:30] = (rnd(12, 20, 2) - 0.5) * alpha[8:20, 10:30, None]
    matte = torch.zeros(h, w, dtype=torch.float64)
    matte[14:30, 20:40] = 1.0
    target = rgb.detach() * 0 + rnd(h, w, 3) * matte[..., None]
    tdir = torch.nn.functional.normalize(rnd(h, w, 2) - 0.5, dim=-1)
    weight = rnd(h, w) * matte
    grads = []
    for fn in (stage_losses, stage_losses_reference):
        ins = [t.clone().requires_grad_() for t in (rgb, dirs, alpha)]
        terms = fn(*ins, target, matte, tdir, weight, 0.2, 0.1, 1.0)
        terms["total"].backward()
        grads.append(
            ([float(terms[k].detach()) for k in ("total", "rgb", "direction", "mask")], [t.grad for t in ins])
        )
    (v1, g1), (v2, g2) = grads
    assert v1 == pytest.approx(v2, rel=1e-10)
    for a, b in zip(g1, g2, strict=True):
        assert torch.allclose(a, b, rtol=1e-8, atol=1e-12)


def test_densification_stops_before_the_end_of_a_short_run(tiny):
    cap, views, depth = tiny
    cfg = small_cfg(iterations=60)
    cfg.densify.stop, cfg.densify.stop_fraction = 1000, 0.5  # the fraction comes first
    assert cfg.densify_stop() == 30
    _, hist = train_gaussians(cap, views, cfg, depth)
    counts = hist["count"]
    assert len(set(counts[:30])) > 1  # it densified (or pruned) before
    assert len(set(counts[30:])) == 1  # and never after 30 of 60
