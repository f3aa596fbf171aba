"""Every command, fed bad input: exit code 2, one line on stderr naming the input and what
is wrong, no traceback, and nothing written outside the output folder (issue 20)."""

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from afford.cli.main import main
from afford.errors import EXIT_USAGE

SPEC = """
name = "{name}"
representation = "oriented"
{top}
[safety]
{safety}
[[subtask]]
name = "T1"
policy = "{{runs}}/T1"
affordance = "{affordance}"
tool = "ee"
threshold = {threshold}
"""


def write_spec(folder: Path, name="x", top="", safety="", affordance="cup_handle", threshold="0.9") -> str:
    path = folder / "spec.toml"
    path.write_text(SPEC.format(name=name, top=top, safety=safety, affordance=affordance, threshold=threshold))
    return str(path)


def fake_checkpoint(runs: Path, task="T1", weights=b"not safetensors", config=None):
    ckpt = runs / task / "checkpoint"
    ckpt.mkdir(parents=True)
    (ckpt / "config.json").write_text(json.dumps({"format": "afford.policy.checkpoint", "version": 1,
                                                  "representation": "oriented", **(config or {})}))
    (ckpt / "weights.safetensors").write_bytes(weights)


def files(root: Path) -> set:
    return {p for p in root.rglob("*") if p.is_file()}


