"""Result files of an experiment: Markdown, CSV and the provenance of the numbers.

Every ``results/<name>.md`` states the exact command, the machine and the commit that
assembled it, and -- from each cell's own stamp (``afford.bench.engine.provenance``) -- the
commits, machines and code hashes its cells were evaluated with and the evaluation seeds
they ran (``afford.bench.engine.seed_ranges``), so a number can always be traced to the
code that made it. A file whose cells were evaluated at several commits says so in its
first line. Beside it, ``cells/<key>.json`` holds each cell's record (every episode's
outcome and the provenance stamp; per-step logs are left in the cache), and
``cells/index.json`` which table of the folder each record belongs to.
"""

from __future__ import annotations

import csv
import json
import platform
import shlex
import sys
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path


def git_commit() -> str:
    """The commit of the ``afford`` source (not of the working directory), ``-dirty`` when
    it has uncommitted changes."""
    from afford.bench.engine.provenance import git_state

    git = git_state()
    return "unknown" if git["commit"] is None else git["commit"] + ("-dirty" if git["dirty"] else "")


def machine_description() -> str:
    from afford.bench.engine.provenance import machine

    return f"{machine()}, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def command_line() -> str:
    argv = list(sys.argv)
    if argv and argv[0].endswith(("afford", "__main__.py", "afford/cli/main.py")):  # every way in
        argv[0] = "afford"
    return " ".join(shlex.quote(a) for a in argv)


@dataclass
class ResultTable:
    """Rows of one experiment plus everything needed to reproduce them."""

    name: str
    title: str
    columns: list[str]
    rows: list[list] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    plots: list[str] = field(default_factory=list)  # file names next to the .md
    command: str = field(default_factory=command_line)
    keep_cells: bool = True  # write the records under cells/ (a summary of other tables' cells does not)

    def write(self, out_dir, wall_time_s: float, records=(), allow_dirty: bool = False) -> Path:
        """Writes ``<name>.csv`` and ``<name>.md``; ``records`` are the cells the rows came from
        (``afford.bench.engine.cells.run_cells``). The file names the commits, machines and
        code hashes its cells were evaluated with (a table may be assembled from cells
        cached at other commits) and each cell's own evaluation time: a rerun that finds
        every cell cached takes seconds, which alone would say nothing. Writing into the
        repository's ``results/`` from a dirty tree is refused unless ``allow_dirty``."""
        from afford.bench.engine.provenance import check_clean_results, git_state

        check_clean_results(out_dir, allow_dirty)
        records = list(records)
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        with (out_dir / f"{self.name}.csv").open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(self.columns)
            writer.writerows(self.rows)
        git = git_state()
        lines = [
            f"# {self.title}{_mixed_commits(records)}",
            "",
            f"- command: `{self.command}`",
            f"- machine: {machine_description()}",
            f"- git commit: {git_commit()} (the code that assembled this table)",
        ]
        if git["dirty"]:
            lines.append(f"- written from a tree with uncommitted changes (diff sha256 "
                         f"{git['diff_sha256']})")
        lines += _cell_provenance(records)
        if records:
            from afford.bench.engine.seed_ranges import describe_seeds

            lines.append(f"- evaluation seeds: {describe_seeds(records) or 'not recorded in the cells'}")
            keyed = [r for r in records if "key" in r]
            if keyed and self.keep_cells:
                lines.append(f"- cell records: `cells/` ({len(keyed)} JSON files named by cell key, listed "
                             f"under `{self.name}` in `cells/index.json`)")
        lines += [
            f"- finished: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
            f"- wall time: {wall_time_s / 60:.1f} min{_cell_time(records)}",
            "",
            "| " + " | ".join(self.columns) + " |",
            "|" + "---|" * len(self.columns),
        ]
        lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in self.rows]
        if self.notes:
            lines += [""] + [f"{n}" for n in self.notes]
        for plot in self.plots:
            lines += ["", f"![{plot}]({plot})"]
        path = out_dir / f"{self.name}.md"
        path.write_text("\n".join(lines) + "\n")
        if self.keep_cells and any("key" in r for r in records):
            write_cell_records(out_dir, self.name, [r for r in records if "key" in r])
        return path


MIXED_COMMITS = "cells from"  # the first line's mark of a file mixing commits: "(cells from 3 commits)"


