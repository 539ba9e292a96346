"""Provides the loading of plug-ins: modules that add robots, controllers, strategies or
fitness functions to the registries, without an edit of the farm's code.

A plug-in is a module that registers what it brings when it is imported (for a strategy,
``STRATEGIES["name"] = Class``; for presets, `add_presets` with a folder of TOML files). evofarm
imports, once, before it reads a registry: every module named in the ``EVOFARM_PLUGINS``
environment variable (comma-separated) and every entry point of the ``evofarm.plugins`` group of
the installed packages. Every process that needs them (server, workers) must see the same
variable or packages.
"""

from __future__ import annotations

import importlib
import os
from importlib import metadata
from pathlib import Path

from typing import Mapping, TypeVar

from .errors import ConfigError

T = TypeVar("T")

ENV = "EVOFARM_PLUGINS"
GROUP = "evofarm.plugins"
_loaded = False
PRESET_FOLDERS: list[Path] = []  # plug-ins' folders of presets, in the order they were added
MODULES: list[str] = []  # the plug-in modules imported (a new run directory records them)


def add_presets(folder: str | Path) -> None:
    """Offers the ``*.toml`` files of ``folder`` as presets (a plug-in calls it when imported);
    a shipped preset of the same name wins."""
    path = Path(folder).resolve()
    if path not in PRESET_FOLDERS:
        PRESET_FOLDERS.append(path)


def load() -> None:
    """Imports the plug-ins (the first call only).

    Raises:
        ConfigError: a module named in EVOFARM_PLUGINS cannot be imported.
    """
    global _loaded
    if _loaded:
        return
    _loaded = True
    for name in filter(None, (n.strip() for n in os.environ.get(ENV, "").split(","))):
        try:
            importlib.import_module(name)
        except ImportError as err:
            raise ConfigError(ENV, name, f"an importable module ({err})") from None
        MODULES.append(name)
    for entry in metadata.entry_points(group=GROUP):
        entry.load()
        MODULES.append(entry.module)


def missing(modules: list[str]) -> list[str]:
    """Of ``modules`` (a run directory's record), those no plug-in loading here imported."""
    load()
    return [m for m in modules if m not in MODULES]


class Registry(dict[str, T]):
    """One kind of plug-in: what each name an experiment may give stands for. The farm's robots,
    controller kinds, fitness functions, strategies and behaviour descriptors are each one
    (`ROBOTS`, `CONTROLLERS`, `FITNESSES`, `STRATEGIES`, `DESCRIPTORS`); a plug-in adds to one
    as to a dict (``STRATEGIES["name"] = Class``), and the farm reads them with `lookup`."""

    def __init__(self, field: str, entries: Mapping[str, T] | None = None):
        super().__init__(entries or {})
        self.field = field  # the experiment field that names an entry ("evolution.strategy")

    def lookup(self, name: str) -> T:
        """The entry of that name, the plug-ins loaded first.

        Raises:
            ConfigError: no such name: the field, the name and the names there are.
        """
        load()
        if name not in self:
            raise ConfigError(self.field, name, "one of " + ", ".join(repr(n) for n in self))
        return self[name]
