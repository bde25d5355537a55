"""launch/run/processes.py's Child with a real process: why it ended, in its own words."""

from __future__ import annotations

import os

from launch.run.processes import Child


def test_a_childs_reason_is_its_last_error_line(tmp_path):
    (tmp_path / "fake_piece.py").write_text(
        "import sys\nprint('up')\nprint('swarm-server: error: cannot listen: taken')\n"
        "print('bye')\nsys.exit(1)\n"
    )
    env = os.environ | {"PYTHONPATH": str(tmp_path)}
    c = Child("server", [], tmp_path / "log", env=env, module="fake_piece")
    assert c.proc.wait(30) == 1
    c.stop()
    assert c.reason() == "cannot listen: taken"
    assert c.ended() == "exited with code 1"
    (tmp_path / "quiet.py").write_text("print('only this')\n")
    q = Child("agent0", [], tmp_path / "log2", env=env, module="quiet")
    q.proc.wait(30)
    q.stop()
    assert q.reason() == "its last line: only this"
