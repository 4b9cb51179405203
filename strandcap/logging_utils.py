"""Logging set-up for the CLI (rich console handler) and progress bars for long loops."""

from __future__ import annotations

import logging


def setup_logging(verbose: int = 0, quiet: bool = False, log_file: str | None = None) -> None:
    """Route strandcap's loggers to a rich console handler (and optionally a file)."""
    from rich.console import Console
    from rich.logging import RichHandler

    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 0 else logging.INFO)
    handlers: list[logging.Handler] = [
        RichHandler(
            console=Console(stderr=True),
            show_path=verbose > 0,
            show_time=verbose > 0,
            markup=False,
            rich_tracebacks=True,
        )
    ]
    if log_file:
        fh = logging.FileHandler(log_file, encoding="utf-8")
        fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        handlers.append(fh)
    root = logging.getLogger("strandcap")
    root.handlers[:] = handlers
    root.setLevel(logging.DEBUG if log_file else level)
    for h in handlers[:1]:
        h.setLevel(level)
    root.propagate = False


def progress(iterable=None, total=None, desc: str = "", **kw):
    """A tqdm progress bar on stderr that hides itself for short loops (< 2 s)."""
    from tqdm.auto import tqdm

    opts = {"mininterval": 0.5, "delay": 2.0, "leave": False, **kw}
    return tqdm(iterable, total=total, desc=desc, **opts)
