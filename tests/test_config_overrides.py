"""--set overrides of nested configs, and stage II's footprint adaptation."""

import dataclasses

import numpy as np
import pytest

from strandcap.config_overrides import apply_overrides
from strandcap.core import Cameras, GaussianSet
from strandcap.core.errors import StrandcapError
from strandcap.pipeline import ReconstructConfig
from strandcap.stages.tracing import StitchConfig, TracingConfig, adapt_to_footprint, footprint_mm_per_px
from strandcap.stages.tracing.pipeline import COARSE_SIGMA_P_MM


def test_overrides_reach_nested_fields_with_their_types():
    cfg = ReconstructConfig(region="eyebrow").resolved()
    out = apply_overrides(
        cfg,
        [
            "tracing.trace.radius_mm=0.4",
            "gaussians.densify.max_gaussians=1000",
            "gaussians.gate=off",
            "adapt_tracing=false",
        ],
    )
    assert out.tracing.trace.radius_mm == 0.4
    assert out.gaussians.densify.max_gaussians == 1000 and isinstance(
        out.gaussians.densify.max_gaussians, int
    )
    assert out.gaussians.gate is False and out.adapt_tracing is False
    # the rest of the preset survives, and the input is untouched
    assert out.tracing.trace.step_mm == cfg.tracing.trace_config().step_mm
    assert cfg.tracing.trace is None and cfg.gaussians.gate is True


@pytest.mark.parametrize(
    "bad, words",
    [
        ("tracing.trace.radius=1", "unknown field 'radius'"),
        ("tracing.trace.radius_mm=abc", "not a valid float"),
        ("gaussians.iterations=2.5", "not a valid int"),
        ("tracing=3", "is a group"),
        ("gaussians.gate=maybe", "not a valid bool"),
        ("radius", "expected path=value"),
        ("=1", "empty"),
    ],
)
def test_bad_overrides_say_which_and_why(bad, words):
    with pytest.raises(StrandcapError, match=words):
        apply_overrides(ReconstructConfig(region="eyebrow").resolved(), [bad])


def test_footprint_is_depth_over_focal_length():
    K = np.array([[500.0, 0, 128], [0, 500.0, 128], [0, 0, 1]])
    cams = Cameras(np.stack([np.eye(4)] * 2), np.stack([K, K]), [256] * 2, [256] * 2)
    n = 101
    means = np.zeros((n, 3))
    means[:, 2] = np.linspace(100, 200, n)  # median depth 150 mm
    g = GaussianSet(means, np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros(n))
    assert footprint_mm_per_px(g, cams) == pytest.approx(150 / 500)


def test_adaptation_leaves_fine_captures_alone_and_only_widens_coarse_ones():
    cfg = TracingConfig(region="eyebrow")
    fine = adapt_to_footprint(cfg, 0.05)
    assert fine.footprint_mm == 0.05  # recorded, and the presets stay in force
    assert dataclasses.replace(fine, footprint_mm=0.0) == cfg
    assert fine.trace_config() == cfg.trace_config() and fine.stitch_config() == cfg.stitch_config()
    assert adapt_to_footprint(cfg, float("nan")) is cfg
    coarse = adapt_to_footprint(cfg, 0.3)
    base = cfg.trace_config()
    assert coarse.trace.radius_mm == pytest.approx(0.51)
    assert coarse.trace.step_mm == base.step_mm  # the Euler step is the paper's
    assert coarse.trace.min_strand_mm == base.min_strand_mm
    for name in ("radius_mm", "angle_deg"):
        assert getattr(coarse.trace, name) >= getattr(base, name)
    for f in dataclasses.fields(cfg.stitch_config()):
        if f.name in ("link_mm", "tangent_mm", "angle_deg"):
            assert getattr(coarse.stitch, f.name) >= getattr(cfg.stitch_config(), f.name)
    assert coarse.mean_shift.radius_mm >= 2 * coarse.mean_shift.sigma_p_mm
    # bridging and lateral weighting follow single hairs, which such pixels do not resolve
    assert base.bridge_mm > 0 and base.lateral_sigma_mm > 0
    assert coarse.trace.bridge_mm == 0 and coarse.trace.lateral_sigma_mm == 0
    # so does junction clean-up, whose kinks are there the directions' scatter
    assert cfg.stitch_config().junction_mm > 0 and coarse.stitch.junction_mm == 0
    # ... and the eyelash's corner links, measured at fine pixels only
    lash = TracingConfig(region="eyelash")
    assert lash.stitch_config().corner_deg > 0 and adapt_to_footprint(lash, 0.3).stitch.corner_deg == 0
    # ... as are the brows' look ahead for junctions and their wider crossing swap
    assert cfg.stitch_config().junction_ahead_mm > 0 and coarse.stitch.junction_ahead_mm == 0
    assert cfg.stitch_config().swap_mm > StitchConfig.swap_mm
    assert coarse.stitch.swap_mm == StitchConfig.swap_mm
    # the fine preset's narrow mean-shift kernel would keep stage I's duplicates of each hair
    assert cfg.mean_shift_config().sigma_p_mm < COARSE_SIGMA_P_MM
    assert coarse.mean_shift.sigma_p_mm == pytest.approx(COARSE_SIGMA_P_MM)
    # the strands are smoothed over a few pixels there, over about one step at fine footprints
    from strandcap.stages.tracing.pipeline import SMOOTH_PX

    assert cfg.smooth_config().sigma_mm == pytest.approx(0.45)  # one and a half Euler steps
    assert coarse.smooth.sigma_mm == pytest.approx(SMOOTH_PX * 0.3)


