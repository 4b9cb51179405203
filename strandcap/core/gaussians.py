"""The ``GaussianSet`` container: 3D Gaussians as stage I produces them (paper section 3.1)."""

from __future__ import annotations

import numpy as np

from strandcap.core._checks import as_array, check_len

#: Zeroth-order real spherical-harmonic constant (colour = 0.5 + SH_C0 * f_dc).
SH_C0 = 0.28209479177387814


class GaussianSet:
    """Anisotropic 3D Gaussians in millimetres.

    Args:
        means: ``(N, 3)`` float32 centres, mm.
        log_scales: ``(N, 3)`` float32 natural-log standard deviations along the local axes.
        quats: ``(N, 4)`` float32 rotations as (w, x, y, z); any non-zero norm (normalised on use).
        opacity_logits: ``(N,)`` float32; opacity = sigmoid(logit).
        sh: ``(N, K, 3)`` float32 spherical-harmonic colour coefficients, ``K = (deg + 1)^2``
            (``K = 1`` is the DC term only). Colour = 0.5 + SH_C0 * sh[:, 0].
        labels: optional ``(N,)`` int32 per-Gaussian labels (e.g. region or stage flags).

    Arrays are numpy; stages move them to torch on the device they compute on.
    """

    __slots__ = ("means", "log_scales", "quats", "opacity_logits", "sh", "labels")

    def __init__(self, means, log_scales, quats, opacity_logits, sh=None, labels=None):
        own = "GaussianSet"
        self.means = as_array("means", means, np.float32, (None, 3), owner=own)
        n = self.means.shape[0]
        self.log_scales = as_array("log_scales", log_scales, np.float32, (None, 3), owner=own)
        self.quats = as_array("quats", quats, np.float32, (None, 4), owner=own)
        self.opacity_logits = as_array("opacity_logits", opacity_logits, np.float32, (None,), owner=own)
        if sh is None:
            sh = np.zeros((n, 1, 3), np.float32)
        self.sh = as_array("sh", sh, np.float32, (None, None, 3), owner=own)
        for name in ("log_scales", "quats", "opacity_logits", "sh"):
            check_len(name, getattr(self, name), n, "Gaussians", own)
        k = self.sh.shape[1]
        deg = int(round(np.sqrt(k))) - 1
        if k < 1 or (deg + 1) ** 2 != k:
            raise ValueError(f"GaussianSet.sh must have (deg+1)^2 coefficients per colour, got {k}")
        if n and np.any(np.linalg.norm(self.quats, axis=1) < 1e-12):
            raise ValueError("GaussianSet.quats holds zero-length quaternions")
        self.labels = None
        if labels is not None:
            self.labels = as_array("labels", labels, np.int32, (None,), owner=own)
            check_len("labels", self.labels, n, "Gaussians", own)

    @classmethod
    def from_activated(cls, means, scales, quats, opacities, colors=None, labels=None):
        """Build from activated values: ``scales (N, 3)`` > 0, ``opacities (N,)`` in (0, 1),
        ``colors (N, 3)`` RGB in [0, 1] (stored as the SH DC term)."""
        scales = np.asarray(scales, np.float64)
        if np.any(scales <= 0):
            raise ValueError("GaussianSet scales must be positive")
        op = np.clip(np.asarray(opacities, np.float64), 1e-7, 1 - 1e-7)
        sh = None
        if colors is not None:
            sh = ((np.asarray(colors, np.float64) - 0.5) / SH_C0)[:, None, :]
        return cls(means, np.log(scales), quats, np.log(op / (1 - op)), sh, labels)

    @classmethod
    def empty(cls, sh_degree: int = 0) -> GaussianSet:
        k = (sh_degree + 1) ** 2
        z = np.zeros
        return cls(z((0, 3)), z((0, 3)), z((0, 4)), z(0), z((0, k, 3)))

    def __len__(self) -> int:
        return self.means.shape[0]

    @property
    def sh_degree(self) -> int:
        return int(round(np.sqrt(self.sh.shape[1]))) - 1

    @property
    def scales(self) -> np.ndarray:
        """Standard deviations ``(N, 3)``, mm."""
        return np.exp(self.log_scales)

    @property
    def opacities(self) -> np.ndarray:
        """Opacities in (0, 1) ``(N,)``."""
        return 1.0 / (1.0 + np.exp(-self.opacity_logits))

    @property
    def colors(self) -> np.ndarray:
        """View-independent RGB ``(N, 3)`` from the DC term, clipped to [0, 1]."""
        return np.clip(0.5 + SH_C0 * self.sh[:, 0], 0.0, 1.0)

    def rotation_matrices(self) -> np.ndarray:
        """Rotation matrices ``(N, 3, 3)`` of the normalised wxyz quaternions."""
        return quat_to_matrix(self.quats)

    def principal_axes(self) -> np.ndarray:
        """Unit direction of the largest scale ``(N, 3)`` (undirected)."""
        r = self.rotation_matrices()
        k = np.argmax(self.log_scales, axis=1)
        return r[np.arange(len(self)), :, k]

    def covariances(self) -> np.ndarray:
        """Covariances ``(N, 3, 3)`` = R diag(s^2) R^T, mm^2."""
        r = self.rotation_matrices()
        s2 = np.exp(2.0 * self.log_scales.astype(np.float64))
        return np.einsum("nij,nj,nkj->nik", r, s2, r)

    def subset(self, index) -> GaussianSet:
        """Gaussians selected by an index array or boolean mask."""
        return GaussianSet(
            self.means[index],
            self.log_scales[index],
            self.quats[index],
            self.opacity_logits[index],
            self.sh[index],
            None if self.labels is None else self.labels[index],
        )

    @classmethod
    def concatenate(cls, parts) -> GaussianSet:
        parts = list(parts)
        if not parts:
            return cls.empty()
        labels = None
        if all(p.labels is not None for p in parts):
            labels = np.concatenate([p.labels for p in parts])
        cat = np.concatenate
        return cls(
            cat([p.means for p in parts]),
            cat([p.log_scales for p in parts]),
            cat([p.quats for p in parts]),
            cat([p.opacity_logits for p in parts]),
            cat([p.sh for p in parts]),
            labels,
        )

    def allclose(self, other: GaussianSet, atol: float = 1e-6) -> bool:
        if not isinstance(other, GaussianSet) or len(self) != len(other):
            return False
        for k in self.__slots__:
            a, b = getattr(self, k), getattr(other, k)
            if (a is None) != (b is None):
                return False
            if a is not None and (a.shape != b.shape or not np.allclose(a, b, atol=atol)):
                return False
        return True

    def __repr__(self) -> str:
        return f"GaussianSet({len(self)} Gaussians, sh_degree={self.sh_degree})"


