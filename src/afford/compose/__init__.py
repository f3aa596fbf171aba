"""Composition runtime: task specs, the progress-arbitrated run loop, safety
limits and the Robot interface that a simulator or a real robot implements.

The package imports lazily (PEP 562): ``afford.compose.spec`` (and its names, e.g.
``ON_JUMP`` for the CLI's parsers) loads without the runner and its scipy."""

from afford._lazy import lazy_exports

_HOME = {
    "Robot": "robot", "RobotError": "robot", "RobotState": "robot", "SubPolicy": "robot", "PolicyWrapper": "robot",
    "close_robot": "robot", "start_robot": "robot",
    "GripperLatch": "gripper", "ObservationEncoder": "encoding", "PoseHold": "hold",
    "ProgressSwitch": "switch", "ToolRetarget": "encoding",
    "RunResult": "runner", "SafetyFilter": "runner", "StepLog": "runner",
    "SubTaskResult": "runner", "TaskRunner": "runner",
    "SafetyLimits": "spec", "SubTaskStep": "spec", "TaskSpec": "spec",
    "builtin_spec_path": "spec", "load_spec": "spec", "spec_from_dict": "spec",
}

__all__ = sorted(_HOME)


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
