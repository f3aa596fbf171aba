"""A LeRobot dataset without affordance frames, brought into afford with the frames
taken from ArUco tracking over its videos (`--map affordance.X=perception:...`).

The recording is made here, in the MuJoCo tea world, whose affordance poses are known:
five steps of the hand coming down over the cup in T1, the fixed `front` and the hand-mounted `wrist` camera,
turned into a plain LeRobot dataset (observation.state / action as x y z quaternion
gripper, the two videos, no afford columns, no meta/afford.json). The images are
1280x960 because the tea set's 2-3 cm markers need that many pixels to be found and
measured to millimetres (docs/perception.md); five frames of it take a few seconds.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from afford.cli.main import main
from afford.data import Dataset, EpisodeBuilder, write_episodes
from afford.data.check import check_dataset
from afford.data.storage import array_stats, image_stats
from afford.data.video import read_video, write_video
from afford.frames import invert_pose, rotation_angle

pytest.importorskip("mujoco")

STEPS = 5
SIZE = (960, 1280)
VIDEO = "observation.images.{}"


def _vec(X, g):
    q = Rotation.from_matrix(X[:, :3, :3]).as_quat()
    return np.concatenate([X[:, :3, 3], q, g[:, None]], axis=1).astype(np.float32)


def _plain_lerobot(afford_root, out):
    """The afford dataset as LeRobot's own writer would leave a robot's recording: only
    LeRobot's columns, 8-D state/action, the videos, no affordance or tool frames."""
    ds = Dataset(afford_root)
    ep = ds.episode(0, images=True)
    rows = ds.rows(0)
    feats = {k: v for k, v in ds.info["features"].items()
             if k in ("timestamp", "frame_index", "episode_index", "index", "task_index") or v["dtype"] == "video"}
    names = ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper"]
    feats["observation.state"] = {"dtype": "float32", "shape": [8], "names": names}
    feats["action"] = {"dtype": "float32", "shape": [8], "names": names}
    cols = {"observation.state": _vec(ep.X_WE, ep.gripper), "action": _vec(ep.X_WE_target, ep.gripper_cmd)}
    table = pa.table({k: (pa.FixedSizeListArray.from_arrays(pa.array(cols[k].reshape(-1)), 8) if k in cols
                          else rows.column(k)) for k in feats if feats[k]["dtype"] != "video"})
    (out / "data/chunk-000").mkdir(parents=True)
    pq.write_table(table, out / "data/chunk-000/file-000.parquet")
    shutil.copytree(afford_root / "videos", out / "videos")
    (out / "meta").mkdir()
    shutil.copy(afford_root / "meta/tasks.parquet", out / "meta/tasks.parquet")
    episodes = pq.read_table(afford_root / "meta/episodes/chunk-000/file-000.parquet")
    keep = [c for c in episodes.column_names if c in ("episode_index", "tasks", "length", "data/chunk_index",
                                                       "data/file_index", "dataset_from_index", "dataset_to_index")
            or c.startswith(("videos/", "meta/episodes/"))]
    (out / "meta/episodes/chunk-000").mkdir(parents=True)
    pq.write_table(episodes.select(keep), out / "meta/episodes/chunk-000/file-000.parquet")
    stats = {k: array_stats(cols[k]) for k in cols}
    stats.update({k: array_stats(table.column(k).to_numpy()) for k in table.column_names if k not in cols})
    stats.update({VIDEO.format(c): image_stats(f) for c, f in ep.images.items()})
    (out / "meta/stats.json").write_text(json.dumps(stats))
    info = dict(ds.info)
    info["features"] = feats
    (out / "meta/info.json").write_text(json.dumps(info))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from afford.perception.sim_adapter import layout_from_marker_layout
    from afford.sim import TeaWorld
    from afford.sim.demos import homed_over
    from afford.sim.subtasks import SUBTASKS

    tmp = tmp_path_factory.mktemp("tea")
    env = TeaWorld("ind", seed=0, image_size=SIZE)
    obs = env.reset(seed=0, tasks=("T1",))
    # The homed hand waits short of the tea set, where the wrist camera sees too little
    # of it: the recording is of the hand coming down over the cup from 38 cm, where the
    # authors' home would have put it.
    over = homed_over(env.site_pose("cup_handle"), z=0.38)
    for _ in range(40):
        obs, _ = env.step(over, 0.0)
    b = EpisodeBuilder(10.0, {"T1": {"affordance": "cup_handle", "tool": "ee"}})
    truth = {"cup_handle": [], "saucer_center": []}
    X_EC = []
    for k in range(STEPS):
        X, g = over.copy(), 0.0
        X[2, 3] -= 0.01 * (k + 1)
        info = env.camera_info()
        X_EC.append(invert_pose(obs.X_WE) @ info["wrist"]["X_WC"])
        for a in truth:
            truth[a].append(env.site_pose(a).copy())
        b.add_step(timestamp=k / 10, X_WE=obs.X_WE,
                   X_WE_target=X, gripper=obs.gripper, gripper_cmd=g, subtask="T1",
                   tools={"ee": obs.X_WE}, affordances={"cup_handle": truth["cup_handle"][-1]},
                   images={c: env.render(c)[c] for c in ("front", "wrist")})
        obs, _ = env.step(X, g)
    ep = b.finish(outcome="success", seed=0, layout="ind")
    write_episodes(tmp / "afford", [ep])
    plain = tmp / "lerobot"
    _plain_lerobot(tmp / "afford", plain)
    assert [str(p) for p in check_dataset(plain)] == []
    # What a user calibrates once: the cameras (intrinsics; the front camera's place in the
    # world, the wrist camera's on the hand) and where the markers sit on the objects.
    front = {k: np.asarray(v).tolist() for k, v in env.camera_info()["front"].items()}
    (tmp / "front.json").write_text(json.dumps(front))
    wrist = {k: np.asarray(v).tolist() for k, v in env.camera_info()["wrist"].items() if k != "X_WC"}
    wrist["X_EC"] = X_EC[0].tolist()
    (tmp / "wrist.json").write_text(json.dumps(wrist))
    layout = layout_from_marker_layout(env.marker_layout(), min_side_px=6.0, upright_prior=True)
    (tmp / "tea.toml").write_text(layout.to_toml())
    assert SUBTASKS["T1"].affordance == "cup_handle"
    return {"dir": tmp, "plain": plain, "truth": {k: np.stack(v) for k, v in truth.items()},
            "X_EC": np.stack(X_EC)}


