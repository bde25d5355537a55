"""A piece started by hand with nobody at its endpoint waits visibly, for a bounded time, and
ends in one line that names the endpoint (swarm/session_wait.py, issue 27)."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

from conftest import ROOT, free_port

TIMEOUT_S = 3.0


def start_agent(port: int) -> tuple[subprocess.Popen, list[tuple[float, str]]]:
    """`swarm agent` to a port nobody listens on; its stderr lines with their times (s after
    the start), read as they come."""
    cmd = [sys.executable, "-m", "launch.cli", "agent", "--id", "0", "--connect", f"tcp/127.0.0.1:{port}",
           "--set", f"agent.start_timeout_s={TIMEOUT_S:g}"]  # fmt: skip
    t0 = time.monotonic()
    p = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    lines: list[tuple[float, str]] = []

    def read() -> None:
        assert p.stderr is not None
        for line in p.stderr:
            lines.append((time.monotonic() - t0, line.rstrip("\n")))

    threading.Thread(target=read, daemon=True).start()
    return p, lines


def test_an_agent_with_no_server_says_so_at_once_and_ends_at_its_timeout(started):
    port = free_port()
    p, lines = start_agent(port)
    started.procs.append(p)
    assert p.wait(30) == 1
    time.sleep(0.2)  # the reader's last line
    waiting = [(t, ln) for t, ln in lines if "waiting for the server" in ln]
    assert waiting and f"tcp/127.0.0.1:{port}" in waiting[0][1], lines
    t_wait = waiting[0][0]
    (t_end, end), *_ = [(t, ln) for t, ln in lines if "no server answered" in ln]
    # the timeout runs from the first attempt, 0.2 s before the line
    assert TIMEOUT_S - 1.0 <= t_end - t_wait <= TIMEOUT_S + 1.0, lines
    assert end == (
        f"swarm: error: swarm-agent 0: no server answered at tcp/127.0.0.1:{port} within "
        f"{TIMEOUT_S:g} s; check that the server is running, its address and port"
    )
    text = "\n".join(ln for _, ln in lines)
    assert "orchestrator.rs" not in text and "Traceback" not in text and "ZError" not in text
    print(
        f"hand-started agent: waiting line {t_wait:.2f} s after the start, exit {t_end - t_wait:.2f} s later"
    )


def test_ctrl_c_while_waiting_ends_at_once(started):
    p, lines = start_agent(free_port())
    started.procs.append(p)
    deadline = time.monotonic() + 20
    while not any("waiting for the server" in ln for _, ln in lines) and time.monotonic() < deadline:
        time.sleep(0.05)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    assert p.wait(5) == 130
    assert time.monotonic() - t0 < 1.5  # within an attempt (0.5 s) and the exit
    time.sleep(0.2)
    assert lines[-1][1] == "swarm: interrupted", lines
