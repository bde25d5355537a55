"""The architecture's boundary: agents and the physics server share only `swarm`, and only
`launch` (the top layer) may reach every side. Inside `launch`, its rooms are layered: each
imports only the rooms below it, and the commands on top (`cli.py` and its options `cli_parser.py`,
`hosts.py`) import any."""

from __future__ import annotations

import ast
import os
import subprocess
import sys

import pytest
from conftest import ROOT

# package → the top-level packages it may not import, anywhere in its files (lazily or not)
FORBIDDEN = {
    "agents": ("physics_server", "launch"),
    "physics_server": ("agents", "launch"),
    "swarm": ("agents", "physics_server", "launch"),
}
SIDES = ("agents", "physics_server", "launch", "swarm")

# launch's rooms → the rooms each may import (its own always): scenarios, then the experiments
# that judge them, then the run machinery; drawing (viz) and measuring (bench) sit on the run
# machinery and never the reverse; clients talk to a running world and need none of them
ROOMS = {
    "scenarios": (),
    "experiments": ("scenarios",),
    "clients": (),
    "run": ("scenarios", "experiments"),
    "viz": ("scenarios", "run", "clients"),
    "bench": ("scenarios", "experiments", "run", "viz"),
}
# launch/*.py: the top, free to import every room (cli_parser: the `swarm` command's options, apart
# from cli.py's commands so that each file holds one idea)
COMMANDS = ("cli", "cli_parser", "hosts")


