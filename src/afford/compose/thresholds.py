"""The switch thresholds written in task specs: read them, and write derived ones in.

The shipped specs (``src/afford/specs/*.toml``) are the one place the default
per-sub-task thresholds live: ``afford sim thresholds --write`` derives them from
the demonstrations (``afford.sim.thresholds``) and rewrites the ``threshold``
values in place through tomlkit, keeping every comment; the benches read them back with
:func:`shipped_thresholds`. A spec (or a bench's ``--threshold``) overrides them.
"""

from __future__ import annotations

from pathlib import Path

from afford.errors import InputError

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

SPECS_DIR = Path(__file__).resolve().parent.parent / "specs"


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

    The spec is edited through a style-preserving TOML library (tomlkit), so however its
    tables are written (``[[ subtask ]]``, keys in any order, an inline array of tables)
    the right sub-task changes; only the number changes (and its trailing comment, set to
    ``note`` when given), every other line and comment stays. Returns the sub-tasks
    changed; a spec that is not valid TOML is refused (:class:`InputError`), untouched.
    """
    import tomlkit
    from tomlkit.exceptions import TOMLKitError

    path = Path(path)
    for name, value in thresholds.items():
        if not 0.0 < float(value) <= 1.0:
            raise ValueError(f"threshold of {name} must be in (0, 1], got {value}")
    try:
        text = path.read_text()
        tomllib.loads(text)
        doc = tomlkit.parse(text)
    except OSError as exc:
        raise InputError(f"spec {str(path)!r}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, TOMLKitError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    subtasks = doc.get("subtask")
    changed = []
    for table in subtasks if isinstance(subtasks, list) else ():
        name = table.get("name") if isinstance(table, dict) else None
        if name not in thresholds or "threshold" not in table:
            continue
        old = table["threshold"]
        new = tomlkit.item(float(f"{float(thresholds[name]):g}"))
        trivia = getattr(old, "trivia", None)
        if note:
            new.comment(note)
            new.trivia.comment_ws = "  "
        elif trivia is not None:
            new.trivia.comment_ws, new.trivia.comment = trivia.comment_ws, trivia.comment
        table["threshold"] = new
        changed.append(str(name))
    text = tomlkit.dumps(doc)
    tomllib.loads(text)  # never leave a spec that does not parse
    path.write_text(text)
    return changed
