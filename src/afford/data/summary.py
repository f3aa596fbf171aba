"""Dataset statistics and the paper's "funnel" figure.

The figure draws each demonstration's tool trajectory in the world frame beside
the same trajectory expressed in its oriented affordance frame: scattered in W,
the trajectories line up along the +x (funnel) axis of O and converge on its
origin, which is what makes 10 demonstrations enough.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from afford.data.storage import Dataset, collect_log_problem
from afford.data.windows import subtask_frames
from afford.files import save_figure
from afford.frames import make_representation, matrix_from_rot6d, seen_affordances, seen_tools


def _nn_median(P: np.ndarray, R: np.ndarray) -> tuple[float, float]:
    """Median over demonstrations of the distance to the nearest *other* demonstration:
    (position in metres, rotation in degrees), each on its own nearest neighbour."""
    if len(P) < 2:
        return float("nan"), float("nan")
    dp = np.linalg.norm(P[:, None] - P[None], axis=-1)
    cos = (np.einsum("aij,bij->ab", R, R) - 1.0) / 2.0  # trace(R_a^T R_b) = 1 + 2 cos
    dr = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    np.fill_diagonal(dp, np.inf)
    np.fill_diagonal(dr, np.inf)
    return float(np.median(dp.min(axis=1))), float(np.median(dr.min(axis=1)))


def demo_spread(root, representation: str = "oriented") -> dict:
    """How consistent the demonstrations of each sub-task are, seen in the policy's frame:
    the median nearest-neighbour distance between demonstrations' start tool poses and
    between their end tool poses (position in cm, rotation in degrees). Ten demos that
    each did something else (a grasp from the other side, a stir the other way) show up
    as a large end spread before any training."""
    ds = Dataset(root)
    rep = make_representation(representation)
    poses: dict[str, dict[str, list]] = {}
    for ep in ds:
        for label, s, e in ep.segments():
            spec = ep.subtasks[label]
            X_WT = seen_tools(ep.tools[spec["tool"]][s:e], ep.X_WE[s:e], ep.gripper[s:e])
            X_WA = seen_affordances(ep.affordances[spec["affordance"]][s:e], ep.X_WE[s:e],
                                    ep.gripper[s:e])
            anchor = rep.anchor(X_WA[0], X_WT[0, :3, 3])
            st = rep.encode_state(anchor, X_WT, ep.gripper[s:e], X_WA, ep.X_WE[s:e])
            d = poses.setdefault(label, {"p0": [], "R0": [], "p1": [], "R1": []})
            for k, i in (("0", 0), ("1", -1)):
                d["p" + k].append(st[i, :3])
                d["R" + k].append(matrix_from_rot6d(st[i, 3:9]))
    out = {}
    for label, d in sorted(poses.items()):
        p0, r0 = _nn_median(np.asarray(d["p0"]), np.asarray(d["R0"]))
        p1, r1 = _nn_median(np.asarray(d["p1"]), np.asarray(d["R1"]))
        out[label] = {"start_cm": 100 * p0, "start_deg": r0, "end_cm": 100 * p1, "end_deg": r1}
    return {"representation": rep.name, "subtasks": out}


def dataset_summary(root, representation: str = "oriented") -> dict:
    """Counts, durations and per-sub-task segment statistics of a dataset, with the
    demonstrations' spread in ``representation``'s frame (:func:`demo_spread`)."""
    ds = Dataset(root)
    fps = ds.fps
    per_task: dict[str, dict] = {}
    lengths = []
    for ep in ds:
        lengths.append(ep.length)
        for label, s, e in ep.segments():
            subtask_frames(ep, label)  # a sub-task naming an unrecorded frame: ValueError, not KeyError
            d = per_task.setdefault(label, {"segments": 0, "steps": [], "affordance": ep.subtasks[label]["affordance"],
                                            "tool": ep.subtasks[label]["tool"], "path_m": []})
            d["segments"] += 1
            d["steps"].append(e - s)
            p = ep.tools[ep.subtasks[label]["tool"]][s:e, :3, 3]
            d["path_m"].append(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()))
    tasks = {}
    for label, d in sorted(per_task.items()):
        st = np.asarray(d["steps"])
        tasks[label] = {
            "affordance": d["affordance"],
            "tool": d["tool"],
            "segments": d["segments"],
            "steps_mean": float(st.mean()),
            "steps_min": int(st.min()),
            "steps_max": int(st.max()),
            "seconds_mean": float(st.mean() / fps),
            "tool_path_m_mean": float(np.mean(d["path_m"])),
        }
    L = np.asarray(lengths) if lengths else np.zeros(0)
    collect = None
    log_path = Path(root) / "meta" / "collect.json"
    if log_path.exists():
        try:
            log = json.loads(log_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
            raise ValueError(f"{log_path}: cannot read it as JSON ({exc})") from exc
        problem = collect_log_problem(log)
        if problem:
            raise ValueError(f"{log_path}: {problem}")
        attempts = log.get("attempts", [])
        failed = [a for a in attempts if not a.get("success")]
        collect = {"attempts": len(attempts), "failed": len(failed),
                   "failures": [f"seed {a['seed']}: {a.get('outcome', '')}" for a in failed]}
    return {
        "collect": collect,
        "root": str(root),
        "fps": fps,
        "episodes": len(ds),
        "successful": int(sum(bool(r["success"]) for r in ds.episodes)),
        "steps": int(L.sum()),
        "duration_s": float(L.sum() / fps),
        "episode_seconds_mean": float(L.mean() / fps) if L.size else 0.0,
        "layouts": sorted({r["layout"] for r in ds.episodes}),
        "seeds": [r["seed"] for r in ds.episodes],
        "features": sorted(ds.info.get("features") or {}),
        "subtasks": tasks,
        "spread": demo_spread(root, representation) if lengths else None,
    }


def format_summary(s: dict) -> str:
    lines = [
        f"dataset {s['root']}: {s['episodes']} episodes ({s['successful']} successful), "
        f"{s['steps']} steps, {s['duration_s']:.1f} s at {s['fps']:g} fps "
        f"(mean episode {s['episode_seconds_mean']:.1f} s)",
        f"layouts: {', '.join(x or '-' for x in s['layouts'])}",
        *([f"recorded by afford collect: {s['collect']['attempts']} attempts, "
           f"{s['collect']['failed']} failed and retried"
           + (f" ({'; '.join(s['collect']['failures'][:5])})" if s['collect']['failed'] else "")]
          if s.get("collect") else []),
        f"fields: {', '.join(s['features'])}",
        "sub-task  affordance/tool            segments  steps mean [min, max]  seconds  tool path (m)",
    ]
    for label, t in s["subtasks"].items():
        lines.append(
            f"{label:<9} {t['affordance'] + '/' + t['tool']:<26} {t['segments']:>8}  "
            f"{t['steps_mean']:>10.1f} [{t['steps_min']}, {t['steps_max']}]"
            f"{t['seconds_mean']:>9.2f}  {t['tool_path_m_mean']:>13.3f}"
        )
    sp = s.get("spread")
    if sp:
        lines.append(f"demonstration spread in the {sp['representation']} frame (median distance to the "
                     "nearest other demonstration's tool pose):")
        lines.append("sub-task  start (cm, deg)   end (cm, deg)")
        for label, t in sp["subtasks"].items():
            lines.append(f"{label:<9} {t['start_cm']:>5.1f} {t['start_deg']:>6.1f}    "
                         f"{t['end_cm']:>5.1f} {t['end_deg']:>6.1f}")
    return "\n".join(lines)


def _cube(ax, pts: np.ndarray) -> None:
    """Same scale on all three axes (a cube around the points), so the funnel is not distorted."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3) * 1.05
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))


