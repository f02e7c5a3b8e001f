"""The verb x kind matrix of the README: every verb reaches its command for a planar and an arm file,
or refuses the arm file in one line where the README says the arm kind does not have it yet."""

from pathlib import Path

import pytest
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT
FILES = {"planar": ROOT / "examples" / "double_integrator2d.toml", "arm": ROOT / "examples" / "arms" / "panda_table.toml",
         "python": ROOT / "examples" / "my_robot.toml", "dubins": "dubins"}
VERBS = ("value", "verify", "run", "study", "compare", "stress", "sweep")
ARM_GAPS = {"compare", "stress", "sweep"}  # the README's "not yet"


@pytest.mark.parametrize("kind", list(FILES))
@pytest.mark.parametrize("verb", VERBS)
def test_every_verb_on_every_kind(tmp_path, svmpc_main, verb, kind):
    target = FILES[kind]
    args = [verb, target] if isinstance(target, str) else [verb, "--scenario", str(target)]
    status, out, err = svmpc_main([*args, "--help"], tmp_path)
    if kind == "arm" and verb in ARM_GAPS:
        lines = [line for line in err.splitlines() if line.strip()]
        assert status == 2 and len(lines) == 1 and "is an arm scenario" in lines[0], lines
    else:
        assert status == 0, err
        assert f"svmpc {verb} --scenario" in " ".join(out.split())
