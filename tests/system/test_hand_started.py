"""A piece started by hand with nobody at its endpoint waits visibly, for a bounded time, and
ends in one line that names the endpoint (swarm/session_wait.py, issue 27): the agent, the
leader, the operator, the view and the server as a client of a separate router."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import NamedTuple

import pytest
from conftest import ROOT, free_port

TIMEOUT_S = 3.0


class Piece(NamedTuple):
    who: str  # how its lines begin
    peer: str  # what it waits for
    module: str  # what it imports before its first attempt (for the start-up baseline)


PIECES = {
    "agent": Piece("swarm-agent 0", "the server", "agents.process"),
    "leader": Piece("swarm leader", "the server", "launch.clients.leader"),
    "robot": Piece("swarm robot", "the server", "launch.clients.operator"),
    "view": Piece("swarm view", "the server", "launch.viz.view"),
    "server": Piece("swarm-server", "the router", "physics_server.server"),
}


def command(
    piece: str, endpoint: str, tmp: Path, timeout_s: float = TIMEOUT_S
) -> tuple[list[str], dict[str, str], Path | None]:
    """The piece's command to `endpoint` with a wait of `timeout_s`, the environment it needs,
    and its credential file."""
    t = f"{timeout_s:g}"
    if piece == "agent":
        return ["agent", "--id", "0", "--connect", endpoint, "--set", f"agent.start_timeout_s={t}"], {}, None
    if piece == "leader":
        return ["leader", "push", "--force", "1", "0", "0", "--connect", endpoint, "--wait", t], {}, None
    if piece == "robot":
        return ["robot", "reset", "0", "--connect", endpoint, "--wait", t], {}, None
    if piece == "view":  # a display is named; the wait comes before any window opens
        return ["view", "--connect", endpoint, "--wait", t], {"DISPLAY": ":2718"}, None
    from swarm.acl import write_configs

    conf = write_configs(tmp / "zenoh", "default", 1, endpoint)["server"]  # a client of a router there
    return ["server", "hold", "--zenoh-config", str(conf), "--set", f"server.ready_timeout_s={t}"], {}, conf


def start(cmd: list[str], env: dict[str, str]) -> tuple[subprocess.Popen, list[tuple[float, str]]]:
    """`swarm CMD`; its output lines with their times (s after the start), read as they come."""
    import os

    t0 = time.monotonic()
    p = subprocess.Popen(
        [sys.executable, "-m", "launch.cli", *cmd],
        cwd=ROOT,
        env=os.environ | env,
        stderr=subprocess.STDOUT,
        stdout=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    lines: list[tuple[float, str]] = []

    def read() -> None:
        assert p.stdout is not None
        for line in p.stdout:
            lines.append((time.monotonic() - t0, line.rstrip("\n")))

    threading.Thread(target=read, daemon=True).start()
    return p, lines


def import_time(module: str) -> float:
    """Wall seconds for a fresh interpreter to import `module`: the piece's start-up before its
    first attempt, measured in the same test (the machine is shared and noisy)."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", f"import {module}"], cwd=ROOT, check=True)
    return time.monotonic() - t0


# the agent and the leader in the default run; the others (the same wait, their own lines) slow
DEFAULT = ("agent", "leader")
EACH = [p if p in DEFAULT else pytest.param(p, marks=pytest.mark.slow) for p in PIECES]


@pytest.mark.parametrize("piece", EACH)
def test_a_piece_with_nobody_there_says_so_at_once_and_ends_at_its_timeout(piece, started, tmp_path):
    who, peer, module = PIECES[piece]
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    cmd, env, conf = command(piece, endpoint, tmp_path)
    baseline = import_time(module)
    p, lines = start(cmd, env)
    started.procs.append(p)
    assert p.wait(30) == 1
    time.sleep(0.2)  # the reader's last line
    text = [ln for _, ln in lines]
    waiting = [(t, ln) for t, ln in lines if "waiting for" in ln]
    assert waiting, text
    t_wait, line = waiting[0]
    assert line == f"{who}: waiting for {peer} at {endpoint} … (up to {TIMEOUT_S:g} s; Ctrl-C to stop)"
    # within 1 s of its start-up (the same imports, timed in a fresh interpreter just before)
    assert t_wait <= baseline + 1.0, (t_wait, baseline)
    t_end, end = lines[-1]
    credentials = f", and the credentials in {conf}" if conf is not None else ""
    assert end == (
        f"{who}: error: nobody answered at {endpoint} within {TIMEOUT_S:g} s; check that {peer} is "
        f"running, its address and port{credentials}"
    ), text
    # the timeout runs from the first attempt, 0.2 s before the waiting line
    assert TIMEOUT_S - 1.0 <= t_end - t_wait <= TIMEOUT_S + 1.0, lines
    joined = "\n".join(text)
    assert ".rs:" not in joined and "Traceback" not in joined and "ZError" not in joined
    print(
        f"{piece}: waiting line {t_wait:.2f} s after the start (imports {baseline:.2f} s), "
        f"exit {t_end - t_wait:.2f} s later"
    )


@pytest.mark.parametrize("piece", EACH)
def test_ctrl_c_while_waiting_ends_at_once(piece, started, tmp_path):
    cmd, env, _ = command(piece, f"tcp/127.0.0.1:{free_port()}", tmp_path, timeout_s=30)
    p, lines = start(cmd, env)
    started.procs.append(p)
    deadline = time.monotonic() + 30
    while not any("waiting for" in ln for _, ln in lines) and time.monotonic() < deadline:
        time.sleep(0.05)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    assert p.wait(5) == 130
    took = time.monotonic() - t0
    time.sleep(0.2)
    assert lines[-1][1] == "swarm: interrupted", lines
    print(f"{piece}: Ctrl-C while waiting ended it in {took:.2f} s")
    assert took < 2.0  # within an attempt (0.5 s) and the interpreter's exit
