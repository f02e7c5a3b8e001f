"""An arm's constraint rows compiled in C++ (``native/arm_rows.cpp``): no Python per node call.

:class:`ArmRowFactory` converts the arm's spheres and obstacles into the compiled rows' input once
and makes the residuals that
:class:`~svmpc.control.arm_problem.ArmProblemBuilder` puts into its constraint manager: the K
nearest sphere-obstacle distances, the nearest self-collision sphere pairs (``[collision] self``), the
step-end acceleration, row scaling and the braking value row (with the self pairs when the arm has them).  They compute what the Python residuals of :mod:`svmpc.control.arm_problem` and
:class:`~svmpc.safety.braking_value.BrakingValueFunction` compute (the tests compare them to
round-off); the verified extension of the braking set
(:class:`~svmpc.safety.braking_extension.BrakingExtensionValueFunction`) is its relaxed braking
value.  Obstacles must be boxes, spheres, capsules, cylinders or planes (the fused kernel of
:mod:`svmpc.geometry.arm_collision`); any other shape is a ConfigError, which the ``auto`` backend
turns into the Python rows; a value other than the braking value keeps its Python row.
"""

from __future__ import annotations

from typing import Any

import crocoddyl
import numpy as np

from svmpc.control.native_build import arm_rows_module
from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.value_function import SafetyValueFunction


class ArmRowFactory:
    """The compiled residuals of one arm (its spheres and obstacles are converted once)."""

    def __init__(self, collision: ArmCollision) -> None:
        self.module = arm_rows_module()
        self.spheres, self.obstacles = self._geometry(collision)
        self.self_pairs = self._self_pairs(collision)

    def _self_pairs(self, collision: ArmCollision) -> Any:
        """The compiled self-collision pairs of ``collision`` (None without them)."""
        pairs = collision.self_collision
        return None if pairs is None else self.module.SelfPairs(**pairs.arrays())

    def _geometry(self, collision: ArmCollision) -> tuple[Any, Any]:
        solids = collision.fused_solids
        if solids is None:
            kinds = sorted({type(shape).__name__ for shape in collision.obstacles})
            raise ConfigError(f"compiled arm rows support boxes, spheres, capsules, cylinders and planes, "
                              f"not all of {', '.join(kinds)}")
        spheres = collision.spheres
        return (self.module.ArmSpheres(spheres.parent_joints(), spheres.joint_offsets(), spheres.radii(),
                                       np.asarray(spheres.mask, dtype=float)),
                self.module.SolidObstacles(**solids.arrays()))

    def value_row(self, state: Any, nu: int, value_function: SafetyValueFunction, scale: float) -> Any | None:
        """r = scale * V(x) in C++ for a braking value (its own spheres and obstacles), else None."""
        from svmpc.safety.braking_extension import BrakingExtensionValueFunction  # (imports JAX: only here)

        if type(value_function) is BrakingExtensionValueFunction:
            value_function = value_function.relaxed  # its value and gradient are the relaxed braking value's
        if type(value_function) is not BrakingValueFunction or value_function.collision.fused_solids is None:
            return None
        if value_function.decel_error is not None:
            return None  # the model-error tube is not compiled: the Python row
        vf = value_function
        spheres, obstacles = self._geometry(vf.collision)
        robot = vf.robot
        value = self.module.BrakingValue(  # on the value's own robot model (the same arm as the node's state)
            crocoddyl.StateMultibody(robot.model), spheres, obstacles, vf.a_lo, vf.a_hi,
            np.asarray(robot.q_lower, dtype=float), np.asarray(robot.q_upper, dtype=float),
            np.asarray(robot.v_max, dtype=float), vf.collision.spheres.reach_radii(), vf.sample_dt,
            vf.cylinder_relaxation)
        value.set_obstacle_floors(np.asarray(vf.obstacle_floors, dtype=float))
        if vf.collision.self_collision is not None:
            value.set_self_pairs(self._self_pairs(vf.collision), vf.collision.self_collision.reach_radii())
        return self.module.BrakingValueResidual(state, nu, value, float(scale))

    def collision(self, state: Any, nu: int, rows: int, scale: float) -> Any:
        """r = scale * the ``rows`` smallest sphere-obstacle distances, ascending."""
        return self.module.SphereObstacleResidual(state, nu, self.spheres, self.obstacles, int(rows), float(scale))

    def self_collision(self, state: Any, nu: int, rows: int, scale: float) -> Any:
        """r = scale * the ``rows`` smallest self-collision pair distances, ascending."""
        if self.self_pairs is None:
            raise ConfigError("compiled arm rows: this arm has no self-collision pairs")
        return self.module.SelfPairResidual(state, nu, self.self_pairs, int(rows), float(scale))

    def step_end_acceleration(self, state: Any, nu: int, dt: float, scale: np.ndarray) -> Any:
        """r = scale * ABA(q1, v1, u) after the node's Euler step under the held torque."""
        return self.module.StepEndAccelerationResidual(state, nu, float(dt), np.asarray(scale, dtype=float))

    def scaled(self, inner: Any, scale: np.ndarray) -> Any:
        """r = scale * inner(x, u)."""
        return self.module.ScaledResidual(inner, np.broadcast_to(np.asarray(scale, dtype=float), (inner.nr,)).copy())
