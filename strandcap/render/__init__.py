"""Rendering: preview images of meshes and strands (and, later, the differentiable Gaussian
rasterizer of stages I and IV). Serves the stages; never imports them."""

from strandcap.render.preview import render_preview

__all__ = ["render_preview"]
