"""MuJoCo cameras as :class:`PinholeCamera` and RGB/depth/segmentation renders.

MuJoCo cameras look along their -z axis with y up; OpenCV cameras look along +z
with y down, so ``R_WC(opencv) = R_WC(mujoco) @ diag(1, -1, -1)``. The focal
length follows from the vertical field of view ``cam_fovy``. Depth from MuJoCo's
renderer is the distance along the optical axis in metres, as :meth:`PinholeCamera.
backproject` expects. Needs ``MUJOCO_GL=egl`` (or osmesa) on a headless machine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afford.frames import make_pose
from afford.perception.camera import PinholeCamera

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


def mujoco_camera(model, data, camera: str | int, width: int, height: int) -> PinholeCamera:
    """The pinhole model of MuJoCo camera ``camera`` (name or id) at its current pose."""
    import mujoco

    cam_id = camera if isinstance(camera, int) else mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam_id < 0 or cam_id >= model.ncam:
        raise ValueError(f"camera {camera!r} is not in the MuJoCo model")
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, cam_id) or f"cam{cam_id}"
    R_WC = data.cam_xmat[cam_id].reshape(3, 3) @ _MJ_TO_CV
    X_WC = make_pose(R_WC, data.cam_xpos[cam_id])
    # Orthonormalise: cam_xmat is float64 but may carry ~1e-9 drift.
    u, _, vt = np.linalg.svd(X_WC[:3, :3])
    X_WC[:3, :3] = u @ vt
    return PinholeCamera.from_fov(width, height, float(model.cam_fovy[cam_id]), X_WC, name=name)


@dataclass
class MujocoRender:
    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray  # geom id per pixel, -1 for background
    camera: PinholeCamera


class MujocoCameraRenderer:
    """Renders RGB, depth and geom-id segmentation of named cameras of one model."""

    def __init__(self, model, width: int = 640, height: int = 480):
        import mujoco

        self.model = model
        self.width, self.height = int(width), int(height)
        self._mujoco = mujoco
        self._renderer = mujoco.Renderer(model, self.height, self.width)

    def render(self, data, camera: str | int, depth: bool = True,
               segmentation: bool = True) -> MujocoRender:
        r = self._renderer
        r.update_scene(data, camera)
        rgb = r.render().copy()
        dep = seg = None
        if depth:
            r.enable_depth_rendering()
            r.update_scene(data, camera)
            dep = r.render().astype(np.float64)
            r.disable_depth_rendering()
        if segmentation:
            r.enable_segmentation_rendering()
            r.update_scene(data, camera)
            s = r.render()
            r.disable_segmentation_rendering()
            seg = np.where(s[..., 1] == int(self._mujoco.mjtObj.mjOBJ_GEOM), s[..., 0], -1)
        cam = mujoco_camera(self.model, data, camera, self.width, self.height)
        return MujocoRender(rgb, dep, seg, cam)

    def close(self) -> None:
        self._renderer.close()
