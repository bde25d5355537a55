"""`swarm launch --foxglove [PORT]`: a bad port is one line and exit 2 before anything starts (in
this process: starting one would fail the test, tests/unit/conftest.py)."""

from __future__ import annotations

import socket

import pytest

from launch.cli import main
from launch.cli_parser import parser


def run_main(capsys, *argv: str) -> tuple[int, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's own exits
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


def test_without_a_port_it_takes_the_default_or_a_free_one():
    assert parser().parse_args(["launch", "hold", "--foxglove"]).foxglove is ...
    assert parser().parse_args(["launch", "--foxglove", "9000"]).foxglove == 9000
    assert parser().parse_args(["launch"]).foxglove is None


@pytest.mark.parametrize("port", ["0", "65536", "-3"])
def test_a_port_out_of_range_is_one_line_and_exit_2(capsys, tmp_path, port):
    out = tmp_path / "run"
    code, err = run_main(capsys, "launch", "--foxglove", port, "--out", str(out))
    assert (
        code == 2
        and err.strip() == f"swarm: error: --foxglove must be a port between 1 and 65535, got {port}"
    )
    assert not out.exists()


def test_a_port_in_use_or_the_worlds_own_is_one_line_and_exit_2(capsys, tmp_path):
    out = tmp_path / "run"
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        code, err = run_main(capsys, "launch", "--foxglove", str(port), "--out", str(out))
    assert code == 2 and err.strip().splitlines() == [
        f"swarm: error: --foxglove: port {port} is in use; name another, or give --foxglove alone"
    ]
    code, err = run_main(capsys, "launch", "--port", "9100", "--foxglove", "9100", "--out", str(out))
    assert (
        code == 2
        and err.strip() == "swarm: error: --foxglove 9100 is the world's --port too; give each its own"
    )
    assert not out.exists()


def test_a_word_for_the_port_is_one_line(capsys):
    code, err = run_main(capsys, "launch", "--foxglove", "team")  # the scenario goes first
    assert code == 2 and err.strip() == "swarm: error: argument --foxglove: invalid int value: 'team'"


def test_without_a_port_the_default_unless_it_is_taken(monkeypatch, tmp_path, capsys):
    """cmd_launch's choice, with the world itself left out (it would start processes)."""
    import launch.run.live
    from swarm import transport

    chosen = []
    monkeypatch.setattr(launch.run.live, "launch_live", lambda *a, **kw: chosen.append(kw["foxglove"]) or 0)
    for taken in (set(), {launch.run.live.FOXGLOVE_PORT}):
        monkeypatch.setattr(
            transport, "port_is_free", lambda port, host="127.0.0.1", taken=taken: port not in taken
        )
        code, _ = run_main(
            capsys, "launch", "hold", "--foxglove", "--port", "9100", "--out", str(tmp_path / "r")
        )
        assert code == 0
    assert chosen[0] == launch.run.live.FOXGLOVE_PORT == 8765
    assert chosen[1] != 8765 and 1 <= chosen[1] <= 65535
    monkeypatch.setattr(transport, "port_is_free", lambda port, host="127.0.0.1": True)
    code, _ = run_main(capsys, "launch", "hold", "--foxglove", "--port", "8765", "--out", str(tmp_path / "r"))
    assert code == 0 and chosen[2] != 8765  # the world's own port is taken for this
