"""Read a run's record (`DIR/record.mcap`, swarm/record_format.py) back into arrays.

Each channel is decoded by its message encoding: `protobuf` for the state-rate topics
(swarm/record_proto.py, through the record's own schema), `json` for the events, the robot
descriptions and every numeric topic of a record written before protobuf. Both give the same
dicts: field name → a float, a bool, a str or a float64 array (`record_proto.decode`,
`record_proto.from_json`).

A message that does not decode (or every message of a channel whose schema this version cannot
read) is counted in `Record.skipped` and left out, with a warning line per topic: the rest of
the record still reads, and `trajectory` keeps only the samples every topic has.

A record cut short (the server killed, the disk full) has no summary section: it is read as a
stream up to its last complete chunk, and `Record.complete` is False. A record that is not MCAP
at all, or is missing, raises `RecordError` with one line.
"""

from __future__ import annotations

import json
import logging
import struct
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from swarm import record_format as fmt
from swarm import record_proto as proto
from swarm.errors import MalformedMessage, UsageError

log = logging.getLogger("swarm")


class RecordError(UsageError):
    """A record that is missing or cannot be read (bad input: exit 2)."""


class Record(NamedTuple):
    """Everything in one record.

    Attributes:
        path: the file.
        metadata: name → key/value strings (the `config` and `end` records hold JSON in `json`).
        messages: topic → decoded messages in log-time order, JSON or the record's own protobuf
            (Foxglove's protobuf topics, /tf and /scene, are counted in `counts` but not
            decoded).
        counts: topic → number of messages.
        schemas: topic → schema name.
        complete: the file ends with its footer (a clean close); False if cut short.
        last_time_s: the latest log time of any message (s), 0 if none.
        skipped: topic → messages left out of `messages` because they did not decode.
        problems: topic → why the first of them did not (one line).
    """

    path: Path
    metadata: dict[str, dict[str, str]]
    messages: dict[str, list[dict[str, Any]]]
    counts: dict[str, int]
    schemas: dict[str, str]
    complete: bool
    last_time_s: float
    skipped: dict[str, int] = {}
    problems: dict[str, str] = {}

    def json_metadata(self, name: str) -> Any:
        """A metadata record that holds one JSON document under `json` (None if absent)."""
        m = self.metadata.get(name)
        return None if m is None else json.loads(m["json"])

    def series(self, topic: str, field: str) -> np.ndarray:
        """One field of every message of a topic, stacked: (T, ...) floats."""
        return np.array([m[field] for m in self.messages.get(topic, [])], dtype=float)


