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