# (name, argv built from the work folder, expected stderr fragment)
CASES = [
    ("run: nan max_step", lambda w: ["run", "--spec", write_spec(w, safety="max_step = nan"), "--runs", str(w)],
     "safety.max_step (metres) must be a number in [0.0001, 0.5], got nan"),
    ("run: negative max_step", lambda w: ["run", "--spec", write_spec(w, safety="max_step = -0.1")],
     "safety.max_step (metres) must be a number"),
    ("run: max_refusals 0", lambda w: ["run", "--spec", write_spec(w, safety="max_refusals = 0")],
     "safety.max_refusals must be a whole number in [1, 10000], got 0"),
    ("run: misspelled safety key", lambda w: ["run", "--spec", write_spec(w, safety="max_stepp = 0.001")],
     "unknown key 'max_stepp' in [safety] (did you mean 'max_step'?)"),
    ("run: representation oriented_gravity",
     lambda w: ["run", "--spec", _spec_text(w, 'representation = "oriented_gravity"\n' + _one_subtask(""))],
     "unknown representation 'oriented_gravity' (did you mean 'oriented'?)"),
    ("run: misspelled top key", lambda w: ["run", "--spec", write_spec(w, top='representaton = "global"')],
     "unknown key 'representaton' in the spec (did you mean 'representation'?)"),
    ("run: threshold list", lambda w: ["run", "--spec", write_spec(w, threshold="[0.5]")],
     "threshold must be in (0, 1], got [0.5]"),
    ("run: safety not a table", lambda w: ["run", "--spec", _spec_text(w, 'safety = 5\n' + _one_subtask(''))],
     "safety must be a [safety] table, got 5"),
    ("run: subtask not a table", lambda w: ["run", "--spec", _spec_text(w, "subtask = [1]")],
     "subtask #1 must be a [[subtask]] table, got 1"),
    ("run: nan time_limit", lambda w: ["run", "--spec", _spec_text(w, _one_subtask("time_limit = nan"))],
     "time_limit (seconds) must be a number"),
    ("run: missing spec file", lambda w: ["run", "--spec", str(w / "nope.toml")], "task spec not found"),
    ("run: corrupt checkpoint config", lambda w: _corrupt_config(w), "is not valid JSON"),
    ("run: corrupt weights", lambda w: _corrupt_weights(w), "checkpoint"),
    ("run: sha256 not a table", lambda w: _corrupt_weights(w, sha256="deadbeef"),
     '"sha256" must map file names to 64-digit hex SHA-256 digests, got \'deadbeef\''),
    ("run: --cup 99", lambda w: ["run", "--spec", "cup_rearrangement", "--cup", "99"],
     "--cup must be a variant in 0..11, got 99"),
    ("run: --seed -5", lambda w: ["run", "--spec", "cup_rearrangement", "--seed", "-5"],
     "argument --seed: must be >= 0, got -5"),
    ("run: --out is a file", lambda w: _out_is_file(w, ["run", "--spec", _good_spec(w), "--runs", str(w / "runs")]),
     "is a file, not a folder"),
    ("run: rate_hz 3", lambda w: _sim_spec(w, top="rate_hz = 3"),
     "rate_hz = 3 is not a whole number of the simulator's 0.1 s ticks per control period"),
    ("run: rate_hz 20", lambda w: _sim_spec(w, top="rate_hz = 20"), "rate_hz = 20 is not a whole number"),
    ("run: sub-tasks out of order", lambda w: _sim_spec(w, tasks=("T2", "T1")),
     "the simulator cannot run sub-tasks ['T2', 'T1']: tasks must be consecutive"),
    ("run: unknown sub-task", lambda w: _sim_spec(w, tasks=("T9",)),
     "the simulator cannot run sub-tasks ['T9']: unknown sub-task 'T9'"),
    ("run: checkpoint of another affordance", lambda w: _sim_spec(w, config={"affordance": "saucer_center"}),
     "runs/T1 was trained with affordance 'saucer_center', but the spec gives 'cup_handle'"),
    ("run: checkpoint of another tool", lambda w: _sim_spec(w, config={"affordance": "cup_handle", "tool": "spout"}),
     "was trained with tool 'spout', but the spec gives 'ee'"),
    ("run: checkpoint of another sub-task", lambda w: _sim_spec(w, tasks=("T2",), config={"task": "T1"}),
     "runs/T2 was trained on sub-task 'T1'"),
    ("run: --video out.xyz", lambda w: ["run", "--spec", _good_spec(w), "--runs", str(w / "runs"), "--video",
                                        str(w / "out.xyz")], "--video"),
    ("sim demo: --video out.xyz", lambda w: ["sim", "demo", "--video", str(w / "v" / "out.xyz")],
     "cannot write a video as '.xyz'; use one of .mp4, .mkv, .mov, .avi"),
    ("run: misspelled built-in spec", lambda w: ["run", "--spec", "cup_rearangement"],
     "no built-in spec 'cup_rearangement' (did you mean 'cup_rearrangement'?)"),
    ("run: --seed 2**64", lambda w: ["run", "--spec", "cup_rearrangement", "--seed", "18446744073709551616"],
     "argument --seed: must be <= 4294967295, got 18446744073709551616"),
    ("run: --seed + --episodes past the last seed", lambda w: ["run", "--spec", "cup_rearrangement", "--seed",
                                                               "4294967290", "--episodes", "20"],
     "the last episode's seed would exceed 4294967295"),
    ("run: the reporting seeds", lambda w: ["run", "--spec", "cup_rearrangement", "--seed", "499990", "--episodes",
                                            "20"],
     "reach into the reporting seeds 500000-599999, which only `afford bench paper` evaluates"),
    ("train: --seed 2**64", lambda w: ["train", "--data", str(w), "--out", str(w / "o"), "--seed", str(2**64)],
     "argument --seed: must be <= 4294967295"),
    ("record: --seed -1", lambda w: ["record", "--task", "T1", "--out", str(w / "r"), "--seed", "-1"],
     "argument --seed: must be >= 0, got -1"),
    ("run: TOML nested 3000 deep", lambda w: ["run", "--spec", _spec_text(w, "x = " + "[" * 3000 + "]" * 3000)],
     "not valid TOML: maximum recursion depth exceeded"),
    ("run: config.json nested 10^5 deep", lambda w: _deep_config(w), "is not valid JSON: maximum recursion depth"),
    ("dataset import: episode ids all NaN", lambda w: ["dataset", "import", _nan_episodes(w), "--out", str(w / "o"),
                                                       "--fps", "10", "--subtask", "T1=cup_handle:ee"],
     "episode id of row 0 is not a finite number"),
    ("collect: --seed -1", lambda w: ["collect", "--task", "T1", "--out", str(w / "d"), "--seed", "-1"],
     "argument --seed: must be >= 0, got -1"),
    ("collect: --demos 0", lambda w: ["collect", "--task", "T1", "--out", str(w / "d"), "--demos", "0"],
     "argument --demos: must be >= 1, got 0"),
    ("collect: --out is a file", lambda w: _out_is_file(w, ["collect", "--task", "T1"]), "is a file, not a folder"),
    ("train: --out is a file", lambda w: _out_is_file(w, ["train", "--data", str(w)]), "is a file, not a folder"),
    ("train: not a dataset", lambda w: ["train", "--data", str(w / "none"), "--out", str(w / "o")],
     "is not a directory"),
    ("train: --batch-size 0", lambda w: ["train", "--data", str(w), "--out", str(w / "o"), "--batch-size", "0"],
     "argument --batch-size: must be >= 1, got 0"),
    ("dataset check: --max-per-kind -1", lambda w: ["dataset", "check", str(w), "--max-per-kind", "-1"],
     "argument --max-per-kind: must be >= 0, got -1"),
    ("dataset info: info.json a list", lambda w: ["dataset", "info", _info_json(w, "[1, 2]")],
     "must be a JSON object, got list"),
    ("dataset info: fps -10", lambda w: ["dataset", "info", _with_info(w, fps=-10)],
     "meta/info.json: fps must be a positive number, got -10"),
    ("dataset info: collect.json a list", lambda w: ["dataset", "info", _collect_log(w, "[1, 2]")],
     "collect.json: must hold a JSON object, got list"),
    ("collect: resumed with collect.json a list", lambda w: ["collect", "--task", "T1", "--demos", "1", "--out",
                                                             _collect_log(w, "[1, 2]")],
     "collect.json: must hold a JSON object, got list"),
    ("dataset import: non-object line", lambda w: ["dataset", "import", _jsonl(w, "[1, 2]\n"), "--out", str(w / "o"),
                                                   "--fps", "10", "--subtask", "T1=cup_handle:ee"],
     "line 1 must be a JSON object, got list"),
    ("sim demo: --episodes 0", lambda w: ["sim", "demo", "--episodes", "0"], "argument --episodes: must be >= 1"),
    ("sim demo: --layout sectr", lambda w: ["sim", "demo", "--layout", "sectr"], "argument --layout: invalid choice"),
    ("sim layouts: --samples 0", lambda w: ["sim", "layouts", "--samples", "0", "--out", str(w / "l.png")],
     "argument --samples: must be >= 1"),
    ("sim thresholds: --tasks T9", lambda w: ["sim", "thresholds", "--tasks", "T9"],
     "--tasks: unknown sub-task 'T9'"),
    ("bench disturbance: --at -1", lambda w: ["bench", "disturbance", "--at", "-1", "--out", str(w / "r"),
                                              "--cache", str(w / "c")], "--at must be >= 0 seconds"),
    ("demo: --repr bogus", lambda w: ["demo", "--repr", "bogus", "--out", str(w / "r"), "--cache", str(w / "c")],
     "unknown --repr 'bogus'"),
    ("demo: --preset quick", lambda w: ["demo", "--preset", "quick", "--out", str(w / "r"), "--cache", str(w / "c")],
     "unknown --preset 'quick'"),
    ("perception calibrate: non-dict", lambda w: ["perception", "calibrate", "--observations", _obs(w, "[5]"),
                                                  "--marker-id", "1", "--marker-length", "0.04"],
     "observation 0: must be an object with image, camera and X_WA, got 5"),
    ("bench: --episodes 0", lambda w: ["bench", "table1", "--episodes", "0", "--cache", str(w / "c"),
                                       "--out", str(w / "r")], "--episodes must be >= 1, got 0"),
    ("bench: --demos 0", lambda w: ["bench", "failure-modes", "--demos", "0", "--cache", str(w / "c"),
                                    "--out", str(w / "r")], "--demos must be >= 1, got 0"),
    ("run: rate_hz 1000 with max_step 0.5", lambda w: ["run", "--spec", write_spec(w, top="rate_hz = 1000",
                                                                            safety="max_step = 0.5")],
     "lets a target lead the arm by 500 m/s, above 5 m/s: lower max_step to 0.005 m or less"),
    ("run --robot franka: 2 m/s", lambda w: (fake_checkpoint(w / "runs"), [
        "run", "--spec", write_spec(w, safety="max_step = 0.2"), "--runs", str(w / "runs"), "--robot",
        "franka:127.0.0.1"])[1],
     "lets a target lead the arm by 2 m/s, above the Franka's 1.7 m/s: lower max_step to 0.17 m or less"),
    ("robot check: stiffness 1e12", lambda w: _franka(w, "[impedance]\ntranslational_stiffness = 1e12\n"),
     "translational_stiffness must be at most 3000 N/m, got 1000000000000.0"),
    ("robot check: gripper force 1e6 N", lambda w: _franka(w, "[gripper]\nforce = 1e6\n"),
     "gripper_force must be at most 140 N"),
    ("robot check: rate_hz 1e9", lambda w: _franka(w, "rate_hz = 1e9\n"), "rate_hz must be at most 1000 Hz"),
    ("robot check: home_q of 100 rad", lambda w: _franka(w, "home_q = [100, 0, 0, -2, 0, 1.5, 0]\n"),
     "home_q joint 1 is 100 rad, outside the arm's limits [-2.8973, 2.8973] rad"),
    ("robot check: --move 0.5", lambda w: ["robot", "check", "--robot", "franka:127.0.0.1", "--move", "0.5"],
     "--move must be in [0, 0.05] metres, got 0.5"),
    ("robot check: --robot bogus", lambda w: ["robot", "check", "--robot", "bogus"],
     "--robot must be 'sim' or 'franka:HOST', got 'bogus'"),
    ("view: missing dataset", lambda w: ["view", str(w / "none"), "--save", str(w / "v.rrd")],
     "none: not a dataset (missing meta/info.json)"),
    ("view: --episodes 99", lambda w: ["view", _with_info(w), "--save", str(w / "v.rrd"), "--episodes", "99"],
     "episode 99 out of range"),
    ("collect: --out a symlink loop", lambda w: ["collect", "--task", "T1", "--demos", "1", "--out", _loop(w)],
     "cannot be resolved (Symlink loop"),
    ("train: --out a symlink loop", lambda w: ["train", "--data", str(w), "--out", _loop(w)], "cannot be resolved"),
    ("dataset info: --plot where no folder can be", lambda w: ["dataset", "info", _with_info(w), "--plot",
                                                               str(_taken(w) / "funnel.png")],
     "is a file, not a folder"),
    ("sim thresholds: --specs missing", lambda w: ["sim", "thresholds", "--tasks", "T1", "--write", "--specs",
                                                   str(w / "none.toml")], "--specs: "),
    ("bench: unknown task", lambda w: ["bench", "table1", "--tasks", "T9", "--cache", str(w / "c"),
                                       "--out", str(w / "r")], "unknown task ['T9']"),
]


