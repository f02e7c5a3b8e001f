"""``svmpc run --scenario ARM`` with a task: --goal x,y,z | PLACE, --task FILE, --command TEXT.

Every bad input is one line and exit 2 before anything is computed or written; a task runs on any
arm file (the iiwa's kuka.toml, the Panda, the UR5) and writes task_rollout.json and rollout.png.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shipped_files import REPO_ROOT
from svmpc.tasks.stub_chat_server import Behaviour, StubChatServer

ROOT = REPO_ROOT
KUKA = ROOT / "svmpc" / "config" / "scenarios" / "kuka_paper.toml"
PANDA = ROOT / "examples" / "arms" / "panda_table.toml"
UR5 = ROOT / "examples" / "arms" / "ur5_shelf.toml"
URL = "http://127.0.0.1:9/v1"


def _task_file(tmp_path: Path, text: str, name: str = "task.json") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


BAD = [
    (KUKA, ["--goal", "0.52,0.0,0.5"], "--goal: (0.52, 0, 0.5) lies inside the obstacle"),
    (PANDA, ["--goal", "0.6,0.0,0.1"], "lies inside the obstacle"),  # in the box
    (PANDA, ["--goal", "0.4,0.4,-0.1"], "lies inside the obstacle"),  # under the table top
    (UR5, ["--goal", "3,0,0.5"], "is out of reach"),
    (KUKA, ["--goal", "kitchen"], "unknown place 'kitchen' (known: bin, home, shelf, tray)"),
    (UR5, ["--goal", "tray"], "unknown place 'tray' (known: shelf, side, top)"),
    (KUKA, ["--goal", "nan,0,0.5"], "3 finite numbers"),
    (KUKA, ["--goal", "0.4,0.5"], "3 finite numbers"),
    (KUKA, ["--goal", "shelf", "--timeout", "nan"], "--timeout must be in (0, 120] s"),
    (KUKA, ["--goal", "shelf", "--timeout", "0"], "--timeout must be in"),
    (KUKA, ["--goal", "shelf", "--timeout", "1e9"], "--timeout must be in"),
    (KUKA, ["--goal", "shelf", "--steps", "3", "--timeout", "1"], "give either --steps or --timeout"),
    (KUKA, ["--goal", "shelf", "--replay"], "drop it with --goal"),
    (KUKA, ["--timeout", "3"], "--timeout needs --goal, --task or --command"),
    (KUKA, ["--goal", "shelf", "--task", "t.json"], "give one of --goal, --task or --command"),
    (KUKA, ["--command", "go to the shelf"], "--command needs --planner-url URL --model NAME"),
    (KUKA, ["--command", "go", "--planner-url", URL, "--model", "m", "--goal", "shelf"], "give one of --goal"),
    (KUKA, ["--planner-url", URL, "--model", "m"], "--planner-url needs --command TEXT"),
    (KUKA, ["--command", "go", "--planner-url", URL], "--planner-url needs --model NAME"),
    (KUKA, ["--command", "go", "--planner-url", URL, "--model", "m", "--timeout", "1e9"], "--timeout must be in"),
    (KUKA, ["--command", "go", "--planner-url", URL, "--model", "m", "--planner-timeout", "0"],
     "--planner-timeout must be in (0, 600] s"),
    (KUKA, ["--model", "m"], "--model and --api-key-env need --planner-url"),
    (PANDA, ["--command", "go", "--planner-url", "ftp://h/v1", "--model", "m"], "http:// or https://"),
    (KUKA, ["--task", "TASK:{\"goal\": [0.52, 0.0, 0.5]}"], "task.json.goal: (0.52, 0, 0.5) lies inside the obstacle"),
    (KUKA, ["--task", "TASK:{\"goal\": \"shelf\", \"waypoints\": [\"attic\"]}"], "unknown place 'attic'"),
    (KUKA, ["--task", "TASK:{\"goal\": [NaN, 0, 0]}"], "NaN"),
    (KUKA, ["--task", "TASK:{\"goal\": \"shelf\", \"timeout\": 1e6}"], "timeout"),
    (KUKA, ["--task", "TASK:not json"], "task.json"),
    (KUKA, ["--task", "MISSING"], "missing.json"),
    (KUKA, ["--task", "TOML:goal = 'shelf'"], "must end in .json"),
    (PANDA, ["--goal", "shelf"], "unknown place 'shelf' (known: home, table, tray)"),
]


@pytest.mark.parametrize("scenario, args, message", BAD, ids=[f"{s.stem}: {m}" for s, _, m in BAD])
def test_bad_task_inputs_are_one_line_and_exit_2(scenario, args, message, tmp_path, svmpc_main):
    resolved = []
    for a in args:
        if a.startswith("TASK:"):
            a = str(_task_file(tmp_path, a[5:]))
        elif a.startswith("TOML:"):
            a = str(_task_file(tmp_path, a[5:], "task.toml"))
        elif a == "MISSING":
            a = str(tmp_path / "missing.json")
        resolved.append(a)
    code, _, err = svmpc_main(["run", "--scenario", scenario, *resolved, "--out", tmp_path / "out"], tmp_path)
    assert code == 2, err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("scenario, goal", [(UR5, "top"), (KUKA, "0.42,-0.52,0.55")], ids=["ur5", "kuka"])
def test_a_reach_task_runs_on_any_arm_and_writes_its_record(scenario, goal, tmp_path, svmpc_main):
    code, out, err = svmpc_main(["run", "--scenario", scenario, "--goal", goal, "--steps", "3",
                                 "--out", tmp_path / "o"], tmp_path)
    assert code == 0, err
    assert "baseline: timed out after 0.0 s" in out and "sv-mpc-braking: timed out after 0.0 s" in out
    record = json.loads((tmp_path / "o" / "task_rollout.json").read_text())
    assert record["goal"] == goal and record["timeout_s"] == pytest.approx(0.03)
    assert set(record["methods"]) == {"baseline", "sv-mpc-braking"}
    for method in record["methods"].values():
        assert method["status"] == "timed out" and method["time_to_goal_s"] is None
        assert len(method["ee_path"]) == 4 and method["task_applied_step"] == 0
        assert not method["failed"] and method["min_clearance_m"] > 0.0
    assert (tmp_path / "o" / "rollout.png").stat().st_size > 10_000


def test_a_task_file_on_the_panda_goes_through_its_waypoint(tmp_path, svmpc_main):
    task = _task_file(tmp_path, '{"goal": "table", "waypoints": ["home", [0.4, 0.2, 0.5]], "label": "tidy"}')
    code, out, err = svmpc_main(["run", "--scenario", PANDA, "--task", task, "--value", "none", "--steps", "2",
                                 "--out", tmp_path / "o"], tmp_path)
    assert code == 0, err
    assert "task: goal table (0.42, 0.42, 0.3) via home (0.3, 0, 0.55), (0.4, 0.2, 0.5)" in out
    record = json.loads((tmp_path / "o" / "task_rollout.json").read_text())
    assert list(record["methods"]) == ["baseline"] and record["task"]["label"] == "tidy"
    assert record["methods"]["baseline"]["targets"] == [[0.3, 0.0, 0.55], [0.4, 0.2, 0.5], [0.42, 0.42, 0.3]]


def test_a_command_on_the_panda_through_a_stub_model_server(tmp_path, svmpc_main):
    with StubChatServer([Behaviour(content='{"goal": "table", "waypoints": ["tray"]}', delay=0.05)]) as server:
        code, out, err = svmpc_main(["run", "--scenario", PANDA, "--command", "go to the tray, then the table",
                                     "--planner-url", server.base_url, "--model", "stub", "--value", "none",
                                     "--timeout", "0.05", "--out", tmp_path / "o"], tmp_path)
    assert code == 0, err
    assert "baseline: planner: request 0 accepted after" in out and "places: home, table, tray" in out
    record = json.loads((tmp_path / "o" / "task_rollout.json").read_text())
    baseline = record["methods"]["baseline"]
    assert baseline["planner_accepted"] == 1 and baseline["task"]["waypoints"] == ["tray"]
    assert baseline["status"] == "timed out" and not baseline["failed"]
    prompt = server.received[0]["body"]["messages"][1]["content"]
    assert "table: [0.42, 0.42, 0.3]" in prompt and "a box at [0.6, 0, 0.15] m" in prompt
    assert "within 1.09 m of [0, 0, 0.333]" in prompt  # the Panda's own reach ball, not the iiwa's


def test_a_command_naming_a_place_out_of_the_arms_reach_is_refused_in_one_line(tmp_path, svmpc_main):
    with StubChatServer([Behaviour(content='{"goal": [0.0, 0.0, 1.5]}')]) as server:  # 1.41 m up from the UR5
        code, out, err = svmpc_main(["run", "--scenario", UR5, "--command", "go up", "--planner-url",
                                     server.base_url, "--model", "stub", "--value", "none", "--out", tmp_path / "o"],
                                    tmp_path)
    assert code == 2 and "refused: the planner gave no valid task" in err and "is out of reach" in err, err
    assert len(err.strip().splitlines()) == 1
    record = json.loads((tmp_path / "o" / "task_rollout.json").read_text())
    assert record["methods"]["baseline"]["status"] == "no task"


def test_a_place_of_the_file_out_of_the_arms_reach_is_refused_as_a_goal(tmp_path, svmpc_main):
    text = UR5.read_text() + '\n[[places]]\nname = "moon"\nposition = [0.0, 0.0, 1.5]\n'  # outside no obstacle
    scenario = tmp_path / "ur5_moon.toml"
    scenario.write_text(text)
    code, _, err = svmpc_main(["run", "--scenario", scenario, "--goal", "moon", "--out", tmp_path / "o"], tmp_path)
    assert code == 2 and "--goal: moon (0, 0, 1.5) is out of reach (1.41 m from the arm's first joint" in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
