"""Read a run's record (`DIR/record.mcap`, swarm/record_format.py) back into arrays.

A record cut short (the server killed, the disk full) has no summary section: it is read as a
stream up to its last complete chunk, and `Record.complete` is False. A record that is not MCAP
at all, or is missing, raises `RecordError` with one line.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from swarm import record_format as fmt
from swarm.errors import UsageError


class RecordError(UsageError):
    """A record that is missing or cannot be read (bad input: exit 2)."""


class Record(NamedTuple):
    """Everything in one record.

    Attributes:
        path: the file.
        metadata: name → key/value strings (the `config` and `end` records hold JSON in `json`).
        messages: topic → decoded JSON messages in log-time order (foxglove protobuf topics,
            /tf and /scene, are counted in `counts` but not decoded).
        counts: topic → number of messages.
        schemas: topic → schema name.
        complete: the file ends with its footer (a clean close); False if cut short.
        last_time_s: the latest log time of any message (s), 0 if none.
    """

    path: Path
    metadata: dict[str, dict[str, str]]
    messages: dict[str, list[dict[str, Any]]]
    counts: dict[str, int]
    schemas: dict[str, str]
    complete: bool
    last_time_s: float

    def json_metadata(self, name: str) -> Any:
        """A metadata record that holds one JSON document under `json` (None if absent)."""
        m = self.metadata.get(name)
        return None if m is None else json.loads(m["json"])

    def series(self, topic: str, field: str) -> np.ndarray:
        """One field of every message of a topic, stacked: (T, ...) floats."""
        return np.array([m[field] for m in self.messages.get(topic, [])], dtype=float)


def read_record(path: Path) -> Record:
    """Read every message of `path` (a record file, or a run folder holding one)."""
    path = Path(path)
    if path.is_dir():
        path = path / fmt.RECORD_FILE
    if not path.is_file():
        raise RecordError(f"no record at {path}")
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    messages: dict[str, list[dict[str, Any]]] = {}
    counts: dict[str, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    complete, last = False, 0
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(rec, Message):
                    ch = channels[rec.channel_id]
                    counts[ch.topic] = counts.get(ch.topic, 0) + 1
                    last = max(last, rec.log_time)
                    if ch.message_encoding == "json":
                        messages.setdefault(ch.topic, []).append(json.loads(rec.data))
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    complete = True
        except (McapError, EOFError, ValueError, KeyError) as exc:  # a tail cut short: keep what came before
            if not channels and not metadata:
                raise RecordError(f"{path} is not a readable MCAP record: {exc}") from None
    topic_schema = {
        ch.topic: schemas[ch.schema_id].name if ch.schema_id in schemas else "" for ch in channels.values()
    }
    return Record(path, metadata, messages, counts, topic_schema, complete, last / 1e9)


def trajectory(rec: Record) -> dict[str, np.ndarray]:
    """The record's ground truth as arrays (`swarm.record_format.trajectory`)."""
    world = rec.metadata.get("world")
    if world is None:
        raise RecordError(f"{rec.path} has no world metadata")
    n = int(world["robots"])
    hand = json.loads(world["hand_mass"])  # a number (one for all, an older record) or one per robot
    return fmt.trajectory(rec.messages, n, hand, json.loads(world["load_half_size"]))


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
