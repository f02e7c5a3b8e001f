"""The tutorial docs/custom_systems.md runs as written (its Python blocks, in order, one namespace).

It defines a fifth system (a boat in a river current) with the public API only, computes its value on a
coarse grid, runs SV-MPC and the baseline and checks the value's soundness: a user can add a system
without touching svmpc's code.
"""

import re
from shipped_files import REPO_ROOT

DOC = REPO_ROOT / "docs" / "custom_systems.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_tutorial_code_runs(tmp_path, monkeypatch, capsys):
    blocks = python_blocks(DOC.read_text())
    assert len(blocks) >= 4
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), namespace)  # noqa: S102 - the project's own documentation
    out = capsys.readouterr().out
    assert "SV-MPC" in out and "baseline" in out
    scenario, value = namespace["scenario"], namespace["value"]
    assert value.metadata["convergence"]["converged"]
    assert value.metadata["safety_hash"] == scenario.safety_hash()
    assert "sampled states with V >= 0.2" in out


def test_tutorial_toml_block_parses():
    import tomllib

    from svmpc.scenarios import parse_scenario

    block = re.findall(r"```toml\n(.*?)```", DOC.read_text(), flags=re.S)[0]
    scenario = parse_scenario(tomllib.loads(block))
    assert scenario.system.name == "unicycle3d" and len(scenario.planar_geometry.obstacles) == 1
