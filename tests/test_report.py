"""The README's numbers are rendered from results/ (``afford bench report``), and agree with it.

The first test is the one that matters: it renders every generated block of README.md from
the results files that ``results/report.toml`` names and fails when the README says
anything else, or when a results file mixing commits does not say so in its first line.
"""

import json
from pathlib import Path

import pytest

from afford.bench.report import (
    ReportConfig,
    ReportError,
    mark_mixed_commits,
    readme_label,
    render_document,
    run,
)

ROOT = Path(__file__).resolve().parents[1]


def test_readme_numbers_agree_with_the_results_files():
    run(ReportConfig(str(ROOT), check=True), say=lambda _: None)  # README.md and the docs with blocks


def test_every_table_of_the_readme_results_section_is_generated():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Results"):text.index("\n## ", text.index("## Results") + 1)]
    outside, depth = [], 0
    for line in section.splitlines():
        depth += line.count("<!-- afford-report:") - line.count("<!-- /afford-report -->")
        if depth == 0 and line.startswith("|"):
            outside.append(line)
    assert not outside, f"README's results section has table lines typed by hand: {outside[:2]}"


def _results(tmp_path, rows_a, rows_b=None):
    results = tmp_path / "results"
    (results / "a").mkdir(parents=True)
    header = "Task,Demos,Oriented affordance (ours) IND,Oriented affordance (ours) OOD,Paper ours IND,Paper ours OOD\n"
    (results / "a" / "table1.csv").write_text(header + "".join(rows_a))
    (results / "a" / "table1.md").write_text("# T\n\n- cells evaluated at commit: abc (2 cells)\n"
                                             "- evaluation seeds: 500000-500019 (reporting seeds, 2 cells)\n")
    if rows_b is not None:
        (results / "b").mkdir()
        (results / "b" / "table1.csv").write_text(header + "".join(rows_b))
    return results


SPEC = {"t": {"kind": "frames", "rows": ["T1", "cup_rearrangement"], "paper": "a/table1.csv",
              "column": [{"label": "ours", "repr": "oriented", "files": ["a/table1.csv", "b/table1.csv"]}]},
        "n": {"kind": "text", "template": "{0} and {1}",
              "values": [["a/table1.csv", "(T1) rotate and grasp cup", "Oriented affordance (ours) IND"],
                         ["a/table1.csv", "(T1) rotate and grasp cup", "Paper ours IND"]], "format": "count"}}
T1 = '(T1) rotate and grasp cup,10,"90.0% [69.9, 97.2] (18/20)","85.0% [64.0, 94.8] (17/20)",81.8%,100.0%\n'
CUP = '(T1+T2) cup rearrangement,10,"5.0% [0.9, 23.6] (1/20)","0.0% [0.0, 16.1] (0/20)",81.8%,81.8%\n'


def test_a_frames_block_takes_each_row_from_the_file_that_has_it(tmp_path):
    results = _results(tmp_path, [T1], [CUP])
    doc = tmp_path / "README.md"
    spec = {"t": {k: v for k, v in SPEC["t"].items() if k != "paper"}}
    text = "x\n<!-- afford-report:t -->\nstale\n<!-- /afford-report -->\ny\n"
    out = render_document(text, spec, results, doc)
    assert "| T1 rotate and grasp cup | 18/20, 17/20 |" in out
    assert "| cup rearrangement (T1+T2) | 1/20, 0/20 |" in out  # from b/
    assert "[results/a/table1.md](results/a/table1.md) (cells at abc; seeds 500000-500019 (reporting" in out
    assert out.startswith("x\n<!-- afford-report:t -->\n| ") and out.endswith("<!-- /afford-report -->\ny\n")
    assert render_document(out, spec, results, doc) == out  # rendering again changes nothing


def test_the_paper_column_comes_from_its_file(tmp_path):
    results, doc = _results(tmp_path, [T1], [CUP]), tmp_path / "README.md"
    text = "<!-- afford-report:t -->\n<!-- /afford-report -->"
    out = render_document(text, {"t": {**SPEC["t"], "rows": ["T1"]}}, results, doc)
    assert "| T1 rotate and grasp cup | 18/20, 17/20 | 81.8, 100 |" in out
    with pytest.raises(ReportError, match="has no row '\\(T1\\+T2\\) cup rearrangement'"):
        render_document(text, SPEC, results, doc)  # a/ has no cup rearrangement row for the paper column


def test_a_row_in_two_files_or_in_none_is_an_error(tmp_path):
    doc, text = tmp_path / "README.md", "<!-- afford-report:t -->\n<!-- /afford-report -->"
    with pytest.raises(ReportError, match="is in results/a/table1.csv and results/b/table1.csv; name one"):
        render_document(text, {"t": SPEC["t"]}, _results(tmp_path, [T1, CUP], [CUP]), doc)
    with pytest.raises(ReportError, match="no row '\\(T1\\+T2\\) cup rearrangement' in results/a/table1.csv"):
        render_document(text, {"t": SPEC["t"]}, _results(tmp_path / "2", [T1], []), doc)
    with pytest.raises(ReportError, match="does not define"):
        render_document("<!-- afford-report:zz -->\n<!-- /afford-report -->", SPEC, _results(tmp_path / "3", [T1]),
                        doc)
    with pytest.raises(ReportError, match="no closing"):
        render_document("<!-- afford-report:n -->", SPEC, _results(tmp_path / "4", [T1]), doc)


