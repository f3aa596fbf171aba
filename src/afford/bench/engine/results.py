"""Result files of an experiment: Markdown, CSV and the provenance of the numbers.

Every ``results/<name>.md`` states the exact command, the machine and the commit that
assembled it, and -- from each cell's own stamp (``afford.bench.engine.provenance``) -- the
commits, machines and code hashes its cells were evaluated with, so a number can always
be traced to the code that made it.
"""

from __future__ import annotations

import csv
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
            f"# {self.title}",
            "",
            f"- command: `{self.command}`",
            f"- machine: {machine_description()}",
            f"- git commit: {git_commit()} (the code that assembled this table)",
        ]
        if git["dirty"]:
            lines.append(f"- written from a tree with uncommitted changes (diff sha256 "
                         f"{git['diff_sha256']})")
        lines += _cell_provenance(records)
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
        return path


def _counted(values) -> str:
    counts: dict[str, int] = {}
    for v in values:
        counts[v] = counts.get(v, 0) + 1
    return ", ".join(f"{k} ({n} cell{'s' * (n != 1)})" for k, n in counts.items())


def _cell_provenance(records) -> list[str]:
    """Lines naming the distinct commits, machines and evaluation-code hashes of ``records``."""
    from afford.bench.engine.provenance import commit_label

    if not records:
        return []
    stamps = [r.get("provenance") or {} for r in records]
    lines = [f"- cells evaluated at commit: {_counted(commit_label(p) for p in stamps)}",
             f"- cells evaluated on: {_counted(p.get('machine', 'unknown') for p in stamps)}",
             f"- cells' evaluation code (sha256 of afford.bench.engine.provenance.CODE_INPUTS): "
             f"{_counted(p.get('source_sha256', 'unknown') for p in stamps)}"]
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
