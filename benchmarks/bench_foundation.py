"""Foundation benchmarks (issue 2): mesh queries and strand file writing.

- 1M near-surface closest-point queries with UVs on a 100k-triangle head-sized mesh (goal < 3 s)
- a 1024x1024 depth map of that mesh by ray casting (goal < 0.3 s)
- writing 60k strands x 32 points to .usdc (goal < 0.5 s) and to .hair (reported)

Run: ``.venv/bin/python benchmarks/bench_foundation.py``. Prints a table, writes
benchmarks/results/bench_foundation.json.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import best_of, peak_rss_mb, report  # noqa: E402

from strandcap.core import Cameras, Strands  # noqa: E402
from strandcap.geometry import MeshQuery  # noqa: E402
from strandcap.geometry.primitives import uv_sphere  # noqa: E402
from strandcap.io import read_strands, write_strands  # noqa: E402


def head_mesh():
    # a head-sized ellipsoid (semi-axes 75 x 110 x 95 mm), ~100k triangles, with UVs
    return uv_sphere(radius=1.0, n_lat=224, n_lon=224, axes=(75.0, 110.0, 95.0))


def near_surface_points(mesh, n, rng):
    f = rng.integers(0, mesh.n_faces, n)
    b = rng.dirichlet([1, 1, 1], n)
    p = mesh.point_at(f, b)
    return p + mesh.normal_at(f, b) * rng.uniform(-2.0, 2.0, (n, 1))


def camera_1024(mesh):
    vm = np.eye(4)
    vm[2, 3] = 450.0  # camera on +z... looking down -z in world: rotate 180 deg about y
    vm[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    vm[:3, 3] = [0, 0, 450.0]
    K = np.array([[2000.0, 0, 512], [0, 2000.0, 512], [0, 0, 1]])
    return Cameras(vm[None], K[None], [1024], [1024])


def strands_60k(rng):
    s, n = 60_000, 32
    roots = rng.normal(0, 50, (s, 1, 3))
    steps = rng.normal(0, 0.3, (s, n, 3)).cumsum(1)
    pts = (roots + steps).reshape(-1, 3)
    return Strands(
        pts,
        np.arange(s + 1) * n,
        root_uv=rng.random((s, 2)),
        root_face=rng.integers(0, 1000, s),
        root_bary=rng.dirichlet([1, 1, 1], s),
        region=np.full(s, 5),
        grounded=np.ones(s, bool),
        widths=np.full(s * n, 0.06, np.float32),
    )


def main():
    rng = np.random.default_rng(0)
    rows = []
    mesh = head_mesh()
    t_build, q = best_of(lambda: MeshQuery(mesh), 1)
    rows.append({"benchmark": f"BVH build ({mesh.n_faces} triangles)", "value": f"{t_build:.3f} s"})

    pts = near_surface_points(mesh, 1_000_000, rng)
    t_cp, res = best_of(lambda: q.closest(pts))
    assert np.all(np.isfinite(res.uv)) and res.distance.max() < 2.1
    rows.append(
        {
            "benchmark": "1M near-surface closest points + face/bary/UV",
            "value": f"{t_cp:.2f} s",
            "goal": "< 3 s",
            "ok": t_cp < 3.0,
            "seconds": t_cp,
        }
    )
    t_in, _ = best_of(lambda: q.contains(pts[:1_000_000], method="parity"), 1)
    rows.append({"benchmark": "1M inside tests (ray parity)", "value": f"{t_in:.2f} s", "seconds": t_in})

    cams = camera_1024(mesh)
    t_d, depth = best_of(lambda: q.depth_map(cams, 0))
    hit = np.isfinite(depth).mean()
    rows.append(
        {
            "benchmark": f"1024x1024 depth map ({100 * hit:.0f}% pixels hit)",
            "value": f"{t_d:.3f} s",
            "goal": "< 0.3 s",
            "ok": t_d < 0.3,
            "seconds": t_d,
        }
    )

    s = strands_60k(rng)
    with tempfile.TemporaryDirectory() as tmp:
        for ext, goal in ((".usdc", 0.5), (".hair", None), (".npz", None), (".usda", None)):
            path = Path(tmp) / f"groom{ext}"
            t_w, _ = best_of(lambda path=path: write_strands(s, path))
            t_r, back = best_of(lambda path=path: read_strands(path))
            assert back.n_strands == s.n_strands
            mb = path.stat().st_size / 2**20
            rows.append(
                {
                    "benchmark": f"write 60k x 32 strands {ext} ({mb:.0f} MB)",
                    "value": f"{t_w:.3f} s",
                    "goal": f"< {goal} s" if goal else "",
                    "ok": (t_w < goal) if goal else None,
                    "seconds": t_w,
                }
            )
            rows.append(
                {"benchmark": f"read 60k x 32 strands {ext}", "value": f"{t_r:.3f} s", "seconds": t_r}
            )
    rows.append({"benchmark": "peak RSS", "value": f"{peak_rss_mb():.0f} MB"})
    report("bench_foundation", rows)


if __name__ == "__main__":
    main()
