"""``afford bench report``: the README's (and docs') results tables, rendered from ``results/``.

A document marks each generated part with a pair of comments::

    <!-- afford-report:table1 -->
    ...generated...
    <!-- /afford-report -->

and ``results/report.toml`` says, for each name, which results files and which of their
rows and columns it is made of. A block whose opening comment ends its line is rendered
as lines (a table and the list of its sources); one inside a line (``... pool
<!-- afford-report:seeds_pooled -->392/420<!-- /afford-report --> ...``) as text in that
line. ``afford bench report`` rewrites every block in place; ``--check`` changes nothing
and fails (exit 1) naming each block whose text differs from what the results files give
(``tests/test_report.py`` runs the check on README.md in the normal suite).

It also keeps the rule of ``afford.bench.engine.results`` for files written before it:
a results Markdown file whose cells were evaluated at several commits says so in its
first line (:func:`mark_mixed_commits`, from the file's own ``cells evaluated at
commit`` line).

Kinds of block (``kind`` in ``report.toml``):

* ``frames``: rows (task groups) x frames, each cell ``k/n`` per layout, a frame's rows
  taken from the first of its ``files`` that has them (a row in two of them is an error:
  which one counts would be a choice nobody wrote down), the paper's columns from the
  ``paper`` file, then one line per frame naming its files, their cells' commits and
  evaluation seeds;
* ``text``: ``template`` filled with ``values``, each ``[file, row, column]`` of a CSV or
  of a Markdown file's first table (``row`` the row's first cell, or a list of its first
  cells), as ``k/n`` (``format = "count"``, the default) or as
  written (``"as is"``).
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

from afford.errors import InputError

NAME = "report"
HELP = "render the README's results tables from results/ (between <!-- afford-report:NAME --> comments)"
DEFAULT_DOCUMENTS = ("README.md", "docs/perception.md")
SPEC = "results/report.toml"
OPEN = re.compile(r"<!-- afford-report:([A-Za-z0-9_-]+) -->")
CLOSE = "<!-- /afford-report -->"
COUNT = re.compile(r"\((\d+)/(\d+)\)")
COMMITS_LINE = "- cells evaluated at commit: "
COMMIT_ENTRY = re.compile(r"(\S+(?: \(diff [0-9a-f]+\))?) \((\d+) cells?\)")


class ReportError(InputError):
    """A block that cannot be rendered: a missing file, row, column or marker."""


@dataclass(frozen=True)
class ReportConfig:
    root: str = "."  # the checkout: documents and results/ are found under it
    documents: tuple[str, ...] = DEFAULT_DOCUMENTS
    check: bool = False  # change nothing; fail naming each block (or results file) that differs


# --- reading results files -------------------------------------------------------------


def read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)`` of a results CSV, or of the first table of a Markdown file."""
    if not path.is_file():
        raise ReportError(f"results file {path} does not exist")
    if path.suffix == ".csv":
        with path.open(newline="") as f:
            table = list(csv.reader(f))
        if not table:
            raise ReportError(f"results file {path} is empty")
        return table[0], table[1:]
    lines = [ln.strip() for ln in path.read_text().splitlines()]
    start = next((i for i, ln in enumerate(lines) if ln.startswith("|")), None)
    if start is None:
        raise ReportError(f"{path} has no table")
    table = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        table.append([c.strip() for c in ln.strip("|").split("|")])
    return table[0], [r for r in table[2:]]  # table[1] is the |---| line


def lookup(path: Path, row: str | list[str], column: str) -> str:
    """The cell of ``column`` in the row whose first cell is ``row``, or whose first cells are
    ``row`` when it is a list (a table whose first column repeats: one task, several objects)."""
    header, rows = read_rows(path)
    if column not in header:
        raise ReportError(f"{path} has no column {column!r} (its columns: {header})")
    key = [row] if isinstance(row, str) else list(row)
    found = [r for r in rows if r[:len(key)] == key]
    if not found:
        shown = [r[0] if isinstance(row, str) else r[:len(key)] for r in rows if r]
        raise ReportError(f"{path} has no row {row!r} (its rows: {shown})")
    return found[0][header.index(column)]


def count(value: str, where: str) -> str:
    """``"90.0% [69.9, 97.2] (18/20)"`` -> ``"18/20"``."""
    m = COUNT.search(value)
    if not m:
        raise ReportError(f"{where}: {value!r} holds no success count like (18/20)")
    return f"{m.group(1)}/{m.group(2)}"


def header_line(md: Path, prefix: str) -> str | None:
    """The rest of the header line of ``md`` starting with ``prefix`` (``- git commit: ``)."""
    if not md.is_file():
        return None
    for line in md.read_text().splitlines():
        if line.startswith(prefix):
            return line[len(prefix):].strip()
    return None


