"""The Franka config, the --robot argument and the affordance sources (no robot needed)."""

from __future__ import annotations

import numpy as np
import pytest

from afford.cli.main import main
from afford.panda import TCP_OFFSET, dh_forward_kinematics, flange_to_tcp
from afford.perception.live import FixedAffordances, affordance_source_from_dict
from afford.robots.franka import (
    franka_config_from_dict,
    franka_hand_X_FE,
    load_franka_config,
    parse_robot_arg,
)


def test_default_tool_centre_is_the_franka_hand_as_in_the_simulated_panda():
    X_FE = franka_hand_X_FE()
    assert TCP_OFFSET == 0.1034 and np.array_equal(X_FE, flange_to_tcp())
    # afford's Panda: ... flange @ Rz(-pi/4) @ Tz(0.1034); the same offset applied to the
    # flange (FK without the hand) gives the TCP
    q = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
    X_BE = dh_forward_kinematics(q)
    X_BF = X_BE @ np.linalg.inv(X_FE)
    assert np.allclose(X_BF[:3, :3] @ [0, 0, 1], X_BE[:3, :3] @ [0, 0, 1])  # z along the flange axis
    assert np.isclose(np.linalg.norm(X_BE[:3, 3] - X_BF[:3, 3]), 0.1034)


def test_config_reads_every_section_and_names_bad_values(tmp_path):
    path = tmp_path / "franka.toml"
    path.write_text(
        'host = "10.0.0.2"\nX_WB = { xyz = [0.1, 0, 0] }\nhome_q = [0, -0.78, 0, -2.35, 0, 1.57, 0.78]\n'
        "[impedance]\ntranslational_stiffness = 1500.0\ndamping = [70, 70, 70, 20, 20, 20]\n"
        "[gripper]\nforce = 30.0\n[tools.teapot_spout]\nxyz = [0.12, 0, 0.05]\n"
        '[affordances]\nkind = "fixed"\ncup_handle = { xyz = [0.5, 0.1, 0.05], euler_xyz_deg = [0, 0, 90] }\n')
    cfg = load_franka_config(path, host="127.0.0.1")
    assert cfg.host == "127.0.0.1" and np.allclose(cfg.X_WB[:3, 3], [0.1, 0, 0])
    assert cfg.translational_stiffness == 1500.0 and cfg.damping == (70, 70, 70, 20, 20, 20)
    assert cfg.gripper_force == 30.0 and set(cfg.tools) == {"teapot_spout"} and cfg.home_q[3] == -2.35
    with pytest.raises(ValueError, match="unknown key"):
        franka_config_from_dict({"host": "h", "stiffness": 3})
    with pytest.raises(ValueError, match=r"\[impedance\] has unknown key"):
        franka_config_from_dict({"impedance": {"stifness": 3}})
    with pytest.raises(ValueError, match="damping must be 6 numbers"):
        franka_config_from_dict({"impedance": {"damping": [1, 2]}})
    with pytest.raises(ValueError, match="home_q must be 7"):
        franka_config_from_dict({"home_q": [0, 1]})
    with pytest.raises(ValueError, match="translational_stiffness must be a positive"):
        franka_config_from_dict({"impedance": {"translational_stiffness": -1.0}})
    with pytest.raises(ValueError, match="realtime must be true or false"):
        franka_config_from_dict({"realtime": "yes"})
    with pytest.raises(ValueError, match="no Franka host"):
        load_franka_config(None)
    with pytest.raises(FileNotFoundError):
        load_franka_config(tmp_path / "missing.toml", host="h")


def test_robot_argument():
    assert parse_robot_arg("sim") == ("sim", None)
    assert parse_robot_arg("franka:172.16.0.2") == ("franka", "172.16.0.2")
    with pytest.raises(ValueError, match="franka:HOST"):
        parse_robot_arg("ur5:1.2.3.4")


