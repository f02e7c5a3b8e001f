"""Studies on a local 2-worker Ray cluster started by the test: equal to the local result, also when a worker dies.

The local reference runs in this process (the local executor with one worker;
tests/unit/studies/test_study_engine.py checks that the local pool gives the same for 1 and 2 workers).
"""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from svmpc.execution import LocalExecutor  # noqa: E402
from svmpc.execution.ray_executor import RayExecutor  # noqa: E402
from shipped_files import REPO_ROOT

GUSTS = REPO_ROOT / "examples" / "dubins4d_gusts.toml"


@pytest.fixture(scope="module")
def cluster():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=256 * 2**20)  # "local": a new cluster, never one running on the machine
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """A scenario file (coarse grid, 1 s rollouts) and its value artifact."""
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario

    folder = tmp_path_factory.mktemp("cluster")
    text = GUSTS.read_text().replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    path = folder / "tiny.toml"
    path.write_text(text.replace("duration = 6.0", "duration = 1.0"))
    scenario = load_scenario(path)
    _, value_path = resolve_value(scenario, None, folder / "cache", progress=False, log=lambda _: None)
    return scenario, value_path


def _run(tiny_study, executor):
    from svmpc.studies.scenario_study import ScenarioSource, StudyConfig, run_study

    scenario, value_path = tiny_study
    config = StudyConfig(trials=3, horizons=(10,), seed=5, workers=2)
    return run_study(ScenarioSource(scenario), value_path, config, progress=False, log=lambda _: None,
                     executor=executor)


def _same(first, second) -> None:
    """Every outcome equal (states bit for bit); solve times are measurements and may differ."""
    (results_a, outcomes_a), (results_b, outcomes_b) = first, second
    assert [(o.trial, o.method) for o in outcomes_a] == [(o.trial, o.method) for o in outcomes_b]
    for a, b in zip(outcomes_a, outcomes_b):
        assert (a.failed, a.failure_step, a.min_margin, a.cost, a.fallback_steps) == \
            (b.failed, b.failure_step, b.min_margin, b.cost, b.fallback_steps)
        assert a.states.tobytes() == b.states.tobytes()
        np.testing.assert_array_equal(a.qp_iterations, b.qp_iterations)
    strip = ("solve_ms", "solve_ms_median", "solve_ms_max")
    rows = [[{k: v for k, v in row.items() if k not in strip} for row in r["table"]] for r in (results_a, results_b)]
    assert rows[0] == rows[1]


@pytest.fixture(scope="module")
def local_result(tiny_study):
    return _run(tiny_study, LocalExecutor(1))


def test_a_study_on_a_two_worker_cluster_equals_the_local_result(cluster, tiny_study, local_result):
    executor = RayExecutor(workers=2, log=lambda _: None)
    on_cluster = _run(tiny_study, executor)
    assert executor.workers == 2 and "Ray" in executor.description
    _same(local_result, on_cluster)
    assert ray.is_initialized()  # the test's cluster is left running: the executor did not start it


def _job_processes() -> list:
    """This test's Ray worker processes now running a job (their title is ray::_ray_job)."""
    import psutil

    found = []
    for process in psutil.Process().children(recursive=True):
        try:
            if process.cmdline() and process.cmdline()[0].startswith("ray::_ray_job"):
                found.append(process)
        except psutil.Error:
            pass
    return found


def test_a_killed_worker_has_its_job_rerun_and_nothing_is_lost_or_counted_twice(cluster, tiny_study, local_result):
    killed: list[int] = []
    stop = threading.Event()

    def kill_one() -> None:
        while not stop.is_set() and not killed:
            running = _job_processes()
            if running:
                time.sleep(0.3)  # well inside the job (building the context or rolling out)
                try:
                    os.kill(running[0].pid, signal.SIGKILL)
                    killed.append(running[0].pid)
                except ProcessLookupError:
                    continue
            time.sleep(0.05)

    killer = threading.Thread(target=kill_one, daemon=True)
    killer.start()
    try:
        on_cluster = _run(tiny_study, RayExecutor(workers=2, log=lambda _: None))
    finally:
        stop.set()
        killer.join(5)
    assert killed, "no worker was killed: the test did not exercise a fault"
    _same(local_result, on_cluster)
    assert len(on_cluster[1]) == 6 and len({(o.trial, o.method) for o in on_cluster[1]}) == 6