def cell_commits(md: Path) -> list[tuple[str, int]]:
    """``[(commit label, cells)]`` of a results file's ``cells evaluated at commit`` line."""
    line = header_line(md, COMMITS_LINE)
    return [(m.group(1), int(m.group(2))) for m in COMMIT_ENTRY.finditer(line or "")]


# --- the blocks -----------------------------------------------------------------------


def readme_label(task: str) -> str:
    """``T1 rotate and grasp cup``, ``cup rearrangement (T1+T2)``, ``utilise teapot (T3-T5)``."""
    from afford.bench.common import TASK_GROUPS

    label, subtasks = TASK_GROUPS[task]
    name = label.split(") ", 1)[1]
    if len(subtasks) == 1:
        return f"{subtasks[0]} {name}"
    span = "+".join(subtasks) if len(subtasks) == 2 else f"{subtasks[0]}-{subtasks[-1]}"
    return f"{name} ({span})"


def _link(results: Path, rel: str, doc: Path) -> str:
    import os

    target = results / rel
    shown = f"results/{rel}"
    return f"[{shown}]({Path(os.path.relpath(target, doc.parent)).as_posix()})"


def _md_of(csv_path: str) -> str:
    return str(Path(csv_path).with_suffix(".md"))


def _sources(results: Path, files: list[str], doc: Path) -> str:
    parts = []
    for rel in files:
        md = results / _md_of(rel)
        commits = cell_commits(md)
        if not commits:
            at = f"assembled at {header_line(md, '- git commit: ') or 'an unstated commit'}"
        elif len(commits) == 1:
            at = f"cells at {commits[0][0]}"
        else:
            at = f"cells at {len(commits)} commits: " + ", ".join(f"{c} ({n})" for c, n in commits)
        seeds = header_line(md, "- evaluation seeds: ")
        at += f"; seeds {seeds}" if seeds else "; no seed range stated: the file predates issue 57"
        parts.append(f"{_link(results, _md_of(rel), doc)} ({at})")
    return ", ".join(parts)


def render_frames(spec: dict, results: Path, doc: Path, name: str) -> str:
    from afford.bench.common import REPR_LABELS, TASK_GROUPS

    rows, layouts, columns = spec.get("rows", list(TASK_GROUPS)), spec.get("layouts", ["ind", "ood"]), spec["column"]
    header = [spec.get("header", ", ".join(f"`{lay}`" for lay in layouts))] + [c["label"] for c in columns]
    if "paper" in spec:
        header.append(spec.get("paper_label", "paper, oriented (%)"))
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for task in rows:
        if task not in TASK_GROUPS:
            raise ReportError(f"report {name!r}: unknown row {task!r}")
        label = TASK_GROUPS[task][0]
        out = [readme_label(task)]
        for col in columns:
            holders = []
            for rel in col["files"]:
                _, table = read_rows(results / rel)
                if any(r and r[0] == label for r in table):
                    holders.append(rel)
            if not holders:
                raise ReportError(f"report {name!r}, column {col['label']!r}: no row {label!r} in "
                                  f"{', '.join('results/' + f for f in col['files'])}")
            if len(holders) > 1:
                raise ReportError(f"report {name!r}, column {col['label']!r}: row {label!r} is in "
                                  f"{' and '.join('results/' + f for f in holders)}; name one")
            path = results / holders[0]
            out.append(", ".join(
                count(lookup(path, label, f"{REPR_LABELS[col['repr']]} {lay.upper()}"), f"results/{holders[0]}")
                for lay in layouts))
        if "paper" in spec:
            vals = [lookup(results / spec["paper"], label, f"Paper ours {lay.upper()}") for lay in layouts]
            out.append(", ".join(_number(v) for v in vals))
        lines.append("| " + " | ".join(out) + " |")
    lines.append("")
    lines.append("Generated by `afford bench report` from `results/report.toml`; each frame's results files:")
    lines.append("")
    for col in columns:
        lines.append(f"- {col['label']}: {_sources(results, col['files'], doc)}")
    return "\n".join(lines)


def _number(value: str) -> str:
    try:
        return f"{float(value.rstrip('%')):g}"
    except ValueError:
        return value


def render_text(spec: dict, results: Path, name: str) -> str:
    values = []
    for file, row, column in spec["values"]:
        raw = lookup(results / file, row, column)
        values.append(raw if spec.get("format", "count") == "as is" else count(raw, f"results/{file}"))
    try:
        return spec["template"].format(*values)
    except (IndexError, KeyError) as exc:
        raise ReportError(f"report {name!r}: its template does not fit its {len(values)} values") from exc


