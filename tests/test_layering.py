"""The layers, read from every module's imports (README, "Layout"): the core imports no layer
above it; the server, the worker and the dashboard import the core and net/, never each other
and never the command line; only the worker imports pybullet; zenoh only in the edges."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"common": "common", "robots": "robots", "net": "net", "server": "server", "worker": "worker",
           "dashboard": "dashboard", "cli": "evofarm"}
CLI_MODULES = {p.stem for p in (ROOT / "evofarm").glob("*.py")} | {p.name for p in (ROOT / "evofarm").iterdir() if p.is_dir() and (p / "__init__.py").exists()}
LAYER_OF = {"common": "common", "robots": "robots", "net": "net", "server": "server", "worker": "worker",
            "dashboard": "dashboard"}
# What each layer may import of the others (the command line may import everything).
ALLOWED = {
    "common": {"common"},
    "robots": {"common", "robots"},
    "net": {"common", "net"},
    "server": {"common", "robots", "net", "server"},
    "worker": {"common", "robots", "net", "worker"},
    "dashboard": {"common", "net", "dashboard"},
}
PYBULLET = {"worker"}
ZENOH = {"net", "server", "worker", "dashboard"}


def imports(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.append(node.module)
            if node.module == "evofarm":  # from evofarm import robots
                names += [f"evofarm.{a.name}" for a in node.names]
    return names


def layer(name: str) -> str | None:
    """The layer an absolute module name belongs to (None: outside the project)."""
    parts = name.split(".")
    if parts[0] != "evofarm" or len(parts) < 2:
        return None
    return LAYER_OF.get(parts[1], "cli" if parts[1] in CLI_MODULES else None)


@pytest.mark.parametrize("folder", sorted(ALLOWED))
def test_each_layer_imports_only_the_layers_below_it(folder):
    wrong = []
    for path in sorted((ROOT / FOLDERS[folder]).rglob("*.py")):
        for name in imports(path):
            top = name.split(".")[0]
            if top == "pybullet" and folder not in PYBULLET or top == "zenoh" and folder not in ZENOH:
                wrong.append(f"{path.relative_to(ROOT)} imports {name}")
            other = layer(name)
            if other is not None and other not in ALLOWED[folder]:
                wrong.append(f"{path.relative_to(ROOT)} imports {name} ({other})")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("folder", ["server", "worker"])
def test_no_class_of_the_server_or_the_worker_has_more_than_20_methods(folder):
    """Big classes are cut along their seams (the population's line and breeder, the run
    directory's stats file, the worker's report protocol): at most 20 methods a class."""
    big = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                n = sum(isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef)) for m in node.body)
                if n > 20:
                    big.append(f"{path.relative_to(ROOT)}: {node.name} has {n} methods")
    assert not big, big
