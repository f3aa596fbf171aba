"""Lazy package exports (PEP 562), so a light part of a package loads without the heavy
rest (MuJoCo, torch, pyarrow) until a name that needs it is first used."""

from __future__ import annotations

import importlib
import sys


def lazy_exports(package: str, home: dict[str, str]):
    """``(__getattr__, __dir__)`` for ``package``, whose name ``n`` lives in its submodule
    ``home[n]``; a name is imported on first use and then kept in the package."""
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str):
        if name in home:
            value = getattr(importlib.import_module(f"{package}.{home[name]}"), name)
            namespace[name] = value  # later look-ups skip this function
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted({*namespace, *home})

    return __getattr__, __dir__
