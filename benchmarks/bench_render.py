"""Rasterizer speed and memory (issue 5): forward + backward, the numba fast path against the
torch reference, side by side in one run; each measurement in a child process for its own peak
memory.

    .venv/bin/python benchmarks/bench_render.py
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import report  # noqa: E402

CHILD = r"""
import json, resource, sys, time
import numpy as np, torch
from strandcap.render.rasterize import rasterize
torch.set_num_threads(2)
n, res, channels, reps = (int(x) for x in sys.argv[1:4] + sys.argv[5:6])
backend = sys.argv[4]
g = torch.Generator().manual_seed(0)
# hair-like needles (~1 mm) filling a 100 mm box 300 mm in front of the camera, which the view
# spans: footprints of a few pixels, like stage I of a face crop
means = torch.cat([(torch.rand(n, 2, generator=g) - 0.5) * 100, 300 + 60 * torch.rand(n, 1, generator=g)], 1)
quats = torch.randn(n, 4, generator=g)
log_scales = torch.log(torch.tensor([0.5, 0.05, 0.05]) * (0.5 + torch.rand(n, 3, generator=g)))
opac = 0.2 + 0.7 * torch.rand(n, generator=g)
feats = torch.rand(n, channels - 1, generator=g)  # + depth = channels composited values
params = [x.float().requires_grad_(True) for x in (means, quats, log_scales, opac, feats)]
f = 3.0 * res
K = torch.tensor([[f, 0, res / 2], [0, f, res / 2], [0, 0, 1.0]])
md = torch.full((res, res), 330.0)  # a skin plane in the middle of the box: gating does work
times = []
for r in range(reps + 1):
    for p in params:
        p.grad = None
    t = time.perf_counter()
    out = rasterize(*params, torch.eye(4), K, res, res, mesh_depth=md, backend=backend)
    loss = out.features.sum() + out.alpha.sum() + 1e-3 * out.depth.sum()
    loss.backward()
    if r:
        times.append(time.perf_counter() - t)  # the first run compiles / warms up
cover = float((out.alpha > 0.01).float().mean())
print(json.dumps({"seconds": min(times), "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "coverage": cover}))
"""


def measure(n, res, channels, backend, reps=3):
    r = subprocess.run(
        [sys.executable, "-c", CHILD, str(n), str(res), str(channels), backend, str(reps)],
        capture_output=True,
        text=True,
    )
    if r.returncode:
        raise SystemExit(r.stderr)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    rows = []
    for n, res, goal in ((50_000, 256, True), (200_000, 512, False)):
        fast = measure(n, res, 7, "numba")
        ref = measure(n, res, 7, "torch", reps=1 if n > 100_000 else 2)
        ratio = ref["seconds"] / fast["seconds"]
        rows.append(
            {
                "benchmark": f"{n // 1000}k Gaussians, {res}x{res}, 7 channels, forward+backward "
                f"({100 * fast['coverage']:.0f}% of pixels covered)",
                "value": f"numba {fast['seconds']:.2f} s ({fast['peak_mb']:.0f} MB peak), torch reference "
                f"{ref['seconds']:.2f} s ({ref['peak_mb']:.0f} MB peak): {ratio:.1f}x",
                "goal": ">= 4x, < 1 GB" if goal else "reported",
                "ok": (ratio >= 4 and fast["peak_mb"] < 1024) if goal else None,
            }
        )
    report("bench_render", rows)


if __name__ == "__main__":
    main()
