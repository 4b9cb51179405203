"""Full-page PNG of a run's report.html, rendered by headless Chromium (Debian's `chromium`).

    python scripts/report_screenshot.py RUN/report.html docs/report/report.png [--width 1400]

Chromium's --screenshot captures one window, so the window is made taller than any report and
the empty page background below the last section is cropped away.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("png", type=Path)
    ap.add_argument("--width", type=int, default=1400)
    ap.add_argument("--max-height", type=int, default=12000)
    a = ap.parse_args()
    exe = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        print("report_screenshot: needs Chromium (Debian: apt-get install chromium)", file=sys.stderr)
        return 1
    if not a.report.is_file():
        print(f"report_screenshot: {a.report}: no such file", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "page.png"
        subprocess.run(
            [
                exe,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--hide-scrollbars",
                f"--window-size={a.width},{a.max_height}",
                f"--screenshot={raw}",
                a.report.resolve().as_uri(),
            ],
            check=True,
            capture_output=True,
            timeout=120,
        )
        img = cv2.imread(str(raw))
    bg = img[-1, -1].astype(int)
    rows = np.flatnonzero((np.abs(img.astype(int) - bg).sum(2) > 6).any(1))
    bottom = min(int(rows[-1]) + 24, img.shape[0]) if len(rows) else img.shape[0]
    a.png.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(a.png), img[:bottom], [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"{a.png}: {a.width} x {bottom} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
