"""A joint-torque disturbance observer: the torque the arm's model missed over the last control period.

The MPC and the braking policy command torques for their model.  On a plant whose links are heavier or
lighter, or whose joints have friction the model lacks, the same torque accelerates the arm differently,
most of all through gravity: with link masses and inertias 10 % off, the Panda's joint accelerations move
by up to 13 rad/s^2 at rest (docs/arms.md, "Model error"), more than the acceleration box.

Over the last period the plant's speeds changed by dv under the applied torque tau.  The model needs
tau_m = zoh_torque(q, v, dv / dt) for that change (:meth:`~svmpc.systems.fixed_base_arm.FixedBaseArm.zoh_torque`,
the same held-torque relation the braking policy uses), so c = tau - tau_m is the torque the model missed
there.  The observer adds c to the next command (clipped to the torque limits).  What is left is how c
changes over one period: the inertia error times the jump of the commanded acceleration, and the drift of
gravity and friction along the path.
"""

from __future__ import annotations

import numpy as np

from svmpc.systems.fixed_base_arm import FixedBaseArm


class TorqueObserver:
    """Adds the last period's missed torque to every command (one per rollout; :meth:`reset` between them)."""

    def __init__(self, robot: FixedBaseArm, control_dt: float, substeps: int) -> None:
        self.robot, self.control_dt, self.substeps = robot, float(control_dt), int(substeps)
        self.correction = np.zeros(robot.nq)

    def reset(self) -> None:
        """Forget the estimate (a new rollout starts with none)."""
        self.correction = np.zeros(self.robot.nq)

    def command(self, u: np.ndarray) -> np.ndarray:
        """The torque to apply for the model's command ``u``: u plus the estimate, within the torque limits."""
        limits = self.robot.torque_limits
        return np.clip(np.asarray(u, dtype=float) + self.correction, -limits, limits)

    def observe(self, q: np.ndarray, v: np.ndarray, applied: np.ndarray, v_next: np.ndarray) -> None:
        """Update the estimate from one period: from (q, v) under ``applied`` the speeds became ``v_next``."""
        mean = (np.asarray(v_next, dtype=float) - np.asarray(v, dtype=float)) / self.control_dt
        needed = self.robot.zoh_torque(q, v, mean, self.control_dt, self.substeps)
        self.correction = np.asarray(applied, dtype=float) - needed
