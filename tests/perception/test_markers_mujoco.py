"""Marker tracking on MuJoCo renders: textured plates, two cameras, rasterised texture."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from afford.frames import make_pose, rotation_angle  # noqa: E402
from afford.perception import AffordanceTracker, MarkerLayout, look_at  # noqa: E402
from afford.perception.aruco import marker_image  # noqa: E402
from afford.perception.mujoco_camera import MujocoCameraRenderer  # noqa: E402

L, N_PX, MARGIN = 0.05, 120, 20  # black square (m), texture pixels, white quiet zone
CAMS = {"left": look_at([0.3, -0.25, 0.45], [0, 0, 0]), "right": look_at([-0.25, -0.3, 0.45], [0, 0, 0])}
IDS = {"card_a": 3, "card_b": 8}


def _xyaxes(X):
    return " ".join(f"{v:.9f}" for v in (*X[:3, 0], *(-X[:3, 1])))


def build():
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


def test_tracker_on_mujoco_renders():
    model, data = build()
    renderer = MujocoCameraRenderer(model, 640, 480)
    layout = MarkerLayout.from_dict({
        "tracker": {"upright_prior": True},
        "objects": {name: {"markers": [{"id": mid, "length": L, "xyz": [0, 0, 0.002]}],
                           "affordances": [{"name": f"{name}_grip", "xyz": [0.03, 0, 0.02],
                                            "euler_xyz_deg": [0, 0, 45]}]}
                    for name, mid in IDS.items()}})
    rng = np.random.default_rng(0)
    pos_err, rot_err = [], []
    tracker = None
    for k in range(3):
        X_WO = {}
        for j, name in enumerate(IDS):
            R = Rotation.from_euler("xyz", [rng.uniform(-15, 15), rng.uniform(-15, 15),
                                            rng.uniform(-180, 180)], degrees=True)
            p = [-0.06 + 0.12 * j + rng.uniform(-0.02, 0.02), rng.uniform(-0.03, 0.03), 0.02]
            q = R.as_quat()
            data.qpos[7 * j:7 * j + 7] = [*p, q[3], q[0], q[1], q[2]]
            X_WO[name] = make_pose(R.as_matrix(), p)
        mujoco.mj_forward(model, data)
        renders = {n: renderer.render(data, n, depth=False, segmentation=False) for n in CAMS}
        if tracker is None:
            tracker = AffordanceTracker(layout, [r.camera for r in renders.values()])
        tracker.reset()
        out = tracker.update({n: r.rgb for n, r in renders.items()}, t=float(k))
        for name, X in X_WO.items():
            tp = out[f"{name}_grip"]
            assert not tp.lost, tp.reason
            X_true = X @ layout.affordances[f"{name}_grip"].X_OA
            pos_err.append(np.linalg.norm(tp.X_WA[:3, 3] - X_true[:3, 3]))
            rot_err.append(np.rad2deg(rotation_angle(tp.X_WA[:3, :3], X_true[:3, :3])))
    renderer.close()
    print("MuJoCo marker tracking error (mm):", np.round(1e3 * np.array(pos_err), 2).tolist(),
          "(deg):", np.round(rot_err, 2).tolist())
    assert np.median(pos_err) < 0.0015 and max(pos_err) < 0.004, pos_err
    assert np.median(rot_err) < 1.0 and max(rot_err) < 1.5, rot_err
