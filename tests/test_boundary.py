"""The architecture's boundary: agents and the physics server share only `swarm`."""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from conftest import ROOT

FORBIDDEN = {"agents": ("physics_server", "launch"), "physics_server": ("agents", "launch"),
             "swarm": ("agents", "physics_server", "launch")}


def imported_modules(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_across_the_boundary(package):
    offenders = []
    for path in sorted((ROOT / package).rglob("*.py")):
        if package == "swarm" and path.name == "cli.py":
            continue  # the CLI dispatches to every side, lazily, inside its command functions
        for line, mod in imported_modules(path):
            if mod.split(".")[0] in FORBIDDEN[package]:
                offenders.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert offenders == []


def test_cli_imports_sides_only_inside_functions():
    tree = ast.parse((ROOT / "swarm" / "cli.py").read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
    names += [n.module for n in top if isinstance(n, ast.ImportFrom) and n.module]
    assert not [m for m in names if m.split(".")[0] in ("agents", "physics_server", "launch")]


@pytest.mark.parametrize("entry,forbidden", [
    ("agents.process", ("physics_server", "launch")),
    ("physics_server.server", ("agents", "launch")),
])
def test_process_entry_points_load_only_their_side(entry, forbidden):
    code = (f"import sys, {entry}; "
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {forbidden!r}); "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
