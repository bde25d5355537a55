"""launch/run/processes.py: how a child's end is told, in words."""

from __future__ import annotations

import signal

from launch.run.processes import exit_words


def test_exit_codes_in_words():
    assert exit_words(0) == "exited with code 0"
    assert exit_words(3) == "exited with code 3"
    assert exit_words(-signal.SIGKILL) == "was killed (signal 9, SIGKILL)"
    assert exit_words(-signal.SIGTERM) == "was stopped (signal 15, SIGTERM)"
    assert exit_words(None) == "is still running"
