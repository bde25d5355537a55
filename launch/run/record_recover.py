"""A cut-short record made whole (issue 27): `swarm record recover RUN_DIR`, and `swarm run` itself
after a child's death.

A server killed mid-run leaves `record.mcap` without its summary and footer, its last chunk
torn. mcap's stream reader reads such a file up to the torn chunk (docs/record.md), but the library's
documented reader, `make_reader(f).iter_messages()`, reads the summary first and fails at once
(`RecordLengthLimitExceeded`), and so does any tool built on it. Recovery is the MCAP format's own
answer (its CLI's `mcap recover`): read every complete record in order and write them again into
a new file with a fresh summary, chunk indexes and footer.

What is kept: the header's profile, every schema, channel, message (log and publish time,
sequence), metadata record and attachment that precede the tear, in their order; the new file's
chunks are zstd-compressed. The cut-short original stays beside it as `record.cut.mcap`, so
nothing a user had is lost. A record that already ends with its footer is left alone.
"""

from __future__ import annotations

import logging
import os
import struct
from pathlib import Path
from typing import NamedTuple

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from launch.run.record import RecordError
from swarm import record_format as fmt

log = logging.getLogger("swarm")

CUT_SUFFIX = ".cut.mcap"  # the cut-short original, kept beside the recovered file


class Recovered(NamedTuple):
    """What a recovery wrote.

    Attributes:
        path: the recovered, complete record (where the cut-short one was).
        original: the cut-short original, kept.
        messages: the messages copied, per topic.
        last_time_s: the log time of the last message copied (s).
        reason: why the original's reading stopped (its torn tail).
    """

    path: Path
    original: Path
    messages: dict[str, int]
    last_time_s: float
    reason: str

    def line(self) -> str:
        """The one line that tells a user what was done."""
        return (
            f"swarm: {self.path} was cut short ({self.reason}): rewritten whole with "
            f"{sum(self.messages.values())} messages up to t={self.last_time_s:.3f} s; the original is "
            f"kept as {self.original}"
        )


def record_path(path: Path) -> Path:
    """The record file of `path` (a record, or a run folder holding one)."""
    path = Path(path)
    return path / fmt.RECORD_FILE if path.is_dir() else path


def is_complete(path: Path) -> bool:
    """Whether the record ends with its footer (a clean close), read from its last bytes: an
    MCAP file ends with the footer record and the magic, so a cut-short one does not."""
    magic = b"\x89MCAP0\r\n"
    footer = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc
    size = path.stat().st_size
    if size < len(magic) * 2 + footer:
        return False
    with open(path, "rb") as f:
        f.seek(size - len(magic) - footer)
        tail = f.read()
    return tail[0] == 0x02 and tail.endswith(magic)


def recover(path: Path) -> Recovered | None:
    """Rewrite a cut-short record (`path`: the file, or its run folder) into a complete one;
    None if it is complete already.

    Raises:
        RecordError: no record there, or nothing of it readable as MCAP (one line).
    """
    src = record_path(path)
    if not src.is_file():
        raise RecordError(f"no record at {src}")
    if is_complete(src):
        return None
    original = src.with_name(src.name.removesuffix(".mcap") + CUT_SUFFIX)
    tmp = src.with_name(src.name + ".recovering")
    try:
        return _rewrite(src, original, tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)  # nothing half-written is left beside the record
        raise


def _rewrite(src: Path, original: Path, tmp: Path) -> Recovered:
    """`recover`'s work: `src` rewritten into `tmp`, then `src` kept as `original` and `tmp` put
    in its place."""
    counts: dict[str, int] = {}
    last, reason = 0, "the file ends where it was cut"
    schemas: dict[int, int] = {}  # the original's ids → the new file's
    channels: dict[int, tuple[int, str]] = {}
    started = False
    with open(src, "rb") as f, open(tmp, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(rec, Header):
                    w.start(profile=rec.profile, library=rec.library)
                    started = True
                elif not started:  # no header: not an MCAP record
                    break
                elif isinstance(rec, Schema):
                    schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    sid = schemas.get(rec.schema_id, 0)
                    cid = w.register_channel(rec.topic, rec.message_encoding, sid, dict(rec.metadata))
                    channels[rec.id] = (cid, rec.topic)
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    cid, topic = channels[rec.channel_id]
                    w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                    counts[topic] = counts.get(topic, 0) + 1
                    last = max(last, rec.log_time)
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, dict(rec.metadata))
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
                elif isinstance(rec, Footer):
                    break
        except (McapError, EOFError, ValueError, KeyError, struct.error) as exc:
            log.debug("%s: the stream reader stopped at %s: %s", src, type(exc).__name__, exc)
            reason = "its tail is torn"
        if started:
            w.finish()
    if not started:
        tmp.unlink(missing_ok=True)
        raise RecordError(f"{src} is not a readable MCAP record: it has no header")
    os.replace(src, original)
    os.replace(tmp, src)
    result = Recovered(src, original, counts, last / 1e9, reason)
    log.debug(result.line())  # the callers say it, each in its place
    return result