def test_the_beard_cylinder_is_at_least_a_pixel_where_the_footprint_is_known():
    from strandcap.stages.tracing import TRACE_PRESETS
    from strandcap.stages.tracing.pipeline import COARSE_CYLINDER_MM

    beard = TracingConfig(region="beard")
    preset = TRACE_PRESETS["beard"].cylinder_mm
    assert beard.trace_config().cylinder_mm == preset  # no footprint: the preset
    assert adapt_to_footprint(beard, 0.04).trace_config().cylinder_mm == preset  # finer than r_c
    assert adapt_to_footprint(beard, 0.11).trace_config().cylinder_mm == pytest.approx(0.11)
    assert adapt_to_footprint(beard, 0.14).trace_config().cylinder_mm == pytest.approx(COARSE_CYLINDER_MM)
    assert adapt_to_footprint(beard, 0.3).trace_config().cylinder_mm == pytest.approx(COARSE_CYLINDER_MM)
    # the parameters a run records are those in force
    assert adapt_to_footprint(beard, 0.11).with_presets().trace.cylinder_mm == pytest.approx(0.11)
    # brows keep theirs (cylinder_px 0) ...
    brow = adapt_to_footprint(TracingConfig(region="eyebrow"), 0.11)
    assert brow.trace_config().cylinder_mm == TRACE_PRESETS["eyebrow"].cylinder_mm
    # ... also in a full-face trace, where each region takes its own preset's rule
    face = adapt_to_footprint(TracingConfig(region="auto"), 0.11)
    assert face.for_region("eyebrow").trace_config().cylinder_mm == TRACE_PRESETS["eyebrow"].cylinder_mm
    assert face.for_region("eyelash").trace_config().cylinder_mm == TRACE_PRESETS["eyelash"].cylinder_mm
    assert face.for_region("beard").trace_config().cylinder_mm == pytest.approx(0.11)


def test_coarse_footprints_link_from_the_coarse_floor_not_the_fine_gap():
    cfg = TracingConfig(region="beard", stitch=StitchConfig(link_mm=3.0, coarse_link_mm=2.0))
    assert adapt_to_footprint(cfg, 0.1).stitch.link_mm == 3.0  # fine: the preset's gap
    assert adapt_to_footprint(cfg, 0.16).stitch.link_mm == pytest.approx(2.0)  # floor, not 3
    assert adapt_to_footprint(cfg, 0.3).stitch.link_mm == pytest.approx(3.0)  # 10 px
    # without a floor of its own a preset's gap is the floor
    plain = TracingConfig(region="beard", stitch=StitchConfig(link_mm=3.0))
    assert adapt_to_footprint(plain, 0.16).stitch.link_mm == 3.0


def test_setting_a_tracing_field_by_hand_turns_the_adaptation_off():
    from strandcap.cli import _reconstruct_config

    assert _reconstruct_config("eyebrow", None, True, "auto", 0).adapt_tracing
    cfg = _reconstruct_config("eyebrow", None, True, "auto", 0, sets=["tracing.trace.radius_mm=0.4"])
    assert not cfg.adapt_tracing and cfg.tracing.trace.radius_mm == 0.4
    cfg = _reconstruct_config(
        "eyebrow", None, True, "auto", 0, sets=["tracing.trace.radius_mm=0.4", "adapt_tracing=true"]
    )
    assert cfg.adapt_tracing
    # the smoothing group resolves to its preset before a field of it is set
    cfg = _reconstruct_config("eyebrow", None, True, "auto", 0, sets=["tracing.smooth.sigma_mm=0"])
    assert cfg.tracing.smooth.sigma_mm == 0 and cfg.tracing.smooth.spacing_mm is None


