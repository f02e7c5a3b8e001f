"""Progress of long batches that shows on a terminal *and* in a log file.

A rich progress bar is redrawn in place and is invisible when stdout is not a
terminal (a 20-minute study then prints nothing between its first and last
line).  :class:`ProgressReport` draws the bar on a terminal and otherwise
writes one flushed plain line per 10 % completed, or after ``min_interval_s``
without a line, whichever comes first::

    rollouts: 120/600 (20%), 95 s elapsed, about 380 s left
    rollouts: 600/600 done in 471 s

:func:`named_progress` does the same for the ``report(name, done, total)``
callbacks of the learned-value code.
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from typing import Any, Callable, Iterator, TextIO

Log = Callable[[str], None]


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def _rich_progress(stream: TextIO | None):
    """A rich Progress with the studies' columns, drawn on ``stream`` (None: rich's default console)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    columns = [TextColumn("[bold]{task.description}[/bold]"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[note]}")]
    kwargs = {} if stream is None else {"console": Console(file=stream)}
    return Progress(*columns, **kwargs)


class ProgressReport:
    """Progress of a counted batch: a rich bar on a terminal, plain lines otherwise.

    ``with ProgressReport("rollouts", len(jobs)) as bar: ... bar.advance()``.
    ``advance(count, note=...)`` may carry a short note (e.g. the current
    residual) shown after the counts, on the bar and in the lines.
    ``clock`` (default :func:`time.monotonic`) is injectable for tests.
    """

    def __init__(self, label: str, total: int, *, enabled: bool = True, log: Log | None = None,
                 min_interval_s: float = 15.0, stream: TextIO | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        self.label = label
        self.total = max(0, int(total))
        self.enabled = enabled
        self.min_interval_s = float(min_interval_s)
        self.completed = 0
        self._log = log
        self._given_stream = stream
        self._stream = stream if stream is not None else sys.stdout
        self._clock = clock or time.monotonic
        self._terminal = enabled and _is_terminal(self._stream)
        self._note = ""
        self._bar = None
        self._task = None
        self._start = self._clock()
        self._last_line = self._start
        self._last_tenth = 0

    # ------------------------------------------------------------ protocol
    def __enter__(self) -> "ProgressReport":
        self._start = self._last_line = self._clock()
        if self._terminal:
            self._bar = _rich_progress(self._given_stream)
            self._bar.__enter__()
            self._task = self._bar.add_task(self.label, total=self.total, note=self._note)
        return self

    def __exit__(self, *exc: Any) -> None:
        if not self.enabled:
            return
        if self._bar is not None:
            bar, self._bar = self._bar, None
            bar.__exit__(*exc)
            return
        if self._terminal:
            return
        elapsed = self._clock() - self._start
        if exc and exc[0] is not None:
            line = f"{self.label}: stopped at {self.completed}/{self.total} after {elapsed:.0f} s"
        else:
            line = f"{self.label}: {self.completed}/{self.total} done in {elapsed:.0f} s"
        self._emit(line + (f", {self._note}" if self._note else ""))

    def advance(self, count: int = 1, *, note: str | None = None) -> None:
        """``count`` more items done; ``note`` replaces the note shown after the counts."""
        self.completed += int(count)
        if note is not None:
            self._note = note
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(self._task, completed=self.completed, note=self._note)
            return
        if self._terminal or self.completed >= self.total:  # the final line reports completion
            return
        now = self._clock()
        tenth = 10 * self.completed // self.total
        if tenth > self._last_tenth or now - self._last_line >= self.min_interval_s:
            self._last_tenth, self._last_line = max(tenth, self._last_tenth), now
            self._emit(self._progress_line(now - self._start))

    # ------------------------------------------------------------ lines
    def _progress_line(self, elapsed: float) -> str:
        percent = 100 * self.completed // self.total
        line = f"{self.label}: {self.completed}/{self.total} ({percent}%), {elapsed:.0f} s elapsed"
        if self.completed > 0:
            left = elapsed * (self.total - self.completed) / self.completed
            line += f", about {left:.0f} s left"
        return line + (f", {self._note}" if self._note else "")

    def _emit(self, line: str) -> None:
        if self._log is not None:
            self._log(line)
        else:
            print(line, file=self._stream, flush=True)


@contextmanager
def named_progress(*, enabled: bool = True, log: Log | None = None, min_interval_s: float = 15.0,
                   stream: TextIO | None = None,
                   clock: Callable[[], float] | None = None) -> Iterator[Callable[[str, int, int], None]]:
    """A ``report(name, done, total)`` callback: one rich bar per name on a terminal, plain lines otherwise.

    ``done`` is absolute.  Off a terminal each name's batch is a :class:`ProgressReport`; it
    prints its final line when ``done`` reaches ``total``, and a new batch starts when ``done``
    goes back or ``total`` changes (a bar over the steps of repeated rollouts).
    """
    out = stream if stream is not None else sys.stdout
    if not enabled:
        yield lambda _name, _done, _total: None
        return
    if _is_terminal(out):
        from rich.console import Console
        from rich.progress import Progress

        with Progress(**({} if stream is None else {"console": Console(file=stream)})) as bar:
            tasks: dict[str, Any] = {}

            def draw(name: str, done: int, total: int) -> None:
                if name not in tasks:
                    tasks[name] = bar.add_task(name, total=total)
                bar.update(tasks[name], completed=done, total=total)

            yield draw
        return

    open_reports: dict[str, ProgressReport] = {}

    def report(name: str, done: int, total: int) -> None:
        current = open_reports.get(name)
        if current is not None and (total != current.total or done < current.completed):
            open_reports.pop(name).__exit__(None, None, None)
            current = None
        if current is None:
            current = ProgressReport(name, total, log=log, min_interval_s=min_interval_s, stream=out,
                                     clock=clock).__enter__()
            open_reports[name] = current
        if done > current.completed:
            current.advance(done - current.completed)
        if current.completed >= current.total:
            open_reports.pop(name).__exit__(None, None, None)

    exc_info: tuple[Any, Any, Any] = (None, None, None)
    try:
        yield report
    except BaseException:
        exc_info = sys.exc_info()
        raise
    finally:
        for name in list(open_reports):
            open_reports.pop(name).__exit__(*exc_info)
