"""Stage III: grounding strands to roots on the tracked mesh (paper section 3.3). Beards and
mustaches (steps III.1 surface consistency and III.2 voting) are in place; completion of flying
strands, eyelashes and eyebrows follow."""

from strandcap.stages.grounding.beard import BeardGroundingConfig, ground_beard

__all__ = ["BeardGroundingConfig", "ground_beard"]
