"""The GL backend's choice: a backend already loaded, MUJOCO_GL, else EGL then OSMesa probed in
children, and one line naming what to install when none works. The probe itself runs a child
interpreter: it is tested in tests/system/test_render.py."""

from __future__ import annotations

import os

import pytest

from launch.viz import gl_backend as gl
from swarm.errors import UsageError


@pytest.fixture
def no_backend_loaded(monkeypatch):
    """A process where no backend module was imported yet, with a scratch environment."""
    monkeypatch.setattr(gl, "_loaded_backend", lambda: None)
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    monkeypatch.setattr(gl.os, "environ", env)
    return env


def test_backend_probed_in_order_egl_then_osmesa(no_backend_loaded):
    tried = []

    def probe(b):
        tried.append(b)
        return "no EGL device" if b == "egl" else None

    assert gl.choose_backend(probe) == "osmesa" and tried == ["egl", "osmesa"]
    assert no_backend_loaded["MUJOCO_GL"] == "osmesa"  # what children of this process will use


def test_backend_from_mujoco_gl_without_probing(no_backend_loaded):
    def probe(b):
        raise AssertionError("MUJOCO_GL set: nothing to probe")

    for value, backend in [("egl", "egl"), (" OSMesa ", "osmesa"), ("glfw", "glfw"), ("glx", "glfw")]:
        no_backend_loaded["MUJOCO_GL"] = value
        assert gl.choose_backend(probe) == backend
    no_backend_loaded["MUJOCO_GL"] = "wgl"
    with pytest.raises(UsageError, match="MUJOCO_GL=wgl"):
        gl.choose_backend(probe)


def test_no_backend_is_one_line_naming_what_to_install(no_backend_loaded):
    with pytest.raises(gl.NoHeadlessGL) as info:
        gl.choose_backend(lambda b: f"{b} is missing\n" * 3)
    text = str(info.value)
    assert isinstance(info.value, UsageError)  # exit 2 through the CLI
    assert "tried egl" in text and "osmesa" in text and "libegl1" in text and "libosmesa6" in text
    assert "\n" not in text


def test_a_backend_already_loaded_wins(monkeypatch):
    monkeypatch.setitem(gl.sys.modules, "mujoco.osmesa", object())
    monkeypatch.delitem(gl.sys.modules, "mujoco.egl", raising=False)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    assert gl.choose_backend(lambda b: "never called") == "osmesa"


def test_a_probe_line_in_words():
    assert gl.in_words("ImportError: Cannot initialize a EGL device display.") == (
        "Cannot initialize a EGL device display."
    )
    assert gl.in_words("AttributeError: 'GLContext' object has no attribute '_context'") == (
        "its library could not be loaded"
    )
    assert gl.one_line("x" * 10 + ". " + "y" * 200) == "x" * 10 + "."
