"""Where a cached artefact came from: code version, machine, and a hash of its code inputs.

Every recording, trained policy and evaluated cell in the bench cache carries
:func:`stamp` ``(scope)``: the git commit of the ``afford`` source that made it, whether
that tree had uncommitted changes (and a hash of the diff), the machine's CPU, the
library versions, the time, and the SHA-256 of the source files of its *code inputs*
(:data:`CODE_INPUTS`). An artefact whose code inputs hash differently now is *stale*:
the bench rebuilds it unless told ``--reuse-stale``, and then the results file says so.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import subprocess
from datetime import datetime, timezone
from pathlib import Path

from afford.errors import InputError

PACKAGE = Path(__file__).resolve().parent.parent  # src/afford

# What each kind of artefact's numbers depend on, as paths under src/afford. The
# evaluation scope covers everything an episode runs through; formatting and caching
# code (bench tables, experiments) is left out, so rewording a table recomputes nothing.
CODE_INPUTS = {
    "recording": ("sim", "data", "frames"),
    "training": ("frames", "data", "policy"),
    "evaluation": ("frames", "data", "policy", "compose", "sim", "robots", "perception",
                   "evaluation.py", "bench/hooks.py"),
}


def _files(rel: str) -> list[Path]:
    root = PACKAGE / rel
    if root.is_file():
        return [root]
    return sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                  and p.suffix not in (".pyc", ".pyo"))


@functools.cache
def source_hash(scope: str) -> str:
    """SHA-256 over the paths and bytes of ``scope``'s code inputs (first 16 hex digits)."""
    if scope not in CODE_INPUTS:
        raise ValueError(f"unknown provenance scope {scope!r}; choose from {sorted(CODE_INPUTS)}")
    h = hashlib.sha256()
    for rel in CODE_INPUTS[scope]:
        for path in _files(rel):
            h.update(str(path.relative_to(PACKAGE)).encode() + b"\0")
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:16]


def _git(*args: str) -> str | None:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, cwd=PACKAGE, timeout=10,
                              check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None


@functools.lru_cache(maxsize=1)
def git_state() -> dict:
    """``{"commit", "dirty", "diff_sha256", "root"}`` of the checkout the ``afford`` source
    lies in (``commit`` None when it is not a git checkout, e.g. an installed wheel).
    ``dirty``: tracked changes, or files in the package git does not track;
    ``diff_sha256`` hashes ``git diff HEAD`` and those files."""
    commit = _git("rev-parse", "--short=10", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None, "diff_sha256": None, "root": None}
    status = _git("status", "--porcelain", "--untracked-files=no") or ""
    # new files in the package count too: they change the code without changing the commit
    untracked = (_git("ls-files", "--others", "--exclude-standard", "--full-name", "--", str(PACKAGE)) or "").split()
    root = (_git("rev-parse", "--show-toplevel") or "").strip() or None
    dirty = bool(status.strip() or untracked)
    h = hashlib.sha256((_git("diff", "HEAD", "--binary") or "").encode())
    for rel in sorted(untracked):
        path = Path(root or PACKAGE) / rel
        h.update(rel.encode() + b"\0" + (path.read_bytes() if path.is_file() else b""))
    return {"commit": commit.strip(), "dirty": dirty, "diff_sha256": h.hexdigest()[:16] if dirty else None,
            "root": root}


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    return f"{cpu_model()}, {os.cpu_count()} cores"


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("torch", "mujoco", "numpy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def stamp(scope: str, **extra) -> dict:
    """The provenance of an artefact made now by code of ``scope``."""
    git = git_state()
    return {"scope": scope, "source_sha256": source_hash(scope), "commit": git["commit"], "dirty": git["dirty"],
            "diff_sha256": git["diff_sha256"], "machine": machine(), "versions": _versions(),
            "finished": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"), **extra}


def is_stale(record: dict | None, scope: str) -> bool:
    """Was ``record`` (a :func:`stamp`) made by other code inputs than today's? A missing
    stamp (an artefact from before provenance was recorded) counts as stale."""
    return not record or record.get("source_sha256") != source_hash(scope)


def commit_label(p: dict) -> str:
    """``abc1234567`` or ``abc1234567-dirty (diff 0123abcd...)``; ``unknown`` without a stamp."""
    if not p or not p.get("commit"):
        return "unknown"
    return p["commit"] + (f"-dirty (diff {p['diff_sha256']})" if p.get("dirty") else "")


def results_folder() -> Path | None:
    """``results/`` of the checkout the source lies in (None outside a checkout)."""
    root = git_state()["root"]
    return Path(root) / "results" if root else None


def check_clean_results(out_dir, allow_dirty: bool) -> None:
    """Refuse to write into the repository's ``results/`` from a tree with uncommitted
    changes: the file could not say which code made its numbers. ``allow_dirty`` lets it
    through (the file then says so)."""
    results, git = results_folder(), git_state()
    if allow_dirty or results is None or not git["dirty"]:
        return
    out = Path(out_dir).resolve()
    if out == results.resolve() or results.resolve() in out.parents:
        raise InputError(f"refusing to write {out} from a tree with uncommitted changes (commit {git['commit']}); "
                         "commit them first, or pass --allow-dirty and the file will say so")
