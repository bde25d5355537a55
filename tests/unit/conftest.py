"""Unit tests run in this process only: starting a process or opening a Zenoh session fails."""

from __future__ import annotations

import subprocess

import mujoco  # noqa: F401  (importing it runs glfw's version check in a child: do it here, once)
import pytest
import zenoh


class ProcessInUnitTest(AssertionError):
    """A unit test tried to start a process or open a session (it belongs in tests/system)."""


def _refuse(what: str):
    def refuse(*args, **kwargs):
        raise ProcessInUnitTest(f"unit tests may not {what}; move the test to tests/system")

    return refuse


@pytest.fixture(autouse=True)
def in_process_only(monkeypatch):
    monkeypatch.setattr(subprocess.Popen, "__init__", _refuse("start a process"))
    monkeypatch.setattr(zenoh, "open", _refuse("open a Zenoh session"))
