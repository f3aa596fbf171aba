"""A miniature bench and a composite run on the simulator with tiny trained policies.

Tiny networks trained for 2 epochs on 2 demonstrations cannot solve the task;
these tests check the machinery (recording, training, composition, caching,
result files), not the method.
"""

import csv
import json

import numpy as np
import pytest

from afford.bench import table1
from afford.bench.engine.hooks import Disturbance
from afford.bench.engine.pipeline import default_preset
from afford.bench.table1 import Table1Config
from afford.cli.main import main
from afford.evaluation import DEMO_SEED0

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("bench-cache")


def test_miniature_table1_runs_end_to_end_and_resumes(cache, tmp_path, tiny):
    config = Table1Config(("T1",), ("oriented", "global"), 2, ("ind", "ood"), tiny(cache, tmp_path, episodes=2))
    assert table1.run(config) == tmp_path / "table1.md"
    md = (tmp_path / "table1.md").read_text()
    assert "- command:" in md and "- git commit:" in md and "- machine:" in md
    rows = list(csv.reader((tmp_path / "table1.csv").open()))
    assert rows[0][:2] == ["Task", "Demos"] and len(rows) == 2
    assert rows[1][0] == "(T1) rotate and grasp cup"
    assert all(cell.endswith("/2)") for cell in rows[1][2:6])  # four cells of 2 episodes each
    assert (tmp_path / "table1_ind.png").stat().st_size > 1000
    cells = sorted((cache / "cells").glob("*.json"))
    assert len(cells) == 4
    record = json.loads(cells[0].read_text())
    assert record["episodes"] == 2 and len(record["outcomes"]) == 2
    assert {o["seed"] for o in record["outcomes"]} == {100_000, 100_001}
    # A rerun finds every cell cached and rewrites the same table.
    before = {p.name: p.stat().st_mtime for p in cells}
    table1.run(config)
    assert {p.name: p.stat().st_mtime for p in sorted((cache / "cells").glob("*.json"))} == before
    assert list(csv.reader((tmp_path / "table1.csv").open())) == rows


def test_composite_switches_sub_policies_on_the_simulator(cache, monkeypatch, tiny_overrides):
    from dataclasses import replace

    from afford.bench.engine.pipeline import PolicyRecipe, ensure_demos, ensure_policy
    from afford.evaluation import evaluate, make_spec
    from afford.sim import TeaWorld

    data = ensure_demos(cache, ["T1", "T2"], 2, progress=False)
    policies = {t: ensure_policy(cache, data, PolicyRecipe(t, "oriented", 2, epochs=2, noise_copies=0, overrides=tiny_overrides),
                                 progress=False) for t in ("T1", "T2")}
    # A very low threshold makes even an untrained progress head switch, so both run; the
    # safety limits are opened (to the widest a spec allows) so that the untrained policy's wild
    # targets are executed.
    spec = make_spec(["T1", "T2"], policies, "oriented", thresholds={"T1": 0.02, "T2": 0.999},
                     safety={"max_step": 0.5, "max_turn": 3.14})
    spec = replace(spec, subtasks=(spec.subtasks[0], replace(spec.subtasks[1], time_limit=1.0)))  # T2 runs 1 s
    ticks = []  # (sub-task the simulator is told is running, saucer position) after every tick

    def make_on_tick():  # the T2 disturbance, fired on T2's first tick
        push = Disturbance.default("T2", at_s=0.0)()

        def on_tick(env, obs):
            push(env, obs)
            ticks.append((obs.task, env.body_pose("saucer")[:2, 3].copy()))
        return on_tick

    # each failed sub-task is classed when the runner judges it, not when the episode ends
    monkeypatch.setattr(TeaWorld, "outcome", lambda self, name: f"classed at tick {self.physics.tick}")
    outcomes, results = evaluate(spec, "ind", 1, keep_results=True, progress=False, make_on_tick=make_on_tick)
    result = results[0]
    classed = {name: int(c.split()[-1]) for name, c in outcomes[0].outcomes.items()}
    assert classed["T1"] < classed["T2"] == len(ticks)
    assert [s.name for s in result.subtasks] == ["T1", "T2"]
    assert result.subtasks[0].switched and result.subtasks[0].reason == "progress"
    executed = [s for s in result.steps if s.subtask == "T1" and s.status == "ok"]
    # the switch happens on the first executed step whose progress crosses the threshold
    assert executed and executed[-1].progress >= 0.02 and all(s.progress < 0.02 for s in executed[:-1])
    assert result.steps[len([s for s in result.steps if s.subtask == "T1"])].subtask == "T2"
    assert outcomes[0].switch_times["T1"] == pytest.approx(result.subtasks[0].end_time, abs=0.01)
    # success is judged by the simulator's predicates, not assumed
    assert outcomes[0].success is False and result.subtasks[0].success is False
    # the runner tells the simulator when T2 begins, and the T2 disturbance moved the saucer once, then
    tasks = [t for t, _ in ticks]
    n1 = tasks.index("T2")
    assert set(tasks[:n1]) == {"T1"} and set(tasks[n1:]) == {"T2"}
    jumps = np.linalg.norm(np.diff([p for _, p in ticks], axis=0), axis=1)
    assert jumps[n1] == pytest.approx(0.12, abs=0.01)  # seen one tick after the push
    assert np.delete(jumps, n1).max(initial=0.0) < 0.01


