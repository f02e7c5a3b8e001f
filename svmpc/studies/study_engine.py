"""One study engine for both scenario kinds: seeded starts, every method from the same ones, one report.

A study is the same three steps for a planar scenario and for an arm: its kind draws the seeded initial
states and makes every method's trials one job batch (:meth:`StudyKind.trials`); the engine runs the
batch (:func:`~svmpc.execution.batch_run.run_batch`: a local pool, Ray, a record for ``--resume``); the
kind turns the finished trials into its report (:meth:`StudyKind.report`), which has the table and
writes ``results.json`` and ``table.md``.  The study kinds are
:class:`~svmpc.studies.scenario_study.PlanarStudy` (a grid value, horizons, the continuous-time referee)
and :class:`~svmpc.studies.arm_study.ArmStudy` (the braking set or a learned value, the arm's plant,
the mesh referee).  :func:`svmpc.studies.study_kinds.run_any_study` (``svmpc.run_study``) picks the kind
from the scenario.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

from svmpc.execution import Executor, JobBatch, RecordSettings
from svmpc.execution.batch_run import run_batch


@dataclass(frozen=True)
class StudyTrials:
    """A study's trials as a batch: the jobs, what the record's fingerprint covers, whether the
    scenario can only run in this process (built in code: a worker cannot rebuild it), and the
    ``replays``: jobs made from the batch's results, run after it on the same executor and not
    recorded (the planar stress suite replays each failed rollout with the nominal task)."""

    batch: JobBatch
    jobs: list[Any]
    description: dict[str, Any]
    in_process: bool = False
    replays: Callable[[list[Any]], list[Any]] | None = None


@dataclass(frozen=True)
class StudyRun:
    """The trials' results in job order, the replays' results in theirs, the wall time (s) of both and
    where they ran."""

    results: list[Any]
    wall: float
    where: str
    replayed: list[Any] = field(default_factory=list)


class StudyReport(Protocol):
    """What a study produced: ``results`` (results.json's content), ``table`` (table.md's) and ``write``."""

    @property
    def results(self) -> dict[str, Any]: ...

    @property
    def table(self) -> str: ...

    def write(self, out: Path) -> list[Path]: ...


@dataclass(frozen=True)
class ResultsReport:
    """A report that is its results and their table, with the kind's own ``detail`` (e.g. the outcomes)."""

    results: dict[str, Any]
    table: str
    detail: Any = None

    def write(self, out: Path) -> list[Path]:
        """results.json and table.md in ``out``."""
        from svmpc.studies.study_report import write_results_and_table

        return list(write_results_and_table(out, self.results, self.table))


class StudyKind(Protocol):
    """The kind-specific parts of a study."""

    def trials(self) -> StudyTrials: ...

    def report(self, run: StudyRun, log: Callable[[str], None]) -> StudyReport: ...


def run_study_kind(kind: StudyKind, *, executor: Executor | None = None, workers: int = 1,
                   record: RecordSettings | None = None, progress: bool = True, log: Callable[[str], None] = print,
                   on_complete: Callable[[int, int], None] | None = None) -> StudyReport:
    """Run ``kind``'s trials (``executor``, else a local pool of ``workers``; ``record`` keeps the finished
    ones for ``--resume``), then its replays, and return its report."""
    trials = kind.trials()
    start = time.perf_counter()
    run = run_batch(trials.batch, trials.jobs, executor=executor, workers=workers, in_process=trials.in_process,
                    record=record, description=trials.description, progress=progress, log=log,
                    on_complete=on_complete)
    replayed: list[Any] = []
    if trials.replays is not None:
        replayed = run_batch(trials.batch, trials.replays(run.results), executor=executor, workers=workers,
                             in_process=trials.in_process, progress=False, log=log).results
    return kind.report(StudyRun(run.results, time.perf_counter() - start, run.where, replayed), log)
