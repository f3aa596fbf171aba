"""Small MuJoCo scenes with exactly known geometry, for checking perception against
the truth (tests and ``benchmarks/perception_speed.py``): an asymmetric 'mug' of three
boxes on a table with two cameras (``MugScene``), and two textured ArUco plates seen by
two cameras (``build``). The MuJoCo counterpart of ``afford.perception.synthetic``.
Rendering uses MUJOCO_GL=egl unless the caller chose another backend."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede the mujoco import

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from afford.frames import make_pose  # noqa: E402
from afford.perception.aruco import marker_image  # noqa: E402
from afford.perception.camera import look_at  # noqa: E402
from afford.perception.mujoco_camera import MujocoCameraRenderer  # noqa: E402

W, H = 320, 240
# (name, half sizes, position in the object frame O)
MUG_BOXES = [
    ("mug_body", (0.04, 0.04, 0.05), (0.0, 0.0, 0.0)),
    ("mug_handle", (0.01, 0.008, 0.03), (0.05, 0.0, 0.005)),
    ("mug_top", (0.015, 0.025, 0.01), (-0.02, 0.01, 0.06)),
]
CAMERAS = {
    "front": look_at([0.45, -0.35, 0.45], [0.0, 0.0, 0.05]),
    "side": look_at([-0.35, -0.45, 0.5], [0.0, 0.0, 0.05]),
}


def _xyaxes(X_WC_cv):
    # MuJoCo camera: x right, y up (OpenCV y is down).
    x, y = X_WC_cv[:3, 0], -X_WC_cv[:3, 1]
    return " ".join(f"{v:.9f}" for v in (*x, *y))


def scene_xml(width: int = W, height: int = H) -> str:
    geoms = "\n".join(
        f'<geom name="{n}" type="box" size="{h[0]} {h[1]} {h[2]}" pos="{p[0]} {p[1]} {p[2]}" '
        f'rgba="0.8 0.3 0.2 1"/>' for n, h, p in MUG_BOXES
    )
    cams = "\n".join(
        f'<camera name="{n}" pos="{X[0, 3]} {X[1, 3]} {X[2, 3]}" xyaxes="{_xyaxes(X)}" fovy="50"/>'
        for n, X in CAMERAS.items()
    )
    return f"""<mujoco>
  <option gravity="0 0 0"/>
  <visual><global offwidth="{width}" offheight="{height}"/><quality shadowsize="0"/>
    <map znear="0.01" zfar="5"/></visual>
  <worldbody>
    <light pos="0 0 2" castshadow="false"/>
    <geom name="table" type="plane" size="1 1 0.01" rgba="0.6 0.6 0.6 1"/>
    <body name="mug" pos="0 0 0.05"><freejoint/>
      {geoms}
    </body>
    {cams}
  </worldbody>
</mujoco>"""


class MugScene:
    """The mug scene with a renderer: ``set_pose(X_WO)``, ``render(camera) -> (out, mask)``."""

    def __init__(self, width: int = W, height: int = H):
        self.model = mujoco.MjModel.from_xml_string(scene_xml(max(width, W), max(height, H)))
        self.data = mujoco.MjData(self.model)
        self.renderer = MujocoCameraRenderer(self.model, width, height)
        self.mug_geoms = {mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, n)
                          for n, _, _ in MUG_BOXES}

    def set_pose(self, X_WO):
        q = Rotation.from_matrix(X_WO[:3, :3]).as_quat()  # xyzw
        self.data.qpos[:7] = [*X_WO[:3, 3], q[3], q[0], q[1], q[2]]
        mujoco.mj_forward(self.model, self.data)

    def render(self, camera: str):
        out = self.renderer.render(self.data, camera)
        mask = np.isin(out.segmentation, list(self.mug_geoms))
        return out, mask


def mug_boxes_in_O():
    return [(make_pose(np.eye(3), p), h) for _, h, p in MUG_BOXES]


def pose(xyz, euler_xyz_deg=(0, 0, 0)):
    return make_pose(Rotation.from_euler("xyz", euler_xyz_deg, degrees=True).as_matrix(), xyz)


# Marker plates: two textured ArUco cards seen by two cameras.
L, N_PX, MARGIN = 0.05, 120, 20  # black square (m), texture pixels, white quiet zone
CAMS = {"left": look_at([0.3, -0.25, 0.45], [0, 0, 0]), "right": look_at([-0.25, -0.3, 0.45], [0, 0, 0])}
IDS = {"card_a": 3, "card_b": 8}


def build():
    """The marker-plate scene: ``(model, data)`` with free bodies ``IDS`` and cameras ``CAMS``."""
    assets, bodies, textures = {}, [], []
    half = L / 2 * (N_PX + 2 * MARGIN) / N_PX
    for name, mid in IDS.items():
        ok, buf = cv2.imencode(".png", marker_image(mid, N_PX, white_margin=MARGIN))
        assets[f"{name}.png"] = buf.tobytes()
        textures.append(f'<texture name="{name}" type="2d" file="{name}.png"/>'
                        f'<material name="{name}" texture="{name}"/>')
        # MuJoCo maps a 2d texture onto the box's +z face with image x along geom x and
        # image up along geom y: the marker frame is the geom frame on that face.
        bodies.append(f'<body name="{name}"><freejoint/><geom name="{name}" type="box" '
                      f'size="{half} {half} 0.002" material="{name}"/></body>')
    cams = "".join(f'<camera name="{n}" pos="{X[0, 3]} {X[1, 3]} {X[2, 3]}" xyaxes="{_xyaxes(X)}" '
                   f'fovy="45"/>' for n, X in CAMS.items())
    xml = f"""<mujoco><option gravity="0 0 0"/>
      <visual><global offwidth="640" offheight="480"/><quality shadowsize="0"/>
        <headlight ambient="0.6 0.6 0.6" diffuse="0.3 0.3 0.3"/></visual>
      <asset>{''.join(textures)}</asset>
      <worldbody><geom type="plane" size="1 1 0.01" rgba="0.4 0.4 0.4 1"/>{''.join(bodies)}{cams}
      </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml, assets=assets)
    return model, mujoco.MjData(model)
