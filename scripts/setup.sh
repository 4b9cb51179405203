#!/usr/bin/env bash
# Sets up a fresh machine for strandcap: Debian libraries, then a .venv with the package.
set -euo pipefail
cd "$(dirname "$0")/.."

# open3d (the mesh query engine) links against libusb at import time.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    if [ "$(id -u)" = "0" ]; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0
    elif command -v sudo >/dev/null; then
        sudo apt-get update -qq
        sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0
    else
        echo "setup: please install Debian's libusb-1.0-0 (needed by open3d)" >&2
        exit 1
    fi
fi

# A new venv takes about 2.5 GB, and pip's downloads more while it installs: say so up front
# rather than fail half-installed with "No space left on device".
need_kb=$((3 * 1024 * 1024))
free_kb=$(df -Pk . | awk 'NR == 2 {print $4}')
if [ ! -x .venv/bin/python ] && [ -n "$free_kb" ] && [ "$free_kb" -lt "$need_kb" ]; then
    echo "setup: only $((free_kb / 1024)) MB free on $(pwd)'s disk; strandcap's .venv needs about 3 GB while it installs" >&2
    exit 1
fi

PY=${PY:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# torch first and pinned, so nothing resolves to a CUDA build.
.venv/bin/python -m pip install -q "torch==2.13.0"
.venv/bin/python -m pip install -q -e ".[dev]"
.venv/bin/python -c "import strandcap, open3d, pxr, cv2, torch; print('strandcap', strandcap.__version__, 'ready; torch', torch.__version__)"
