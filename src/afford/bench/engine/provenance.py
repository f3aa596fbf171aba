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

PACKAGE = Path(__file__).resolve().parents[2]  # src/afford

# What each kind of artefact's numbers depend on, as paths under src/afford. The
# evaluation scope covers everything an episode runs through; formatting and caching
# code (bench tables, experiments) is left out, so rewording a table recomputes nothing.
CODE_INPUTS = {
    "recording": ("sim", "data", "frames"),
    "training": ("frames", "data", "policy"),
    "evaluation": ("frames", "data", "policy", "compose", "sim", "robots", "perception",
                   "evaluation.py", "bench/engine/hooks.py"),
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


# Variables that make git read another repository than the one the source lies in.
_GIT_LOCATION_VARS = ("GIT_DIR", "GIT_WORK_TREE", "GIT_INDEX_FILE", "GIT_OBJECT_DIRECTORY", "GIT_COMMON_DIR",
                      "GIT_ALTERNATE_OBJECT_DIRECTORIES", "GIT_NAMESPACE", "GIT_CEILING_DIRECTORIES",
                      "GIT_DISCOVERY_ACROSS_FILESYSTEM", "GIT_PREFIX")


class _GitFailed(Exception):
    pass


def _git(*args: str) -> str:
    """``git ARGS`` in the source's checkout (whatever ``GIT_DIR`` says); :class:`_GitFailed`
    with git's first line of complaint if git is missing or refuses (e.g. "dubious ownership")."""
    env = {k: v for k, v in os.environ.items() if k not in _GIT_LOCATION_VARS}
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, cwd=PACKAGE, timeout=10,
                              check=True, env=env).stdout
    except subprocess.CalledProcessError as exc:
        lines = (exc.stderr or "").strip().splitlines()
        raise _GitFailed(lines[0] if lines else f"git {args[0]} exited with {exc.returncode}") from None
    except (OSError, subprocess.SubprocessError) as exc:
        raise _GitFailed(f"git could not run: {exc}") from None


def source_root() -> Path | None:
    """The checkout the source lies in, found without git: ``src/afford``'s grandparent when
    it holds ``pyproject.toml`` (None for an installed package)."""
    root = PACKAGE.parent.parent
    return root if PACKAGE.parent.name == "src" and (root / "pyproject.toml").is_file() else None


@functools.lru_cache(maxsize=1)
def git_state() -> dict:
    """``{"commit", "dirty", "diff_sha256", "root", "error"}`` of the checkout the ``afford``
    source lies in. ``dirty``: tracked changes, or files in the package git does not track;
    ``diff_sha256`` hashes ``git diff HEAD`` and those files. When git cannot say (not a
    checkout, git missing, a checkout git will not read) ``commit`` and ``dirty`` are None
    and ``error`` says why."""
    try:
        commit = _git("rev-parse", "--short=10", "HEAD")
        status = _git("status", "--porcelain", "--untracked-files=no")
        # new files in the package count too: they change the code without changing the commit
        untracked = _git("ls-files", "--others", "--exclude-standard", "--full-name", "--", str(PACKAGE)).split()
        root = _git("rev-parse", "--show-toplevel").strip() or None
        diff = _git("diff", "HEAD", "--binary")
    except _GitFailed as exc:
        return {"commit": None, "dirty": None, "diff_sha256": None, "root": None, "error": str(exc)}
    dirty = bool(status.strip() or untracked)
    h = hashlib.sha256(diff.encode())
    for rel in sorted(untracked):
        path = Path(root or PACKAGE) / rel
        h.update(rel.encode() + b"\0" + (path.read_bytes() if path.is_file() else b""))
    return {"commit": commit.strip(), "dirty": dirty, "diff_sha256": h.hexdigest()[:16] if dirty else None,
            "root": root, "error": None}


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
    root = git_state()["root"] or source_root()
    return Path(root) / "results" if root else None


def check_clean_results(out_dir, allow_dirty: bool) -> None:
    """Refuse to write into the repository's ``results/`` from a tree with uncommitted
    changes, or from one whose state git cannot tell (git missing, or refusing the
    checkout): the file could not say which code made its numbers. ``allow_dirty`` lets
    it through (the file then says so)."""
    if allow_dirty:
        return
    git = git_state()
    out = Path(out_dir).resolve()
    guarded = {(Path(r) / "results").resolve() for r in (git["root"], source_root()) if r}
    if not any(out == r or r in out.parents for r in guarded):
        return
    if git["dirty"] is False:
        return
    if git["dirty"] is None:
        raise InputError(f"refusing to write {out}: cannot tell whether the tree has uncommitted changes "
                         f"({git.get('error') or 'git gave no state'}); fix git, or pass --allow-dirty "
                         "and the file will say so")
    raise InputError(f"refusing to write {out} from a tree with uncommitted changes (commit {git['commit']}); "
                     "commit them first, or pass --allow-dirty and the file will say so")
