"""The README's failure table, the rows that need no running world (issue 27): each situation
as a new user meets it, its exact line, its exit code, and no internals (a Rust source path, a
Python exception's class, a traceback) anywhere in what the user sees."""

from __future__ import annotations

import os
import re
import socket
import subprocess

import pytest
from conftest import free_port, says, swarm_env


def test_out_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    says(
        swarm_env("run", "hold", "--robots", "1", "--duration", "0.2", "--out", str(f)),
        2,
        re.escape(f"swarm: error: --out {f} is a file, not a folder: name a folder (it is made if missing)"),
    )
    says(
        swarm_env("launch", "hold", "--robots", "1", "--out", str(f / "sub")),
        2,
        re.escape(f"swarm: error: --out {f / 'sub'} is inside {f}, a file, not a folder: ")
        + r"name a folder \(it is made if missing\)",
    )
    assert f.read_text() == "x"  # the file is left as it was


@pytest.fixture
def unwritable(tmp_path):
    """A folder this process cannot write: a read-only tmpfs as root (root writes anywhere
    else), a folder without write permission otherwise."""
    where = tmp_path / "ro"
    where.mkdir()
    if os.geteuid() == 0:
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(where)], capture_output=True
        )
        if r.returncode != 0:
            pytest.skip(f"cannot mount a read-only tmpfs here: {r.stderr.decode().strip()}")
        try:
            yield where, "read-only file system"
        finally:
            subprocess.run(["umount", "-l", str(where)], capture_output=True)
    else:
        where.chmod(0o500)
        try:
            yield where, "permission denied"
        finally:
            where.chmod(0o700)


def test_out_not_writable(unwritable):
    where, why = unwritable
    out = where / "run"
    says(
        swarm_env("run", "hold", "--robots", "1", "--duration", "0.2", "--out", str(out)),
        2,
        re.escape(f"swarm: error: cannot write the run folder {out}: {why}; name another with --out"),
    )


def test_a_corrupt_config_json(tmp_path):
    cut = tmp_path / "config.json"
    cut.write_text('{"server": {"mode": "lock')  # a config.json cut short
    says(
        swarm_env("server", "--config", str(cut)),
        2,
        re.escape(f"swarm: error: config {cut} is not valid JSON at line 1, column ")
        + r"\d+ \(cut short\?\)",
    )
    empty = tmp_path / "empty.json"
    empty.write_text("")
    says(swarm_env("server", "--config", str(empty)), 2, re.escape(f"swarm: error: config {empty} is empty"))
    says(
        swarm_env("server", "--config", str(tmp_path / "none.json")),
        2,
        re.escape(f"swarm: error: config {tmp_path / 'none.json'} not found"),
    )


def test_a_corrupt_scenario_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[server\nmode = 'realtime'\n")
    says(
        swarm_env("run", str(bad), "--duration", "0.2", "--out", str(tmp_path / "r")),
        2,
        re.escape(f"swarm: error: {bad} is not valid TOML: expected ']' at the end of a table declaration ")
        + r"\(at line 1, column \d+\)",
    )
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[server]\nmode = 3\n")
    says(
        swarm_env("run", str(wrong), "--duration", "0.2", "--out", str(tmp_path / "r")),
        2,
        r"swarm: error: server\.mode: .*3.*",
    )


def test_a_missing_or_corrupt_credentials_file(tmp_path):
    none = tmp_path / "leader.json5"
    says(
        swarm_env("leader", "push", "--force", "1", "0", "0", "--zenoh-config", str(none)),
        2,
        re.escape(f"swarm: error: the Zenoh config {none} not found"),
    )
    garbage = tmp_path / "garbage.json5"
    garbage.write_text("{ mode: 'client', connect: { endpoints: [")
    for cmd in (["leader", "release"], ["robot", "reset", "0"], ["agent", "--id", "0"]):
        says(
            swarm_env(*cmd, "--zenoh-config", str(garbage)),
            2,
            re.escape(
                f"swarm: error: cannot read the Zenoh config {garbage}: it is not a Zenoh config at line "
            )
            + r"\d+, column \d+",
        )


@pytest.fixture
def taken_port():
    """A port something else listens on."""
    s = socket.socket()
    s.bind(("127.0.0.1", free_port()))
    s.listen()
    try:
        yield s.getsockname()[1]
    finally:
        s.close()


def test_a_port_in_use(taken_port, tmp_path):
    p = taken_port
    says(
        swarm_env("launch", "hold", "--robots", "1", "--port", str(p), "--out", str(tmp_path / "w")),
        2,
        re.escape(
            f"swarm: error: --port {p}: the port is in use on 127.0.0.1 (another world or program holds it); "
            "name another, or leave --port out for a free one"
        ),
    )
    says(
        swarm_env("server", "hold", "--robots", "1", "--listen", f"tcp/127.0.0.1:{p}"),
        2,
        re.escape(
            f"swarm: error: cannot listen on tcp/127.0.0.1:{p}: the port is in use (another world or program "
            "holds it); choose another port"
        ),
    )


def test_no_display_for_view():
    says(
        swarm_env("view", "--connect", "tcp/127.0.0.1:1", env={"DISPLAY": None, "WAYLAND_DISPLAY": None}),
        2,
        re.escape(
            "swarm: error: swarm view needs a display (DISPLAY is not set); on a headless machine run it "
            "under xvfb-run, or watch with swarm launch --foxglove, or render a run with swarm render"
        ),
    )


def test_no_gl_for_render(recorded):
    """No headless OpenGL: EGL finds no vendor library (as on a machine without libegl-mesa),
    and a display backend with no display."""
    hint = re.escape(
        "install libegl1 and libgl1-mesa-dri (Debian/Ubuntu) for EGL, or libosmesa6 for OSMesa "
        "(then MUJOCO_GL=osmesa)"
    )
    no_egl = {"__EGL_VENDOR_LIBRARY_DIRS": "/nonexistent", "MUJOCO_GL": "egl"}
    says(
        swarm_env("render", str(recorded), "--out", str(recorded / "a.mp4"), env=no_egl),
        2,
        r"swarm: error: no headless OpenGL: MUJOCO_GL=egl failed \([^)]*\): " + hint,
    )
    glfw = {"MUJOCO_GL": "glfw", "DISPLAY": None, "WAYLAND_DISPLAY": None}
    says(
        swarm_env("render", str(recorded), "--out", str(recorded / "b.mp4"), env=glfw),
        2,
        re.escape(
            "swarm: error: MUJOCO_GL=glfw (or glx) needs a display, and DISPLAY is not set: unset MUJOCO_GL "
            "to render headless through EGL or OSMesa"
        ),
    )
    assert not (recorded / "a.mp4").exists() and not (recorded / "b.mp4").exists()
