"""Batches of independent jobs, run in this process, on a local process pool, or on a Ray cluster.

Every study hands its rollouts here as a :class:`~svmpc.execution.job_batch.JobBatch`:
a module-level ``run_job(context, job)`` and a picklable *workload* whose
``build()`` makes the context (scenario, value function, controllers) once per
worker process.  A job is a pure function of its inputs, so results are the
same in any order, on any number of workers, locally or on the cluster.

- :mod:`~svmpc.execution.batch_run`: one study's run (the executor picked, the record kept, the wall time),
  the same for every study of either kind.
- :mod:`~svmpc.execution.local_executor`: this process or a spawn pool (the default).
- :mod:`~svmpc.execution.ray_executor`: Ray, imported only when asked for (``--cluster``).
- :mod:`~svmpc.execution.executor_choice`: the ``--cluster`` value to an executor.
- :mod:`~svmpc.execution.job_record`: finished jobs as JSON lines, for ``--resume``, held by one run.
- :mod:`~svmpc.execution.result_checks`: what a study asks of a result read back from a record.
"""

from svmpc.execution.executor import Executor
from svmpc.execution.executor_choice import executor_for, parse_cluster
from svmpc.execution.job_batch import JobBatch
from svmpc.execution.job_record import JobRecord, RecordSettings
from svmpc.execution.local_executor import LocalExecutor
from svmpc.execution.staged_file import StagedFile

__all__ = ["Executor", "JobBatch", "JobRecord", "LocalExecutor", "RecordSettings", "StagedFile", "executor_for", "parse_cluster"]
