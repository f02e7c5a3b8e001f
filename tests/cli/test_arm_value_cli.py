"""``svmpc value --scenario F --learned`` and ``svmpc verify --scenario F --mode M --value DIR`` for any arm."""

from __future__ import annotations

import json

import pytest
from shipped_files import REPO_ROOT, iiwa_point_file

REPO = REPO_ROOT
IIWA = str(iiwa_point_file())  # one sphere: the cheapest arm to train


@pytest.mark.slow  # ~60 s: the training step compiles three times (probe, run, final losses), whatever the budget
def test_value_learned_trains_a_checkpoint_bound_to_the_scenario(tmp_path, svmpc_main, monkeypatch) -> None:
    import svmpc.cli.arm_value_commands as commands
    from svmpc.safety.learned.checkpoint import load_checkpoint
    from svmpc.scenarios.arm_scenario import load_arm_scenario

    monkeypatch.setattr(commands, "TRAINING_LABEL_POOL", 64)  # a tiny run
    out = tmp_path / "value"
    code, stdout, stderr = svmpc_main(["value", "--scenario", IIWA, "--learned", "--minutes", "0.02",
                                       "--width", "8", "--out", str(out)], tmp_path)
    assert code in (0, None), stderr
    manifest = json.loads((out / "manifest.json").read_text())
    scenario = load_arm_scenario(IIWA)
    assert manifest["safety_hash"] == scenario.safety_hash() and manifest["network"]["width"] == 8
    assert load_checkpoint(out, scenario).network.input_dim == 13
    assert f"--mode learned --value {out}" in stdout
    # the study refuses it until it is verified, in one line
    code, _, stderr = svmpc_main(["study", "--scenario", IIWA, "--value", f"learned:{out}", "--trials", "1",
                                  "--steps", "1", "--out", str(tmp_path / "study")], tmp_path)
    assert code == 2 and "no 'braking-union' verification" in stderr and len(stderr.strip().splitlines()) == 1


def test_value_learned_checks_its_output_before_training(tmp_path, svmpc_main) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where a folder belongs")
    code, _, stderr = svmpc_main(["value", "--scenario", IIWA, "--learned", "--out", str(blocker)], tmp_path)
    assert code == 2 and "exists and is not a directory" in stderr, stderr


@pytest.mark.parametrize("args, message", [
    (["verify", "--scenario", IIWA, "--mode", "sideways"], "--mode must be one of"),
    (["verify", "--scenario", IIWA, "--mode", "learned", "--value", "EMPTY"], "no learned-value checkpoint"),
    (["verify", "--scenario", IIWA, "--mode", "learned"], "no learned-value checkpoint"),
    (["study", "--scenario", IIWA, "--value", "extended", "--trials", "1", "--steps", "1", "--out", "S"],
     "no verified extension shipped for scenario 'iiwa-point'"),
    (["study", "--scenario", IIWA, "--value", "braking:somewhere", "--trials", "1", "--steps", "1", "--out", "S"],
     "takes no record folder"),
])
def test_value_records_are_one_line_errors(tmp_path, svmpc_main, args, message) -> None:
    (tmp_path / "EMPTY").mkdir()
    code, _, stderr = svmpc_main(args, tmp_path)
    assert code == 2 and message in stderr, stderr


def test_verify_extended_on_a_foreign_record_folder_is_refused(tmp_path, svmpc_main) -> None:
    import shutil

    from svmpc.safety.braking_extension import RECORD_PATH

    shutil.copy(RECORD_PATH, tmp_path / "extension.json")  # the paper's iiwa record, not the whole-arm kuka's
    code, _, stderr = svmpc_main(["study", "--scenario", IIWA, "--value", f"extended:{tmp_path}", "--trials", "1",
                                  "--steps", "1", "--out", str(tmp_path / "S")], tmp_path)
    assert code == 2 and "made for another scenario" in stderr, stderr