def test_adaptation_stops_growing_past_the_coarsest_footprint():
    from strandcap.stages.tracing.pipeline import COARSEST_ADAPTED_FOOTPRINT_MM

    cfg = TracingConfig(region="beard")
    a = adapt_to_footprint(cfg, COARSEST_ADAPTED_FOOTPRINT_MM)
    b = adapt_to_footprint(cfg, 5 * COARSEST_ADAPTED_FOOTPRINT_MM)
    assert b.footprint_mm == 5 * COARSEST_ADAPTED_FOOTPRINT_MM  # the measured footprint is recorded
    assert dataclasses.replace(a, footprint_mm=0.0) == dataclasses.replace(b, footprint_mm=0.0)
    assert a.trace_config() == b.trace_config()


def test_a_stage_version_bump_changes_only_that_stage_fingerprint(monkeypatch):
    from strandcap import pipeline
    from strandcap.pipeline import ReconstructConfig

    cfg = ReconstructConfig(region="eyebrow").resolved()
    before = {st: pipeline._stage_fingerprint(st, cfg.tracing) for st in pipeline.STAGE_VERSIONS}
    # version 1 adds nothing: folders written before versions existed keep their fingerprints
    assert pipeline._stage_fingerprint("orientation", cfg.orientation) == pipeline._fingerprint(
        cfg.orientation
    )
    monkeypatch.setitem(pipeline.STAGE_VERSIONS, "strands", pipeline.STAGE_VERSIONS["strands"] + 1)
    after = {st: pipeline._stage_fingerprint(st, cfg.tracing) for st in pipeline.STAGE_VERSIONS}
    assert after["strands"] != before["strands"]
    assert after["orientation"] == before["orientation"] and after["gaussians"] == before["gaussians"]


def test_bad_tracing_values_are_named_before_a_run_starts():
    from strandcap.cli import _reconstruct_config

    assert _reconstruct_config("eyebrow", None, True, "auto", 0).tracing.problems() == []
    for text, expected in (
        ("tracing.smooth.sigma_mm=-1", "tracing.smooth.sigma_mm must be a finite number of at least 0"),
        ("tracing.trace.step_mm=0", "tracing.trace.step_mm must be above 0"),
        ("tracing.stitch.link_mm=inf", "tracing.stitch.link_mm must be a finite number"),
    ):
        cfg = _reconstruct_config("eyebrow", None, True, "auto", 0, sets=[text])
        assert any(p.startswith(expected) for p in cfg.tracing.problems()), text
    # zero is allowed where it turns a step off
    cfg = _reconstruct_config("eyebrow", None, True, "auto", 0, sets=["tracing.smooth.sigma_mm=0"])
    assert cfg.tracing.problems() == []


def test_bad_values_of_every_stage_are_named_before_a_run_starts():
    from strandcap.cli import _reconstruct_config

    for region in ("eyebrow", "eyelash", "beard", "mustache", "stubble"):
        assert _reconstruct_config(region, None, True, "auto", 0).problems() == [], region
    for text, expected in (
        ("gaussians.densify.every=0", "gaussians.densify.every must be above 0"),
        ("gaussians.densify.stop_fraction=1.5", "gaussians.densify.stop_fraction must lie between 0 and 1"),
        ("gaussians.init.scale_mm=-0.1", "gaussians.init.scale_mm must be a finite number of at least 0"),
        ("gaussians.optim.means_lr=inf", "gaussians.optim.means_lr must be a finite number"),
        ("orientation.dog_sigmas=[0.4, 0]", "orientation.dog_sigmas must be above 0"),
        ("orientation.n_orientations=0", "orientation.n_orientations must be above 0"),
        ("grounding.beard.vote_fraction=2", "grounding.beard.vote_fraction must lie between 0 and 1"),
        ("grounding.eyebrow.completion.max_grow_mm=-3", "grounding.eyebrow.completion.max_grow_mm must be"),
        ("tracing.stitch.enclosed_fraction=1.2", "tracing.stitch.enclosed_fraction must lie between 0 and 1"),
    ):
        cfg = _reconstruct_config("eyebrow", None, True, "auto", 0, sets=[text])
        assert any(p.startswith(expected) for p in cfg.problems()), (text, cfg.problems())
    # signed fields (a direction) may be negative; zero where it turns a step off is fine
    ok = [
        "grounding.eyebrow.front=[0, 0, -1]",
        "gaussians.densify.reset_every=0",
        "gaussians.holdout_every=0",
    ]
    assert _reconstruct_config("eyebrow", None, True, "auto", 0, sets=ok).problems() == []
