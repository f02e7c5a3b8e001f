"""Plants whose links are off the model: each link's mass and rotational inertia scaled by its own factor.

:func:`link_scales` picks the corners of a +/- bound box for a trial (the study's ``--plant-inertia``);
:func:`scaled_links` applies factors to a copy of the pinocchio model.  The plant that integrates them is
the study's (:class:`~svmpc.studies.arm_trial.ArmPlant`), for compare and sweep too.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from svmpc.systems.fixed_base_arm import FixedBaseArm


def link_scales(robot: FixedBaseArm, bound: float, seed: int, trial: int) -> tuple[float, ...]:
    """Per moving link, 1 - bound or 1 + bound: trial 0 every link heavier, trial 1 every link lighter (the
    uniform corners: all gravity errors of one sign), every later trial a seeded corner (seed and trial pick it)."""
    links = robot.model.njoints - 1
    if trial in (0, 1):
        signs = np.full(links, 1.0 if trial == 0 else -1.0)
    else:
        signs = np.random.default_rng([int(seed), int(trial), 0x1E77]).choice((-1.0, 1.0), size=links)
    return tuple(float(1.0 + bound * s) for s in signs)


def scaled_links(model: pin.Model, scales: tuple[float, ...] | list[float]) -> pin.Model:
    """A copy of ``model`` with link j's mass and rotational inertia (about its centre of mass) times scales[j-1]."""
    scaled = model.copy()
    for j, factor in enumerate(scales, start=1):
        inertia = model.inertias[j]
        scaled.inertias[j] = pin.Inertia(inertia.mass * factor, inertia.lever, inertia.inertia * factor)
    return scaled