def test_fixed_affordances_and_their_table():
    src = affordance_source_from_dict({"kind": "fixed", "cup_handle": {"xyz": [0.5, 0.1, 0.05]}})
    assert isinstance(src, FixedAffordances)
    poses, lost = src.update(1.0)
    assert lost == frozenset() and np.allclose(poses["cup_handle"][:3, 3], [0.5, 0.1, 0.05])
    poses["cup_handle"][0, 3] = 9.0  # callers get copies
    assert src.update(2.0)[0]["cup_handle"][0, 3] == 0.5
    with pytest.raises(ValueError, match="kind must be"):
        affordance_source_from_dict({"kind": "lidar"})
    with pytest.raises(ValueError, match="lists no affordance"):
        affordance_source_from_dict({"kind": "fixed"})
    with pytest.raises(ValueError, match="needs layout"):
        affordance_source_from_dict({"kind": "markers", "cameras": []})


def test_marker_source_tracks_a_recording_without_a_simulator(tmp_path):
    """kind = "markers" on a recorded camera: the marker layout and frames come from files."""
    import cv2

    from afford.frames import make_pose
    from afford.perception import PinholeCamera, look_at, marker_image
    from afford.perception.icp import RGBDFrame
    from afford.perception.sources import FrameRecorder

    cam = PinholeCamera.from_fov(640, 480, 50.0, X_WC=look_at([0.0, -0.4, 0.5], [0.0, 0.0, 0.0]), name="front")
    # a flat marker on the table, drawn by projecting its corners (planar homography)
    side, X_WM = 0.06, make_pose(np.eye(3), [0.0, 0.0, 0.0])
    img = np.full((480, 640, 3), 255, np.uint8)
    tex = marker_image(3, 200, "DICT_4X4_50")
    h = side / 2
    corners_M = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    uv = cam.project((X_WM[:3, :3] @ corners_M.T).T + X_WM[:3, 3])
    H = cv2.getPerspectiveTransform(np.float32([[0, 0], [199, 0], [199, 199], [0, 199]]), np.float32(uv))
    warped = cv2.warpPerspective(cv2.cvtColor(tex, cv2.COLOR_GRAY2RGB) if tex.ndim == 2 else tex, H, (640, 480),
                                 borderValue=(255, 255, 255))
    mask = cv2.warpPerspective(np.full((200, 200), 255, np.uint8), H, (640, 480)) > 0
    img[mask] = warped[mask]
    rec = FrameRecorder(tmp_path / "rec", cam)
    for t in (0.0, 0.1):
        rec.write(RGBDFrame(img, None, t, cam))
    (tmp_path / "markers.toml").write_text(
        '[objects.cup]\nmarkers = [{ id = 3, length = 0.06 }]\n'
        'affordances = [{ name = "cup_handle", xyz = [0.0, 0.0, 0.05] }]\n')
    src = affordance_source_from_dict({"kind": "markers", "layout": "markers.toml",
                                       "cameras": [{"recording": "rec"}]}, base=tmp_path)
    poses, lost = src.update(0.0)
    assert lost == frozenset()
    assert np.linalg.norm(poses["cup_handle"][:3, 3] - [0.0, 0.0, 0.05]) < 0.01
    src.close()


def test_cli_refuses_bad_robot_arguments(tmp_path, capsys):
    assert main(["robot", "check", "--robot", "ur5:1.2.3.4"]) == 2  # bad input (issue 61.13)
    assert "franka:HOST" in capsys.readouterr().err
    assert main(["run", "--spec", "cup_rearrangement", "--robot", "franka:", "--runs", str(tmp_path)]) == 2
    assert "afford run:" in capsys.readouterr().err
    assert main(["record", "--task", "T9", "--out", str(tmp_path / "x")]) == 2
    assert "T9" in capsys.readouterr().err
    assert main(["record", "--task", "T1", "--out", str(tmp_path / "x"), "--step", "-0.01"]) == 2
    assert "--step must be a positive number" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
