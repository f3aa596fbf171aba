"""Composition runtime: task specs, the progress-arbitrated run loop, safety
limits and the Robot interface that a simulator or a real robot implements."""

from afford.compose.robot import Robot, RobotState, SubPolicy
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
    "load_spec",
    "spec_from_dict",
]
