"""One run per folder: the lock, and what a new run clears of an old one's files."""

from __future__ import annotations

import os

import pytest

from launch.run.run_folder import FolderInUse, RunFolder, clear_outputs
from swarm.errors import UsageError


def test_a_held_folder_refuses_a_second_holder_naming_the_first(tmp_path):
    with RunFolder(tmp_path / "run"):
        assert (tmp_path / "run" / ".lock").read_text().strip() == str(os.getpid())
        with pytest.raises(FolderInUse) as e:
            RunFolder(tmp_path / "run").acquire()  # a second descriptor: as another process would
        pid = os.getpid()
        assert (
            str(e.value)
            == f"run folder {tmp_path / 'run'} is in use by pid {pid}; wait for it, or choose another --out"
        )
    with RunFolder(tmp_path / "run"):  # released: free again (a stale .lock file blocks nothing)
        pass


def test_a_folder_that_cannot_be_created_is_one_line(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(UsageError, match=r"is inside .*file, a file, not a folder"):
        RunFolder(tmp_path / "file" / "run").acquire()
    with pytest.raises(UsageError, match=r"--out .*file is a file, not a folder"):
        RunFolder(tmp_path / "file").acquire()


def test_clear_outputs_removes_only_what_runs_write(tmp_path):
    keep = ["notes.txt", "other.png", "data/x.csv"]
    gone = [
        "record.mcap",
        "summary.json",
        "server.json",
        "fig5.png",
        "fig5.mp4",
        "agents/a.json",
        "v1/record.mcap",
    ]
    for name in keep + gone:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x")
    clear_outputs(tmp_path, "fig5", ("v1",))
    assert all((tmp_path / n).exists() for n in keep)
    assert not any((tmp_path / n).exists() for n in gone)
