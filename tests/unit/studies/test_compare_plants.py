"""benchmarks/compare_plants.py: verdict by verdict, the movers' and self-collision verdicts where present."""

from __future__ import annotations

import importlib.util

from shipped_files import REPO_ROOT

_spec = importlib.util.spec_from_file_location("compare_plants", REPO_ROOT / "benchmarks" / "compare_plants.py")
compare_plants = importlib.util.module_from_spec(_spec)  # type: ignore[arg-type]
_spec.loader.exec_module(compare_plants)  # type: ignore[union-attr]


def _trial(**changes: object) -> dict:
    trial = {"trial": 0, "success": True, "collided": False, "joint_limits_violated": False, "mesh_collided": False,
             "arrived": True, "arrival_time": 1.5, "final_distance": 0.01, "min_distance": 0.1,
             "mesh_min_distance": 0.1, "mover_collided": False, "mover_rest_contact": False,
             "mesh_mover_collided": False, "mesh_mover_rest_contact": False}
    return {**trial, **changes}


def _run(plant: str, trial: dict) -> dict:
    return {"initial_states": [[0.0]], "plant": {"name": plant}, "trials": {"sv-mpc-braking": [trial]}}


def test_agreeing_runs_and_a_mover_verdict_that_differs() -> None:
    ours = _run("svmpc", _trial())
    theirs = _run("mujoco", _trial(contact_collided=False, contact_mover_collided=False))
    lines, disagreements = compare_plants.compare(ours, theirs)
    assert disagreements == 0 and any("mover_rest_contact" in line for line in lines)
    assert any("movers verdict in 1 of 1" in line for line in lines)
    lines, disagreements = compare_plants.compare(ours, _run("mujoco", _trial(mesh_mover_rest_contact=True)))
    assert disagreements == 1 and any("**NO**" in line for line in lines)
