"""Memory this process may still use, and a check before a step that would run out of it.

A trace too large for the machine is killed by the kernel part way, with no message and
nothing written. Stages II+III's peak memory is close to linear in the number of split
needle points (:func:`strandcap.stages.tracing.filtering.split_counts`), so the check runs
before the first large allocation and says, in one sentence, what it would need.

``STRANDCAP_MEMORY_CHECK=off`` skips the check (swap, or a machine whose limits this module
cannot read). ``STRANDCAP_MEMORY_LIMIT_GB=8`` holds the process to 8 GB where the machine
leaves more (a shared node running several captures at once).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from strandcap.core.errors import StrandcapError

log = logging.getLogger(__name__)

#: Stages II+III's peak resident memory, bytes: ``TRACE_BASE_BYTES + TRACE_BYTES_PER_POINT x
#: split points``. Measured with ``/usr/bin/time -v strandcap trace`` on stage-I-like beards
#: (2026-12-25, GB = 2^30 bytes): 0.68M points 0.42 GB, 2.04M 0.82 GB, 4.49M 1.37 GB; the
#: 4.2M-Gaussian long beard (18.9M points) 4.86 GB. The slope is 240-300 bytes a point; 300
#: and the intercept keep the estimate 6-15% above every measured peak.
TRACE_BASE_BYTES = 300 * 2**20
TRACE_BYTES_PER_POINT = 300
#: warn when the estimate passes this share of what the process may use; refuse past 1 / share
WARN_SHARE = 0.85
REFUSE_RATIO = 1.25


class MemoryLimitError(StrandcapError, MemoryError):
    """A step would need far more memory than this machine leaves the process."""


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_headroom() -> int | None:
    """Bytes left under a cgroup v2 memory limit (containers), or None without one."""
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit == "max":
            return None
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        return max(int(limit) - used, 0)
    except (OSError, ValueError):
        return None


def process_rss_bytes() -> int:
    """This process's resident memory now, bytes (0 where it cannot be read)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def memory_ceiling_bytes() -> int | None:
    """How large this process may grow, bytes: what it holds now plus what the machine (and
    a cgroup limit, where one is set) has available, at most ``STRANDCAP_MEMORY_LIMIT_GB``;
    None where none of these can be read."""
    free = [b for b in (_meminfo_available(), _cgroup_headroom()) if b is not None]
    ceiling = process_rss_bytes() + min(free) if free else None
    limit = os.environ.get("STRANDCAP_MEMORY_LIMIT_GB", "").strip()
    if limit:
        try:
            cap = float(limit) * 2**30
        except ValueError:
            raise StrandcapError(f"STRANDCAP_MEMORY_LIMIT_GB must be a number of GB, got {limit!r}") from None
        if not cap > 0:
            raise StrandcapError(f"STRANDCAP_MEMORY_LIMIT_GB must be above 0, got {limit!r}")
        ceiling = int(cap) if ceiling is None else min(ceiling, int(cap))
    return ceiling


def check_memory(need_bytes: float, what: str, ceiling_bytes: int | None = None) -> None:
    """Refuse (:class:`MemoryLimitError`) a step whose estimated peak ``need_bytes`` passes
    ``REFUSE_RATIO`` x the ceiling, and log a warning past ``WARN_SHARE`` of it. ``what``
    names the step for the sentence; ``ceiling_bytes`` defaults to :func:`memory_ceiling_bytes`."""
    if os.environ.get("STRANDCAP_MEMORY_CHECK", "").strip().lower() in ("off", "0", "no", "false"):
        return
    ceiling = memory_ceiling_bytes() if ceiling_bytes is None else ceiling_bytes
    if not ceiling:
        return
    gb = 2.0**30
    if need_bytes > REFUSE_RATIO * ceiling:
        raise MemoryLimitError(
            f"{what} would need about {need_bytes / gb:.1f} GB and this machine leaves "
            f"{ceiling / gb:.2g} GB: crop the Gaussians to the hair (`trace --crop`) or trace "
            "one region at a time, or set STRANDCAP_MEMORY_CHECK=off to try anyway"
        )
    if need_bytes > WARN_SHARE * ceiling:
        log.warning(
            "%s may need about %.1f GB, and this machine leaves %.2g GB: it may run out of memory",
            what,
            need_bytes / gb,
            ceiling / gb,
        )


def trace_peak_bytes(n_points: int) -> float:
    """Estimated peak resident memory of stages II+III on ``n_points`` split points, bytes."""
    return TRACE_BASE_BYTES + TRACE_BYTES_PER_POINT * float(n_points)
