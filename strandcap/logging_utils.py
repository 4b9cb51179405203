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


#: where stderr is no terminal (CI logs, batch jobs, output sent to a file), a bar's redraws
#: pile up in the log as one long line: progress is logged instead, at most once per this many
#: seconds and once when done (``STRANDCAP_PROGRESS=bar`` keeps the bar, ``=log`` forces lines)
LOG_PROGRESS_SECONDS = 30.0


def _bars_wanted() -> bool:
    """Whether :func:`progress` draws tqdm bars: on a terminal or in a notebook, unless
    ``STRANDCAP_PROGRESS`` says otherwise."""
    import os
    import sys

    mode = os.environ.get("STRANDCAP_PROGRESS", "").strip().lower()
    if mode in ("bar", "log"):
        return mode == "bar"
    stream = sys.stderr
    return bool(getattr(stream, "isatty", lambda: False)()) or "ipykernel" in sys.modules


def progress(iterable=None, total=None, desc: str = "", **kw):
    """A tqdm progress bar on stderr that hides itself for short loops (< 2 s); where stderr is
    no terminal, a :class:`LoggedProgress` with the same calls."""
    if not _bars_wanted():
        return LoggedProgress(iterable, total=total, desc=desc, **kw)
    from tqdm.auto import tqdm

    opts = {"mininterval": 0.5, "delay": 2.0, "leave": False, **kw}
    return tqdm(iterable, total=total, desc=desc, **opts)


class LoggedProgress:
    """The calls strandcap makes on a tqdm bar (``update``, ``set_postfix``, ``set_postfix_str``,
    ``close``, iteration, ``with``), as INFO lines on the ``strandcap.progress`` logger: "desc:
    n/total unit (percent), postfix", at most every ``interval`` s and once at the end of a loop
    that ran at least ``delay`` s (a short one logs nothing; its steps log their own lines)."""

    def __init__(
        self,
        iterable=None,
        total=None,
        desc: str = "",
        unit: str = "it",
        delay: float = 2.0,
        interval: float = LOG_PROGRESS_SECONDS,
        **_ignored,
    ):
        import time

        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)
        self.total, self.desc, self.unit = total, desc, unit
        self.delay, self.interval = delay, interval
        self.n, self.postfix = 0, ""
        self._clock = time.monotonic
        self._start = self._last = self._clock()
        self._logged_at = -1
        self._closed = False

    def __iter__(self):
        for item in self.iterable if self.iterable is not None else ():
            yield item
            self.update(1)
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def update(self, n: int = 1) -> None:
        self.n += n
        now = self._clock()
        if now - self._last >= self.interval:
            self._last = now
            self._log()

    def set_postfix(self, ordered_dict=None, refresh: bool = True, **kwargs) -> None:
        items = dict(ordered_dict or {}, **kwargs)
        self.postfix = ", ".join(f"{k}={v}" for k, v in items.items())

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        """Set the line's tail; with ``refresh``, also log the line when ``interval`` s have
        passed, so a long step that reports where it is (stitching's rounds) shows in logs."""
        self.postfix = str(s)
        now = self._clock()
        if refresh and now - self._last >= self.interval:
            self._last = now
            self._log()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._clock() - self._start >= self.delay and self._logged_at != self.n:
            self._log()

    def _log(self) -> None:
        self._logged_at = self.n
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        share = f" ({100.0 * self.n / self.total:.0f}%)" if self.total else ""
        tail = f", {self.postfix}" if self.postfix else ""
        logging.getLogger("strandcap.progress").info("%s: %s %s%s%s", self.desc, done, self.unit, share, tail)
