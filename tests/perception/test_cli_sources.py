"""``afford perception inspect|calibrate``, recording playback and the RealSense guard."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from afford.cli.main import main
from afford.frames import make_pose, rotation_angle
from afford.perception import MarkerLayout, PinholeCamera, look_at
from afford.perception.icp import RGBDFrame
from afford.perception.sources import CameraSource, FrameRecorder, RecordingPlayer
from afford.perception.synthetic import render_marker_scene

LAYOUT = """
[tracker]
max_unseen_s = 0.5

[objects.cup]
markers = [{ id = 3, length = 0.05 }]
affordances = [{ name = "cup_handle", xyz = [0.04, 0.0, -0.02], euler_xyz_deg = [0, 0, 90] }]
"""


def scene(tmp_path):
    cam = PinholeCamera.from_fov(640, 480, 45, look_at([0.25, -0.2, 0.42], [0, 0, 0]), name="cam")
    X_WM = make_pose(np.eye(3), [0.01, 0.02, 0.0])
    gray = render_marker_scene(cam, [(3, 0.05, X_WM)])
    rgb = np.repeat(gray[..., None], 3, axis=2)
    cv2.imwrite(str(tmp_path / "img.png"), rgb[..., ::-1])
    cam.save(tmp_path / "cam.json")
    (tmp_path / "layout.toml").write_text(LAYOUT)
    return cam, X_WM, rgb


def test_inspect_image_draws_frames(tmp_path, capsys):
    cam, X_WM, rgb = scene(tmp_path)
    rc = main(["perception", "inspect", str(tmp_path / "img.png"), "--layout",
               str(tmp_path / "layout.toml"), "--camera", str(tmp_path / "cam.json"),
               "--out", str(tmp_path / "out.png")])
    out = capsys.readouterr().out
    assert rc == 0 and "1 marker(s): [3]" in out and "cup_handle: tracking" in out
    drawn = cv2.imread(str(tmp_path / "out.png"))[..., ::-1]
    assert drawn.shape == rgb.shape
    # Coloured axes were drawn where the affordance projects (the input is grey).
    X_WA = X_WM @ MarkerLayout.load(tmp_path / "layout.toml").X_MA("cup_handle")
    u, v = np.round(cam.project(X_WA[:3, 3])).astype(int)
    patch = drawn[v - 6:v + 7, u - 6:u + 7].astype(int)
    assert (np.abs(patch[..., 0] - patch[..., 1]) > 60).any()
    # Bad input: a clear error line, exit code 2.
    assert main(["perception", "inspect", str(tmp_path / "nope.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["perception", "inspect", str(tmp_path / "img.png"), "--layout",
                 str(tmp_path / "layout.toml")]) == 2
    assert "--camera" in capsys.readouterr().err


def test_recording_roundtrip_and_inspect(tmp_path, capsys):
    cam, _, rgb = scene(tmp_path)
    rec = FrameRecorder(tmp_path / "rec", cam)
    depth = np.full((480, 640), 0.8)
    depth[:10] = 0.0
    for k in range(3):
        rec.write(RGBDFrame(rgb, depth if k != 1 else None, 0.1 * k, cam))
    player = RecordingPlayer(tmp_path / "rec")
    assert isinstance(player, CameraSource) and len(player) == 3
    f0 = player.read()
    np.testing.assert_array_equal(f0.color, rgb)
    np.testing.assert_allclose(f0.depth, depth, atol=1e-9)
    np.testing.assert_allclose(player.camera.K, cam.K)
    assert player.read().depth is None and player.read().t == pytest.approx(0.2)
    assert player.read() is None
    with pytest.raises(ValueError, match="uint8"):
        rec.write(RGBDFrame(rgb.astype(float), None, 0.3, cam))
    rc = main(["perception", "inspect", str(tmp_path / "rec"), "--layout",
               str(tmp_path / "layout.toml"), "--frame", "2", "--out", str(tmp_path / "r.png")])
    assert rc == 0 and (tmp_path / "r.png").exists()
    assert "cup_handle: tracking" in capsys.readouterr().out
    with pytest.raises(ValueError, match="camera.json"):
        RecordingPlayer(tmp_path)


def test_calibrate_recovers_marker_to_affordance(tmp_path, capsys):
    X_MA = make_pose(Rotation.from_euler("xyz", [0, 0, 90], degrees=True).as_matrix(),
                     [0.04, 0.0, -0.02])
    rng = np.random.default_rng(3)
    obs = []
    for k in range(4):
        cam = PinholeCamera.from_fov(640, 480, 45, look_at([0.25 - 0.1 * k, -0.25, 0.42], [0, 0, 0]))
        R = Rotation.from_euler("xyz", [rng.uniform(-10, 10), rng.uniform(-10, 10),
                                        rng.uniform(-90, 90)], degrees=True).as_matrix()
        X_WM = make_pose(R, [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0.0])
        img = render_marker_scene(cam, [(5, 0.05, X_WM)], noise_std=1.0, rng=rng)
        cv2.imwrite(str(tmp_path / f"o{k}.png"), img)
        cam.save(tmp_path / f"c{k}.json")
        obs.append({"image": f"o{k}.png", "camera": f"c{k}.json", "X_WA": (X_WM @ X_MA).tolist()})
    (tmp_path / "obs.json").write_text(json.dumps(obs))
    rc = main(["perception", "calibrate", "--observations", str(tmp_path / "obs.json"),
               "--marker-id", "5", "--marker-length", "0.05", "--object", "cup",
               "--affordance", "cup_handle", "--upright", "--out", str(tmp_path / "cal.toml")])
    assert rc == 0, capsys.readouterr().err
    est = MarkerLayout.load(tmp_path / "cal.toml").X_MA("cup_handle")
    assert np.linalg.norm(est[:3, 3] - X_MA[:3, 3]) < 0.003
    assert np.rad2deg(rotation_angle(est[:3, :3], X_MA[:3, :3])) < 1.0
    assert main(["perception", "calibrate", "--observations", str(tmp_path / "obs.json"),
                 "--marker-id", "9", "--marker-length", "0.05"]) == 2
    assert "marker 9 not found" in capsys.readouterr().err


def test_realsense_missing_gives_clear_error():
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        from afford.perception.sources import RealSenseCamera

        with pytest.raises(ImportError, match=r"afford\[realsense\]"):
            RealSenseCamera()
    else:  # pragma: no cover - only where the SDK is installed (needs a device)
        pytest.skip("pyrealsense2 is installed; this checks the guard when it is missing")


def test_inspect_draws_detections_from_a_saved_model(tmp_path, capsys):
    """--detect loads Grounding DINO with from_pretrained: here a tiny random model saved
    to a folder (the same call takes a hub name)."""
    pytest.importorskip("transformers")
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    import tiny_models

    det = tiny_models.tiny_grounding_dino()
    det.model.save_pretrained(tmp_path / "gd")
    det.processor.save_pretrained(tmp_path / "gd")
    scene(tmp_path)
    rc = main(["perception", "inspect", str(tmp_path / "img.png"), "--detect", "cup",
               "--detector-model", str(tmp_path / "gd"), "--box-threshold", "0.0",
               "--out", str(tmp_path / "det.png")])
    out = capsys.readouterr().out
    assert rc == 0 and "detection(s) of 'cup'" in out
    drawn = cv2.imread(str(tmp_path / "det.png"))[..., ::-1].astype(int)
    assert (np.abs(drawn[..., 0] - drawn[..., 1]) > 100).any()  # magenta boxes on grey
    assert main(["perception", "inspect", str(tmp_path / "img.png"), "--detect", "cup",
                 "--detector-model", str(tmp_path / "missing")]) == 2
    assert "cannot load detector" in capsys.readouterr().err
