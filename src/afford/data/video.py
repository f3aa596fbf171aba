"""Camera frames stored as one H.264 MP4 per camera and episode (LeRobot-style),
not as raw bytes in the step rows. ``yuv444p`` at CRF 18 keeps colour detail
(mean absolute error about 2-3 grey levels on rendered frames). A keyframe every
``KEYFRAME_INTERVAL`` frames, as LeRobot's own encoder (``g=2``): a reader that seeks to
one frame (LeRobot's, for every sample) decodes at most one frame before it; with
x264's default of one keyframe per 250 frames every sample decoded its episode from the
start (docs/data.md, measured)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

KEYFRAME_INTERVAL = 2  # LeRobot's encode_video_frames(g=2)
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"


def write_video(path: Path, frames: np.ndarray, fps: float) -> None:
    """Write (T, H, W, 3) uint8 frames atomically (temporary file + ``os.replace``)."""
    import imageio.v2 as iio

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 (T, H, W, 3), got {frames.dtype} {frames.shape}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.mp4")
    w = iio.get_writer(tmp, format="FFMPEG", fps=float(fps), codec="libx264", quality=None,
                       pixelformat="yuv444p", ffmpeg_params=["-crf", "18", "-g", str(KEYFRAME_INTERVAL)], macro_block_size=1,
                       ffmpeg_log_level="error")
    try:
        for f in frames:
            w.append_data(f)
    finally:
        w.close()
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def iter_video(path: Path, start: int = 0, count: int | None = None):
    """Frames ``start .. start + count - 1`` (all from ``start`` without ``count``) of an MP4,
    one (H, W, 3) uint8 array at a time. Decoding stops after the last frame asked for, so
    one episode of a file LeRobot concatenated several episodes into costs only up to its
    own end, and a long episode never has to fit in memory."""
    import imageio.v2 as iio

    r = iio.get_reader(path, format="FFMPEG")
    try:
        for k, f in enumerate(r):
            if count is not None and k >= start + count:
                break
            if k >= start:
                yield np.asarray(f)
    finally:
        r.close()


def read_video(path: Path, start: int = 0, count: int | None = None) -> np.ndarray:
    """Those frames (``iter_video``) as one (N, H, W, 3) uint8 array."""
    frames = list(iter_video(path, start, count))
    if not frames:
        return np.zeros((0, 0, 0, 3), dtype=np.uint8)
    return np.stack(frames)


def count_frames(path: Path) -> int:
    import imageio.v2 as iio

    r = iio.get_reader(path, format="FFMPEG")
    try:
        return int(r.count_frames())
    finally:
        r.close()
