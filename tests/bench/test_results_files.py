"""What a results file says about its cells: the seed range, commits mixed in its first line,
and the cells' records kept beside it (issue 57)."""

import json

from afford.bench.engine.results import ResultTable
from afford.bench.engine.seed_ranges import REPORT_SEED0, describe_seeds, seed_range_name


def _record(key, seed0, commit="aaaaaaaaaa", episodes=2, progress=False):
    rec = {"key": key, "cell": {"seed0": seed0, "episodes": episodes}, "episodes": episodes, "successes": 1,
           "outcomes": [{"seed": seed0 + i, "success": i == 0} for i in range(episodes)], "wall_s": 3.0,
           "provenance": {"commit": commit, "dirty": False, "machine": "m", "source_sha256": "s"}}
    if progress:
        rec["progress"] = [[[0.0, "T1", 0.1]] * 50] * episodes
    return rec


def test_seed_ranges_are_named():
    assert seed_range_name(100_000) == "development" and seed_range_name(REPORT_SEED0 + 19) == "reporting"
    assert seed_range_name(300_000) == "other" and seed_range_name(700_000) == "other"
    assert describe_seeds([_record("a", 100_000), _record("b", 100_000), _record("c", REPORT_SEED0)]) == (
        "100000-100001 (development seeds, 2 cells), 500000-500001 (reporting seeds, 1 cell)")
    assert describe_seeds([]) is None


def test_results_file_states_seeds_and_keeps_its_cells(tmp_path):
    records = [_record("k1", REPORT_SEED0, progress=True), _record("k2", REPORT_SEED0)]
    md = ResultTable("t", "Title", ["x"], command="afford bench x").write(tmp_path, 1.0, records).read_text()
    assert md.splitlines()[0] == "# Title"  # one commit: nothing to say
    assert "- evaluation seeds: 500000-500001 (reporting seeds, 2 cells)" in md
    assert "- cell records: `cells/` (2 JSON files named by cell key, listed under `t` in `cells/index.json`)" in md
    kept = json.loads((tmp_path / "cells" / "k1.json").read_text())
    assert "progress" not in kept and kept["steps_left_in_cache"] is True
    assert kept["outcomes"] == records[0]["outcomes"] and kept["provenance"] == records[0]["provenance"]
    assert json.loads((tmp_path / "cells" / "index.json").read_text()) == {"t": ["k1", "k2"]}
    # another table in the folder keeps its own; a rerun of t with other cells drops t's old ones
    ResultTable("u", "U", ["x"]).write(tmp_path, 1.0, [_record("k3", 100_000)])
    ResultTable("t", "Title", ["x"]).write(tmp_path, 1.0, [_record("k2", REPORT_SEED0)])
    assert sorted(p.name for p in (tmp_path / "cells").glob("*.json")) == ["index.json", "k2.json", "k3.json"]
    assert json.loads((tmp_path / "cells" / "index.json").read_text()) == {"t": ["k2"], "u": ["k3"]}


def test_a_file_mixing_commits_says_so_in_its_first_line(tmp_path):
    records = [_record("k1", 100_000, "aaaaaaaaaa"), _record("k2", 100_000, "bbbbbbbbbb")]
    md = ResultTable("t", "Title", ["x"]).write(tmp_path, 1.0, records).read_text()
    assert md.splitlines()[0] == "# Title (cells from 2 commits: aaaaaaaaaa, bbbbbbbbbb)"
    from afford.bench.report import mark_mixed_commits

    assert mark_mixed_commits(tmp_path, write=False) == []  # the report's rule agrees with the writer's


def test_a_summary_table_keeps_no_cells(tmp_path):
    md = ResultTable("s", "S", ["x"], keep_cells=False).write(tmp_path, 1.0, [_record("k1", 100_000)]).read_text()
    assert "- evaluation seeds: 100000-100001 (development seeds, 1 cell)" in md
    assert "cell records" not in md and not (tmp_path / "cells").exists()
