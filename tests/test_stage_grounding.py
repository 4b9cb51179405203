"""Stage III beard grounding: roots at the skin end, voting for strands off the skin."""

import numpy as np

from strandcap.core import Strands
from strandcap.geometry import MeshQuery
from strandcap.geometry.primitives import uv_sphere
from strandcap.stages.grounding import ground_beard

G = np.array([0.0, -1.0, 0.0])


def chin_strand(theta_deg, length=10.0, lift=0.2):
    """A strand leaving the sphere's lower front at the gravity-blended direction."""
    t = np.radians(theta_deg)
    p = 100.0 * np.array([0.0, -np.sin(t), np.cos(t)])
    n = p / 100.0
    r = 0.3 * n + 0.7 * G
    r /= np.linalg.norm(r)
    return p + lift * n + np.linspace(0, length, 21)[:, None] * r, p


def test_a_beard_strand_pointing_down_from_the_chin_gets_its_root_at_the_skin_end():
    mesh = uv_sphere(100.0, 48, 96)
    poly, skin = chin_strand(40)
    s = Strands.from_list([poly[::-1]])  # given tip first
    out = ground_beard(s, mesh, G)
    assert out.grounded.all()
    np.testing.assert_allclose(out.roots[0], skin, atol=0.5)
    assert MeshQuery(mesh).closest(out.roots).distance[0] < 1e-3
    np.testing.assert_allclose(out.root_uv, mesh.uv_at(out.root_face, out.root_bary), atol=1e-6)
    assert np.linalg.norm(out.tips[0] - poly[-1]) < 1e-4


def test_voting_decides_a_strand_with_no_consistent_end():
    mesh = uv_sphere(100.0, 48, 96)
    polys = [chin_strand(a)[0] for a in (30, 32, 34, 36, 38)]
    # a floating strand 3 mm off the skin, given tip first: neither end is near the mesh
    floating = chin_strand(34, lift=3.0)[0][::-1]
    out = ground_beard(Strands.from_list([*polys, floating]), mesh, G)
    # it is turned root-first like its neighbours (root = the end higher up)
    assert out.strand(5)[0, 1] > out.strand(5)[-1, 1]
    assert out.grounded[:5].all() and not out.grounded[5]
