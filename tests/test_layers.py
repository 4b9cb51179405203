"""The package's import arrows stay one-way (DESIGN.md): checked in fresh interpreters."""

import json
import subprocess
import sys

import pytest

FORBIDDEN = {
    # core imports no file format and no algorithm, and no heavy optional engine
    "strandcap.core": [
        "strandcap.io",
        "strandcap.geometry",
        "strandcap.render",
        "strandcap.stages",
        "strandcap.pipeline",
        "strandcap.cli",
        "open3d",
        "pxr",
        "torch",
        "cv2",
    ],
    "strandcap.io": [
        "strandcap.geometry",
        "strandcap.render",
        "strandcap.stages",
        "strandcap.pipeline",
        "strandcap.cli",
        "open3d",
        "torch",
    ],
    "strandcap.geometry": [
        "strandcap.render",
        "strandcap.stages",
        "strandcap.pipeline",
        "strandcap.cli",
        "pxr",
        "torch",
    ],
    # the rasterizer serves stages I and IV; it never reaches up into them
    "strandcap.render.rasterize": [
        "strandcap.stages",
        "strandcap.pipeline",
        "strandcap.cli",
        "strandcap.synth",
    ],
}


@pytest.mark.parametrize("module", sorted(FORBIDDEN))
def test_import_arrows(module):
    code = f"import sys, json, {module}; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = json.loads(out.stdout)
    bad = [m for m in loaded for f in FORBIDDEN[module] if m == f or m.startswith(f + ".")]
    assert not bad, f"{module} pulls in {sorted(set(bad))[:5]}"
