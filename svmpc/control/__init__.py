"""MPC on Crocoddyl + mim_solvers: Safety Value MPC, the state-constrained baseline, the fallback.

Layer rule: imports only svmpc.config, svmpc.systems, svmpc.geometry, svmpc.scenarios, svmpc.safety,
svmpc.errors. Any scenario's MPC: :mod:`svmpc.control.system_problem`.
See docs/control.md.
"""

from svmpc.control.constraint_scaling import ConstraintScaling
from svmpc.control.mpc_controller import MpcController
from svmpc.control.problem_builder import NodeModels, ProblemBuilder, TerminalValueRow
from svmpc.control.settings import MpcSettings
from svmpc.control.step_record import ControlSource, StepRecord
from svmpc.control.task_cost import GoalDistanceCost

__all__ = [
    "ConstraintScaling",
    "ControlSource",
    "GoalDistanceCost",
    "MpcController",
    "MpcSettings",
    "NodeModels",
    "ProblemBuilder",
    "StepRecord",
    "TerminalValueRow",
]
