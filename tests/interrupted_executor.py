"""A local executor interrupted (as by Ctrl-C) after a number of jobs: the resume tests' stand-in for a user."""

from __future__ import annotations

from svmpc.execution import LocalExecutor


class InterruptedExecutor(LocalExecutor):
    """The local executor in this process, raising KeyboardInterrupt after ``count`` jobs (never for None);
    ``ran`` counts the jobs it ran."""

    def __init__(self, count: int | None = None):
        super().__init__(1)
        self.count, self.ran = count, 0

    def _completions(self, batch, jobs):
        for item in super()._completions(batch, jobs):
            if self.ran == self.count:
                raise KeyboardInterrupt
            self.ran += 1
            yield item
