"""The delaying relay (launch/bench/relay.py) over real sockets on loopback: a chunk reaches the
other side D ± J ms after it was sent (measured from outside the relay), what it forwards arrives
intact and in order, an end of stream is passed on after the bytes ahead of it, its cap bounds
what it holds, it refuses what is not loopback, `stop()` ends everything, and its command refuses
bad options in one line (tests/system/test_relay.py runs it as a process)."""

from __future__ import annotations

import hashlib
import socket
import struct
import threading
import time

import pytest
from conftest import free_port, wait_for

from launch.bench.relay import CHUNK_BYTES, Relay, main

D_MS, J_MS = 2.0, 1.0
EPS_MS = 0.01  # the clocks' own rounding: a hold is never shorter than D − J
SLACK_MS = 10.0  # scheduling on a shared machine, for the upper bounds only (loose)
STAMP = struct.Struct("<qd")  # a message's number and its send time (time.perf_counter(), s)


class Echo:
    """A TCP echo server on loopback, each connection in a thread of its own."""

    def __init__(self, rcvbuf: int | None = None, echo: bool = True):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:  # accepted sockets inherit it: a slow reader's small window
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.port = self.sock.getsockname()[1]
        self.echo, self.conns = echo, []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.echo:
                threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn):
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.fixture
def echo():
    e = Echo()
    yield e
    e.close()


