"""Progress where stderr is no terminal: log lines instead of bar redraws."""

import logging

from strandcap.logging_utils import LoggedProgress, progress


class _Lines(logging.Handler):
    def __init__(self):
        super().__init__(logging.INFO)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def _listen():
    logger = logging.getLogger("strandcap.progress")
    handler = _Lines()
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    return logger, handler


def test_progress_logs_lines_where_stderr_is_no_terminal(monkeypatch):
    monkeypatch.setenv("STRANDCAP_PROGRESS", "log")
    logger, seen = _listen()
    try:
        bar = progress(total=4, desc="stage I gaussians", unit="it", delay=0.0)
        assert isinstance(bar, LoggedProgress)
        bar.interval = 0.0  # a line per update
        with bar:
            bar.update(1)
            bar.set_postfix(loss="0.1000", gaussians="52")
            bar.update(3)
        assert bar.n == 4
        assert seen.lines == [
            "stage I gaussians: 1/4 it (25%)",
            "stage I gaussians: 4/4 it (100%), loss=0.1000, gaussians=52",
        ]
        # a loop shorter than its delay logs nothing; iteration yields every item
        seen.lines.clear()
        assert list(progress(range(3), desc="views", delay=60.0)) == [0, 1, 2]
        assert seen.lines == []
    finally:
        logger.removeHandler(seen)


def test_a_long_step_that_says_where_it_is_shows_in_the_log(monkeypatch):
    monkeypatch.setenv("STRANDCAP_PROGRESS", "log")
    logger, seen = _listen()
    try:
        clock = [0.0]
        bar = progress(total=9, desc="stage II+III", unit="step", delay=0.0)
        bar._clock = lambda: clock[0]
        bar._start = bar._last = 0.0
        bar.set_postfix_str("stitch: round 1")  # before the interval: no line
        clock[0] = 31.0
        bar.set_postfix_str("stitch: round 2")
        bar.set_postfix_str("stitch: round 3", refresh=False)
        assert seen.lines == ["stage II+III: 0/9 step (0%), stitch: round 2"]
        bar.close()
    finally:
        logger.removeHandler(seen)


def test_progress_draws_a_bar_when_asked(monkeypatch):
    from tqdm.auto import tqdm

    monkeypatch.setenv("STRANDCAP_PROGRESS", "bar")
    bar = progress(total=2, desc="x")
    try:
        assert isinstance(bar, tqdm)
    finally:
        bar.close()
