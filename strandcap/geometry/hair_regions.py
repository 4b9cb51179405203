"""Hair regions from a head mesh's face labels (``HeadMesh.face_regions`` / ``region_names``).

A label names a part of the face (``"eyebrow_l"``, ``"upper_lid_r"``, ``"chin"``); the hair
region it stands for (eyelash, eyebrow, mustache, stubble, beard) comes from
:data:`LABEL_ALIASES` after any side suffix. Labels that stand for no hair region (``"skin"``,
``"eye_l"``) and unlabelled faces have none. Stage II traces each region with its preset
(``TracingConfig(region="auto")``) and stage III grounds each with its rule
(``GroundingConfig(region="auto")``).
"""

from __future__ import annotations

import numpy as np

from strandcap.core import HeadMesh, region_code

#: Mesh label names (lower case, before any ``_l``/``_r``/``.L`` suffix) that mean a hair region.
LABEL_ALIASES = {
    "eyelash": "eyelash",
    "lash": "eyelash",
    "lashes": "eyelash",
    "lash_strip": "eyelash",
    "lashstrip": "eyelash",
    "lashstrip_upper": "eyelash",
    "lashstrip_lower": "eyelash",
    "lid": "eyelash",
    "upper_lid": "eyelash",
    "lower_lid": "eyelash",
    "eyebrow": "eyebrow",
    "brow": "eyebrow",
    "mustache": "mustache",
    "moustache": "mustache",
    "stubble": "stubble",
    "beard": "beard",
    "chin": "beard",
    "jaw": "beard",
    "cheek": "beard",
    "cheeks": "beard",
    "neck": "beard",
}

_SIDE_SUFFIXES = ("_l", "_r", ".l", ".r", "_left", "_right", "-l", "-r")


def hair_region_of_label(name: str) -> str | None:
    """The hair region a mesh label stands for (``"eyebrow_l"`` -> ``"eyebrow"``), or None."""
    key = name.lower().strip()
    for suffix in _SIDE_SUFFIXES:
        if key.endswith(suffix):
            key = key[: -len(suffix)]
            break
    return LABEL_ALIASES.get(key)


def has_region_labels(mesh: HeadMesh) -> bool:
    """Whether ``mesh`` carries face labels with names."""
    return mesh.face_regions is not None and bool(mesh.region_names)


def face_hair_codes(mesh: HeadMesh) -> np.ndarray:
    """``(F,)`` int8 hair region code per face (an index into ``HAIR_REGIONS``; 0: the face's
    label stands for no hair region, or it has none)."""
    if not has_region_labels(mesh):
        return np.zeros(mesh.n_faces, np.int8)
    codes = np.array(
        [region_code(r) if (r := hair_region_of_label(n)) else 0 for n in mesh.region_names] + [0], np.int8
    )
    labels = mesh.face_regions.astype(np.int64)
    return codes[np.where((labels >= 0) & (labels < len(mesh.region_names)), labels, len(mesh.region_names))]