def connect(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def recv_exactly(s: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        data = s.recv(n - len(out))
        assert data, f"the connection ended after {len(out)} of {n} bytes"
        out += data
    return out


class Sink:
    """A TCP server on loopback that reads one connection's STAMP messages and notes when each
    arrived: the time of the recv() that completed it (time.perf_counter(), s)."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.arrivals: list[tuple[int, float, float]] = []  # (number, sent, arrived)
        self.ended = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        conn, _ = self.sock.accept()
        with conn:
            buf = b""
            while data := conn.recv(65536):
                now = time.perf_counter()
                buf += data
                while len(buf) >= STAMP.size:
                    k, sent = STAMP.unpack_from(buf)
                    self.arrivals.append((k, sent, now))
                    buf = buf[STAMP.size :]
        self.ended.set()

    def close(self):
        self.sock.close()


def one_way_ms(d_ms: float, j_ms: float, count: int = 80, gap_s: float = 0.004) -> list[float]:
    """Send `count` stamped messages through a relay of D ± J ms to a Sink, `gap_s` apart (each
    its own chunk); each one's delay from its send to its arrival (ms), in the order received,
    after checking that they arrived in the order sent."""
    sink = Sink()
    try:
        with Relay(
            target_host="127.0.0.1", target_port=sink.port, delay_ms=d_ms, jitter_ms=j_ms, seed=7
        ) as r:
            with connect(r.port) as s:
                for k in range(count):
                    s.sendall(STAMP.pack(k, time.perf_counter()))
                    time.sleep(gap_s)
            assert sink.ended.wait(10), "the relay did not pass the end of the stream on"
    finally:
        sink.close()
    assert [k for k, _, _ in sink.arrivals] == list(range(count))
    return [1e3 * (arrived - sent) for _, sent, arrived in sink.arrivals]


def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


@pytest.mark.parametrize("d_ms, j_ms", [(1.0, 0.5), (2.0, 1.0)])
def test_a_chunk_reaches_the_other_side_d_plus_minus_j_ms_after_it_was_sent(d_ms, j_ms):
    """Measured outside the relay, from the sender's send() to the receiver's recv(): never
    sooner than D − J, mostly within D + J (plus this machine's scheduling), and spread by the
    jitter (a uniform hold over 2J has 1.6 J between its 10th and 90th percentiles)."""
    delays = one_way_ms(d_ms, j_ms)
    got = {q: round(percentile(delays, q), 3) for q in (0.1, 0.5, 0.9, 0.99)}
    assert min(delays) >= d_ms - j_ms - EPS_MS, got
    assert d_ms - j_ms <= got[0.5] <= d_ms + j_ms + SLACK_MS, got
    within = [d_ms - j_ms - EPS_MS <= x <= d_ms + j_ms + SLACK_MS for x in delays]
    assert sum(within) >= 0.9 * len(delays), got
    assert got[0.9] - got[0.1] >= j_ms, got


def test_chunks_sent_closer_than_the_jitter_keep_their_order():
    """200 messages 0.1 ms apart through 2 ± 1 ms: each draws its own hold, yet none overtakes
    one ahead of it (its release is never before the previous one's)."""
    sink = Sink()
    try:
        with Relay(target_host="127.0.0.1", target_port=sink.port, delay_ms=2, jitter_ms=1, seed=3) as r:
            with connect(r.port) as s:
                for k in range(200):
                    s.sendall(STAMP.pack(k, time.perf_counter()))
                    time.sleep(0.0001)
            assert sink.ended.wait(10)
            chunks = r.stats()["up"]["chunks"]
    finally:
        sink.close()
    assert [k for k, _, _ in sink.arrivals] == list(range(200))
    assert chunks >= 20  # many chunks, each with its own draw, were in flight at once
    assert min(1e3 * (a - t) for _, t, a in sink.arrivals) >= 1.0 - EPS_MS


def test_an_end_of_stream_follows_the_bytes_ahead_of_it(echo):
    """A client that sends and then half-closes still gets every byte of the answer, then the
    end (the echo server closes once it has read the end)."""
    msg = b"the last words " * 1000
    with Relay(target_host="127.0.0.1", target_port=echo.port, delay_ms=2, jitter_ms=1) as r:
        with connect(r.port) as s:
            s.sendall(msg)
            s.shutdown(socket.SHUT_WR)
            assert recv_exactly(s, len(msg)) == msg
            assert s.recv(16) == b""


def test_messages_arrive_intact_in_order_each_held_delay_plus_minus_jitter(echo):
    with Relay(target_host="127.0.0.1", target_port=echo.port, delay_ms=D_MS, jitter_ms=J_MS, seed=1) as r:
        with connect(r.port) as s:
            rtts = []
            for i in range(60):  # one at a time: each message is a chunk, each way
                msg = f"message {i:04d} ".encode() * (1 + i % 7)
                t0 = time.perf_counter()
                s.sendall(msg)
                assert recv_exactly(s, len(msg)) == msg
                rtts.append(1e3 * (time.perf_counter() - t0))
            burst = b"".join(f"<{i:05d}>".encode() for i in range(3000))  # many in flight at once
            s.sendall(burst)
            assert recv_exactly(s, len(burst)) == burst
        stats = r.stats()
    assert stats["connections"] == 1
    for way in ("up", "down"):
        d = stats[way]
        # a chunk per message at least (the burst's last may still be counting as the test reads)
        assert d["chunks"] >= 60 and d["bytes"] == stats["up"]["bytes"]
        assert d["hold_min_ms"] >= D_MS - J_MS - EPS_MS, d
        assert D_MS - J_MS <= d["hold_p50_ms"] <= D_MS + J_MS + SLACK_MS, d
    assert stats["chunks"] == stats["up"]["chunks"] + stats["down"]["chunks"]
    assert min(rtts) >= 2 * (D_MS - J_MS)


def test_a_slow_reader_is_met_by_backpressure_never_more_than_the_cap_held():
    cap = CHUNK_BYTES  # the least cap: the reader must stop at it
    try:  # more than the relay's own send buffer can absorb, so that the cap is reached
        wmem = int(open("/proc/sys/net/ipv4/tcp_wmem").read().split()[2])
    except (OSError, ValueError, IndexError):
        wmem = 4 << 20
    total = wmem + (4 << 20)
    data = bytes(range(256)) * (total // 256)
    slow = Echo(rcvbuf=4096, echo=False)
    try:
        with Relay(target_host="127.0.0.1", target_port=slow.port, delay_ms=1, cap_bytes=cap) as r:
            client = connect(r.port)
            sender = threading.Thread(target=client.sendall, args=(data,), daemon=True)
            sender.start()
            wait_for(lambda: r.up.peak_held >= cap, 60, "the relay to hold its cap while the reader waits")
            assert r.up.peak_held == cap
            conn = wait_for(lambda: slow.conns[0] if slow.conns else None, 10, "the relay's connection")
            conn.settimeout(30)
            digest, got = hashlib.sha256(), 0
            while got < len(data):  # the reader reads at last: everything arrives, intact
                chunk = conn.recv(1 << 16)
                assert chunk, f"the stream ended after {got} of {len(data)} bytes"
                digest.update(chunk)
                got += len(chunk)
            sender.join(30)
            assert digest.digest() == hashlib.sha256(data).digest()
            assert r.stats()["up"]["peak_held_bytes"] == cap
            client.close()
    finally:
        slow.close()


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"target_host": "10.1.2.3"}, "loopback"),
        ({"target_host": "example.com"}, "loopback"),
        ({"listen_host": "0.0.0.0"}, "loopback"),
        ({"jitter_ms": 3.0}, "jitter"),
        ({"delay_ms": float("nan")}, "delay"),
        ({"target_port": 0}, "target port"),
        ({"cap_bytes": 10}, "cap_bytes"),
    ],
)
def test_refuses_what_is_not_loopback_and_bad_values_in_one_line(kwargs, needle):
    args = {"target_host": "127.0.0.1", "target_port": 9, "delay_ms": 1.0} | kwargs
    with pytest.raises(ValueError, match=needle) as err:
        Relay(**args)
    assert "\n" not in str(err.value)


def test_stop_ends_every_connection_and_the_thread(echo):
    r = Relay(target_host="127.0.0.1", target_port=echo.port, delay_ms=0.5)
    port = r.start()
    threads = [t for t in threading.enumerate() if t.name == "relay"]
    clients = [connect(port) for _ in range(3)]
    for s in clients:
        s.sendall(b"ping")
        assert recv_exactly(s, 4) == b"ping"
    r.stop()
    assert not any(t.is_alive() for t in threads)
    for s in clients:
        try:
            assert s.recv(16) == b""
        except ConnectionResetError:
            pass
        s.close()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=5)