def _spec_text(w: Path, body: str) -> str:
    path = w / "spec.toml"
    path.write_text(f'name = "x"\n{body}\n')
    return str(path)


def _one_subtask(extra: str) -> str:
    return ('[[subtask]]\nname = "T1"\npolicy = "p"\naffordance = "cup_handle"\ntool = "ee"\n'
            f"threshold = 0.9\n{extra}")


def _good_spec(w: Path, runs="runs") -> str:
    fake_checkpoint(w / runs)
    return write_spec(w)


def _sim_spec(w: Path, top="", tasks=("T1",), config=None) -> list:
    """A spec whose checkpoints exist, with sub-tasks ``tasks``, run on the simulator."""
    body = "".join(f'[[subtask]]\nname = "{t}"\npolicy = "{{runs}}/{t}"\naffordance = "cup_handle"\n'
                   f'tool = "ee"\nthreshold = 0.9\n' for t in tasks)
    for t in tasks:
        fake_checkpoint(w / "runs", task=t, config=config)
    return ["run", "--spec", _spec_text(w, f"{top}\n{body}"), "--runs", str(w / "runs"), "--out", str(w / "o")]


def _corrupt_config(w: Path) -> list:
    ckpt = w / "runs" / "T1" / "checkpoint"
    ckpt.mkdir(parents=True)
    (ckpt / "config.json").write_text("{broken")
    return ["run", "--spec", write_spec(w), "--runs", str(w / "runs")]


