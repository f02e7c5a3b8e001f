"""One study engine for both scenario kinds: seeded starts, every method from the same ones, one report.

A study is the same three steps for a planar scenario and for an arm: its kind draws the seeded initial
states and makes every method's trials one job batch (:meth:`StudyKind.trials`); the engine runs the
batch (:func:`~svmpc.execution.batch_run.run_batch`: a local pool, Ray, a record for ``--resume``); the
kind turns the finished trials into its report (:meth:`StudyKind.report`), which has the table and
writes ``results.json`` and ``table.md``.  The kinds are
:class:`~svmpc.studies.scenario_study.PlanarStudy` (a grid value, horizons, the continuous-time referee)
and :class:`~svmpc.studies.arm_study.ArmStudy` (the braking set or a learned value, the arm's plant,
the mesh referee).  :func:`svmpc.studies.study_kinds.run_any_study` (``svmpc.run_study``) picks the kind
from the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol

from svmpc.execution import Executor, JobBatch, RecordSettings
from svmpc.execution.batch_run import BatchRun, run_batch


@dataclass(frozen=True)
class StudyTrials:
    """A study's trials as a batch: the jobs, what the record's fingerprint covers, and whether the
    scenario can only run in this process (built in code: a worker cannot rebuild it)."""

    batch: JobBatch
    jobs: list[Any]
    description: dict[str, Any]
    in_process: bool = False


class StudyReport(Protocol):
    """What a study produced: ``results`` (results.json's content), ``table`` (table.md's) and ``write``."""

    @property
    def results(self) -> dict[str, Any]: ...

    @property
    def table(self) -> str: ...

    def write(self, out: Path) -> list[Path]: ...


class StudyKind(Protocol):
    """The kind-specific parts of a study."""

    def trials(self) -> StudyTrials: ...

    def report(self, run: BatchRun, log: Callable[[str], None]) -> StudyReport: ...


def run_study_kind(kind: StudyKind, *, executor: Executor | None = None, workers: int = 1,
                   record: RecordSettings | None = None, progress: bool = True, log: Callable[[str], None] = print,
                   on_complete: Callable[[int, int], None] | None = None) -> StudyReport:
    """Run ``kind``'s trials (``executor``, else a local pool of ``workers``; ``record`` keeps the finished
    ones for ``--resume``) and return its report."""
    trials = kind.trials()
    run = run_batch(trials.batch, trials.jobs, executor=executor, workers=workers, in_process=trials.in_process,
                    record=record, description=trials.description, progress=progress, log=log,
                    on_complete=on_complete)
    return kind.report(run, log)