def test_a_text_block_fills_its_line(tmp_path):
    results = _results(tmp_path, [T1])
    with pytest.raises(ReportError, match="holds no success count"):  # the paper column is a percentage
        render_document("a <!-- afford-report:n -->old<!-- /afford-report --> b", SPEC, results, tmp_path / "R.md")
    spec = {"n": {**SPEC["n"], "values": SPEC["n"]["values"][:1] * 2}}
    assert render_document("a <!-- afford-report:n -->old<!-- /afford-report --> b", spec, results,
                           tmp_path / "R.md") == "a <!-- afford-report:n -->18/20 and 18/20<!-- /afford-report --> b"


def test_a_text_value_can_name_a_row_by_its_first_cells(tmp_path):
    from afford.bench.report import lookup

    path = tmp_path / "intra.csv"
    path.write_text("Task,Object,Success\ncups,cup 1,(3/5)\ncups,all unseen cups,(8/10)\n")
    assert lookup(path, "cups", "Success") == "(3/5)"  # the first row of that task
    assert lookup(path, ["cups", "all unseen cups"], "Success") == "(8/10)"
    with pytest.raises(ReportError, match="no row"):
        lookup(path, ["cups", "cup 9"], "Success")


def test_check_names_the_block_that_disagrees(tmp_path):
    results = _results(tmp_path, [T1])
    spec = {"n": {**SPEC["n"], "values": SPEC["n"]["values"][:1] * 2}}
    (results / "report.toml").write_text(
        "[n]\nkind = \"text\"\ntemplate = \"{0} and {1}\"\nvalues = " + json.dumps(spec["n"]["values"]) + "\n")
    (tmp_path / "README.md").write_text("pool <!-- afford-report:n -->19/20 and 18/20<!-- /afford-report -->\n")
    with pytest.raises(ReportError, match="README.md: block 'n' differs"):
        run(ReportConfig(str(tmp_path), ("README.md",), check=True), say=lambda _: None)
    run(ReportConfig(str(tmp_path), ("README.md",)), say=lambda _: None)
    assert "18/20 and 18/20" in (tmp_path / "README.md").read_text()
    run(ReportConfig(str(tmp_path), ("README.md",), check=True), say=lambda _: None)
    with pytest.raises(ReportError, match="document .*docs/x.md does not exist"):
        run(ReportConfig(str(tmp_path), ("docs/x.md",)), say=lambda _: None)


def test_results_files_mixing_commits_are_marked_in_their_first_line(tmp_path):
    md = tmp_path / "x.md"
    md.write_text("# Title\n\n- cells evaluated at commit: aaa (2 cells), bbb-dirty (diff 0f1e) (1 cell)\n")
    one = tmp_path / "y.md"
    one.write_text("# One\n\n- cells evaluated at commit: aaa (3 cells)\n")
    assert mark_mixed_commits(tmp_path, write=False) == [md]
    assert mark_mixed_commits(tmp_path) == [md]
    assert md.read_text().splitlines()[0] == "# Title (cells from 2 commits: aaa, bbb-dirty (diff 0f1e))"
    assert mark_mixed_commits(tmp_path) == []  # once


def test_readme_labels():
    assert readme_label("T6") == "T6 pick up teaspoon with sugar"
    assert readme_label("cup_rearrangement") == "cup rearrangement (T1+T2)"
    assert readme_label("utilise_teapot") == "utilise teapot (T3-T5)"
    assert readme_label("serve_tea") == "serve tea (T1-T7)"


def test_the_demo_block_is_what_afford_demo_printed_from_its_report(tmp_path):
    results = tmp_path / "results"
    (results / "demo").mkdir(parents=True)
    report = results / "demo" / "README.md"
    report.write_text("# afford demo\n\n- wall time: 4.2 min (record 9 s, train 200 s)\n\n"
                      "| layout | cup rearrangement (T1+T2) | T1 grasped (in those episodes) | failures |\n"
                      "|---|---|---|---|\n| ind | 70.0% [39.7, 89.2] (7/10) | 80.0% [49.0, 94.3] (8/10) | 1x T1: timeout |\n")
    spec = {"d": {"kind": "demo", "file": "demo/README.md", "stages": ["== 1/3 record"]}}
    out = render_document("<!-- afford-report:d -->\n<!-- /afford-report -->", spec, results, tmp_path / "R.md")
    assert out.splitlines()[1:-1] == [
        "```", "== 1/3 record", "  ind: cup rearrangement 70.0% [39.7, 89.2] (7/10)", "",
        "| layout | cup rearrangement (T1+T2) | T1 grasped (in those episodes) | failures |", "|---|---|---|---|",
        "| ind | 70.0% [39.7, 89.2] (7/10) | 80.0% [49.0, 94.3] (8/10) | 1x T1: timeout |", "",
        "report: report/README.md  (4.2 min)", "```"]
    report.write_text(report.read_text().replace("- wall time: 4.2 min (record 9 s, train 200 s)\n", ""))
    with pytest.raises(ReportError, match="has no '- wall time:' line"):
        render_document("<!-- afford-report:d -->\n<!-- /afford-report -->", spec, results, tmp_path / "R.md")
