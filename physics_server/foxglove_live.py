"""The run's record, live: its channels over Foxglove's WebSocket protocol (docs/record.md).

`python -m physics_server --out DIR --foxglove [HOST:]PORT` starts foxglove-sdk's WebSocket server
on the record writer's own context. A client therefore sees the record's channels themselves:
the same topics, schemas and messages as DIR/record.mcap, so one Foxglove layout serves a run
live and on replay.

Late joiners. The SDK's server sends a client what is logged after it subscribes, and replays
nothing. What the record logs once, at t=0 (/scene and each /robot/{i}/robot_description), is
served live from a copy of its channel instead: the same topic, schema and bytes, marked with
the metadata key `LIVE_COPY`. The record's file leaves the copies out and the live server leaves
the originals out, so each client sees one channel per topic and the file holds each message
once. A copy sends its message again whenever a client subscribes to it (every client then
subscribed to it gets it again; it is the same message). The fixed frames of /tf come with
every flush of the record, at least once a second; the moving ones come with every sample.

The end. The SDK's `stop` drops what it has not yet sent (measured: 248 of 2000 messages logged
just before it), so the run's end event could be lost. At the end the server waits for its
clients to leave, each one's last subscription going being the signal, and stops at once when
they have; a client that stays (the Foxglove app does) is cut after `LINGER_S`.

Cost. The SDK sends a channel's messages only to the clients subscribed to it. With nobody
connected the server's tick does the work it does without `--foxglove`.
"""

from __future__ import annotations

import logging
import threading
import time

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from physics_server.record_writer import LIVE_COPY, RecordWriter
from swarm.errors import UsageError

DEFAULT_HOST = "127.0.0.1"
LINGER_S = 2.0  # s: at the end, how long connected clients have to take the last messages and leave


def parse_address(text: str) -> tuple[str, int]:
    """`[HOST:]PORT` as (host, port): HOST defaults to 127.0.0.1 (an IPv6 address goes in
    brackets, `[::1]:8765`); PORT 0 takes a free port.

    Raises:
        ValueError: not of that form, or the port out of 0 to 65535.
    """
    host, _, port = text.rpartition(":")
    if len(host) > 2 and host[0] == "[" and host[-1] == "]":
        host = host[1:-1]
    elif ":" in host:
        port = ""  # an IPv6 address without its brackets
    host = host or DEFAULT_HOST
    if not (port.isascii() and port.isdigit() and int(port) <= 65535):
        raise ValueError(
            f"takes [HOST:]PORT with PORT between 0 and 65535, e.g. 127.0.0.1:8765; got {text!r}"
        )
    return host, int(port)


def ws_url(host: str, port: int) -> str:
    """The client's URL of a server at host:port."""
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


class _CopyWarnings(logging.Filter):
    """Drops the SDK's warning that a topic has a second channel, for the live copies' topics:
    a second channel on the topic is what a copy is."""

    def __init__(self) -> None:
        super().__init__()
        self.topics: set[str] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        msg = record.getMessage()
        return not ("already exists" in msg and any(f"topic {t} " in msg for t in self.topics))


_copy_warnings = _CopyWarnings()


class LiveServer(ServerListener):
    """A Foxglove WebSocket server on a record writer's context (see the module's docstring).

    Attributes:
        host: the address it listens on.
        port: the port it listens on (the one bound, if 0 was asked for).
        url: where a client connects, `ws://HOST:PORT`.
    """

    def __init__(self, writer: RecordWriter, host: str, port: int, name: str = "force-swarm"):
        """Start serving.

        Args:
            writer: the run's record writer; its context's channels are served.
            host: the address to listen on.
            port: the port (0: a free one).
            name: the server's name, as a client shows it.

        Raises:
            UsageError: the address cannot be listened on (the port taken, an unknown host).
        """
        self.writer = writer
        self.subscribed: set[tuple[int, int]] = set()  # (client id, channel id), on the SDK's thread
        self.left = threading.Condition()
        # the SDK's own lines (a server started, a client connected) stay out of the server's log
        logging.getLogger("foxglove").setLevel(logging.WARNING)
        context_log = logging.getLogger("foxglove.context")
        if _copy_warnings not in context_log.filters:
            context_log.addFilter(_copy_warnings)
        originals = {channel.id() for channel, _ in writer.static}
        self.copies: dict[int, tuple[foxglove.Channel, bytes]] = {}
        for channel, data in writer.static:
            _copy_warnings.topics.add(channel.topic())
            copy = foxglove.Channel(
                channel.topic(),
                message_encoding=channel.message_encoding,
                schema=channel.schema(),
                metadata={LIVE_COPY: "static"},
                context=writer.ctx,
            )
            self.copies[copy.id()] = (copy, data)
        try:
            self.server = foxglove.start_server(
                name=name,
                host=host,
                port=port,
                context=writer.ctx,
                server_listener=self,
                channel_filter=lambda ch: ch.id not in originals,  # asked once per channel
            )
        except RuntimeError as exc:  # the SDK's errors are RuntimeError("FoxgloveError: ...")
            self.close_copies()
            reason = str(exc).removeprefix("FoxgloveError: ")
            if "in use" in reason:
                reason = "the port is taken by another process"
            raise UsageError(f"--foxglove: cannot listen on {host}:{port}: {reason}") from None
        self.host, self.port = host, self.server.port
        self.url = ws_url(host, self.port)

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """A client subscribed (on the SDK's thread, the subscription already in place): a live
        copy's message goes out again, stamped with the latest sample's time."""
        with self.left:
            self.subscribed.add((client.id, channel.id))
        entry = self.copies.get(channel.id)
        if entry is not None:
            copy, data = entry
            copy.log(data, log_time=int(round(self.writer.t * 1e9)))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        """A client unsubscribed, or left (the SDK unsubscribes each of its channels then)."""
        with self.left:
            self.subscribed.discard((client.id, channel.id))
            self.left.notify_all()

    def drain(self, timeout: float | None = None) -> bool:
        """Wait until no client is subscribed, at most `timeout` s (`LINGER_S`); whether none is."""
        deadline = time.monotonic() + (LINGER_S if timeout is None else timeout)
        with self.left:
            while self.subscribed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.left.wait(left)
        return True

    def close_copies(self) -> None:
        """Unadvertise the live copies."""
        for copy, _ in self.copies.values():
            copy.close()

    def stop(self) -> None:
        """Let the clients take the last messages and leave (`drain`), then disconnect whoever
        stayed and stop listening (again: a no-op)."""
        self.drain()
        self.server.stop()
        self.close_copies()
