"""Bad arguments to the main-job commands give one clear line and exit 2."""

from afford.cli.main import main


def test_run_rejects_bad_arguments(tmp_path, capsys):
    assert main(["run", "--spec", "cup_rearrangement", "--episodes", "0"]) == 2
    assert "--episodes must be >= 1" in capsys.readouterr().err
    assert main(["run", "--spec", "tea_party", "--runs", str(tmp_path)]) == 2
    assert "no built-in spec 'tea_party'" in capsys.readouterr().err
    assert main(["run", "--spec", "cup_rearrangement", "--runs", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err  # no trained checkpoints there


def test_demo_rejects_bad_counts(tmp_path, capsys):
    assert main(["demo", "--demos", "0", "--out", str(tmp_path / "r"), "--cache", str(tmp_path / "c")]) == 2
    assert "--demos and --episodes must be >= 1" in capsys.readouterr().err
