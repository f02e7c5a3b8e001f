"""docs/arms.md's Python block runs as written (from the repository root, where its paths point)."""

import re
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT
DOC = ROOT / "docs" / "arms.md"


def test_arms_guide_code_runs(monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert blocks
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), namespace)  # noqa: S102 - the project's own documentation
    out = capsys.readouterr().out
    assert "spheres; closest pair" in out and "V_b at rest" in out
    assert namespace["braking"].value(namespace["x"]) >= 0.0
    assert "V_b = " in out and "safe: True" in out  # the first script: SV-MPC from the Panda's posture
