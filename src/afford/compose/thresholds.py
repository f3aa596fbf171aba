"""The switch thresholds written in task specs: read them, and write derived ones in.

The shipped specs (``src/afford/specs/*.toml``) are the one place the default
per-sub-task thresholds live: ``afford sim thresholds --write`` derives them from
the demonstrations (``afford.sim.thresholds``) and rewrites the ``threshold``
lines in place, keeping every comment; the benches read them back with
:func:`shipped_thresholds`. A spec (or a bench's ``--threshold``) overrides them.
"""

from __future__ import annotations

import re
from pathlib import Path

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

SPECS_DIR = Path(__file__).resolve().parent.parent / "specs"
_NAME = re.compile(r'^\s*name\s*=\s*"([^"]+)"')
_THRESHOLD = re.compile(r"^(\s*threshold\s*=\s*)([0-9.eE+-]+)(.*)$")


def spec_thresholds(path) -> dict[str, float]:
    """``{sub-task: threshold}`` of one spec file."""
    data = tomllib.loads(Path(path).read_text())
    return {s["name"]: float(s["threshold"]) for s in data.get("subtask", []) if "threshold" in s}


def shipped_thresholds(specs_dir=SPECS_DIR) -> dict[str, float]:
    """Each sub-task's threshold in the shipped specs; raises if two specs disagree."""
    out: dict[str, tuple[float, str]] = {}
    for path in sorted(Path(specs_dir).glob("*.toml")):
        for name, value in spec_thresholds(path).items():
            if name in out and out[name][0] != value:
                raise ValueError(f"shipped specs disagree on {name}'s threshold: {out[name][0]} in "
                                 f"{out[name][1]}, {value} in {path.name}")
            out[name] = (value, path.name)
    return {k: v for k, (v, _) in out.items()}


def write_thresholds(path, thresholds: dict[str, float], note: str = "") -> list[str]:
    """Rewrite the ``threshold`` of each ``[[subtask]]`` of ``path`` named in ``thresholds``.

    Only the number changes (and its trailing comment, set to ``note`` when given);
    returns the sub-tasks changed. The file must still parse afterwards.
    """
    path = Path(path)
    for name, value in thresholds.items():
        if not 0.0 < float(value) <= 1.0:
            raise ValueError(f"threshold of {name} must be in (0, 1], got {value}")
    lines = path.read_text().splitlines(keepends=True)
    current, changed = None, []
    for i, line in enumerate(lines):
        if line.strip() == "[[subtask]]":
            current = None
            continue
        m = _NAME.match(line)
        if m:
            current = m.group(1)
            continue
        m = _THRESHOLD.match(line.rstrip("\n"))
        if m and current in thresholds:
            comment = f"  # {note}" if note else m.group(3)
            lines[i] = f"{m.group(1)}{float(thresholds[current]):g}{comment}\n"
            changed.append(current)
    text = "".join(lines)
    tomllib.loads(text)  # never leave a spec that does not parse
    path.write_text(text)
    return changed
