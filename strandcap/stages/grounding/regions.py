"""One entry point for stage III: each strand goes to its region's rule (paper section 3.3).

The region is either given (``GroundingConfig.region``) or, with ``region="auto"``, the one a
strand carries (``Strands.region``, which stage II's ``region="auto"`` sets), else the region of
the labelled faces its points lie nearest to, weighted toward the points on the skin
(``strandcap.geometry.hair_regions.strand_region_codes``). Beards, mustaches
and stubble use the gravity-blended rule, eyelashes proximity, eyebrows the frontal projection.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np

from strandcap.core import HAIR_REGIONS, HeadMesh, Strands
from strandcap.geometry import MeshQuery
from strandcap.geometry.hair_regions import require_region_labels, strand_region_codes
from strandcap.stages.grounding.beard import BeardGroundingConfig, ground_beard
from strandcap.stages.grounding.eyebrow import EyebrowGroundingConfig, ground_eyebrow
from strandcap.stages.grounding.eyelash import EyelashGroundingConfig, ground_eyelash
from strandcap.stages.grounding.widths import WidthConfig, taper_widths

log = logging.getLogger(__name__)

GROUNDING_REGIONS = ("eyelash", "eyebrow", "mustache", "stubble", "beard")


#: Stage III fields that must be above 0, that are shares (0 to 1), and that are signed
#: (points and directions), for :func:`strandcap.config_checks.value_problems`.
POSITIVE_FIELDS = frozenset(
    {
        "beard.direction_mm",
        "eyelash.direction_mm",
        "eyebrow.strips",
        "beard.completion.neighbours",
        "beard.tips.window_mm",
        "eyelash.tips.window_mm",
        "eyebrow.tips.window_mm",
        "eyelash.completion.neighbours",
        "eyebrow.completion.neighbours",
        "widths.eyelash_mm",
        "widths.eyebrow_mm",
        "widths.mustache_mm",
        "widths.stubble_mm",
        "widths.beard_mm",
    }
)
FRACTION_FIELDS = frozenset(
    {"beard.gravity_weight", "beard.vote_fraction", "eyelash.vote_fraction", "widths.tip_share"}
)
SIGNED_FIELDS = frozenset({"eyebrow.front", "eyebrow.midline"})


@dataclass
class GroundingConfig:
    """Stage III.

    Attributes:
        region: eyelash, eyebrow, mustache, stubble, beard, or "auto" (per strand: the region
            it carries, else the mesh's face labels nearest its points on the skin; unlabelled
            places use the beard rule, the most general prior).
        beard: rule for beard, mustache and stubble (its ``region`` field is set per call).
        eyelash: rule for eyelashes.
        eyebrow: rule for eyebrows.
        widths: each region's root diameter and the taper to the tip, written with the
            strands (:mod:`strandcap.stages.grounding.widths`; a style, not a measurement).
    """

    region: str = "auto"
    beard: BeardGroundingConfig = field(default_factory=BeardGroundingConfig)
    eyelash: EyelashGroundingConfig = field(default_factory=EyelashGroundingConfig)
    eyebrow: EyebrowGroundingConfig = field(default_factory=EyebrowGroundingConfig)
    widths: WidthConfig = field(default_factory=WidthConfig)

    def problems(self) -> list[str]:
        """What is wrong with the values, one sentence each (empty when all is well): every
        number finite and at least 0 except the :data:`SIGNED_FIELDS`, the sizes in
        :data:`POSITIVE_FIELDS` above 0 and the shares in :data:`FRACTION_FIELDS` at most 1."""
        from strandcap.config_checks import value_problems

        return value_problems(self, "grounding.", POSITIVE_FIELDS, FRACTION_FIELDS, SIGNED_FIELDS)


def strand_regions(s: Strands, mesh: HeadMesh, query: MeshQuery) -> np.ndarray:
    """Hair region name per strand ``(S,)`` (object array) from the mesh labels
    (:func:`strandcap.geometry.hair_regions.strand_region_codes`; "beard" where none tells)."""
    return np.array(HAIR_REGIONS, object)[strand_region_codes(s, mesh, query)]


def ground(
    s: Strands,
    mesh: HeadMesh,
    gravity=(0.0, -1.0, 0.0),
    cfg: GroundingConfig | None = None,
    query: MeshQuery | None = None,
) -> Strands:
    """Ground traced strands region by region; returns root-first strands with UV roots.

    Args:
        s: traced strands (stage II output), any point order.
        mesh: tracked head mesh, mm.
        gravity: ``(3,)`` gravity direction in the mesh frame (the capture's).
        cfg: stage III configuration.
        query: prebuilt MeshQuery of ``mesh``.
    """
    cfg = cfg or GroundingConfig()
    q = query or MeshQuery(mesh)
    if cfg.region == "auto":
        require_region_labels(mesh)
        # the region a strand carries (stage II's region="auto", or a file's); the labels' vote
        # only for the others
        regions = np.array(HAIR_REGIONS, object)[s.region]
        unknown = np.flatnonzero(s.region == 0)
        if len(unknown):
            regions[unknown] = strand_regions(s[unknown], mesh, q)
    elif cfg.region in GROUNDING_REGIONS:
        regions = np.full(s.n_strands, cfg.region, object)
    else:
        raise ValueError(f"unknown region {cfg.region!r}; use auto or one of {', '.join(GROUNDING_REGIONS)}")
    parts = []
    for name in GROUNDING_REGIONS:
        pick = regions == name
        if not pick.any():
            continue
        part = s[pick]
        if name == "eyelash":
            parts.append(ground_eyelash(part, mesh, cfg.eyelash, q))
        elif name == "eyebrow":
            parts.append(ground_eyebrow(part, mesh, gravity, cfg.eyebrow, q))
        else:
            parts.append(ground_beard(part, mesh, gravity, replace(cfg.beard, region=name), q))
    return taper_widths(Strands.concatenate(parts), cfg.widths) if parts else Strands.empty()
