"""Per-step logs and the self-progress figure of a run (paper Fig. "Self-Progress")."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from afford.compose.runner import RunResult
from afford.files import save_figure


def write_step_log(result: RunResult, path) -> Path:
    """One CSV row per executed control tick."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["t", "subtask", "progress", "gripper_cmd", "target_x", "target_y", "target_z",
                         "ee_x", "ee_y", "ee_z", "status"])
        for s in result.steps:
            writer.writerow([f"{s.t:.3f}", s.subtask, f"{s.progress:.4f}", f"{s.gripper_cmd:.3f}",
                             *s.target, *s.ee, s.status])
    return path


def write_result_json(result: RunResult, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result.to_dict(), indent=2))
    return path


def _plain(text) -> str:
    """``text`` shown as written: a spec's name may hold '$' that matplotlib would parse as
    (possibly invalid) mathtext and fail on while drawing."""
    return str(text).replace("$", r"\$")


def plot_progress(results: list[RunResult], path, thresholds: dict[str, float] | None = None,
                  title: str = "Predicted self-progress", markers: list[float] | None = None,
                  successes: list[bool] | None = None) -> Path:
    """Predicted progress over time, one panel per sub-task, every run overlaid.

    Time is measured from each sub-task's own start; the dashed line is the
    switching threshold. ``markers`` (seconds from run start) draw grey dotted
    verticals, e.g. when a disturbance happened. ``successes`` overrides each
    run's own verdict for the colour (for runs rebuilt from logged steps).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names: list[str] = []
    for r in results:
        for s in r.steps:
            if s.subtask not in names:
                names.append(s.subtask)
    if not names:
        raise ValueError("no executed steps to plot")
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.0), squeeze=False, sharey=True)
    for ax, name in zip(axes[0], names, strict=True):
        for k, r in enumerate(results):
            steps = [s for s in r.steps if s.subtask == name]
            if not steps:
                continue
            t0 = steps[0].t
            ok = successes[k] if successes is not None else (
                r.success if r.success is not None else r.completed)
            ax.plot([s.t - t0 for s in steps], [s.progress for s in steps],
                    color="tab:green" if ok else "tab:red", alpha=0.6, lw=1.2)
        if thresholds and name in thresholds:
            ax.axhline(thresholds[name], ls="--", color="k", lw=1, label="threshold")
        for m in markers or []:
            first = next((s.t for r in results for s in r.steps if s.subtask == name), 0.0)
            ax.axvline(m - first, ls=":", color="grey")
        ax.set_title(_plain(name))
        ax.set_xlabel("time in sub-task [s]")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("predicted progress")
    fig.suptitle(_plain(title) + "  (green: success, red: failure)", fontsize=10)
    return save_figure(fig, path, dpi=110)
