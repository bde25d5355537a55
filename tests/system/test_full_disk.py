"""A full disk mid-run is one clear failure (issue 27): the server brakes every robot and ends
the run naming the file and the reason, the launcher prints that line and exits 1, and the
record stays readable to its last complete chunk. On a 300 kB tmpfs (root only: skipped
otherwise, with the reason)."""

from __future__ import annotations

import os
import subprocess

import pytest
from conftest import read_pids, swarm, wait_dead

from launch.run.record import read_record

SIZE = "300k"  # the record reaches it about 2.5 s into the run


@pytest.fixture
def small_disk(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    where = tmp_path / "small"
    where.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={SIZE}", "tmpfs", str(where)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_a_full_disk_ends_the_run_in_one_clear_line(small_disk):
    out = small_disk / "run"
    r = swarm("run", "hold", "--robots", "1", "--duration", "8", "--out", str(out), "--quiet", timeout=180)
    text = r.stdout + r.stderr
    assert r.returncode == 1, text
    failed = [ln for ln in text.splitlines() if ln.startswith("  FAILED server:")]
    assert (
        failed
        and (f"cannot write {out}/record.mcap: no space left on device; every robot braked, the run ends")
        in failed[0]
    ), text
    for internal in ("Traceback", "FoxgloveError", "Errno", "Expecting value", "orchestrator.rs"):
        assert internal not in text, (internal, text)
    assert "the summary could not be written: the lines above are its essentials" in text
    rec = read_record(out)  # to its last complete chunk
    assert not rec.complete and 1.0 < rec.last_time_s < 8.0 and sum(rec.counts.values()) > 100
    assert not (out / "record.mcap.recovering").exists()
    assert wait_dead(read_pids(out).values()) == []