def test_evaluate_builds_a_fresh_tick_hook_for_every_episode(cache, tiny_overrides):
    from dataclasses import replace

    from afford.bench.engine.pipeline import PolicyRecipe, ensure_demos, ensure_policy
    from afford.evaluation import evaluate, make_spec

    data = ensure_demos(cache, ["T1"], 2, progress=False)
    policy = ensure_policy(cache, data, PolicyRecipe("T1", "oriented", 2, epochs=2, noise_copies=0,
                                                     overrides=tiny_overrides), progress=False)
    seen = []  # (hook number, episode time) of every tick
    made = []  # hook numbers, in the order evaluate asked for them

    def make_on_tick():
        number = len(made)
        made.append(number)

        def on_tick(env, obs):
            seen.append((number, round(obs.t, 3)))
        return on_tick

    spec = make_spec(["T1"], {"T1": policy}, "oriented", safety={"max_step": 0.5, "max_turn": 3.14})
    spec = replace(spec, subtasks=(replace(spec.subtasks[0], time_limit=0.5),))  # short episodes
    evaluate(spec, "ind", 2, progress=False, make_on_tick=make_on_tick)
    hooks = sorted({n for n, _ in seen})
    assert hooks == [0, 1]  # one hook per episode, and each saw its own episode from its start
    assert all(min(t for n, t in seen if n == h) < 0.2 for h in hooks)


def test_two_benches_asking_for_one_recording_at_once_share_it(tmp_path):
    """The second waits for the first's recording instead of failing on its writer's lock."""
    from concurrent.futures import ThreadPoolExecutor

    from afford.bench.engine.pipeline import ensure_demos
    from afford.data.storage import read_episodes_meta

    with ThreadPoolExecutor(2) as pool:
        runs = [pool.submit(ensure_demos, tmp_path, ["T2"], 1, progress=False) for _ in range(2)]
        folders = [r.result() for r in runs]  # re-raises a worker's error
    assert folders[0] == folders[1]
    assert sum(bool(r["success"]) for r in read_episodes_meta(folders[0])) == 1  # recorded once


def test_bench_rejects_unknown_names(tmp_path, capsys):
    assert main(["bench", "table1", "--tasks", "T9", "--cache", str(tmp_path)]) == 2
    assert "unknown task ['T9']" in capsys.readouterr().err
    assert main(["bench", "table1", "--reprs", "pixels", "--cache", str(tmp_path)]) == 2
    assert "unknown representation ['pixels']" in capsys.readouterr().err


