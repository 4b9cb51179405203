"""Errors strandcap raises on bad input.

Every message is one sentence that names the file (when there is one) and the problem, so the
CLI can print it as is and exit non-zero without a traceback.
"""

from __future__ import annotations

import os


class StrandcapError(Exception):
    """Base class of every error strandcap reports to a user."""


class FormatError(StrandcapError, ValueError):
    """A file is unreadable, truncated, of the wrong kind, or holds invalid values."""

    def __init__(self, path: str | os.PathLike | None, problem: str):
        self.path = None if path is None else os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)


class CaptureError(StrandcapError, ValueError):
    """A capture (images, mattes, cameras, mesh) is inconsistent or invalid.

    ``problems`` holds every problem found; the message is the first one plus a count.
    """

    def __init__(self, problems: list[str] | str):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        first = self.problems[0] if self.problems else "invalid capture"
        more = len(self.problems) - 1
        suffix = f" (and {more} more problem{'s' * (more > 1)}; run `strandcap validate`)" if more else ""
        super().__init__(first + suffix)
