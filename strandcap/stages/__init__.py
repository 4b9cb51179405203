"""The method's stages (paper section 3): orientation, gaussians, tracing, grounding, refinement.

A stage is a pure function of core containers and its config dataclass; it never imports
``strandcap.pipeline`` or the CLI, and never a later stage.
"""
