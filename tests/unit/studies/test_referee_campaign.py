"""benchmarks/referee_campaign.py: the shipped planar files it runs, and its table from finished studies."""

from __future__ import annotations

import importlib.util
import json

from shipped_files import REPO_ROOT

_spec = importlib.util.spec_from_file_location("referee_campaign", REPO_ROOT / "benchmarks" / "referee_campaign.py")
campaign = importlib.util.module_from_spec(_spec)  # type: ignore[arg-type]
_spec.loader.exec_module(campaign)  # type: ignore[union-attr]


def test_every_planar_file_without_an_agent_is_in_the_campaign():
    names = {p.stem for p in campaign.shipped_scenarios()}
    assert {"dubins4d", "dubins4d_gusts", "unicycle3d", "my_robot"} <= names
    assert "dubins4d_pursuit" not in names  # an agent's file has no corners; its runs are its own


def test_the_table_counts_every_rollout_and_every_referee_collision(tmp_path):
    scenario = REPO_ROOT / "examples" / "dubins4d.toml"
    for kind, collisions in (("uniform", 0), ("band", 1)):
        folder = tmp_path / f"dubins4d.{kind}"
        folder.mkdir()
        row = {"uses_value_function": True, "successes": 10, "trials": 10, "referee_collisions": collisions,
               "referee_min_margin": -0.001 * collisions + 0.2, "closed_loop_eps_bound": 0.5}
        (folder / "results.json").write_text(json.dumps({
            "table": [row], "initial_states_from": "the certified set {V >= 0.3} (eps 0.01)"}))
    text = campaign.summary([scenario], tmp_path)
    assert "| `dubins4d` | {V >= 0.3} | uniform | 10/10 | 0 / +0.2000 | 0.500 |" in text
    assert "| band | 10/10 | 1 / +0.1990 | - |" in text and "| corner | not run |" in text
    assert "20 SV-MPC rollouts, 1 referee collisions." in text
