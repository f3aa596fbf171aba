"""Files every package reads or writes the same way: TOML input and figures.

On the ground floor (it imports nothing of afford), so that a spec, a perception config,
a robot config and every plot share one reader and one writer.
"""

from __future__ import annotations

from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

TOMLDecodeError = tomllib.TOMLDecodeError


def loads_toml(text: str) -> dict:
    """``text`` parsed as TOML (:data:`TOMLDecodeError` if it does not parse)."""
    return tomllib.loads(text)


def read_toml(path, error: type[Exception] = ValueError, name: str | None = None) -> dict:
    """The TOML file at ``path`` as a dict. A file that does not parse (bad syntax, not
    UTF-8, nested past Python's recursion limit) raises ``error`` with
    ``"<name>: not valid TOML: <why>"`` (``name`` defaults to the path)."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise error(f"{name or path}: not valid TOML: {exc or 'nested too deep'}") from None


def save_figure(fig, path, dpi: int = 110) -> Path:
    """Lay out ``fig``, write it to ``path`` (making its folder) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
