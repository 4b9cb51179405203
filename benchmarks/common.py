"""Shared helpers for benchmark scripts: timing, peak memory, machine facts, tables, JSON."""

from __future__ import annotations

import json
import os
import platform
import resource
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_gib": round(mem, 1),
        "python": platform.python_version(),
        "date": time.strftime("%Y-%m-%d"),
    }


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def best_of(fn, repeat: int = 3) -> tuple[float, object]:
    """Best wall time over ``repeat`` runs (machines here are shared and noisy)."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def report(name: str, rows: list[dict], extra: dict | None = None) -> None:
    """Print a table and write ``results/<name>.json``."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=name)
    for col in ("benchmark", "value", "goal", "ok"):
        table.add_column(col)
    for r in rows:
        ok = "" if r.get("ok") is None else ("yes" if r["ok"] else "NO")
        table.add_row(r["benchmark"], r["value"], r.get("goal", ""), ok)
    Console(width=180).print(table)
    RESULTS.mkdir(exist_ok=True)
    out = {"machine": machine(), "rows": rows, **(extra or {})}
    (RESULTS / f"{name}.json").write_text(json.dumps(out, indent=1))
