"""An arm's kinematic model and its visual geometry from a URDF, with some joints locked.

The 3-D replay (:mod:`svmpc.plots.arm_replay`) poses the URDF's visual meshes
with pinocchio; the geometry must hang on the same (reduced) model as the
configurations it replays.  :func:`reduced_visual_model` builds both at once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from svmpc.errors import ConfigError
from svmpc.systems.robot_descriptions import geometry_from_urdf_text, model_from_urdf_text
from svmpc.systems.urdf_files import read_urdf


def reduced_visual_model(urdf_path: str | Path, package_dirs: Sequence[str | Path] = (),
                         locked_joints: Mapping[str, float] | None = None) -> tuple[pin.Model, pin.GeometryModel]:
    """(model, visual geometry) of ``urdf_path`` with ``locked_joints`` (name -> position) removed.

    ``package_dirs`` are the folders that ``package://`` and relative mesh paths resolve against
    (the URDF's own folder is always one). A missing file, an unparsable or hostile URDF
    (:mod:`svmpc.systems.urdf_files`), a mesh outside those folders or an unknown joint is one
    ConfigError line.
    """
    urdf = Path(urdf_path)
    text = read_urdf(urdf)
    folders = [str(urdf.parent)] + [str(folder) for folder in package_dirs]
    full = model_from_urdf_text(text)
    visual = geometry_from_urdf_text(text, full, "visual", folders)
    locked = dict(locked_joints or {})
    reference = pin.neutral(full)
    ids = []
    for name, value in locked.items():
        if not full.existJointName(name):
            raise ConfigError(f"{urdf.name}: no joint named {name!r}")
        joint = full.joints[full.getJointId(name)]
        if joint.nq != 1:
            raise ConfigError(f"{urdf.name}: joint {name!r} has {joint.nq} coordinates; only 1-DoF joints lock")
        reference[joint.idx_q] = float(value)
        ids.append(full.getJointId(name))
    if not ids:
        return full, visual
    model, reduced = pin.buildReducedModel(full, visual, ids, np.asarray(reference))
    return model, reduced
