"""Run by LeRobot's interpreter (Python >= 3.12, ``make lerobot-venv``), not by afford's.

``python lerobot_probe.py DATASET_DIR OUT.npz``: opens the dataset with
``LeRobotDataset``, iterates every frame, builds ``delta_timestamps`` windows and
one DataLoader batch, and saves what it read for the afford-side test to compare,
with the largest gap between keyframes of each video (pyav's packets, as LeRobot seeks).
Warnings LeRobot logs while loading are saved too (the test wants none).
"""

import json
import logging
import sys
import warnings

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def main(root: str, out: str) -> None:
    log = _Collect()
    logging.getLogger().addHandler(log)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = LeRobotDataset("afford/probe", root=root, video_backend="pyav")
        fps = ds.meta.fps
        windows = LeRobotDataset("afford/probe", root=root, video_backend="pyav", delta_timestamps={
            "observation.state": [-1 / fps, 0.0], "action": [k / fps for k in range(16)]})
    keys = [k for k in ds.meta.features if ds.meta.features[k]["dtype"] not in ("video", "string")]
    frames = {k: [] for k in keys}
    images = {k: [] for k in ds.meta.video_keys}
    for i in range(len(ds)):
        item = ds[i]
        for k in keys:
            frames[k].append(np.asarray(item[k]))
        for k in images:
            images[k].append(np.asarray(item[k]))
    w = windows[len(windows) // 2]
    loader = torch.utils.data.DataLoader(windows, batch_size=4, shuffle=False)
    batch = next(iter(loader))
    res = {f"frame/{k}": np.stack(v) for k, v in frames.items()}
    res.update({f"image/{k}": np.stack(v) for k, v in images.items()})
    res["window/index"] = np.asarray(w["index"])
    res["window/observation.state"] = np.asarray(w["observation.state"])
    res["window/action"] = np.asarray(w["action"])
    res["window/action_is_pad"] = np.asarray(w["action_is_pad"])
    res["batch/action_shape"] = np.asarray(batch["action"].shape)
    res["subtask"] = np.asarray([ds[i]["subtask"] for i in range(len(ds))], dtype=str)
    res["task"] = np.asarray([ds[i]["task"] for i in range(len(ds))], dtype=str)
    meta = {"num_episodes": ds.num_episodes, "num_frames": ds.num_frames,
            "tasks": list(ds.meta.tasks.index), "keyframe_gaps": keyframe_gaps(root),
            "stats_keys": sorted(ds.meta.stats or {}), "video_keys": list(ds.meta.video_keys),
            "warnings": [str(c.message) for c in caught] + log.messages}
    res["meta"] = np.asarray(json.dumps(meta))
    np.savez(out, **res)


def keyframe_gaps(root: str) -> dict:
    """Per video file: the most frames from one keyframe to the next (or to the end)."""
    from pathlib import Path

    import av

    gaps = {}
    for path in sorted(Path(root).glob("videos/*/chunk-*/*.mp4")):
        with av.open(str(path)) as c:
            keys = [p.is_keyframe for p in c.demux(c.streams.video[0]) if p.size]
        at = [i for i, k in enumerate(keys) if k] + [len(keys)]
        gaps[str(path.relative_to(root))] = max(b - a for a, b in zip(at, at[1:], strict=False))
    return gaps


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