def _perception(video, camera, rec, **extra):
    opts = "".join(f",{k}={v}" for k, v in extra.items())
    return f"perception:{VIDEO.format(video)},camera={rec['dir'] / camera},markers={rec['dir'] / 'tea.toml'}{opts}"


def _args(rec, out, *maps, source=None):
    args = ["dataset", "import", str(source or rec["plain"]), "--out", str(out), "--subtask", "T1=cup_handle:ee",
            "--map", "ee=observation.state[0:7]", "--map", "ee_target=action[0:7]",
            "--map", "gripper=observation.state[7]", "--map", "gripper_cmd=action[7]"]
    for m in maps:
        args += ["--map", m]
    return args


def _errors(X, truth):
    dp = np.linalg.norm(X[:, :3, 3] - truth[:, :3, 3], axis=1)
    dr = np.rad2deg([rotation_angle(a[:3, :3], b[:3, :3]) for a, b in zip(X, truth, strict=True)])
    return dp, dr


def test_affordance_frames_from_marker_tracking_match_the_truth(recording, tmp_path, capsys):
    rec = recording
    # the wrist camera really is rigid on the hand (the X_EC a user would calibrate)
    np.testing.assert_allclose(rec["X_EC"], rec["X_EC"][:1].repeat(STEPS, 0), atol=1e-9)
    out = tmp_path / "imported"
    assert main(_args(rec, out, "affordance.cup_handle=" + _perception("front", "front.json", rec),
                      "affordance.saucer_center=" + _perception("wrist", "wrist.json", rec))) == 0, \
        capsys.readouterr().err
    ep = Dataset(out).episode(0)
    assert check_dataset(out) == []
    assert ep.extra["perception"]["affordance.cup_handle"] == {
        "video": "observation.images.front", "frame": "cup_handle", "observed_steps": STEPS, "held_steps": 0}
    dp, dr = _errors(ep.affordances["cup_handle"], rec["truth"]["cup_handle"])
    assert dp.max() < 0.006 and dr.max() < 2.5, (dp, dr)  # measured 2.2 mm, 0.6 deg
    dp, dr = _errors(ep.affordances["saucer_center"], rec["truth"]["saucer_center"])
    assert dp.max() < 0.004 and dr.max() < 2.5, (dp, dr)  # the wrist camera: measured 0.5-1.1 mm, 0.1-0.4 deg