def imported_modules(path):
    """Every absolute import in the file, at any depth (inside functions, classes, `if`s and
    `TYPE_CHECKING` blocks too), as (line, module)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module
        elif isinstance(node, ast.Call) and _dynamic_import(node):
            yield node.lineno, node.args[0].value


def _dynamic_import(node: ast.Call) -> bool:
    """`importlib.import_module("x")` or `__import__("x")` with a literal name."""
    f = node.func
    named = (isinstance(f, ast.Attribute) and f.attr == "import_module") or (
        isinstance(f, ast.Name) and f.id in ("__import__", "import_module")
    )
    return (
        named
        and bool(node.args)
        and isinstance(node.args[0], ast.Constant)
        and isinstance(node.args[0].value, str)
    )


def relative_imports(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    return [node.lineno for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.level]


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_across_the_boundary(package):
    offenders = []
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, package
    for path in files:
        for line, mod in imported_modules(path):
            if mod.split(".")[0] in FORBIDDEN[package]:
                offenders.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert offenders == []


def launch_room(module: str) -> str | None:
    """The room (or top-level command) of a `launch.…` module, None outside launch."""
    parts = module.split(".")
    return parts[1] if parts[0] == "launch" and len(parts) > 1 else None


def test_launch_is_rooms_and_commands_only():
    rooms = {p.name for p in (ROOT / "launch").iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    top = {p.stem for p in (ROOT / "launch").glob("*.py")} - {"__init__"}
    assert rooms == set(ROOMS)
    assert top == set(COMMANDS)


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_a_room_imports_only_the_rooms_below_it(room):
    offenders = []
    for path in sorted((ROOT / "launch" / room).rglob("*.py")):
        for line, mod in imported_modules(path):
            other = launch_room(mod)
            if other is not None and other != room and other not in ROOMS[room]:
                offenders.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):  # `from launch import X`: X is the room
            if isinstance(node, ast.ImportFrom) and node.module == "launch" and node.level == 0:
                for a in node.names:
                    if a.name != room and a.name not in ROOMS[room]:
                        offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} imports launch.{a.name}")
    assert offenders == []


def test_the_room_check_sees_an_upward_import(tmp_path):
    """The check itself: run importing viz is caught, viz importing run is not."""
    p = tmp_path / "m.py"
    p.write_text("def f():\n    from launch.viz.render import render\nimport launch.run.plan\n")
    assert sorted(launch_room(m) for _, m in imported_modules(p)) == ["run", "viz"]
    assert "viz" not in ROOMS["run"] and "run" in ROOMS["viz"]


@pytest.mark.parametrize("package", SIDES)
def test_no_relative_imports_hide_the_boundary(package):
    offenders = [
        f"{p.relative_to(ROOT)}:{line}"
        for p in sorted((ROOT / package).rglob("*.py"))
        for line in relative_imports(p)
    ]
    assert offenders == []


def test_the_walk_sees_lazy_imports(tmp_path):
    """The check itself: an import inside a function, a method or a TYPE_CHECKING block counts."""
    p = tmp_path / "m.py"
    p.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import launch.cli\n"
        "def f():\n    from agents.agent import Agent\n"
        "class C:\n    def g(self):\n        import physics_server.world as w\n"
        "def h():\n    import importlib\n    importlib.import_module('launch.run.plan')\n"
    )
    assert sorted(m for _, m in imported_modules(p)) == [
        "agents.agent",
        "importlib",
        "launch.cli",
        "launch.run.plan",
        "physics_server.world",
        "typing",
    ]


def test_the_cli_is_gone_from_swarm():
    assert not (ROOT / "swarm" / "cli.py").exists()
    assert (ROOT / "launch" / "cli.py").is_file()


def test_cli_imports_sides_only_inside_functions():
    """launch/cli.py dispatches to every side, lazily, inside its command functions (so
    `swarm leader` starts fast)."""
    tree = ast.parse((ROOT / "launch" / "cli.py").read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
    names += [n.module for n in top if isinstance(n, ast.ImportFrom) and n.module]
    assert not [m for m in names if m.split(".")[0] in ("agents", "physics_server", "launch")]


def fresh_interpreter(code: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        stdin=subprocess.DEVNULL,
    )


@pytest.mark.parametrize(
    "entry,forbidden",
    [
        ("agents", ("physics_server", "launch")),
        ("agents.process", ("physics_server", "launch")),
        ("physics_server", ("agents", "launch")),
        ("agents.agent", ("physics_server", "launch")),
        ("physics_server.server", ("agents", "launch")),
        ("physics_server.simulation", ("agents", "launch")),
        ("swarm.transport", ("agents", "physics_server", "launch")),
        ("swarm.errors", ("agents", "physics_server", "launch")),
    ],
)
def test_process_entry_points_load_only_their_side(entry, forbidden):
    code = (
        f"import sys, {entry}; "
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {forbidden!r}); "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = fresh_interpreter(code)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("module", ["agents", "physics_server"])
def test_the_packages_main_is_not_run_on_import(module):
    """`python -m agents` and `python -m physics_server` run their process; importing the
    package (as `import agents.process` does) must not."""
    r = fresh_interpreter(f"import {module}; print('imported')")
    assert r.returncode == 0 and r.stdout.strip() == "imported", r.stdout + r.stderr


def test_importing_the_transport_leaves_the_zenoh_runtime_alone():
    env = {k: v for k, v in os.environ.items() if k not in ("ZENOH_RUNTIME", "SWARM_ROUTER_RUNTIME")}
    code = (
        "import os, swarm.transport, agents.process, physics_server.server, launch.cli; "
        "print(os.environ.get('ZENOH_RUNTIME', 'unset'))"
    )
    r = fresh_interpreter(code, env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "unset"
    # the entry points select it, before their first session
    code = (
        "import os, swarm.transport as t; t.use_endpoint_runtime(); "
        "print(os.environ['ZENOH_RUNTIME'] == t.ENDPOINT_RUNTIME)"
    )
    assert fresh_interpreter(code, env).stdout.strip() == "True"


def module_graph() -> dict[str, set[str]]:
    """Every project module → the project modules it imports, at any depth (lazily too)."""
    paths = {}
    for side in SIDES:
        for p in (ROOT / side).rglob("*.py"):
            parts = p.relative_to(ROOT).with_suffix("").parts
            paths[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    graph = {}
    for mod, p in paths.items():
        names = {m for _, m in imported_modules(p)}
        tree = ast.parse(p.read_text())
        names |= {  # `from pkg import module`
            f"{n.module}.{a.name}"
            for n in ast.walk(tree)
            if isinstance(n, ast.ImportFrom) and n.module
            for a in n.names
        }
        graph[mod] = {m for m in names if m in paths and m != mod}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = [stack.pop()]
            while comp[-1] != v:
                comp.append(stack.pop())
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_module_imports_itself_back_through_others():
    assert circles(module_graph()) == []
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]  # the check itself