def _mixed_commits(records) -> str:
    """`` (cells from N commits: a, b)`` when ``records`` were evaluated at several commits."""
    from afford.bench.engine.provenance import commit_label

    commits = list(dict.fromkeys(commit_label(r.get("provenance") or {}) for r in records))
    if len(commits) < 2:
        return ""
    return f" ({MIXED_COMMITS} {len(commits)} commits: {', '.join(commits)})"


def cell_record(record: dict) -> dict:
    """What of a cell's record is kept in the repository: everything but its per-step logs
    (``progress``, kept by ``keep_steps`` cells; the cache keeps them)."""
    out = {k: v for k, v in record.items() if k != "progress"}
    if "progress" in record:
        out["steps_left_in_cache"] = True
    return out


def write_cell_records(out_dir, table: str, records) -> Path:
    """``<out_dir>/cells/<key>.json`` for each of ``records`` and ``cells/index.json`` mapping
    ``table`` to their keys. Records that no table of the index names any more (those of an
    earlier run of this table with other cells) are removed; other tables' records stay."""
    from afford.bench.engine.pipeline import write_json_atomic

    folder = Path(out_dir) / "cells"
    folder.mkdir(parents=True, exist_ok=True)
    index_path = folder / "index.json"
    try:
        index = json.loads(index_path.read_text())
    except (OSError, ValueError):
        index = {}
    keys = list(dict.fromkeys(r["key"] for r in records))
    index[table] = keys
    for r in records:
        write_json_atomic(folder / f"{r['key']}.json", cell_record(r))
    kept = {k for ks in index.values() for k in ks}
    for stale in folder.glob("*.json"):
        if stale.name != "index.json" and stale.stem not in kept:
            stale.unlink()
    write_json_atomic(index_path, dict(sorted(index.items())), indent=1)
    return folder


def _counted(values, one: str = "cell", many: str = "cells") -> str:
    """``"a (2 cells), b (1 cell)"``: each distinct value with how often it occurs."""
    counts: dict[str, int] = {}
    for v in values:
        counts[v] = counts.get(v, 0) + 1
    return ", ".join(f"{k} ({n} {one if n == 1 else many})" for k, n in counts.items())


def _cell_provenance(records) -> list[str]:
    """Lines naming the distinct commits, machines and evaluation-code hashes of ``records``."""
    from afford.bench.engine.provenance import commit_label, is_stale

    if not records:
        return []
    stamps = [r.get("provenance") or {} for r in records]
    lines = [f"- cells evaluated at commit: {_counted(commit_label(p) for p in stamps)}",
             f"- cells evaluated on: {_counted(p.get('machine', 'unknown') for p in stamps)}",
             f"- cells' evaluation code (sha256 of afford.bench.engine.provenance.CODE_INPUTS): "
             f"{_counted(p.get('source_sha256', 'unknown') for p in stamps)}"]
    trained = {(pol.get("recipe"), pol.get("commit"), pol.get("source_sha256")): pol
               for p in stamps for pol in (p.get("policies") or {}).values() if isinstance(pol, dict)}
    if trained:
        lines.append("- policies trained at commit: "
                     + _counted((commit_label(pol) for pol in trained.values()), "policy", "policies"))
        other = sum(is_stale(pol, "training") for pol in trained.values())
        if other:
            lines.append(f"- **{other} of {len(trained)} policies trained by other training code than this "
                         "commit's (`--reuse-stale`)**")
    unstaged = [f"seed {u['seed']} of {r['key']}" for r in records for u in r.get("unstaged", ())]
    if unstaged:
        lines.append(f"- **episode starts the simulator could not stage, left out of their cells (n counts the "
                     f"others): {len(unstaged)}** -- {', '.join(unstaged)}")
    stale = sum(bool(r.get("reused_stale")) for r in records)
    if stale:
        lines.append(f"- **{stale} of {len(records)} cells reused although their code inputs changed since "
                     "(`--reuse-stale`)**")
    return lines


def _cell_time(records) -> str:
    seconds = [r["wall_s"] for r in records if "wall_s" in r]
    if not seconds:
        return ""
    return (f" this run; evaluating its {len(seconds)} cells took {sum(seconds) / 60:.1f} min of worker time "
            "when they ran (cached cells, policies and recordings are reused)")