def test_short_losses_are_held_and_missing_frames_are_named(recording, tmp_path, capsys):
    rec = recording
    lossy = tmp_path / "lossy"
    shutil.copytree(rec["plain"], lossy)
    video = next((lossy / "videos" / VIDEO.format("front")).rglob("*.mp4"))
    frames = read_video(video)
    frames[2] = 128  # the marker hidden for one frame (an arm passing in front)
    write_video(video, frames, 10)
    cup = "affordance.cup_handle=" + _perception("front", "front.json", rec)
    assert main(_args(rec, tmp_path / "a", cup, source=lossy)) == 0
    ep = Dataset(tmp_path / "a").episode(0)
    np.testing.assert_array_equal(ep.affordances["cup_handle"][2], ep.affordances["cup_handle"][1])
    assert ep.extra["perception"]["affordance.cup_handle"]["held_steps"] == 1
    # Held longer than max_gap_s: refused, naming the episode, frame and steps.
    assert main(_args(rec, tmp_path / "b", cup + ",max_gap_s=0.05", source=lossy)) == 2
    assert f"{lossy} episode 0: affordance.cup_handle: observation.images.front: 'cup_handle' unseen in steps " \
           "2..2 (0.1 s > max_gap_s 0.05)" in capsys.readouterr().err
    # A frame whose marker never shows: the episode and the frame are named.
    toml = (rec["dir"] / "tea.toml").read_text() + (
        '\n[objects.ghost]\nmarkers = [{ id = 40, length = 0.03 }]\naffordances = [{ name = "ghost_rim" }]\n')
    (tmp_path / "ghost.toml").write_text(toml)
    ghost = (f"affordance.cup_handle=perception:{VIDEO.format('front')},camera={rec['dir'] / 'front.json'},"
             f"markers={tmp_path / 'ghost.toml'},frame=ghost_rim")
    assert main(_args(rec, tmp_path / "c", ghost)) == 2
    assert f"episode 0: affordance.cup_handle: observation.images.front: 'ghost_rim' was never seen in {STEPS} " \
           "frames (ghost: object never seen)" in capsys.readouterr().err
    # Nothing mapped: the error names the frame and every source, perception on this dataset's videos included.
    assert main(_args(rec, tmp_path / "d")) == 2
    err = capsys.readouterr().err
    assert "the sub-tasks need ['affordance.cup_handle']: map each to a constant pose" in err
    assert "or to ArUco marker tracking over one of its videos (affordance.cup_handle=perception:" \
           "observation.images.front,camera=CAMERA.json,markers=LAYOUT.toml)" in err
    # Bad perception sources are refused before any decoding.
    for bad, expect in [
        (cup.replace("images.front", "images.top"), "no video feature 'observation.images.top' in the LeRobot "
                                                    "dataset (its videos: ['observation.images.front', "
                                                    "'observation.images.wrist'])"),
        (cup + ",frame=spout", "the marker layout has no frame 'spout'"),
        (cup.replace("front.json", "nope.json"), "camera file"),
        (f"affordance.cup_handle=perception:{VIDEO.format('front')}", "missing ['camera', 'markers']"),
    ]:
        assert main(_args(rec, tmp_path / "e", bad)) == 2
        assert expect in capsys.readouterr().err
    # A camera of another size than the video: named once the frames are there.
    small = json.loads((rec["dir"] / "front.json").read_text()) | {"width": 640, "height": 480}
    (tmp_path / "small.json").write_text(json.dumps(small))
    for bad, expect in [
        (cup.replace(str(rec["dir"] / "front.json"), str(tmp_path / "small.json")),
         "episode 0: affordance.cup_handle: images['observation.images.front'] has shape (960, 1280, 3), camera "
         "expects (480, 640[, C])"),
    ]:
        assert main(_args(rec, tmp_path / "e", bad)) == 2
        assert expect in capsys.readouterr().err
    assert not (tmp_path / "e").exists() or not (tmp_path / "e" / "meta" / "info.json").exists()


def test_the_json_form_of_a_perception_source(recording, tmp_path):
    rec = recording
    spec = {"source": "perception", "video": VIDEO.format("front"),
            "camera": json.loads((rec["dir"] / "front.json").read_text()),
            "markers": str(rec["dir"] / "tea.toml"), "max_gap_s": 0.3}
    assert main(_args(rec, tmp_path / "j", "affordance.cup_handle=" + json.dumps(spec))) == 0
    dp, _ = _errors(Dataset(tmp_path / "j").episode(0).affordances["cup_handle"], rec["truth"]["cup_handle"])
    assert dp.max() < 0.006
