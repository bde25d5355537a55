"""A cut-short record made whole (launch/run/record_recover.py): after the rewrite mcap's own
reader, `make_reader(...).iter_messages()`, reads every message the stream reader could."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from launch.run.inprocess import run_inprocess
from launch.run.record import RecordError, read_record
from launch.run.record_recover import CUT_SUFFIX, is_complete, recover
from launch.scenarios.scenario import load_scenario


@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> bytes:
    """A complete record of 2.5 s of hold (several chunks: one closes every sim second)."""
    path = tmp_path_factory.mktemp("rec") / "record.mcap"
    run_inprocess(load_scenario("hold", robots=1, duration=2.5), record=path)
    return path.read_bytes()


def stream_counts(path: Path) -> Counter:
    """Messages per topic as mcap's stream reader reads a (possibly cut-short) file."""
    topics, counts = {}, Counter()
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    counts[topics[rec.channel_id]] += 1
        except (McapError, EOFError, ValueError, KeyError):  # the torn tail
            pass
    return counts


def test_a_cut_short_record_is_rewritten_whole_and_the_original_kept(tmp_path, whole):
    run = tmp_path / "run"
    run.mkdir()
    cut = run / "record.mcap"
    cut.write_bytes(whole[: int(len(whole) * 0.7)])  # a kill in the middle of a chunk
    assert not is_complete(cut)
    before = stream_counts(cut)
    assert sum(before.values()) > 0
    with open(cut, "rb") as f, pytest.raises(McapError):  # what the library's reader does
        list(make_reader(f).iter_messages())
    r = recover(run)
    assert r is not None and r.path == cut and r.original == run / f"record{CUT_SUFFIX}"
    assert r.original.read_bytes() == whole[: int(len(whole) * 0.7)]  # kept as it was
    assert is_complete(cut) and dict(before) == r.messages
    with open(cut, "rb") as f:
        after = Counter(ch.topic for _, ch, _ in make_reader(f).iter_messages())
    assert after == before
    rec, kept = read_record(run), read_record(r.original)
    assert rec.complete and not kept.complete and rec.counts == dict(before) == kept.counts
    assert rec.metadata == kept.metadata and rec.metadata  # the run's description, kept
    assert recover(run) is None  # complete now: nothing to do


def test_a_complete_record_is_left_alone_and_no_record_is_one_line(tmp_path, whole):
    (tmp_path / "record.mcap").write_bytes(whole)
    assert is_complete(tmp_path / "record.mcap") and recover(tmp_path) is None
    assert not (tmp_path / f"record{CUT_SUFFIX}").exists()
    with pytest.raises(RecordError, match="no record at"):
        recover(tmp_path / "nowhere")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "record.mcap").write_bytes(b"not an mcap file at all, only text")
    with pytest.raises(RecordError, match="not a readable MCAP record"):
        recover(tmp_path / "junk")


def test_swarm_record_recover_says_what_it_did_in_one_line(tmp_path, whole, capsys):
    from launch.cli import main

    (tmp_path / "record.mcap").write_bytes(whole[: len(whole) // 2])
    assert main(["record", "recover", str(tmp_path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "was cut short" in out[0] and "record.cut.mcap" in out[0], out
    assert main(["record", "recover", str(tmp_path)]) == 0
    assert "is complete; nothing to recover" in capsys.readouterr().out
    assert main(["record", "recover", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no record at" in err[0] and "Traceback" not in err[0]