def _corrupt_weights(w: Path, **config) -> list:
    fake_checkpoint(w / "runs", config=config)
    return ["run", "--spec", write_spec(w), "--runs", str(w / "runs"), "--out", str(w / "out")]


def _out_is_file(w: Path, argv: list) -> list:
    (w / "taken").write_text("a file")
    return [*argv, "--out", str(w / "taken")]


def _info_json(w: Path, text: str) -> str:
    (w / "ds" / "meta").mkdir(parents=True)
    (w / "ds" / "meta" / "info.json").write_text(text)
    return str(w / "ds")


def _deep_config(w: Path) -> list:
    ckpt = w / "runs" / "T1" / "checkpoint"
    ckpt.mkdir(parents=True)
    (ckpt / "config.json").write_text("[" * 100_000 + "]" * 100_000)
    return ["run", "--spec", write_spec(w), "--runs", str(w / "runs")]


def _nan_episodes(w: Path) -> str:
    """A CSV recording whose episode column is empty in every row (NaN to a CSV reader)."""
    from afford.data import make_synthetic_episode
    from afford.data.importer import episode_to_columns

    cols = episode_to_columns(make_synthetic_episode(0, tasks=("T1",), steps_per_task=6))
    cols["episode"] = [float("nan")] * len(cols["subtask"])
    path = w / "rec.csv"
    import csv

    names = list(cols)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for i in range(len(cols["subtask"])):
            writer.writerow(["" if names[k] == "episode" else cols[names[k]][i] for k in range(len(names))])
    return str(path)