def test_afford_run_cli_with_a_shipped_spec(cache, tmp_path, capsys, tiny_overrides, monkeypatch):
    """`afford run --spec cup_rearrangement --runs DIR` finds policies trained into DIR/T1, DIR/T2."""
    import shutil

    from afford.bench.engine.pipeline import PolicyRecipe, ensure_demos, ensure_policy

    data = ensure_demos(cache, ["T1", "T2"], 2, progress=False)
    runs = tmp_path / "runs"
    for t in ("T1", "T2"):
        src = ensure_policy(cache, data, PolicyRecipe(t, "oriented", 2, epochs=2, noise_copies=0, overrides=tiny_overrides),
                            progress=False)
        shutil.copytree(src, runs / t)
    out = tmp_path / "out"
    argv = ["run", "--spec", "cup_rearrangement", "--runs", str(runs), "--episodes", "1",
            "--out", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 1 and summary["successes"] == 0
    assert sum(summary["outcome_classes"].values()) == 1
    assert (out / "progress.png").is_file() and (out / "episodes" / "seed100000.csv").is_file()
    # a spec whose checkpoints were trained for another representation is refused at load
    from afford.compose import builtin_spec_path

    spec = tmp_path / "global.toml"
    spec.write_text(builtin_spec_path("cup_rearrangement").read_text()
                    .replace('representation = "oriented"', 'representation = "global"'))
    assert main(["run", "--spec", str(spec), "--runs", str(runs), "--episodes", "1"]) == 2
    assert "trained for representation 'oriented'" in capsys.readouterr().err
    # Ctrl-C in the middle of an episode: the episodes so far and the interrupted one are logged.
    from afford.robots import SimRobot

    calls, command = {"n": 0}, SimRobot.command

    def interrupted(self, X_BE_target, gripper):
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        return command(self, X_BE_target, gripper)

    monkeypatch.setattr(SimRobot, "command", interrupted)
    capsys.readouterr()
    out = tmp_path / "interrupted"
    assert main(["run", "--spec", "cup_rearrangement", "--runs", str(runs), "--episodes", "3",
                 "--out", str(out), "--json"]) == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["successes"] == 0
    assert summary["interrupted"] == ("Ctrl-C in episode seed 100000: T1: interrupted: Ctrl-C (KeyboardInterrupt)")
    result = json.loads((out / "episodes" / "seed100000.json").read_text())
    assert result["subtasks"][-1]["reason"] == "interrupted: Ctrl-C (KeyboardInterrupt)"
    assert (out / "episodes" / "seed100000.csv").read_text().count("\n") >= 2  # its steps, header and all


def test_miniature_sample_efficiency_gives_every_count_the_same_steps(cache, tmp_path, tiny):
    from afford.bench import sample_efficiency

    sample_efficiency.run(sample_efficiency.SampleEfficiencyConfig(
        demos=(2, 1), reprs=("oriented",), task="T1", layouts=("ind",), settings=tiny(cache, tmp_path)))
    rows = list(csv.reader((tmp_path / "sample_efficiency.csv").open()))
    assert rows[0] == ["Demos", "Epochs", "Oriented affordance (ours) (ind)"]
    # the smallest count trains the tiny settings' epochs (2); twice the demos, half the epochs
    assert [r[:2] for r in rows[1:]] == [["1", "2"], ["2", "1"]]
    assert all(r[2].endswith("/1)") for r in rows[1:])
    trained = {p.parent.parent.name.split("-n0-")[0]: json.loads(p.read_text())["epoch"]
               for p in (cache / "policies").glob("T1-oriented-*demos-*/checkpoint/config.json")}
    preset = default_preset("T1", "oriented")  # T1's own
    assert trained[f"T1-oriented-1demos-{preset}-e2"] == 2
    assert trained[f"T1-oriented-2demos-{preset}-e1"] == 1
    assert (tmp_path / "sample_efficiency_ind.png").stat().st_size > 1000


def test_sample_efficiency_refuses_bad_counts(tmp_path, capsys):
    assert main(["bench", "sample-efficiency", "--demos", "10,x", "--cache", str(tmp_path)]) == 2
    assert "--demos wants whole numbers" in capsys.readouterr().err
    assert main(["bench", "sample-efficiency", "--demos", "0,10", "--cache", str(tmp_path)]) == 2
    assert "at least 1" in capsys.readouterr().err


def test_miniature_disturbance_bench_writes_its_table_and_plot(cache, tmp_path, tiny):
    from afford.bench import disturbance

    disturbance.run(disturbance.DisturbanceConfig(Disturbance.default("T2", at_s=0.0), demos=2,
                                                  settings=tiny(cache, tmp_path)))
    rows = list(csv.reader((tmp_path / "disturbance_T2.csv").open()))
    assert rows[0] == ["Condition", "T2 success", "Disturbed", "Progress dropped", "Recovered", "Begun again",
                       "Progress vs undisturbed"]
    assert [r[0] for r in rows[1:]] == ["undisturbed", "disturbed"]
    assert rows[2][2] == "1/1"  # pushed on T2's first tick, so the one episode was disturbed
    assert rows[2][5].endswith("(0/1)")  # T2 has no restart_drop: never begun again
    assert "saucer moved 12 cm away from the gripper 0 s into T2" in (tmp_path / "disturbance_T2.md").read_text()
    assert (tmp_path / "disturbance_T2.png").stat().st_size > 1000


def test_cells_carry_provenance_and_are_recomputed_when_their_code_changes(tmp_path, monkeypatch, tiny_overrides):
    from afford.bench.engine import provenance
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.pipeline import ensure_demos

    cache = tmp_path / "cache"
    cell = Cell(("T1",), "oriented", 2, "ind", 1, epochs=2, overrides=tiny_overrides, noise_copies=0,
                seed0=100_005)
    (rec,) = run_cells(cache, [cell], workers=1, progress=False)
    stamp = rec["provenance"]
    assert stamp["source_sha256"] == provenance.source_hash("evaluation") and stamp["wall_s"] > 0
    assert "cores" in stamp["machine"] and "commit" in stamp and "dirty" in stamp
    trained = stamp["policies"]["T1"]
    assert trained["scope"] == "training" and trained["recording"]["scope"] == "recording"
    assert [o["seed"] for o in rec["outcomes"]] == [100_005]  # seed0 reaches the evaluation
    assert run_cells(cache, [cell], workers=1, progress=False) == [rec]  # same code: reused as it is

    real = provenance.source_hash
    monkeypatch.setattr(provenance, "source_hash", lambda s: "new-eval" if s == "evaluation" else real(s))
    (kept,) = run_cells(cache, [cell], workers=1, progress=False, reuse_stale=True)
    assert kept["reused_stale"] and kept["provenance"] == stamp  # reused, and marked
    (again,) = run_cells(cache, [cell], workers=1, progress=False)
    assert again["provenance"]["source_sha256"] == "new-eval" and "reused_stale" not in again
    assert again["provenance"]["policies"] == stamp["policies"]  # training code unchanged: same policy
    assert again["outcomes"] == rec["outcomes"]  # (the code did not really change: same episodes)

    # the training code changes: the policy is set aside (kept, not deleted) and trained again
    monkeypatch.setattr(provenance, "source_hash", lambda s: "new-" + s if s != "recording" else real(s))
    policy = cache / "policies" / cell.recipes()["T1"].name
    (retrained,) = run_cells(cache, [cell], workers=1, progress=False)
    assert retrained["provenance"]["policies"]["T1"]["source_sha256"] == "new-training"
    assert [p.name for p in policy.parent.glob(policy.name + ".stale-*")] == [
        f"{policy.name}.stale-{trained['source_sha256']}"]
    assert retrained["outcomes"] == rec["outcomes"]

    # the recording code changes: the recording is set aside before anything is read from it
    monkeypatch.setattr(provenance, "source_hash", lambda s: "new-" + s)
    data = ensure_demos(cache, ["T1"], 0, progress=False)
    assert not data.exists() and len(list(data.parent.glob(data.name + ".stale-*"))) == 1
    assert len(list(data.parent.glob(data.name + ".provenance.json.stale-*"))) == 1  # and its stamp


def test_a_policy_is_trained_again_when_its_recording_comes_back_with_other_demonstrations(tmp_path, tiny_overrides):
    """A changed demonstrator re-records a recording under the same name; the policy
    trained on the old one must not be reused, while a recording that came back the same
    keeps its policy."""
    import shutil

    from afford.bench.engine.pipeline import (
        PolicyRecipe,
        demos_stamp_path,
        ensure_demos,
        ensure_policy,
    )
    from afford.policy.checkpoint import read_config, resolve_checkpoint

    cache = tmp_path / "cache"
    recipe = PolicyRecipe("T2", "oriented", 1, epochs=1, noise_copies=0, overrides=tiny_overrides)
    data = ensure_demos(cache, ["T2"], 1, progress=False)
    policy = ensure_policy(cache, data, recipe, progress=False)
    first = read_config(resolve_checkpoint(policy))["data_hash"]

    def record_again(seed):
        other = ensure_demos(tmp_path / "other", ["T2"], 1, seed=seed, progress=False)
        shutil.rmtree(data)
        shutil.copytree(other, data)
        shutil.copy(demos_stamp_path(other), demos_stamp_path(data))

    record_again(seed=0)  # the same demonstration again: the policy stays
    assert ensure_policy(cache, data, recipe, progress=False) == policy
    assert not list(policy.parent.glob(policy.name + ".stale-*"))
    record_again(seed=3)  # another one: trained again, the old policy set aside
    assert ensure_policy(cache, data, recipe, progress=False) == policy
    assert read_config(resolve_checkpoint(policy))["data_hash"] != first
    assert len(list(policy.parent.glob(policy.name + ".stale-*"))) == 1


def test_miniature_moving_base_perception_and_frame_variant_benches(cache, tmp_path, tiny):
    from afford.bench import frame_variant, moving_base, perception

    moving_base.run(moving_base.MovingBaseConfig(demos=2, settings=tiny(cache, tmp_path)))
    rows = list(csv.reader((tmp_path / "moving_base.csv").open()))
    assert [r[0] for r in rows[1:]] == ["standing still", "moving (<= 0.04 m/s, 0.08 rad/s)"]
    cells = [json.loads(p.read_text()) for p in (cache / "cells").glob("T1+T2-oriented-2d-ind-1ep-*.json")]
    assert {(c["cell"]["mobile_base"], str(c["cell"]["base_motion"])) for c in cells} >= {
        (True, "None"), (True, str({"speed": 0.04, "turn": 0.08, "period_s": 4.0}))}

    perception.run(perception.PerceptionConfig(demos=2, layouts=("ind",), settings=tiny(cache, tmp_path)))
    rows = list(csv.reader((tmp_path / "perception.csv").open()))
    assert rows[0] == ["Affordance poses", "IND", "failures", "Paper"]
    assert [r[3] for r in rows[1:]] == ["-", "80% (ArUco)"] and all(r[1].endswith("/1)") for r in rows[1:])
    assert "marker-free pipeline (FoundationPose) 70%" in (tmp_path / "perception.md").read_text()

    frame_variant.run(frame_variant.FrameVariantConfig(("T1",), demos=2, settings=tiny(cache, tmp_path)))
    rows = list(csv.reader((tmp_path / "frame_variant.csv").open()))
    assert rows[0][2:] == ["Oriented, paper's minimal rotation IND", "Oriented, paper's minimal rotation OOD",
                           "Oriented affordance (ours) IND", "Oriented affordance (ours) OOD"]
    assert list((cache / "policies").glob("T1-oriented_paper-2demos-*")) and len(rows) == 2


def test_a_second_trainer_of_one_policy_waits_until_the_first_lets_go(tmp_path, tiny_overrides):
    """Two benches on one cache asking for the same policy: the second must not train it
    beside the first (they would overwrite each other's checkpoint) but wait until the first
    lets go, then take what it left: here nothing, so it trains."""
    import fcntl
    import threading

    from afford.bench.engine.pipeline import PolicyRecipe, ensure_demos, ensure_policy

    cache = tmp_path / "cache"
    recipe = PolicyRecipe("T2", "oriented", 1, epochs=1, noise_copies=0, overrides=tiny_overrides)
    data = ensure_demos(cache, ["T2"], 1, progress=False)
    policy = cache / "policies" / recipe.name
    policy.parent.mkdir(parents=True)
    with open(policy.with_name(policy.name + ".lock"), "w") as first_trainer:
        fcntl.flock(first_trainer, fcntl.LOCK_EX)
        second = threading.Thread(target=ensure_policy, args=(cache, data, recipe), kwargs={"progress": False})
        second.start()
        second.join(timeout=3.0)
        assert second.is_alive() and not policy.exists()  # waiting, nothing written
        fcntl.flock(first_trainer, fcntl.LOCK_UN)
    second.join(timeout=120.0)
    assert not second.is_alive() and (policy / "checkpoint").exists()


def test_miniature_seeds_bench_trains_each_seed_apart_and_shares_seed_0_with_table1(cache, tmp_path, tiny):
    from afford.bench import seeds

    seeds.run(seeds.SeedsConfig(("T2",), seeds=(0, 3), demos=2, layouts=("ind",), settings=tiny(cache, tmp_path)))
    rows = list(csv.reader((tmp_path / "seeds.csv").open()))
    assert rows[0] == ["Task", "seed 0 IND", "seed 3 IND", "all seeds IND", "seed range IND"]
    assert rows[1][0] == "(T2) place cup on saucer" and len(rows) == 2  # one row: nothing to pool
    assert rows[1][1].endswith("/1)") and rows[1][2].endswith("/1)") and rows[1][3].endswith("/2)")
    weights = {s: (next((cache / "policies").glob(f"T2-oriented-2demos-*-s{s}")) / "checkpoint"
                   / "weights.safetensors").read_bytes() for s in (0, 3)}
    assert weights[0] != weights[3]  # the seed reached the training
    assert (tmp_path / "seeds_ind.png").stat().st_size > 1000
    # seed 0 is table1's policy and cell: table1 finds it cached
    before = set((cache / "cells").glob("T2-oriented-2d-ind-1ep-*.json"))
    table1.run(Table1Config(("T2",), ("oriented",), 2, ("ind",), tiny(cache, tmp_path)))
    assert set((cache / "cells").glob("T2-oriented-2d-ind-1ep-*.json")) == before


def test_seeds_bench_refuses_bad_seeds(tmp_path, capsys):
    assert main(["bench", "seeds", "--seeds", "0,x", "--cache", str(tmp_path)]) == 2
    assert "--seeds wants whole numbers" in capsys.readouterr().err
    assert main(["bench", "seeds", "--seeds=-1,0", "--cache", str(tmp_path)]) == 2
    assert "0 or more" in capsys.readouterr().err
    assert main(["bench", "seeds", "--repr", "oriented,global", "--cache", str(tmp_path)]) == 2
    assert "--repr takes one representation" in capsys.readouterr().err


def test_miniature_image_baseline_trains_image_policies_on_camera_frames_and_resumes(cache, tmp_path, tiny):
    from afford.bench import image_baseline

    config = image_baseline.ImageBaselineConfig(demos=(1, 2), task="T1", layouts=("ind",), oriented_demos=2,
                                                settings=tiny(cache, tmp_path))
    image_baseline.run(config)
    rows = list(csv.reader((tmp_path / "image_baseline.csv").open()))
    assert rows[0] == ["Policy", "Demos", "Epochs", "Steps", "Train min", "success (ind)"]
    assert [r[:3] for r in rows[1:]] == [["Oriented affordance (ours), 2 demos", "2", "2"],
                                         ["Image-based, 1 demo", "1", "2"], ["Image-based, 2 demos", "2", "1"]]
    image_steps = [int(r[3]) for r in rows[2:]]
    assert image_steps[0] > 0 and abs(image_steps[1] - image_steps[0]) <= 1  # one budget of steps
    recording = cache / "demos" / f"T1-ind-img48x64-s{DEMO_SEED0}"
    assert sorted(p.name for p in (recording / "videos").iterdir()) == ["observation.images.front",
                                                                         "observation.images.wrist"]
    checkpoint = next((cache / "policies").glob("T1-image-1demos-image-*-s0")) / "checkpoint" / "config.json"
    saved = json.loads(checkpoint.read_text())
    assert saved["vision"]["cameras"] == ["front", "wrist"] and saved["representation"] == "image"
    md = (tmp_path / "image_baseline.md").read_text()
    assert "ind: the image-based policy matches the oriented policy's" in md and "305" in md
    assert (tmp_path / "image_baseline_ind.png").stat().st_size > 1000
    # a rerun finds every cell done and trains nothing again
    before = checkpoint.stat().st_mtime_ns
    image_baseline.run(config)
    assert checkpoint.stat().st_mtime_ns == before


def test_image_baseline_refuses_a_preset_without_an_image_encoder(tmp_path):
    assert main(["bench", "image-baseline", "--image-preset", "fast", "--cache", str(tmp_path)]) == 2


def test_a_start_the_simulator_cannot_stage_is_left_out_of_its_cell_and_named(tmp_path, monkeypatch, tiny_overrides):
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import _cell_provenance
    from afford.sim.episode import TeaWorld

    stage = TeaWorld._stage
    # every layout seed 100_011 draws defeats the warm-up: the sim's own reset gives up on it
    monkeypatch.setattr(TeaWorld, "_stage", lambda self, *a: self.seed != 100_011 and stage(self, *a))
    cell = Cell(("T1",), "oriented", 2, "ind", 3, epochs=2, overrides=tiny_overrides, noise_copies=0,
                seed0=100_010)
    (rec,) = run_cells(tmp_path, [cell], workers=1, progress=False)
    assert [o["seed"] for o in rec["outcomes"]] == [100_010, 100_012] and rec["episodes"] == 2
    (left_out,) = rec["unstaged"]
    assert left_out["seed"] == 100_011 and "start condition of T1" in left_out["reason"]
    assert any("seed 100011 of " + cell.key in line for line in _cell_provenance([rec]))

    monkeypatch.setattr(TeaWorld, "_stage", lambda self, *a: False)  # no start at all: the cell fails
    with pytest.raises(RuntimeError, match="none of the 3 starts"):
        run_cells(tmp_path, [Cell(("T1",), "oriented", 2, "ind", 3, epochs=2, overrides=tiny_overrides,
                                  noise_copies=0, seed0=100_020)], workers=1, progress=False)
