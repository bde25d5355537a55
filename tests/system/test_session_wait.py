"""swarm/session_wait.py and the transport with real Zenoh sessions on loopback: a taken port
told in one line, a listener that refuses told from nobody there, and Ctrl-C during a wait."""

from __future__ import annotations

import socket

import pytest

from swarm import session_wait, transport


def test_a_taken_port_is_one_line():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(transport.PortInUse) as info:
            transport.open_session(listen=[f"tcp/127.0.0.1:{port}"])
    assert str(info.value) == (
        f"cannot listen on tcp/127.0.0.1:{port}: the port is in use (another world or program holds it); "
        "choose another port"
    )


def test_a_listener_that_is_not_zenoh_refuses_at_once_and_names_the_credential(tmp_path):
    """A plain TCP listener accepts and never answers Zenoh's handshake: two attempts, then one
    line naming the role's credential to give (no wait to the timeout)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(8)
        port = s.getsockname()[1]
        with pytest.raises(session_wait.SessionRefused) as info:
            session_wait.open_waiting(
                [f"tcp/127.0.0.1:{port}"],
                who="swarm leader",
                timeout_s=30,
                role="leader",
            )
    err = info.value
    assert err.prog == "swarm leader"
    assert str(err) == (
        f"the server at tcp/127.0.0.1:{port} refused the session: if its access control is on (the "
        "default), give --zenoh-config DIR/zenoh/leader.json5"
    )


def test_a_stop_request_ends_the_wait():
    with pytest.raises(KeyboardInterrupt):
        session_wait.open_waiting(["tcp/127.0.0.1:1"], who="x", timeout_s=30, stop=lambda: True)