def render_demo(spec: dict, results: Path, name: str) -> str:
    """What ``afford demo`` printed, from the report it wrote (``file``): its ``stages`` lines as
    the spec gives them, each layout's cup-rearrangement rate, the report's table, its wall time;
    as a code block."""
    md = results / spec["file"]
    header, rows = read_rows(md)
    if header[:2] != ["layout", "cup rearrangement (T1+T2)"]:
        raise ReportError(f"report {name!r}: {md}'s first table is not afford demo's (its header: {header})")
    wall = header_line(md, "- wall time:")
    if not wall:
        raise ReportError(f"report {name!r}: {md} has no '- wall time:' line")
    lines = ["```", *spec["stages"]]
    lines += [f"  {r[0]}: cup rearrangement {r[1]}" for r in rows]
    lines += ["", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lines += ["", f"report: report/README.md  ({wall.split(' (')[0]})", "```"]
    return "\n".join(lines)


def render_block(name: str, specs: dict, results: Path, doc: Path) -> str:
    if name not in specs:
        raise ReportError(f"{doc} has a block {name!r} that {results / 'report.toml'} does not define "
                          f"(it defines {sorted(specs)})")
    spec = specs[name]
    kind = spec.get("kind")
    if kind == "frames":
        return render_frames(spec, results, doc, name)
    if kind == "text":
        return render_text(spec, results, name)
    if kind == "demo":
        return render_demo(spec, results, name)
    raise ReportError(f"report {name!r}: unknown kind {kind!r} (frames, text or demo)")


def render_document(text: str, specs: dict, results: Path, doc: Path) -> str:
    """``text`` with every block rendered from ``results``."""
    out, pos = [], 0
    for m in OPEN.finditer(text):
        if m.start() < pos:
            continue
        end = text.find(CLOSE, m.end())
        if end < 0:
            raise ReportError(f"{doc}: block {m.group(1)!r} has no closing {CLOSE}")
        nested = OPEN.search(text, m.end(), end)
        if nested:
            raise ReportError(f"{doc}: block {m.group(1)!r} is not closed before {nested.group(1)!r} opens")
        body = render_block(m.group(1), specs, results, doc)
        block = text[m.end():m.end() + 1] == "\n"
        out += [text[pos:m.end()], f"\n{body}\n" if block else body]
        pos = end
    out.append(text[pos:])
    return "".join(out)


def load_specs(root: Path) -> dict:
    from afford.files import read_toml

    path = root / SPEC
    if not path.is_file():
        raise ReportError(f"{path} does not exist: it says which results files each block comes from")
    return read_toml(path, error=ReportError)


# --- the first-line mark of results files mixing commits ------------------------------------


def mark_mixed_commits(results: Path, write: bool = True) -> list[Path]:
    """Results Markdown files whose ``cells evaluated at commit`` line names several commits
    and whose first line does not say so: marked (``write``) and returned."""
    from afford.bench.engine.results import MIXED_COMMITS

    changed = []
    for md in sorted(results.rglob("*.md")):
        commits = cell_commits(md)
        if len(commits) < 2:
            continue
        lines = md.read_text().split("\n")
        if MIXED_COMMITS in lines[0]:
            continue
        lines[0] += f" ({MIXED_COMMITS} {len(commits)} commits: {', '.join(c for c, _ in commits)})"
        changed.append(md)
        if write:
            md.write_text("\n".join(lines))
    return changed


def run(config: ReportConfig, say=print) -> tuple:
    """Render (or with ``check``, compare) every block of ``config.documents``; returns the
    paths written. With ``check`` a difference is a :class:`ReportError` naming each one."""
    root = Path(config.root)
    results = root / "results"
    specs = load_specs(root)
    problems, written = [], []
    for rel in config.documents:
        doc = root / rel
        if not doc.is_file():
            raise ReportError(f"document {doc} does not exist")
        text = doc.read_text()
        new = render_document(text, specs, results, doc)
        if new == text:
            continue
        if config.check:
            problems += [f"{rel}: block {n!r} differs from what results/ gives" for n in _differing(text, new)]
        else:
            doc.write_text(new)
            written.append(doc)
            say(f"rendered {rel}")
    mixed = mark_mixed_commits(results, write=not config.check)
    if config.check:
        problems += [f"{md.relative_to(root)}: cells from several commits, not said in its first line"
                     for md in mixed]
        if problems:
            raise ReportError("; ".join(problems) + " (run `afford bench report` to regenerate)")
        say(f"{', '.join(config.documents)} agree with results/")
    else:
        for md in mixed:
            say(f"marked {md.relative_to(root)}: its cells come from several commits")
    return (*written, *mixed)


def _differing(old: str, new: str) -> list[str]:
    def blocks(text):
        out = {}
        for m in OPEN.finditer(text):
            out.setdefault(m.group(1), text[m.end():text.find(CLOSE, m.end())])
        return out

    a, b = blocks(old), blocks(new)
    return [n for n in b if a.get(n) != b[n]] or ["(outside the blocks)"]