def read_record(path: Path) -> Record:
    """Read every message of `path` (a record file, or a run folder holding one).

    Raises:
        RecordError: no record there, or not MCAP at all (one line). A message that does not
            decode is skipped and counted instead (`Record.skipped`).
    """
    path = Path(path)
    if path.is_dir():
        path = path / fmt.RECORD_FILE
    if not path.is_file():
        raise RecordError(f"no record at {path}")
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    decoders: dict[int, _Decode | None] = {}  # channel id → its decoder (None: counted only)
    messages: dict[str, list[dict[str, Any]]] = {}
    counts: dict[str, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    skipped: dict[str, int] = {}
    problems: dict[str, str] = {}
    complete, last = False, 0
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(rec, Message):
                    ch = channels[rec.channel_id]
                    topic = ch.topic
                    counts[topic] = counts.get(topic, 0) + 1
                    last = max(last, rec.log_time)
                    decode = decoders[rec.channel_id]
                    if decode is None:
                        continue
                    try:
                        messages.setdefault(topic, []).append(decode(rec.data))
                    except MalformedMessage as exc:
                        skipped[topic] = skipped.get(topic, 0) + 1
                        problems.setdefault(topic, f"a message at {rec.log_time / 1e9:.3f} s: {exc}")
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    decoders[rec.id] = _decoder(rec, schemas.get(rec.schema_id))
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    complete = True
        # a tail cut short (mcap's stream reader raises any of these): keep what came before
        except (McapError, EOFError, ValueError, KeyError, struct.error) as exc:
            if not channels and not metadata:
                raise RecordError(f"{path} is not a readable MCAP record: {exc}") from None
    for topic, n in skipped.items():
        log.warning(f"swarm: {path}: {n} {topic} message(s) skipped: {problems[topic]}")
    topic_schema = {
        ch.topic: schemas[ch.schema_id].name if ch.schema_id in schemas else "" for ch in channels.values()
    }
    return Record(path, metadata, messages, counts, topic_schema, complete, last / 1e9, skipped, problems)


_Decode = Callable[[bytes], dict[str, Any]]


def _json(data: bytes) -> dict[str, Any]:
    """A JSON message: one object."""
    try:
        msg = json.loads(data)
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise MalformedMessage(f"not JSON: {exc}") from None
    if not isinstance(msg, dict):
        raise MalformedMessage(f"a JSON {type(msg).__name__}, not an object")
    return msg


def _json_table(name: str, data: bytes) -> dict[str, Any]:
    """A JSON message of one of the state-rate schemas, as its protobuf decodes."""
    return proto.from_json(name, _json(data))


def _refuse(reason: str) -> _Decode:
    """A decoder that refuses every message of its channel, for `reason`."""

    def refuse(data: bytes) -> dict[str, Any]:
        raise MalformedMessage(reason)

    return refuse


def _decoder(ch: Channel, schema: Schema | None) -> _Decode | None:
    """How a channel's messages are decoded, by its message encoding: JSON, the record's own
    protobuf (through its schema) or, for Foxglove's schemas (/tf, /scene) and anything else,
    not at all (None: counted only)."""
    if ch.message_encoding == "json":
        if schema is not None and schema.name in proto.MESSAGES:  # a record from before protobuf
            return partial(_json_table, schema.name)
        return _json
    if ch.message_encoding != "protobuf" or schema is None or schema.name not in proto.MESSAGES:
        return None
    if schema.encoding != "protobuf":
        return _refuse(f"protobuf messages with a {schema.encoding!r} schema")
    try:
        return proto.decoder(schema.name, schema.data)
    except MalformedMessage as exc:
        return _refuse(f"its schema: {exc}")


def _aligned(rec: Record, topics: list[str]) -> dict[str, list[dict[str, Any]]]:
    """`rec.messages` with each of `topics` cut to the sample times all of them have (a message
    skipped in one topic drops that sample from all, so that the k-th of each is one instant)."""
    common = set.intersection(*({m.get("t") for m in rec.messages.get(t, [])} for t in topics))
    return rec.messages | {t: [m for m in rec.messages.get(t, []) if m.get("t") in common] for t in topics}


def trajectory(rec: Record) -> dict[str, np.ndarray]:
    """The record's ground truth as arrays (`swarm.record_format.trajectory`)."""
    world = rec.metadata.get("world")
    if world is None:
        raise RecordError(f"{rec.path} has no world metadata")
    n = int(world["robots"])
    hand = json.loads(world["hand_mass"])  # a number (one for all, an older record) or one per robot
    topics = [fmt.LOAD, fmt.LEADER, fmt.INTERNAL, fmt.MUJOCO, *(fmt.robot_state(i) for i in range(n))]
    messages = _aligned(rec, topics) if any(t in rec.skipped for t in topics) else rec.messages
    return fmt.trajectory(messages, n, hand, json.loads(world["load_half_size"]))


def export_npz(run_dir: Path, path: Path) -> int:
    """Write the record's ground truth (`trajectory`) as one .npz; returns its sample count."""
    traj = trajectory(read_record(run_dir))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **traj)  # type: ignore[arg-type]
        tmp.replace(path)
    except OSError as exc:
        raise RecordError(f"cannot write {path}: {exc.strerror}") from None
    return len(traj["t"])
