"""Task interface for an untrusted high-level planner (language model, rules, a file).

A planner turns a command into a :class:`TaskSpec` (goal, waypoints, cost
weights); :class:`TaskHolder` validates and applies it to the MPC's cost
between steps, keeping the last valid task when a new one is rejected.  The
safety constraints are never reachable from here.  :class:`RoutePlanner` turns
a task's targets into a route around the failure set, and
:func:`run_planar_task` runs a task until it is done or times out.  See
docs/tasks.md.

Layer rule: imports only svmpc.config, svmpc.errors, svmpc.control and svmpc.simulation.
"""

from svmpc.tasks.background_planner import BackgroundPlanner, PlannerRequest
from svmpc.tasks.chat_completions_client import ChatCompletionsClient, ChatCompletionsError
from svmpc.tasks.landmark_planner import LandmarkPlanner
from svmpc.tasks.language_model_planner import LanguageModelClient, LanguageModelPlanner, extract_json_reply
from svmpc.tasks.planner import TaskPlanner
from svmpc.tasks.route_planner import RoutedTask, RoutePlanner
from svmpc.tasks.schema import shipped_schema_path, task_spec_schema
from svmpc.tasks.task_cost_mapping import task_cost
from svmpc.tasks.task_holder import TaskEvent, TaskHolder
from svmpc.tasks.task_run import TaskOutcome, run_planar_task, run_until_done
from svmpc.tasks.task_spec import (
    Target,
    TaskError,
    TaskSpec,
    TaskWeights,
    load_task_spec,
    parse_task_json,
    parse_task_spec,
    parse_task_toml,
)

__all__ = [
    "BackgroundPlanner",
    "ChatCompletionsClient",
    "ChatCompletionsError",
    "PlannerRequest",
    "LandmarkPlanner",
    "LanguageModelClient",
    "LanguageModelPlanner",
    "RoutePlanner",
    "RoutedTask",
    "Target",
    "TaskError",
    "TaskEvent",
    "TaskHolder",
    "TaskOutcome",
    "TaskPlanner",
    "TaskSpec",
    "TaskWeights",
    "extract_json_reply",
    "load_task_spec",
    "parse_task_json",
    "parse_task_spec",
    "parse_task_toml",
    "run_planar_task",
    "run_until_done",
    "shipped_schema_path",
    "task_cost",
    "task_spec_schema",
]
