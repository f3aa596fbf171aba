"""Provenance of cached artefacts and result files (afford.bench.engine.provenance)."""

import pytest

from afford.bench.engine import provenance
from afford.bench.engine.results import ResultTable
from afford.cli.main import main


def _dirty_checkout(monkeypatch, root):
    state = {"commit": "abc1234567", "dirty": True, "diff_sha256": "feedbeef00112233", "root": str(root)}
    monkeypatch.setattr(provenance, "git_state", lambda: state)
    return state


def test_source_hash_covers_the_code_inputs_and_changes_with_them(tmp_path, monkeypatch):
    assert set(provenance.CODE_INPUTS) == {"recording", "training", "evaluation"}
    for scope, inputs in provenance.CODE_INPUTS.items():
        assert all((provenance.PACKAGE / rel).exists() for rel in inputs), scope
        assert len(provenance.source_hash(scope)) == 16
    with pytest.raises(ValueError, match="unknown provenance scope 'render'"):
        provenance.source_hash("render")
    # a package of two files: editing one byte of either changes the hash
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "b.xml").write_text("<mujoco/>\n")
    monkeypatch.setattr(provenance, "PACKAGE", tmp_path)
    monkeypatch.setitem(provenance.CODE_INPUTS, "recording", ("pkg",))
    provenance.source_hash.cache_clear()
    before = provenance.source_hash("recording")
    (tmp_path / "pkg" / "b.xml").write_text("<mujoco />\n")
    provenance.source_hash.cache_clear()
    assert provenance.source_hash("recording") != before
    provenance.source_hash.cache_clear()


def test_a_stamp_names_commit_machine_and_code():
    stamp = provenance.stamp("evaluation", wall_s=1.5)
    assert stamp["source_sha256"] == provenance.source_hash("evaluation") and stamp["wall_s"] == 1.5
    assert stamp["machine"] == provenance.machine() and "cores" in stamp["machine"]
    assert stamp["versions"]["torch"] and {"commit", "dirty", "diff_sha256", "finished"} <= set(stamp)
    assert not provenance.is_stale(stamp, "evaluation")
    assert provenance.is_stale(stamp, "training")  # another scope hashes other inputs
    assert provenance.is_stale(None, "evaluation") and provenance.is_stale({}, "evaluation")  # unstamped: stale
    assert provenance.commit_label({"commit": "abc", "dirty": True, "diff_sha256": "12"}) == "abc-dirty (diff 12)"
    assert provenance.commit_label({}) == "unknown"


def test_result_table_lists_the_commits_of_its_cells(tmp_path):
    a = {"commit": "aaaaaaaaaa", "dirty": False, "machine": "Xeon, 2 cores", "source_sha256": "s1"}
    b = {"commit": "bbbbbbbbbb", "dirty": True, "diff_sha256": "d1", "machine": "EPYC, 2 cores", "source_sha256": "s2"}
    records = [{"wall_s": 60.0, "provenance": a}, {"wall_s": 60.0, "provenance": a},
               {"wall_s": 60.0, "provenance": b, "reused_stale": True}, {"wall_s": 1.0}]
    md = ResultTable("t", "T", ["x"], command="afford bench x").write(tmp_path, 1.0, records).read_text()
    assert ("cells evaluated at commit: aaaaaaaaaa (2 cells), bbbbbbbbbb-dirty (diff d1) (1 cell), "
            "unknown (1 cell)") in md
    assert "cells evaluated on: Xeon, 2 cores (2 cells), EPYC, 2 cores (1 cell), unknown (1 cell)" in md
    assert "s1 (2 cells), s2 (1 cell)" in md
    assert "1 of 4 cells reused although their code inputs changed since (`--reuse-stale`)" in md
    assert "policies trained at" not in md  # these records name none


def test_result_table_lists_the_commits_that_trained_its_policies(tmp_path):
    from afford.bench.engine import provenance

    today = {"commit": "cccccccccc", "dirty": False, "source_sha256": provenance.source_hash("training")}
    older = {"commit": "dddddddddd", "dirty": False, "source_sha256": "old"}

    def record(**policies):
        return {"wall_s": 1.0, "provenance": {"commit": "eeeeeeeeee", "policies": policies}}

    # T1's policy is shared by both cells: each policy counts once
    records = [record(T1={**older, "recipe": "T1-a"}, T2={**today, "recipe": "T2-a"}),
               record(T1={**older, "recipe": "T1-a"})]
    md = ResultTable("t", "T", ["x"], command="afford bench x").write(tmp_path, 1.0, records).read_text()
    assert "policies trained at commit: dddddddddd (1 policy), cccccccccc (1 policy)" in md
    assert "1 of 2 policies trained by other training code than this commit's (`--reuse-stale`)" in md


