"""Stage III: grounding strands to roots on the tracked mesh (paper section 3.3): beards and
mustaches (surface consistency with a gravity-blended reference, voting, completion),
eyelashes (proximity, then voting and completion) and eyebrows (mirrored frontal projection with
the quadrant rule). :func:`ground` dispatches by region."""

from strandcap.geometry.hair_regions import hair_region_of_label
from strandcap.stages.grounding.beard import BeardGroundingConfig, beard_root_ends, ground_beard
from strandcap.stages.grounding.common import (
    CompletionConfig,
    complete_flying,
    complete_flying_reference,
    snap_roots,
    vote_roots,
)
from strandcap.stages.grounding.eyebrow import (
    EyebrowGroundingConfig,
    eyebrow_root_ends,
    eyebrow_strips,
    frontal_coordinates,
    ground_eyebrow,
)
from strandcap.stages.grounding.eyelash import EyelashGroundingConfig, eyelash_root_ends, ground_eyelash
from strandcap.stages.grounding.regions import (
    GROUNDING_REGIONS,
    GroundingConfig,
    ground,
    strand_regions,
)
from strandcap.stages.grounding.widths import WidthConfig, taper_widths, taper_widths_reference

__all__ = [
    "GROUNDING_REGIONS",
    "BeardGroundingConfig",
    "CompletionConfig",
    "EyebrowGroundingConfig",
    "EyelashGroundingConfig",
    "GroundingConfig",
    "WidthConfig",
    "beard_root_ends",
    "complete_flying",
    "complete_flying_reference",
    "eyebrow_root_ends",
    "eyebrow_strips",
    "eyelash_root_ends",
    "frontal_coordinates",
    "ground",
    "ground_beard",
    "ground_eyebrow",
    "ground_eyelash",
    "hair_region_of_label",
    "snap_roots",
    "strand_regions",
    "taper_widths",
    "taper_widths_reference",
    "vote_roots",
]
