"""``svmpc run --scenario ARM.toml``: one rollout of SV-MPC and of the baseline on an arm (a few steps)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT
PANDA = ROOT / "examples" / "arms" / "panda_table.toml"
METHODS = {"baseline", "sv-mpc-braking"}


def _record(folder: Path) -> dict:
    return json.loads((folder / "rollout.json").read_text())


def test_run_writes_both_methods_from_the_studys_first_state(svmpc_main, tmp_path):
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_trial import initial_states

    status, out, err = svmpc_main(["run", "--scenario", str(PANDA), "--steps", "3"], tmp_path)
    assert status == 0, err
    folder = tmp_path / "runs" / "run-panda-table"  # the default --out
    data = _record(folder)
    assert (folder / "rollout.png").stat().st_size > 0
    assert set(data["methods"]) == METHODS and data["steps"] == 3 and data["scenario"]["name"] == "panda-table"
    for method, record in data["methods"].items():
        assert len(record["ee_path"]) == 4 and len(record["closest_distances_m"]) == 3, method
        assert record["solve_ms"]["median"] > 0.0 and isinstance(record["success"], bool)
        assert any(line.startswith(f"{method}: ") and "min clearance" in line and "final distance" in line
                   for line in out.splitlines()), out
    scenario = load_arm_scenario(PANDA)
    robot = build_arm(scenario)
    study_start = initial_states(scenario, robot, braking_value_function(scenario, robot), 1)[0]
    assert np.allclose(data["start"], study_start) and data["seed"] == scenario.initial_states.seed

    again = tmp_path / "given"  # the same start given: the same baseline rollout; --value none: baseline only
    start = ",".join(repr(float(x)) for x in data["start"])
    status, _, err = svmpc_main(["run", "--scenario", str(PANDA), "--steps", "3", "--start", start,
                                 "--value", "none", "--out", str(again)], tmp_path)
    assert status == 0, err
    given = _record(again)
    assert set(given["methods"]) == {"baseline"} and given["seed"] is None
    assert given["methods"]["baseline"]["cost"] == data["methods"]["baseline"]["cost"]


def test_another_seed_draws_another_start(svmpc_main, tmp_path):
    status, _, err = svmpc_main(["run", "--scenario", str(PANDA), "--steps", "1", "--seed", "5", "--value", "none",
                                 "--replay", "--out", str(tmp_path / "out")], tmp_path)
    assert status == 0, err
    data = _record(tmp_path / "out")
    assert data["seed"] == 5 and data["start_braking_value"] >= 0.0
    assert (tmp_path / "out" / "replay_baseline.html").stat().st_size > 0


ZEROS = ["0", "0", "0", "-1", "0", "1", "0"] + ["0"] * 7  # the Panda's q4 range is below 0


@pytest.mark.parametrize("args, fragment", [
    (["--start", "0,0"], "expected 14 numbers"),
    (["--start", ",".join(["nan"] + ZEROS[1:])], "q1 = nan is not finite"),
    (["--start", ",".join(ZEROS[:13] + ["inf"])], "v7 = inf is not finite"),
    (["--start", ",".join(["9"] + ZEROS[1:])], "outside joint 1's range"),
    (["--start", ",".join(ZEROS[:13] + ["50"])], "over joint 7's speed limit"),
    (["--start", "a,b"], "comma-separated numbers"),
    (["--value", "learned"], "--value: expected braking or none"),
    (["--steps", "0"], "--steps"),
    (["--seed", "-1"], "--seed"),
    (["--seed", "1", "--start", ",".join(ZEROS)], "not both"),
])
def test_bad_input_is_one_line_before_any_rollout(args, fragment, svmpc_main, tmp_path, monkeypatch):
    import svmpc.studies.arm_rollout as arm_rollout

    def refuse(*_args, **_kwargs):
        raise AssertionError("the rollout ran")

    monkeypatch.setattr(arm_rollout, "run_rollout", refuse)
    status, out, err = svmpc_main(["run", "--scenario", str(PANDA), *args], tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and fragment in lines[0], err
    assert not any(tmp_path.iterdir())  # nothing written
