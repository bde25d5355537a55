"""The README's failure table, the rows that need a running world (issue 27): a wrong or
missing credential for each piece, and the server gone mid-run, seen by `swarm launch` and by a
hand-started agent. Each with its exact line, its exit code, the robots' state and what was kept."""

from __future__ import annotations

import os
import re
import signal
from pathlib import Path

import pytest
from conftest import Started, free_port, read_pids, says, swarm_env, wait_dead, wait_for
from mcap.reader import make_reader

from launch.run.record import read_record


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """`swarm launch hold` with one robot, access control on (the default)."""
    out = tmp_path_factory.mktemp("world")
    port = free_port()
    s = Started()
    p = s.swarm("launch", "hold", "--robots", "1", "--port", str(port), "--out", str(out), out=out)
    try:
        wait_for(lambda: any("running on" in ln for ln in p.lines) or p.poll() is not None, 180, "the world")
        assert p.poll() is None, "".join(p.lines)
        yield out, port, p
    finally:
        s.cleanup()


def wrong_password(path: Path, to: Path) -> Path:
    """`path`, a run's credential, with its password changed."""
    text = path.read_text()
    changed = re.sub(r'("password":\s*")[^"]*(")', r"\1not-the-password\2", text)
    assert changed != text
    to.write_text(changed)
    return to


ROLE_OF = {"leader": "leader", "robot": "operator", "view": "monitor", "agent": "robot0"}
PIECE_CMD = {
    "leader": (["leader", "push", "--force", "1", "0", "0", "--duration", "0.5"], "swarm leader"),
    "robot": (["robot", "reset", "0"], "swarm robot"),
    "view": (["view", "--watch"], "swarm view"),
    "agent": (["agent", "--id", "0"], "swarm-agent 0"),
}


@pytest.mark.slow  # one shared world for the credential rows (the default run keeps the kills)
@pytest.mark.parametrize("piece", list(PIECE_CMD))
def test_a_wrong_credential_is_refused_at_once_naming_the_file(world, piece, tmp_path):
    out, port, launch = world
    bad = wrong_password(out / "zenoh" / f"{ROLE_OF[piece]}.json5", tmp_path / "bad.json5")
    cmd, who = PIECE_CMD[piece]
    says(
        swarm_env(*cmd, "--zenoh-config", str(bad), env={"DISPLAY": ":2718"}),
        1,
        re.escape(
            f"{who}: error: the server at tcp/127.0.0.1:{port} refused the session: check the credentials "
            f"in {bad} (the right run's, the right role's)"
        ),
    )
    assert launch.poll() is None, "".join(launch.lines)  # the world goes on, untouched


@pytest.mark.slow  # one shared world for the credential rows (the default run keeps the kills)
@pytest.mark.parametrize("piece", ["leader", "robot"])
def test_no_credential_to_an_access_controlled_world_names_the_one_to_give(world, piece, tmp_path):
    out, port, launch = world
    cmd, who = PIECE_CMD[piece]
    role = ROLE_OF[piece]
    says(
        swarm_env(*cmd, "--connect", f"tcp/127.0.0.1:{port}", cwd=tmp_path),
        1,
        re.escape(
            f"{who}: error: the server at tcp/127.0.0.1:{port} refused the session: if its access control is "
            f"on (the default), give --zenoh-config DIR/zenoh/{role}.json5"
        ),
    )
    assert launch.poll() is None


@pytest.mark.slow  # one shared world for the credential rows (the default run keeps the kills)
def test_the_right_credential_still_works(world):
    out, _, _ = world
    r = swarm_env("robot", "reset", "0", "--zenoh-config", str(out / "zenoh" / "operator.json5"))
    assert r[0] == 0 and r[1][-1] == f"swarm: robot 0 reset sent to {out / 'zenoh' / 'operator.json5'}", r


def test_the_server_killed_under_swarm_launch(tmp_path, started):
    """The launcher says the server was killed, stops the agents, and rewrites the record whole
    (the cut-short original kept), so `mcap`'s documented reader opens it."""
    out = tmp_path / "w"
    p = started.swarm(
        "launch", "hold", "--robots", "1", "--port", str(free_port()), "--out", str(out), out=out
    )
    wait_for(lambda: any("running on" in ln for ln in p.lines) or p.poll() is not None, 180, "the world")
    pids = read_pids(out)
    wait_for(lambda: (out / "record.mcap").stat().st_size > 200_000, 120, "some record")
    os.kill(pids["server"], signal.SIGKILL)
    assert p.wait(60) == 1, "".join(p.lines)
    lines = [ln.split("\r")[-1].replace("\x1b[K", "") for ln in "".join(p.lines).splitlines()]
    lines = [ln for ln in lines if ln.strip()]
    server = pids["server"]
    assert re.fullmatch(
        re.escape(f"swarm: error: the physics server (pid {server}) was killed (signal 9, SIGKILL): ") + ".+",
        lines[-1],
    ), lines
    assert re.fullmatch(
        re.escape(f"swarm: {out}/record.mcap was cut short (")
        + r"[^)]+\): rewritten whole with \d+ messages up to t=[\d.]+ s; the original is kept as "
        + re.escape(f"{out}/record.cut.mcap"),
        lines[-2],
    ), lines
    assert wait_dead(list(pids.values())) == []  # every robot's agent stopped with it
    with open(out / "record.mcap", "rb") as f:
        n = sum(1 for _ in make_reader(f).iter_messages())
    assert n > 100 and read_record(out / "record.cut.mcap").counts == read_record(out).counts


def test_the_server_killed_under_a_hand_started_agent(tmp_path, started):
    """An agent whose server vanishes says so in one line and exits 1 (it actuates nothing more)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = started.swarm("server", "hold", "--robots", "1", "--listen", endpoint)
    wait_for(lambda: any("listening" in ln for ln in server.lines) or server.poll() is not None, 60, "server")
    agent = started.swarm("agent", "--id", "0", "--connect", endpoint)
    wait_for(lambda: any("up, share" in ln for ln in agent.lines) or agent.poll() is not None, 120, "agent")
    wait_for(lambda: any("ready" in ln for ln in server.lines), 60, "the server's ready line")
    server.send_signal(signal.SIGKILL)
    assert agent.wait(30) == 1, "".join(agent.lines)
    last = agent.lines[-1].rstrip("\n")
    assert re.fullmatch(
        r"swarm-agent 0: (the server no longer listens for this robot|no sensor message for 2 s); "
        r"the server is gone\. Exiting",
        last,
    ), agent.lines