def _franka(w: Path, text: str) -> list:
    (w / "franka.toml").write_text(text)
    return ["robot", "check", "--robot", "franka:127.0.0.1", "--robot-config", str(w / "franka.toml")]


def _loop(w: Path) -> str:
    (w / "a").symlink_to(w / "b")
    (w / "b").symlink_to(w / "a")
    return str(w / "a")


def _taken(w: Path) -> Path:
    (w / "taken").write_text("a file")
    return w / "taken"


def _with_info(w: Path, **fields) -> str:
    """A recorded dataset whose meta/info.json has ``fields`` changed."""
    from afford.data import make_synthetic_episode, write_episodes

    write_episodes(w / "ds", [make_synthetic_episode(0, tasks=("T1",), steps_per_task=6)])
    info = w / "ds" / "meta" / "info.json"
    info.write_text(json.dumps({**json.loads(info.read_text()), **fields}))
    return str(w / "ds")


def _collect_log(w: Path, text: str) -> str:
    """A recorded dataset whose meta/collect.json holds ``text``."""
    from afford.data import make_synthetic_episode, write_episodes

    write_episodes(w / "ds", [make_synthetic_episode(0, tasks=("T1",), steps_per_task=6)])
    (w / "ds" / "meta" / "collect.json").write_text(text)
    return str(w / "ds")


def _jsonl(w: Path, text: str) -> str:
    (w / "rec.jsonl").write_text(text)
    return str(w / "rec.jsonl")


def _obs(w: Path, text: str) -> str:
    (w / "obs.json").write_text(text)
    return str(w / "obs.json")