def test_results_folder_is_refused_from_a_dirty_tree(tmp_path, monkeypatch, capsys):
    _dirty_checkout(monkeypatch, tmp_path)
    table = ResultTable("t", "T", ["x"], command="afford bench x")
    with pytest.raises(ValueError, match="uncommitted changes .*--allow-dirty"):
        table.write(tmp_path / "results" / "clamp", 1.0)
    assert not (tmp_path / "results").exists()
    md = table.write(tmp_path / "results", 1.0, allow_dirty=True).read_text()
    assert "uncommitted changes (diff sha256 feedbeef00112233)" in md
    table.write(tmp_path / "elsewhere", 1.0)  # scratch folders outside results/ are fine
    # the bench refuses before it records, trains or evaluates anything
    cache = tmp_path / "cache"
    assert main(["bench", "table1", "--tasks", "T1", "--reprs", "oriented", "--cache", str(cache),
                 "--out", str(tmp_path / "results")]) == 2
    assert "refusing to write" in capsys.readouterr().err and not cache.exists()
    assert main(["bench", "start-states", "--out", str(tmp_path / "results")]) == 2
    assert "--allow-dirty" in capsys.readouterr().err


def test_an_interrupted_json_write_leaves_the_old_file_and_no_temporary_one(tmp_path, monkeypatch):
    import json
    import os

    from afford.bench.engine import pipeline

    path = tmp_path / "cells" / "cell.json"
    pipeline.write_json_atomic(path, {"successes": 1})

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        pipeline.write_json_atomic(path, {"successes": 2})
    assert json.loads(path.read_text()) == {"successes": 1}
    assert [p.name for p in path.parent.iterdir()] == ["cell.json"]


@pytest.fixture
def checkout(tmp_path, monkeypatch):
    """A committed checkout of a stand-in ``src/afford`` whose state git_state() reads."""
    import subprocess

    def git(*args, cwd):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=cwd, check=True,
                       capture_output=True)

    for name in ("repo", "other"):
        root = tmp_path / name
        (root / "src" / "afford").mkdir(parents=True)
        (root / "pyproject.toml").write_text("[project]\nname = 'afford'\n")
        (root / "src" / "afford" / "a.py").write_text("x = 1\n")
        git("init", "-q", cwd=root)
        git("add", ".", cwd=root)
        git("commit", "-qm", "init", cwd=root)
    for key in [k for k in __import__("os").environ if k.startswith("GIT_")]:
        monkeypatch.delenv(key)
    monkeypatch.setattr(provenance, "PACKAGE", tmp_path / "repo" / "src" / "afford")
    provenance.git_state.cache_clear()
    yield tmp_path / "repo"
    provenance.git_state.cache_clear()


def _refusal(out) -> str | None:
    provenance.git_state.cache_clear()
    try:
        provenance.check_clean_results(out, allow_dirty=False)
    except ValueError as exc:
        return str(exc)
    return None


def test_the_results_guard_reads_the_sources_checkout_and_refuses_when_git_cannot_tell(checkout, monkeypatch,
                                                                                        tmp_path):
    """Issue 61.2: GIT_DIR pointing elsewhere, git missing, or a checkout git refuses
    ("dubious ownership") let a write into results/ through."""
    results = checkout / "results" / "t"
    assert _refusal(results) is None  # clean: allowed
    (checkout / "src" / "afford" / "a.py").write_text("x = 2\n")
    assert "uncommitted changes" in _refusal(results)
    assert _refusal(tmp_path / "scratch") is None  # outside results/: always fine
    # GIT_DIR / GIT_WORK_TREE naming another (clean) repository: still this checkout's state
    monkeypatch.setenv("GIT_DIR", str(tmp_path / "other" / ".git"))
    monkeypatch.setenv("GIT_WORK_TREE", str(tmp_path / "other"))
    assert "uncommitted changes" in _refusal(results)
    assert provenance.git_state()["root"] == str(checkout)
    monkeypatch.delenv("GIT_DIR")
    monkeypatch.delenv("GIT_WORK_TREE")
    # git missing from PATH, or refusing to read the checkout: cannot tell, so refused
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    monkeypatch.setenv("PATH", str(bin_dir))
    assert "cannot tell whether the tree has uncommitted changes (git could not run" in _refusal(results)
    fake = bin_dir / "git"
    fake.write_text("#!/bin/sh\necho \"fatal: detected dubious ownership in repository at '$PWD'\" >&2\nexit 128\n")
    fake.chmod(0o755)
    msg = _refusal(results)
    assert "cannot tell" in msg and "dubious ownership" in msg and "--allow-dirty" in msg
    provenance.check_clean_results(results, allow_dirty=True)  # told to: allowed (the file says so)
    assert provenance.git_state()["commit"] is None
