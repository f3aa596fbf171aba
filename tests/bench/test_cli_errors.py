"""Bad arguments to the main-job commands give one clear line and exit 2."""

from afford.cli.main import main


def _rc(argv):
    try:
        return main(argv)
    except SystemExit as exc:  # refused while parsing the arguments
        return exc.code


def _refused(capsys, argv, message):
    """``argv`` exits 2 and its error output contains ``message``."""
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_run_rejects_bad_arguments(tmp_path, capsys):
    assert _rc(["run", "--spec", "cup_rearrangement", "--episodes", "0"]) == 2
    assert "argument --episodes: must be >= 1" in capsys.readouterr().err
    assert main(["run", "--spec", "tea_party", "--runs", str(tmp_path)]) == 2
    assert "no built-in spec 'tea_party'" in capsys.readouterr().err
    assert main(["run", "--spec", "cup_rearrangement", "--runs", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err  # no trained checkpoints there


def test_demo_rejects_bad_counts(tmp_path, capsys):
    assert _rc(["demo", "--demos", "0", "--out", str(tmp_path / "r"), "--cache", str(tmp_path / "c")]) == 2
    assert "argument --demos: must be >= 1, got 0" in capsys.readouterr().err


def test_demo_runs_end_to_end_in_miniature(tmp_path, capsys):
    """The README's main job, shrunk: record, train, compose on both layouts, report."""
    out = tmp_path / "report"
    args = ["demo", "--demos", "2", "--episodes", "1", "--epochs", "1", "--noise-copies", "0",
            "--out", str(out), "--cache", str(tmp_path / "cache")]
    assert main(args) == 0
    report = (out / "README.md").read_text()
    assert "ind" in report and "ood" in report and "Wilson" in report
    assert (out / "progress_ind.png").stat().st_size > 5000
    assert (out / "progress_ood.png").stat().st_size > 5000
    assert (out / "rollout_ind.mp4").stat().st_size > 1000


def test_bench_disturbance_rejects_a_bad_shift_or_time(tmp_path, capsys):
    common = ["--cache", str(tmp_path / "c"), "--out", str(tmp_path / "r")]
    _refused(capsys, ["bench", "disturbance", "--shift", "4", *common],
             "--shift must be 'dx,dy' in centimetres, got '4'")
    _refused(capsys, ["bench", "disturbance", "--at", "-1", *common], "--at must be >= 0 seconds, got -1.0")
    assert not (tmp_path / "c").exists()  # refused before any work


def test_bench_threshold_must_lie_between_0_and_1(tmp_path, capsys):
    import pytest

    with pytest.raises(SystemExit) as exc:
        main(["bench", "table1", "--threshold", "1.5", "--cache", str(tmp_path / "c")])
    assert exc.value.code == 2
    assert "--threshold: must be a number between 0 and 1, got '1.5'" in capsys.readouterr().err


def test_table1_names_a_paper_column_for_every_layout():
    from afford.bench.table1 import PAPER_LAYOUT
    from afford.sim.catalog import LAYOUTS, PAPER_OOD

    assert tuple(PAPER_LAYOUT) == LAYOUTS
    assert [lay for lay, col in PAPER_LAYOUT.items() if col == "OOD"] == list(PAPER_OOD)


def test_bench_recipe_rejects_bad_lists(tmp_path, capsys):
    common = ["--cache", str(tmp_path / "c"), "--out", str(tmp_path / "o")]
    for flag, value, message in [
        ("--budgets", "25,x", "--budgets wants whole numbers separated by commas (got '25,x')"),
        ("--executes", "0", "--executes must be at least 1 (got '0')"),
        ("--margins", "-0.1", "--margins must be >= 0 (got '-0.1')"),
        ("--widths", "64x", "--widths wants levels joined by x, e.g. 64x128 (got '64x')"),
    ]:
        _refused(capsys, ["bench", "recipe", flag, value, *common], message)