def plot_funnel(root, out, task: str | None = None, representation: str = "oriented") -> Path:
    """Write the funnel figure (one row per sub-task) to ``out`` (PNG); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = Dataset(root)
    rep = make_representation(representation)
    trajs: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for ep in ds:
        for label, s, e in ep.segments(task):
            spec = ep.subtasks[label]
            X_WT = ep.tools[spec["tool"]][s:e]  # the world panel: where the tool really went
            X_WA = seen_affordances(ep.affordances[spec["affordance"]][s:e], ep.X_WE[s:e],
                                    ep.gripper[s:e])
            anchor = rep.anchor(X_WA[0], X_WT[0, :3, 3])
            states = rep.encode_state(anchor, seen_tools(X_WT, ep.X_WE[s:e], ep.gripper[s:e]),
                                      ep.gripper[s:e], X_WA, ep.X_WE[s:e])
            trajs.setdefault(label, []).append((X_WT[:, :3, 3], X_WA[0, :3, 3], states[:, :3]))
    if not trajs:
        raise ValueError(f"{root}: no segments of task {task!r} to plot")
    rows = len(trajs)
    fig = plt.figure(figsize=(10, 4.5 * rows))
    cmap = plt.get_cmap("viridis")
    for r, (label, items) in enumerate(sorted(trajs.items())):
        axw = fig.add_subplot(rows, 2, 2 * r + 1, projection="3d")
        axo = fig.add_subplot(rows, 2, 2 * r + 2, projection="3d")
        for k, (p_W, p_WA0, p_O) in enumerate(items):
            c = cmap(k / max(1, len(items) - 1))
            axw.plot(*p_W.T, color=c, lw=1)
            axw.scatter(*p_W[0], color=c, s=10)
            axw.scatter(*p_WA0, color=c, marker="x", s=30)
            axo.plot(*p_O.T, color=c, lw=1)
            axo.scatter(*p_O[0], color=c, s=10)
        axo.scatter(0, 0, 0, color="red", marker="x", s=40)
        reach = max(np.abs(np.concatenate([it[2] for it in items])).max(), 1e-3)
        axo.plot([0, reach], [0, 0], [0, 0], "r--", lw=0.8)
        axw.set_title(f"{label}: tool trajectories in world W (x: affordance)")
        axo.set_title(f"{label}: same in {rep.name} frame (red: origin, +x funnel axis)")
        _cube(axw, np.concatenate([np.vstack([it[0], it[1]]) for it in items]))
        _cube(axo, np.concatenate([np.vstack([it[2], np.zeros(3)]) for it in items]))
        for ax in (axw, axo):
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            ax.set_zlabel("z (m)")
    return save_figure(fig, out, dpi=90)
