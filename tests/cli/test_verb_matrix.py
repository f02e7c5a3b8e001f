"""The verb x kind matrix of the README: every verb reaches its command for a planar and an arm file,
and the arm's compare, stress and sweep run end to end (one tiny run each)."""

import json

import pytest
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT
FILES = {"planar": ROOT / "examples" / "double_integrator2d.toml", "arm": ROOT / "examples" / "arms" / "panda_table.toml",
         "python": ROOT / "examples" / "my_robot.toml", "dubins": "dubins"}
VERBS = ("value", "verify", "run", "study", "compare", "stress", "sweep")
KUKA = ROOT / "svmpc" / "config" / "scenarios" / "kuka_paper.toml"  # a small arm: 6 joints, one sphere


@pytest.mark.parametrize("kind", list(FILES))
@pytest.mark.parametrize("verb", VERBS)
def test_every_verb_on_every_kind(tmp_path, svmpc_main, verb, kind):
    target = FILES[kind]
    args = [verb, target] if isinstance(target, str) else [verb, "--scenario", str(target)]
    status, out, err = svmpc_main([*args, "--help"], tmp_path)
    assert status == 0, err
    assert f"svmpc {verb} --scenario" in " ".join(out.split())


ARM_RUNS = {  # verb -> (options of one tiny run, what its results.json must hold)
    "compare": ["--trials", "1", "--steps", "3", "--disturbance", "0,1", "--mismatch", "1"],
    "stress": ["--trials", "6", "--steps", "3"],
    "sweep": ["--trials", "1", "--steps", "3", "--grid", "horizon=5,8 margin=0,0.02 disturbance=0,1"],
}


@pytest.mark.parametrize("verb", sorted(ARM_RUNS))
def test_the_arm_batch_verbs_run(tmp_path, svmpc_main, verb):
    status, out, err = svmpc_main([verb, "--scenario", str(KUKA), *ARM_RUNS[verb], "--workers", "1", "--out", "out"],
                                  tmp_path)
    assert status == 0, err
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert (tmp_path / "out" / "table.md").read_text() in out
    assert "rollouts: " in out  # the progress reporter's lines
    if verb == "compare":
        assert {(r["disturbance_bound"], r["controller"]) for r in results["table"]} == {
            (b, c) for b in (0.0, 1.0) for c in ("sv-mpc", "baseline", "lr-filter", "cbf-filter")}
        assert "masses and inertias x 1.1" in results["mismatch_text"]
        assert (tmp_path / "out" / "compare.png").stat().st_size > 0
    elif verb == "stress":
        assert [r["method"] for r in results["table"]] == ["sv-mpc", "baseline"]
        assert {t["family"] for t in results["scripts"]} == set(results["config"]["families"])
        assert results["table"][0]["collisions"] == 0 and len(results["rollouts"]) == 12
        assert "ArmPlant" in results["collision_definition"] and "mesh" in results["referee_definition"]
        assert results["table"][0]["mesh_collisions"] is not None and "mesh collisions" in out
    else:
        cells = {(r["horizon"], r["disturbance"], r["margin"], r["controller"]) for r in results["table"]}
        assert cells == ({(h, b, m, "sv-mpc") for h in (5, 8) for b in (0.0, 1.0) for m in (0.0, 0.02)}
                         | {(h, b, None, "baseline") for h in (5, 8) for b in (0.0, 1.0)})
        assert all(r["trials"] == 1 for r in results["table"]) and len(results["trials"]) == 12
        assert "rad/s^2" in results["parameters"]["disturbance"] and results["failure_definition"]
        assert (tmp_path / "out" / "sweep.png").stat().st_size > 0
