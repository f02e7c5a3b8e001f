"""The planar study among a moving agent: SV-MPC in the agent's frame, the one-period check, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_runner import svmpc_in_process
from shipped_files import tiny_pursuit_text
from svmpc.control.scenario_controller import controller_for_scenario
from svmpc.control.relative_frame import RelativeFrameController
from svmpc.control.step_record import ControlSource
from svmpc.safety.scenario_value import compute_value
from svmpc.scenarios.scenario_file import load_scenario


@pytest.fixture(scope="module")
def pursuit(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("pursuit")
    (folder / "pursuit.toml").write_text(tiny_pursuit_text())
    return folder


def test_the_controller_plans_in_the_agents_frame_and_checks_one_period(pursuit: Path) -> None:
    scenario = load_scenario(pursuit / "pursuit.toml")
    value = compute_value(scenario, progress=False)
    agent = np.array([1.0, -2.0])
    controller = RelativeFrameController(controller_for_scenario(scenario, value), scenario, lambda: agent)
    x = np.array([-2.0, 0.5, 0.0, 1.0])  # relative to the agent
    control, record = controller.step(x)
    assert controller.inner.task.goal == pytest.approx((3.0 - 1.0, 0.0 + 2.0))  # the goal in the agent's frame
    assert record.source in (ControlSource.SOLVER, ControlSource.SAFE_CONTROL) and np.isfinite(control).all()
    # right next to the disc every direction the agent can step in must keep V >= 0: the check refuses
    near = np.array([0.55, 0.0, np.pi, 2.0])  # heading into the agent at full speed
    assert not controller.one_step_safe(near)
    assert controller.one_step_safe(np.array([3.5, 0.0, 0.0, 2.0]))
    far = np.array([3.5, 0.0, 0.0, 2.0])  # the check holds the terminal rule's level, not just V >= 0
    value = float(controller.value_function.value_and_gradient(far)[0])
    assert controller.one_step_safe(far, value - 0.05) and not controller.one_step_safe(far, value + 0.05)


def test_study_among_a_pursuer_records_reach_and_the_referee(pursuit: Path, tmp_path: Path) -> None:
    run = svmpc_in_process("study", "--scenario", pursuit / "pursuit.toml", "--trials", 2, "--workers", 1,
                           "--out", tmp_path / "out", "--cache", tmp_path / "cache", "--no-certify", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert "no certificate" in results["initial_states_from"]
    for row in results["table"]:
        assert {"reached", "time_to_goal_median", "one_step_overrides"} <= set(row)
        assert row["referee_collisions"] is not None
    assert "agent" in results["plant"] and "agent" in results["referee"]
    assert "Reach, time to goal" in (tmp_path / "out" / "table.md").read_text()


@pytest.mark.parametrize("verb", [["run"], ["stress"], ["sweep", "--grid", "horizon=10"], ["compare"]])
def test_verbs_that_do_not_move_agents_refuse_a_mover_scenario(pursuit: Path, tmp_path: Path, verb: list) -> None:
    run = svmpc_in_process(*verb, "--scenario", pursuit / "pursuit.toml", cwd=tmp_path)
    assert run.returncode == 2
    assert "has a [mover]" in run.stderr and len(run.stderr.strip().splitlines()) == 1
