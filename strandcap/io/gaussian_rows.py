"""Screening the rows a Gaussian reader read: one check for every Gaussian format (3DGS ``.ply``,
native ``.npz``), so that a diverged training's NaN or zero-length rotations are refused, or left
out with ``drop_invalid``, in the same words whichever file they came in."""

from __future__ import annotations

import logging

import numpy as np

from strandcap.core import GaussianSet
from strandcap.core.errors import FormatError

log = logging.getLogger(__name__)


def screened_gaussians(path, drop_invalid: bool, means, log_scales, quats, opacity_logits, sh, labels=None):
    """A GaussianSet of the given rows (``means (N, 3)``, ``log_scales (N, 3)``, ``quats (N, 4)``,
    ``opacity_logits (N,)``, ``sh (N, K, 3)``, ``labels (N,)`` or None) read from ``path``.
    Rows with a non-finite value or a zero-length quaternion raise one FormatError, or with
    ``drop_invalid`` are left out (a warning counts them; all of them invalid is an error)."""
    arrays = [np.asarray(a) for a in (means, log_scales, quats, opacity_logits, sh)]
    n = len(arrays[0])
    bad = np.zeros(n, bool)
    for a in arrays:
        bad |= ~np.isfinite(a.reshape(n, -1)).all(1)
    with np.errstate(invalid="ignore", over="ignore"):
        bad |= ~(np.linalg.norm(np.asarray(quats, np.float64), axis=1) >= 1e-12)
    if bad.any():
        what = f"{int(bad.sum())} of {n} Gaussians hold non-finite values (NaN or inf)"
        what += " or zero-length rotations"
        if not drop_invalid or bad.all():
            hint = "" if bad.all() else "; trace, convert and merge read the others with --drop-invalid"
            raise FormatError(path, what + hint)
        log.warning("%s: %s; left out", path, what)
        keep = ~bad
        arrays = [a[keep] for a in arrays]
        labels = None if labels is None else np.asarray(labels)[keep]
    return GaussianSet(*arrays, labels)