@pytest.mark.parametrize("name, argv, message", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(name, argv, message, tmp_path, monkeypatch, capsys):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    args = argv(work)
    before = files(tmp_path)
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse refuses while parsing
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == EXIT_USAGE, err
    assert message in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert files(tmp_path) == before  # refused before anything was written


def _one_failed_episode_per_evaluation(monkeypatch):
    """``evaluation.evaluate`` replaced by one failed one-step episode: the run's writing
    of results is what these tests look at, not the policy."""
    from afford import evaluation
    from afford.compose import RunResult, StepLog

    def fake_evaluate(spec, layout, episodes, **kw):
        result = RunResult(spec=spec.name, steps=[StepLog(0.0, "T1", 0.1, 0.0, [0, 0, 0], [0, 0, 0], "ok")])
        outcome = evaluation.EpisodeOutcome(0, False, "T1: time_limit", {}, {}, {}, 0)
        if kw.get("on_episode"):
            kw["on_episode"](outcome, result)
        return [outcome], [result] if kw.get("keep_results") else []

    monkeypatch.setattr(evaluation, "evaluate", fake_evaluate)


def test_a_spec_name_cannot_lead_the_output_outside_its_folder(tmp_path, monkeypatch, capsys):
    """name = "x/../../ESCAPED": the logs land in a folder with a sanitised name, inside --runs."""
    _one_failed_episode_per_evaluation(monkeypatch)
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    fake_checkpoint(work / "runs")
    spec = write_spec(work, name="x/../../ESCAPED")
    assert main(["run", "--spec", spec, "--runs", "runs", "--episodes", "1"]) == 0
    written = files(tmp_path) - {work / "spec.toml"}
    out = (work / "runs" / "run-x_.._.._ESCAPED-ind").resolve()
    assert all(out in p.resolve().parents or p.resolve().parent == (work / "runs" / "T1" / "checkpoint").resolve()
               for p in written), sorted(map(str, written))
    assert (out / "summary.json").is_file()


def test_a_spec_name_matplotlib_cannot_draw_loses_no_results(tmp_path, monkeypatch, capsys):
    """Issue 61.8: name = '$\\frac$' failed in matplotlib after every episode had run, so no
    summary.json; the title is drawn as plain text, and the results are written first."""
    _one_failed_episode_per_evaluation(monkeypatch)
    monkeypatch.chdir(tmp_path)
    fake_checkpoint(tmp_path / "runs")
    spec = write_spec(tmp_path, name="$\\frac$")
    assert main(["run", "--spec", spec, "--runs", "runs", "--episodes", "1", "--out", "o"]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["progress_plot"] == str(Path("o") / "progress.png")
    assert (tmp_path / "o" / "progress.png").is_file()
    assert (tmp_path / "o" / "episodes" / "seed0.csv").is_file()  # written as the episode ended


def test_run_writes_each_episodes_log_as_it_ends_and_keeps_only_what_the_plot_needs(tmp_path, monkeypatch):
    """Issue 61.16: afford run kept every episode's full step log in memory until the end."""
    from afford import evaluation
    from afford.compose import RunResult, StepLog, report

    seen = {}

    def fake_evaluate(spec, layout, episodes, **kw):
        assert not kw.get("keep_results") and kw.get("on_episode")  # nothing kept by evaluate
        outcomes = []
        for i in range(episodes):
            steps = [StepLog(0.1 * k, "T1", 0.01 * k, 1.0, [0.1, 0.2, 0.3], [0.1, 0.2, 0.3], "ok") for k in range(50)]
            outcome = evaluation.EpisodeOutcome(i, False, "T1: time_limit", {}, {}, {}, 0)
            kw["on_episode"](outcome, RunResult(spec=spec.name, steps=steps))
            seen[i] = (tmp_path / "o" / "episodes" / f"seed{i}.csv").is_file()  # on disk before the next one
            outcomes.append(outcome)
        return outcomes, []

    kept = []
    real_plot = report.plot_progress
    monkeypatch.setattr(report, "plot_progress", lambda results, *a, **kw: kept.extend(results) or real_plot(
        results, *a, **kw))
    monkeypatch.setattr(evaluation, "evaluate", fake_evaluate)
    monkeypatch.chdir(tmp_path)
    fake_checkpoint(tmp_path / "runs")
    assert main(["run", "--spec", write_spec(tmp_path), "--runs", "runs", "--episodes", "3", "--out", "o"]) == 0
    assert seen == {0: True, 1: True, 2: True}
    assert len(kept) == 3 and all(s.target == () and s.ee == () for r in kept for s in r.steps)
    assert (tmp_path / "o" / "episodes" / "seed2.csv").read_text().count("\n") == 51


def test_exit_codes_are_documented():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert "exit code 2" in readme


# Writing into the repository's results/ (afford.bench.engine.provenance) from a tree with
# uncommitted changes, or from one git cannot read, is refused for every command that can.
RESULTS_CASES = [
    ("demo", lambda w: ["demo", "--out", str(w / "results" / "demo"), "--cache", str(w / "c")]),
    ("run", lambda w: ["run", "--spec", _good_spec(w), "--runs", str(w / "runs"), "--out", str(w / "results" / "x")]),
    ("run: default out", lambda w: ["run", "--spec", _good_spec(w, runs="results"), "--runs", str(w / "results")]),
    ("run: robot", lambda w: ["run", "--spec", _good_spec(w), "--runs", str(w / "runs"), "--robot", "franka:127.0.0.1",
                              "--out", str(w / "results" / "arm")]),
    ("bench", lambda w: ["bench", "table1", "--tasks", "T1", "--cache", str(w / "c"), "--out", str(w / "results")]),
]
GIT_STATES = {
    "dirty": ({"commit": "abc1234567", "dirty": True, "diff_sha256": "feedbeef", "root": None, "error": None},
              "from a tree with uncommitted changes"),
    "git cannot tell": ({"commit": None, "dirty": None, "diff_sha256": None, "root": None,
                         "error": "fatal: detected dubious ownership in repository at '/x'"},
                        "cannot tell whether the tree has uncommitted changes (fatal: detected dubious ownership"),
}


@pytest.mark.parametrize("state", list(GIT_STATES))
@pytest.mark.parametrize("name, argv", RESULTS_CASES, ids=[c[0] for c in RESULTS_CASES])
def test_results_folder_is_refused_unless_the_tree_is_known_clean(name, argv, state, tmp_path, monkeypatch, capsys):
    """Issue 61.2: demo and run wrote into results/ from a dirty tree, and a git that could
    not answer (missing, "dubious ownership") let every command through."""
    from afford.bench.engine import provenance

    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    git, message = GIT_STATES[state]
    monkeypatch.setattr(provenance, "git_state", lambda: git)
    monkeypatch.setattr(provenance, "source_root", lambda: work)  # the checkout is the work folder
    args = argv(work)
    before = files(tmp_path)
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == EXIT_USAGE and message in err and "--allow-dirty" in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert files(tmp_path) == before and not (work / "c").exists()


class _RefusingArm:
    """A robot whose connection fails: the run ends at once, its (empty) logs are written."""

    def start(self):
        from afford.compose.robot import RobotError

        raise RobotError("connection refused")


class _PassThroughView:
    @classmethod
    def open(cls, target, name=""):
        return cls()

    def wrap(self, robot, spec):
        return robot

    def wrap_policies(self, policies):
        return policies

    def close(self):
        pass


@pytest.mark.parametrize("extra", [["--robot", "franka:127.0.0.1"], ["--view", "v.rrd"]],
                         ids=["robot", "view"])
def test_a_spec_name_cannot_escape_on_the_robot_and_viewer_paths(extra, tmp_path, monkeypatch, capsys):
    """Issue 61.1: the robot and viewer branch of afford run named its folder by spec.name."""
    import sys

    from afford.cli import robot as robot_cli
    from afford.policy import Policy

    monkeypatch.setattr(Policy, "load", classmethod(lambda cls, path, **kw: SimpleNamespace(representation="oriented")))
    monkeypatch.setattr(robot_cli, "_make_robot", lambda args, spec: (_RefusingArm(), None))
    viz = type(sys)("afford.viz")
    viz.RunView = _PassThroughView
    monkeypatch.setitem(sys.modules, "afford.viz", viz)
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    fake_checkpoint(work / "runs")
    spec = write_spec(work, name="x/../../../../PWNED")
    assert main(["run", "--spec", spec, "--runs", "runs", *extra]) == 1  # the run was cut short
    assert "connection refused" in capsys.readouterr().err
    written = files(tmp_path) - {work / "spec.toml"}
    runs = (work / "runs").resolve()
    assert written and all(runs in p.resolve().parents for p in written), sorted(map(str, written))
    kind = "franka" if "--robot" in extra else "sim"
    assert (runs / f"run-x_.._.._.._.._PWNED-{kind}" / "summary.json").is_file()


def test_a_second_train_on_one_out_is_refused_while_the_first_runs(tmp_path, monkeypatch, capsys):
    """Issue 61.3: two afford train on one --out both exited 0 and the folder held one run."""
    import fcntl

    from afford.data import make_synthetic_episode, write_episodes

    data, out = tmp_path / "data", tmp_path / "run"
    write_episodes(data, [make_synthetic_episode(i, tasks=("T1",), steps_per_task=24) for i in range(2)])
    argv = ["train", "--data", str(data), "--task", "T1", "--epochs", "1", "--noise-copies", "0", "--quiet",
            "--out", str(out)]
    out.mkdir()
    with open(out / "train.lock", "w") as held:  # the first trainer, still training
        fcntl.flock(held, fcntl.LOCK_EX)
        held.write("pid 4242\n")
        held.flush()
        assert main(argv) == EXIT_USAGE
        err = capsys.readouterr().err
        assert "is being trained by another afford train (pid 4242)" in err, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert not (out / "checkpoint").exists()
    # the first one has finished (or was killed: the lock dies with it): training goes ahead
    assert main(argv) == 0
    assert (out / "checkpoint" / "config.json").is_file()


# Issue 61.11: an output the machine refuses (read-only mount, full disk) was a traceback.
READ_ONLY_CASES = [
    ("train", lambda w: ["train", "--data", str(w), "--out", str(w / "ro" / "run")]),
    ("collect", lambda w: ["collect", "--task", "T1", "--demos", "1", "--out", str(w / "ro" / "d")]),
    ("run", lambda w: ["run", "--spec", _good_spec(w), "--runs", str(w / "runs"), "--out", str(w / "ro" / "o")]),
    ("dataset import", lambda w: ["dataset", "import", _jsonl(w, "{}\n"), "--out", str(w / "ro" / "o"), "--fps", "10",
                                  "--subtask", "T1=cup_handle:ee"]),
]


@pytest.mark.parametrize("name, argv", READ_ONLY_CASES, ids=[c[0] for c in READ_ONLY_CASES])
def test_an_output_folder_on_a_read_only_mount_is_refused_before_any_work(name, argv, tmp_path, monkeypatch,
                                                                          capsys):
    import os

    work = tmp_path / "work"
    (work / "ro").mkdir(parents=True)
    monkeypatch.chdir(work)
    real_access = os.access
    # as os.access answers for a read-only mount (EROFS), whoever runs the test
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if (mode & os.W_OK and str(p) == str(work / "ro"))
                        else real_access(p, mode, **kw))
    args = argv(work)
    before = files(tmp_path)
    assert main(args) == EXIT_USAGE
    err = capsys.readouterr().err
    assert f"{str(work / 'ro')!r} is not writable (read-only, or no permission)" in err, err
    assert len(err.strip().splitlines()) == 1 and files(tmp_path) == before


def test_a_full_disk_is_one_line_naming_the_file(tmp_path, monkeypatch, capsys):
    import errno

    from afford.data import make_synthetic_episode, write_episodes

    data = tmp_path / "data"
    write_episodes(data, [make_synthetic_episode(i, tasks=("T1",), steps_per_task=24) for i in range(2)])

    def full(tensors, filename, metadata=None):  # what safetensors raises on ENOSPC
        raise RuntimeError("Error while serializing: I/O error: No space left on device (os error 28)")

    monkeypatch.setattr("safetensors.torch.save_file", full)
    argv = ["train", "--data", str(data), "--task", "T1", "--epochs", "1", "--noise-copies", "0", "--quiet",
            "--out", str(tmp_path / "run")]
    assert main(argv) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1].startswith("afford train: ") and "No space left on device" in err, err
    assert "weights.safetensors" in err.strip().splitlines()[-1] and "Traceback" not in err
    assert not (tmp_path / "run" / "checkpoint").exists()  # the half-written one stays aside, in .tmp
    # pyarrow's full disk is an OSError with the OS's errno
    monkeypatch.setattr("afford.data.storage.DatasetWriter.add_episode",
                        lambda self, ep: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device",
                                                                       "d/data/chunk-000/file-000.parquet")))
    assert main(["collect", "--task", "T1", "--demos", "1", "--out", str(tmp_path / "d")]) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "afford collect: d/data/chunk-000/file-000.parquet: No space left on device", err


def test_a_target_farther_than_the_workspace_is_refused_not_approached():
    """Issue 61.14: with on_jump = "clamp" a target 10^6 m away was followed at full speed
    to the workspace wall; a target farther than the workspace is wide is a refusal."""
    import numpy as np

    from afford.compose import SafetyLimits
    from afford.compose.runner import SafetyFilter

    f = SafetyFilter(SafetyLimits())
    now = np.eye(4)
    now[:3, 3] = [0.5, 0.0, 0.3]
    far = now.copy()
    far[0, 3] = 1e6
    X, note = f.limit(far, now)
    assert note is None and "outside the workspace" in f.check(X, 0.0, now)
    near = now.copy()
    near[0, 3] += 0.3  # a far but sensible target: still approached at max_step
    X, note = f.limit(near, now)
    assert note == "clamped jump 0.300 m" and f.check(X, 0.0, now) is None
