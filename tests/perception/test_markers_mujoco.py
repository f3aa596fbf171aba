"""Marker tracking on MuJoCo renders: textured plates, two cameras, rasterised texture."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from afford.frames import make_pose, rotation_angle  # noqa: E402
from afford.perception import AffordanceTracker, MarkerLayout  # noqa: E402
from afford.perception.mujoco_camera import MujocoCameraRenderer  # noqa: E402
from afford.perception.mujoco_scenes import CAMS, IDS, L, build  # noqa: E402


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
