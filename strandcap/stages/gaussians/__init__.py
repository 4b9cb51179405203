"""Stage I: depth-gated Gaussian optimisation (paper section 3.1)."""

from strandcap.stages.gaussians.config import (
    DensifyConfig,
    GaussianStageConfig,
    InitConfig,
    LossConfig,
    OptimConfig,
    preset,
)
from strandcap.stages.gaussians.train import (
    ViewTensors,
    evaluate_views,
    pick_device,
    prepare_views,
    render_view,
    to_gaussian_set,
    train_gaussians,
)

__all__ = [
    "DensifyConfig",
    "GaussianStageConfig",
    "InitConfig",
    "LossConfig",
    "OptimConfig",
    "ViewTensors",
    "evaluate_views",
    "pick_device",
    "prepare_views",
    "preset",
    "render_view",
    "to_gaussian_set",
    "train_gaussians",
]
