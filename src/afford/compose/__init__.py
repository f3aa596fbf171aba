"""Composition runtime: task specs, the progress-arbitrated run loop, safety
limits and the Robot interface that a simulator or a real robot implements."""

from afford.compose.robot import Robot, RobotError, RobotState, SubPolicy, close_robot, start_robot
from afford.compose.runner import RunResult, SafetyFilter, StepLog, SubTaskResult, TaskRunner
from afford.compose.spec import (
    SafetyLimits,
    SubTaskStep,
    TaskSpec,
    builtin_spec_path,
    load_spec,
    spec_from_dict,
)

__all__ = [
    "Robot",
    "RobotError",
    "RobotState",
    "RunResult",
    "SafetyFilter",
    "SafetyLimits",
    "StepLog",
    "SubPolicy",
    "SubTaskResult",
    "SubTaskStep",
    "TaskRunner",
    "TaskSpec",
    "builtin_spec_path",
    "close_robot",
    "load_spec",
    "spec_from_dict",
    "start_robot",
]
