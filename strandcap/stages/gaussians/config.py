"""Stage I configuration (paper section 3.1; DESIGN.md "Stage I gaussians")."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

#: Stage I fields that must be above 0 (``densify.every`` is a modulus; a zero count or size
#: leaves nothing to optimise).
POSITIVE_FIELDS = frozenset(
    {
        "blur_px2",
        "iterations",
        "init.count",
        "init.candidates_factor",
        "init.scale_mm",
        "densify.every",
        "densify.max_gaussians",
    }
)
#: Stage I fields that are shares or opacities, between 0 and 1.
FRACTION_FIELDS = frozenset(
    {
        "init.matte_threshold",
        "densify.stop_fraction",
        "densify.prune_opacity",
        "densify.reset_opacity",
        "loss.ssim_weight",
    }
)


@dataclass
class InitConfig:
    """Initial Gaussians: inside the mattes' visual hull, outside the mesh, near it.

    Attributes:
        count: number of initial Gaussians.
        max_distance_mm: sampled between the skin and this far out along the normal
            (region-dependent: brows lie on the skin, beards stand off it).
        min_distance_mm: and at least this far out (outside the mesh).
        candidates_factor: candidates drawn per kept Gaussian (most fall outside the hull), in
            each batch.
        max_candidates_factor: batches are drawn until ``count`` Gaussians are kept or this
            many candidates per Gaussian have been drawn (at most ``candidates_factor``: one
            batch). Lashes stand off the lid in a shell ten times as deep as a brow's, and fill
            a tiny share of it: on the eyelash demo's capture one batch of 8x kept 108
            Gaussians and left 67 of its 150 lashes without one within 0.3 mm; stage I's
            densification then grew from those, and 9 lashes stayed without any Gaussian.
            300x kept 4,180 and left none (thirty-sixth session).
        matte_threshold: a candidate must project inside the matte (above this) in every view
            that sees it unoccluded.
        scale_mm: initial standard deviation along the needle axis; the others are 1/4 of it.
        subsurface: also sample under the skin, with a visual hull that ignores the mesh: the
            initialisation of a plain 3DGS, which knows no mesh. False (the default) keeps
            every initial Gaussian outside the skin. The gate ablation protocol
            (benchmarks/bench_stage1.py) starts both arms from this.
        subsurface_mm: how far under the skin the subsurface start samples; None: as far as
            ``max_distance_mm``. A plain 3DGS's start is bounded only by the mattes' visual
            hull, which under a brow lying on the skin reaches several millimetres deep, far
            beyond the brow preset's 2 mm standoff.
    """

    count: int = 20000
    max_distance_mm: float = 2.0
    min_distance_mm: float = 0.05
    candidates_factor: int = 8
    max_candidates_factor: int = 0
    matte_threshold: float = 0.3
    scale_mm: float = 0.25
    subsurface: bool = False
    subsurface_mm: float | None = None


@dataclass
class OptimConfig:
    """Adam learning rates (the usual 3DGS ones; positions scale with the scene extent).

    Attributes:
        means_lr: initial position rate times the scene extent (3DGS: 1.6e-4), decaying
            exponentially to ``means_lr_final`` by the last iteration.
        means_lr_final: final position rate times the extent (3DGS: 1.6e-6).
        log_scales_lr, quats_lr, opacity_lr, color_lr: 3DGS rates (5e-3, 1e-3, 5e-2, 2.5e-3).
    """

    means_lr: float = 1.6e-4
    means_lr_final: float = 1.6e-6
    log_scales_lr: float = 5e-3
    quats_lr: float = 1e-3
    opacity_lr: float = 5e-2
    color_lr: float = 2.5e-3


@dataclass
class DensifyConfig:
    """3DGS adaptive density control.

    Attributes:
        start, stop, every: densify between these iterations, every so often.
        stop_fraction: and never in the last (1 - this) of a run: the Gaussians added last
            need iterations to settle before export. 3DGS densifies through half of its 30k
            iterations; 0.8 is the 3000-iteration preset's 2400. Without it, the demo's
            1500-iteration run densified to its end (stop 2400): stopping at 1200 gave 75k
            Gaussians instead of 87k, 4% less stage I time and the same held-out IoU, and
            F1 / SC 0.960 / 0.840 against 0.957 / 0.835 (benchmarks/HISTORY.md).
        grad_threshold: clone / split Gaussians whose mean screen-space gradient (in
            normalised device units, as 3DGS) exceeds this (3DGS: 2e-4).
        split_scale_fraction: split (instead of clone) when the largest scale exceeds this
            fraction of the scene extent (3DGS: 0.01).
        prune_opacity: remove Gaussians whose opacity falls below this (3DGS: 0.005).
        reset_every: reset opacities to ``reset_opacity`` this often (3DGS: 3000 of 30k
            iterations; 1000 here for runs of a few thousand), never in the last 40% of a run.
        max_gaussians: never grow beyond this many.
        prune_hidden: with the gate on, remove at every densification step the Gaussians
            whose centre lies more than eps behind the skin (or off screen) in every training
            view: the gate hides them everywhere, so they get no gradient and would otherwise
            stay as sub-surface dead weight (paper 3.1: gating "prevents gradients from flowing
            to spurious sub-surface geometry").
    """

    start: int = 300
    stop: int = 2400
    stop_fraction: float = 0.8
    every: int = 100
    grad_threshold: float = 2e-4
    split_scale_fraction: float = 0.01
    prune_opacity: float = 0.005
    reset_every: int = 1000
    reset_opacity: float = 0.01
    max_gaussians: int = 400_000
    prune_hidden: bool = True


@dataclass
class LossConfig:
    """Losses (DESIGN.md): premultiplied-matte RGB, orientation and mask.

    Attributes:
        ssim_weight: L_rgb = (1 - w) L1 + w (1 - SSIM) (paper / 3DGS: 0.2).
        direction_weight: lambda_dir of the confidence-weighted orientation loss (0.1).
        mask_weight: lambda_mask of L1(matte, gated accumulated opacity) (1.0).
    """

    ssim_weight: float = 0.2
    direction_weight: float = 0.1
    mask_weight: float = 1.0


@dataclass
class GaussianStageConfig:
    """Stage I: depth-gated Gaussian optimisation.

    Attributes:
        region: the hair region whose mattes supervise (eyebrow, eyelash, mustache, stubble,
            beard).
        iterations: optimisation steps (one view each).
        gate: the paper's depth gate; False is the DGR ablation (plain 3DGS compositing).
        gate_eps_mm: tolerance of the gate (paper: 3 mm).
        blur_px2: screen-space low-pass added to every projected covariance, px^2. 3DGS
            uses 0.3; 0.1 is Mip-Splatting's 2D filter, close to a pixel's box filter
            (variance 1/12), which is how the mattes integrate sub-pixel hairs. On the eyebrow
            demo 0.3 / 0.15 / 0.1 / 0.05 gave held-out IoU 0.820 / 0.875 / 0.887 / 0.875 and
            SC at 0.5 mm 0.873 / 0.914 / 0.932 / 0.931 (benchmarks/HISTORY.md).
        holdout_every: every n-th view is held out for evaluation (0 = none).
        checkpoint_every: save a resumable checkpoint this often (iterations).
        seed: initialisation and view-order seed.
        device: "auto" (CUDA if available, else CPU), "cpu" or "cuda".
        init, optim, densify, loss: see their classes.
    """

    region: str = "eyebrow"
    iterations: int = 3000
    gate: bool = True
    gate_eps_mm: float = 3.0
    blur_px2: float = 0.1
    holdout_every: int = 8
    checkpoint_every: int = 500
    seed: int = 0
    device: str = "auto"
    init: InitConfig = field(default_factory=InitConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    densify: DensifyConfig = field(default_factory=DensifyConfig)
    loss: LossConfig = field(default_factory=LossConfig)

    def densify_stop(self) -> int:
        """First iteration without densification: ``densify.stop``, or ``stop_fraction`` of
        the run if that comes first."""
        return min(self.densify.stop, int(self.densify.stop_fraction * self.iterations))


def preset(region: str, **changes) -> GaussianStageConfig:
    """Region presets: how far from the skin hair may be, and how many Gaussians to start with."""
    init = {
        "eyebrow": InitConfig(count=20000, max_distance_mm=2.0),
        "eyelash": InitConfig(
            count=8000, max_distance_mm=10.0, min_distance_mm=0.2, max_candidates_factor=400
        ),
        "mustache": InitConfig(count=30000, max_distance_mm=8.0),
        "stubble": InitConfig(count=30000, max_distance_mm=2.0),
        "beard": InitConfig(count=40000, max_distance_mm=20.0),
    }
    if region not in init:
        raise ValueError(f"unknown region {region!r}; expected one of {', '.join(init)}")
    return replace(GaussianStageConfig(region=region, init=init[region]), **changes)
