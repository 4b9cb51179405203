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
    np.testing.assert_allclose(resumed.means, straight.means, atol=1e-5)
    np.testing.assert_allclose(resumed.opacity_logits, straight.opacity_logits, atol=1e-4)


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
        cfg.init.max_distance_mm = 8.0
        g, _ = train_gaussians(cap, views, cfg, depth)
        sd = q.closest(g.means).signed_distance
        deep[gate] = int((sd < -cfg.gate_eps_mm - 1.0).sum())  # hidden from every view
    assert deep[False] > 20  # the plain-3DGS start puts Gaussians deep under the skin
    assert deep[True] <= deep[False] // 10
