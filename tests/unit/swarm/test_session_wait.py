"""swarm/session_wait.py and the transport's one-line faults, without a server: the Rust
locations taken out, a config file's faults, a taken port, and the listener probe that tells a
refused session from nobody there."""

from __future__ import annotations

import socket

import pytest

from swarm import session_wait, transport
from swarm.errors import UsageError


def test_plain_takes_out_rust_locations():
    raw = (
        "Can not create a new TCP listener bound to tcp/127.0.0.1:7447: [127.0.0.1:7447: Address already in "
        "use (os error 98) at /root/.cargo/git/checkouts/zenoh-9c/cc8/io/zenoh-link-commons/src/tcp.rs:61.] "
        "at /root/.cargo/git/checkouts/zenoh-9c/cc8/io/zenoh-links/zenoh-link-tcp/src/unicast.rs:338."
    )
    text = transport.plain(ValueError(raw))
    assert ".rs" not in text and "/root" not in text
    assert text.endswith("Address already in use (os error 98)]")


@pytest.mark.parametrize(
    "text,said",
    [
        ("{ mode: 'client', connect: {", r"it is not a Zenoh config at line \d+, column \d+$"),
        ('{"mode": "bogus"}', r"it is not a Zenoh config at line 1, column \d+$"),
        ("", r"it is empty$"),
    ],
)
def test_a_bad_zenoh_config_file_is_one_line(tmp_path, text, said):
    f = tmp_path / "c.json5"
    f.write_text(text)
    with pytest.raises(UsageError, match=rf"^cannot read the Zenoh config {f}: {said}"):
        transport.read_config_file(f)
    with pytest.raises(UsageError, match=r"^the Zenoh config .*none\.json5 not found$"):
        transport.read_config_file(tmp_path / "none.json5")


def test_the_probe_tells_a_listener_from_nobody():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert session_wait.listening([f"tcp/127.0.0.1:{port}"])
        assert session_wait.listening(["udp/127.0.0.1:9", f"tcp/127.0.0.1:{port}"])
    assert not session_wait.listening([f"tcp/127.0.0.1:{port}"])  # closed now
    assert not session_wait.listening(["udp/127.0.0.1:9", "unixsock-stream//tmp/x"])