def quat_to_matrix(quats: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` from wxyz quaternions ``(N, 4)`` (normalised here)."""
    q = np.asarray(quats, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """wxyz unit quaternions ``(N, 4)`` (w >= 0) from rotation matrices ``(N, 3, 3)``."""
    r = np.asarray(r, dtype=np.float64)
    m = r.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    # Shepperd's method: pick the numerically largest component per matrix.
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((m.shape[0], 4))
    for case in range(4):
        sel = k == case
        if not np.any(sel):
            continue
        a = m[sel]
        if case == 0:
            s = np.sqrt(1.0 + tr[sel]) * 2
            q[sel] = np.stack(
                [
                    0.25 * s,
                    (a[:, 2, 1] - a[:, 1, 2]) / s,
                    (a[:, 0, 2] - a[:, 2, 0]) / s,
                    (a[:, 1, 0] - a[:, 0, 1]) / s,
                ],
                1,
            )
        elif case == 1:
            s = np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2]) * 2
            q[sel] = np.stack(
                [
                    (a[:, 2, 1] - a[:, 1, 2]) / s,
                    0.25 * s,
                    (a[:, 0, 1] + a[:, 1, 0]) / s,
                    (a[:, 0, 2] + a[:, 2, 0]) / s,
                ],
                1,
            )
        elif case == 2:
            s = np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2]) * 2
            q[sel] = np.stack(
                [
                    (a[:, 0, 2] - a[:, 2, 0]) / s,
                    (a[:, 0, 1] + a[:, 1, 0]) / s,
                    0.25 * s,
                    (a[:, 1, 2] + a[:, 2, 1]) / s,
                ],
                1,
            )
        else:
            s = np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1]) * 2
            q[sel] = np.stack(
                [
                    (a[:, 1, 0] - a[:, 0, 1]) / s,
                    (a[:, 0, 2] + a[:, 2, 0]) / s,
                    (a[:, 1, 2] + a[:, 2, 1]) / s,
                    0.25 * s,
                ],
                1,
            )
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(r.shape[:-2] + (4,))
