"""``--cluster`` and ``--resume`` on ``svmpc compare`` (also ``--robust``) and ``stress``: a malformed address
is one line and exit 2; a rerun with ``--resume`` skips every finished job and writes the same results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from shipped_files import REPO_ROOT

GUSTS = REPO_ROOT / "examples" / "dubins4d_gusts.toml"

COMMANDS = {
    "compare": ["compare", "--disturbance", "0,1", "--controllers", "sv-mpc,baseline"],
    "robustness": ["compare", "--robust", "--disturbance", "0,1"],
    "stress": ["stress", "--families", "goal_in_obstacle"],
}
ROLLOUTS = {"compare": 2 * 2, "robustness": 3 * 2, "stress": 2}  # one trial each


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("batch")
    text = GUSTS.read_text().replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    (folder / "tiny.toml").write_text(text.replace("duration = 6.0", "duration = 0.3"))
    return folder


def _run(name: str, out: str, *extra: str) -> list[str]:
    return [*COMMANDS[name], "--scenario", "tiny.toml", "--trials", "1", "--workers", "1", "--horizon", "10",
            "--cache", "cache", "--out", out, *extra]


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_malformed_cluster_address_is_one_line(name, tmp_path, svmpc_main):
    (tmp_path / "tiny.toml").write_text(GUSTS.read_text())
    status, _, err = svmpc_main(_run(name, "out", "--cluster", "no-port"), tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "--cluster" in lines[0], lines
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_resume_skips_the_finished_jobs_and_gives_the_same_results(name, folder, svmpc_main):
    status, _, err = svmpc_main(_run(name, name), folder)
    assert status == 0, err
    first = json.loads((folder / name / "results.json").read_text())
    record = (folder / name / "jobs.jsonl").read_text().splitlines()
    assert len(record) == 1 + ROLLOUTS[name]  # the header and every rollout
    status, out, err = svmpc_main(_run(name, name, "--resume"), folder)
    assert status == 0, err
    assert f"{ROLLOUTS[name]} of {ROLLOUTS[name]} rollouts already done (jobs.jsonl): skipped" in out + err
    again = json.loads((folder / name / "results.json").read_text())
    first.pop("wall_time_s"), again.pop("wall_time_s")
    assert again == first


def test_stress_options_before_the_system_are_refused(tmp_path, svmpc_main):
    status, _, err = svmpc_main(["stress", "--resume", "dubins"], tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "give a scenario name (dubins | kuka | kuka-paper) or --scenario F" in lines[0], lines