def test_a_vanished_target_closes_the_client_and_the_relay_goes_on(echo):
    gone = free_port()  # nothing listens there
    with Relay(target_host="127.0.0.1", target_port=gone, delay_ms=0.5) as r, connect(r.port) as s:
        assert s.recv(16) == b""
    with Relay(target_host="127.0.0.1", target_port=echo.port, delay_ms=0.5) as r:
        with connect(r.port) as s:
            s.sendall(b"first")
            assert recv_exactly(s, 5) == b"first"
            wait_for(lambda: echo.conns, 10, "the target's connection")
            echo.conns[0].shutdown(socket.SHUT_RDWR)  # the target goes away mid-stream
            assert s.recv(16) == b""
        with connect(r.port) as s:  # and the relay still serves the next one
            s.sendall(b"again")
            assert recv_exactly(s, 5) == b"again"


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--to", "8.8.8.8:53", "--delay-ms", "1"], "loopback"),
        (["--to", "nohost", "--delay-ms", "1"], "HOST:PORT"),
        (["--to", "127.0.0.1:9", "--delay-ms", "fast"], "--delay-ms"),
        (["--to", "127.0.0.1:9", "--delay-ms", "1", "--jitter-ms", "2"], "jitter"),
        (["--delay-ms", "1"], "--to"),
    ],
)
def test_the_command_refuses_bad_options_in_one_line_with_exit_2(capsys, args, needle):
    """(tests/system/test_relay.py runs the process itself.)"""
    assert main(args) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert out.out == "" and len(lines) == 1, lines
    assert lines[0].startswith("relay: error:") and needle in lines[0], lines
