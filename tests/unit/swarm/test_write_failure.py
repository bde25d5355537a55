"""One line for a file that could not be written (swarm/errors.py, `write_failure`)."""

from __future__ import annotations

import errno

from swarm import errors
from swarm.errors import write_failure


def test_an_os_error_says_why_in_words():
    exc = OSError(errno.ENOSPC, "No space left on device")
    assert (
        write_failure(exc, "/data/run/record.mcap")
        == "cannot write /data/run/record.mcap: no space left on device"
    )
    assert (
        write_failure(PermissionError(errno.EACCES, "Permission denied"), "x")
        == "cannot write x: permission denied"
    )


def test_a_wrapped_error_is_told_from_the_free_space(tmp_path, monkeypatch):
    path = tmp_path / "record.mcap"
    wrapped = RuntimeError("FoxgloveError: MCAP error: I/O error from writing")
    assert write_failure(wrapped, path) == f"cannot write {path}: the write failed"  # room enough here
    monkeypatch.setattr(errors, "FULL_BELOW", 1 << 62)  # as if this filesystem were full
    assert write_failure(wrapped, path) == f"cannot write {path}: no space left on device"
