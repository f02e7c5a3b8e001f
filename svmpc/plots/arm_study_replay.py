"""``svmpc study --scenario ARM.toml --replay``: the first trial of each method as a self-contained 3-D HTML page."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from svmpc.errors import ConfigError
from svmpc.plots.arm_replay import write_arm_replay
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.systems.urdf_visuals import reduced_visual_model

if TYPE_CHECKING:
    from svmpc.studies.arm_study import StudyResult
    from svmpc.studies.arm_trial import TrialResult


def _locked_joints(result: "StudyResult") -> dict[str, float]:
    """Every joint of the URDF that the scenario does not control, at its locked value (0 unless given)."""
    from svmpc.systems.robot_descriptions import load_urdf_file

    spec = result.scenario.robot
    full = load_urdf_file(spec.urdf_path)
    movable = [full.names[j] for j in range(1, full.njoints) if full.joints[j].nq == 1]
    return {name: float(spec.locked.get(name, 0.0)) for name in movable if name not in spec.joints}


def _plans(trial: "TrialResult", frames: int) -> np.ndarray:
    """(frames, L, 3) end-effector plans, shorter plans (fallback steps) padded with their last point."""
    plans = [np.asarray(p, dtype=float).reshape(-1, 3) for p in trial.plan_paths] or [np.asarray(trial.ee_path[:1])]
    length = max(len(p) for p in plans)
    padded = [np.vstack([p, np.repeat(p[-1:], length - len(p), axis=0)]) for p in plans]
    padded += [padded[-1]] * (frames - len(padded))
    return np.array(padded[:frames])


def write_study_replay(result: "StudyResult", out: Path) -> list[Path]:
    """replay_<method>.html in ``out`` for the first trial of each method (recorded with ``record_replay``)."""
    spec = result.scenario.robot
    model, visual = reduced_visual_model(spec.urdf_path, spec.package_dirs, _locked_joints(result))
    robot = build_arm(result.scenario)
    collision = arm_collision(result.scenario, robot)
    obstacles = [shape.describe() for shape in result.scenario.obstacles]
    paths = []
    for method, trials in result.trials.items():
        trial = trials[0]
        if not trial.joint_path:
            raise ConfigError("the replay needs a study run with record_replay=True (svmpc study --scenario F --replay)")
        qs = np.asarray(trial.joint_path, dtype=float)
        if qs.shape[1] != model.nq:
            raise ConfigError(f"the replay's model has {model.nq} joints, the study's arm {qs.shape[1]}")
        m = collision.spheres.size
        centers = collision.spheres.centers_along(qs).reshape(3, len(qs), m).transpose(1, 2, 0)
        paths.append(write_arm_replay(
            out / f"replay_{method}.html", model, visual, qs, result.scenario.task.time_step,
            (centers, collision.spheres.radii()), obstacles, _plans(trial, len(qs)),
            f"{result.scenario.name}: {method}, trial {trial.trial}"))
    return paths
