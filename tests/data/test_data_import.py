"""`afford dataset import`: CSV / JSON lines / npz per-step recordings round trip."""

import json

import numpy as np
import pandas as pd
import pytest

from afford.cli.main import main
from afford.data import Dataset, make_synthetic_episode
from afford.data.check import check_dataset
from afford.data.importer import episode_to_columns, import_recordings, read_recordings

SUBTASKS = {"T1": {"affordance": "mug_handle", "tool": "ee"}, "T2": {"affordance": "cup_rim", "tool": "spout"}}


def _frame(eps):
    parts = []
    for i, ep in enumerate(eps):
        df = pd.DataFrame(episode_to_columns(ep))
        df.insert(0, "episode", 10 + i)
        parts.append(df)
    return pd.concat(parts, ignore_index=True)


def _compare(ep, back):
    np.testing.assert_allclose(back.timestamp, ep.timestamp, atol=1e-12)
    for name in ("X_WE", "X_WE_target", "X_WB"):
        np.testing.assert_allclose(getattr(back, name), getattr(ep, name), atol=1e-12, err_msg=name)
    for k in ep.tools:
        np.testing.assert_allclose(back.tools[k], ep.tools[k], atol=1e-12)
    for k in ep.affordances:
        np.testing.assert_allclose(back.affordances[k], ep.affordances[k], atol=1e-12)
    np.testing.assert_array_equal(back.gripper_cmd, ep.gripper_cmd)
    np.testing.assert_allclose(back.q, ep.q, atol=1e-15)
    assert list(back.subtask) == list(ep.subtask)


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "npz"])
def test_import_round_trip(tmp_path, fmt):
    eps = [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=12) for i in range(2)]
    df = _frame(eps)
    src = tmp_path / f"log.{fmt}"
    if fmt == "csv":
        df.to_csv(src, index=False, float_format="%.17g")
    elif fmt == "jsonl":
        df.to_json(src, orient="records", lines=True, double_precision=15)
    else:
        np.savez(src, **{c: df[c].to_numpy(dtype=str if c == "subtask" else None) for c in df.columns})
    out = tmp_path / "ds"
    assert import_recordings([src], out, fps=10.0, subtasks=SUBTASKS) == [0, 1]
    ds = Dataset(out)
    for ep, back in zip(eps, ds, strict=True):
        _compare(ep, back)
        assert back.extra["source_episode"] in ("10", "11")
    assert check_dataset(out) == []


def test_npz_with_matrix_poses_and_single_subtask(tmp_path):
    ep = make_synthetic_episode(3, steps_per_task=15)
    src = tmp_path / "one.npz"
    np.savez(src, ee=ep.X_WE, ee_target=ep.X_WE_target, **{"affordance.mug_handle": ep.affordances["mug_handle"]},
             gripper=ep.gripper, gripper_cmd=ep.gripper_cmd, q=ep.q)
    (back,) = read_recordings(src, fps=10.0, subtasks={"T1": SUBTASKS["T1"]})
    np.testing.assert_array_equal(back.tools["ee"], ep.X_WE)  # tool "ee" defaults to the EE
    np.testing.assert_allclose(back.timestamp, np.arange(15) / 10.0)
    assert list(back.subtask) == ["T1"] * 15


def test_import_errors_name_the_problem(tmp_path):
    df = _frame([make_synthetic_episode(0, steps_per_task=6)])
    src = tmp_path / "log.csv"
    df.drop(columns=["ee_target.qw"]).to_csv(src, index=False)
    with pytest.raises(ValueError, match=r"pose 'ee_target' lacks columns \['ee_target.qw'\]"):
        read_recordings(src, 10.0, SUBTASKS)
    bad = df.copy()
    bad.loc[3, ["ee.qx", "ee.qy", "ee.qz", "ee.qw"]] = 0.0
    bad.to_csv(src, index=False)
    with pytest.raises(ValueError, match=r"ee: row 3 has a zero quaternion"):
        read_recordings(src, 10.0, SUBTASKS)
    df.to_csv(src, index=False)
    with pytest.raises(ValueError, match="subtask label 'T1' has no entry"):
        read_recordings(src, 10.0, {"T2": SUBTASKS["T2"]})
    with pytest.raises(ValueError, match="cannot tell the format"):
        read_recordings(tmp_path / "log.txt", 10.0, SUBTASKS)


def test_cli_import_and_info_plot(tmp_path, capsys):
    eps = [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=10) for i in range(3)]
    src = tmp_path / "log.csv"
    _frame(eps).to_csv(src, index=False, float_format="%.17g")
    out = tmp_path / "ds"
    rc = main(["dataset", "import", str(src), "--out", str(out), "--fps", "10",
               "--subtask", "T1=mug_handle:ee", "--subtask", "T2=cup_rim:spout"])
    assert rc == 0 and "imported 3 episode(s)" in capsys.readouterr().out
    png = tmp_path / "funnel.png"
    assert main(["dataset", "info", str(out), "--plot", str(png), "--json"]) == 0
    s = json.loads(capsys.readouterr().out.split("\nwrote")[0])
    assert s["episodes"] == 3 and s["steps"] == 60
    assert s["subtasks"]["T2"] == pytest.approx(
        {"affordance": "cup_rim", "tool": "spout", "segments": 3, "steps_mean": 10.0, "steps_min": 10,
         "steps_max": 10, "seconds_mean": 1.0, "tool_path_m_mean": s["subtasks"]["T2"]["tool_path_m_mean"]})
    assert png.stat().st_size > 20_000 and png.read_bytes()[:4] == b"\x89PNG"
    rc = main(["dataset", "import", str(src), "--out", str(out), "--fps", "10", "--subtask", "T1=mug"])
    assert rc == 2 and "LABEL=AFFORDANCE:TOOL" in capsys.readouterr().err


def test_irregular_timestamps_are_refused_unless_accepted_or_regridded(tmp_path, capsys):
    ep = make_synthetic_episode(0, tasks=("T1",), steps_per_task=10)
    df = _frame([ep])
    df.loc[6:, "timestamp"] += 0.05  # a late tick: LeRobot's decoder would miss the frames from here on
    src = tmp_path / "jitter.csv"
    df.to_csv(src, index=False, float_format="%.17g")
    args = ["dataset", "import", str(src), "--out", str(tmp_path / "x"), "--fps", "10", "--subtask",
            "T1=mug_handle:ee"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "jitter.csv episode 10: row 6, step 6, field timestamp: timestamp 0.65 s is off the 1/fps grid by " \
           "+0.05 s (expected 0.6 s at 10 fps; LeRobot's tolerance is 0.0001 s); pass --timestamps regrid" in err
    assert not (tmp_path / "x" / "meta" / "info.json").exists()
    (kept,) = read_recordings(src, 10.0, {"T1": SUBTASKS["T1"]}, timestamps="accept")
    np.testing.assert_allclose(kept.timestamp[6], 0.65)
    assert main(args[:4] + [str(tmp_path / "y")] + args[5:] + ["--timestamps", "regrid"]) == 0
    back = Dataset(tmp_path / "y").episode(0)
    np.testing.assert_allclose(back.timestamp, np.arange(10) / 10)
    np.testing.assert_allclose(back.X_WE, ep.X_WE, atol=1e-12)  # every step kept, only the times change
    assert check_dataset(tmp_path / "y") == []
