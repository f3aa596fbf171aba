"""Result files of an experiment: Markdown, CSV and the provenance of the numbers.

Every ``results/<name>.md`` states the exact command, the machine, the git
commit and the wall time, so a number can always be traced to how it was made.
"""

from __future__ import annotations

import csv
import os
import platform
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path


def git_commit(cwd=None) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=cwd, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=cwd, timeout=5).stdout.strip()
        return out + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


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

    def write(self, out_dir, wall_time_s: float, records=()) -> Path:
        """Writes ``<name>.csv`` and ``<name>.md``; ``records`` are the cells the rows came from
        (``afford.bench.experiments.run_cells``), whose own evaluation time is stated too: a
        rerun that finds every cell cached takes seconds, which alone would say nothing."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        with (out_dir / f"{self.name}.csv").open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(self.columns)
            writer.writerows(self.rows)
        lines = [
            f"# {self.title}",
            "",
            f"- command: `{self.command}`",
            f"- machine: {machine_description()}",
            f"- git commit: {git_commit()}",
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


def _cell_time(records) -> str:
    seconds = [r["wall_s"] for r in records if "wall_s" in r]
    if not seconds:
        return ""
    return (f" this run; evaluating its {len(seconds)} cells took {sum(seconds) / 60:.1f} min of worker time "
            "when they ran (cached cells, policies and recordings are reused)")
