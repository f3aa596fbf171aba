"""Camera sources behind one interface: recorded frames (playback) and Intel RealSense.

A source has ``camera`` (a :class:`PinholeCamera`) and ``read() -> RGBDFrame | None``
(None at the end of a recording). Recordings are plain folders so they can be
inspected by hand::

    camera.json          intrinsics, distortion, X_WC (PinholeCamera.to_dict)
    frames.csv           index,t
    color/000000.png     RGB frames
    depth/000000.png     optional, uint16 millimetres (0 = no reading)
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from afford.perception.camera import PinholeCamera
from afford.perception.icp import RGBDFrame


@runtime_checkable
class CameraSource(Protocol):
    camera: PinholeCamera

    def read(self) -> RGBDFrame | None: ...

    def close(self) -> None: ...


class FrameRecorder:
    """Writes frames of one camera into a recording folder (appends if it exists)."""

    def __init__(self, path, camera: PinholeCamera):
        self.path = Path(path)
        (self.path / "color").mkdir(parents=True, exist_ok=True)
        (self.path / "depth").mkdir(exist_ok=True)
        camera.save(self.path / "camera.json")
        self.camera = camera
        self._index_file = self.path / "frames.csv"
        self.n = len(_read_index(self._index_file)) if self._index_file.exists() else 0
        if not self._index_file.exists():
            self._index_file.write_text("index,t\n")

    def write(self, frame: RGBDFrame) -> None:
        color = np.asarray(frame.color)
        if color.shape != (self.camera.height, self.camera.width, 3) or color.dtype != np.uint8:
            raise ValueError(f"frame.color must be uint8 ({self.camera.height}, "
                             f"{self.camera.width}, 3), got {color.dtype} {color.shape}")
        name = f"{self.n:06d}.png"
        cv2.imwrite(str(self.path / "color" / name), color[..., ::-1])
        if frame.depth is not None:
            d = np.asarray(frame.depth, dtype=np.float64)
            mm = np.where(np.isfinite(d) & (d > 0), np.round(d * 1000.0), 0)
            cv2.imwrite(str(self.path / "depth" / name), np.clip(mm, 0, 65535).astype(np.uint16))
        # Index last: a crash mid-frame leaves the recording readable up to the last frame.
        with open(self._index_file, "a") as f:
            f.write(f"{self.n},{float(frame.t)!r}\n")
        self.n += 1


def _read_index(path: Path) -> list[tuple[int, float]]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    try:
        return [(int(r["index"]), float(r["t"])) for r in rows]
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{path} must have columns index,t with numbers: {exc}") from exc


class RecordingPlayer:
    """Plays a recording folder back as a camera source (also indexable)."""

    def __init__(self, path):
        self.path = Path(path)
        if not (self.path / "camera.json").is_file():
            raise ValueError(f"recording {str(self.path)!r} has no camera.json")
        if not (self.path / "frames.csv").is_file():
            raise ValueError(f"recording {str(self.path)!r} has no frames.csv")
        self.camera = PinholeCamera.load(self.path / "camera.json")
        self.index = _read_index(self.path / "frames.csv")
        self._next = 0

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> RGBDFrame:
        if not -len(self) <= k < len(self):
            raise IndexError(f"frame {k} out of range: recording has {len(self)} frames")
        i, t = self.index[k]
        name = f"{i:06d}.png"
        bgr = cv2.imread(str(self.path / "color" / name), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"missing or unreadable frame {self.path / 'color' / name}")
        depth = None
        dpath = self.path / "depth" / name
        if dpath.exists():
            raw = cv2.imread(str(dpath), cv2.IMREAD_UNCHANGED)
            depth = raw.astype(np.float64) / 1000.0
        return RGBDFrame(bgr[..., ::-1].copy(), depth, t, self.camera)

    def read(self) -> RGBDFrame | None:
        if self._next >= len(self):
            return None
        self._next += 1
        return self[self._next - 1]

    def close(self) -> None:
        pass


class RealSenseCamera:
    """Intel RealSense colour + depth aligned to colour (needs ``afford[realsense]``).

    ``X_WC`` is the camera's pose in the world (hand-eye / extrinsic calibration);
    intrinsics and distortion come from the device.
    """

    def __init__(self, serial: str | None = None, width: int = 640, height: int = 480,
                 fps: int = 30, depth: bool = True, X_WC=None, name: str = "realsense"):
        try:
            import pyrealsense2 as rs
        except ImportError as exc:
            raise ImportError(
                "RealSenseCamera needs pyrealsense2: pip install 'afford[realsense]' "
                "(or pyrealsense2); use RecordingPlayer to replay recorded frames instead"
            ) from exc
        self._rs = rs
        self.pipeline = rs.pipeline()
        cfg = rs.config()
        if serial:
            cfg.enable_device(serial)
        cfg.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        if depth:
            cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        profile = self.pipeline.start(cfg)
        self.align = rs.align(rs.stream.color) if depth else None
        self.depth_scale = profile.get_device().first_depth_sensor().get_depth_scale() if depth else 0
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])
        coeffs = list(intr.coeffs)[:5]
        self.camera = PinholeCamera(K, intr.width, intr.height,
                                    np.eye(4) if X_WC is None else X_WC, coeffs, name)

    def read(self) -> RGBDFrame | None:
        frames = self.pipeline.wait_for_frames()
        if self.align is not None:
            frames = self.align.process(frames)
        color = np.asanyarray(frames.get_color_frame().get_data()).copy()
        depth = None
        if self.align is not None:
            depth = np.asanyarray(frames.get_depth_frame().get_data()).astype(np.float64)
            depth *= self.depth_scale
        return RGBDFrame(color, depth, frames.get_timestamp() / 1000.0, self.camera)

    def close(self) -> None:
        self.pipeline.stop()
