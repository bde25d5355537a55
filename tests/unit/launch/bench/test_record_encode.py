"""`python -m launch.bench.record_encode`: the record's encoding of a sample, JSON against
protobuf, each variant timed on the same real samples (no timing targets: a benchmark's)."""

from __future__ import annotations

import json

from launch.bench import record_encode as bench
from swarm import record_proto as proto


def test_the_variants_encode_the_same_messages():
    s = bench.samples(2, 3)[-1]
    as_json = [json.loads(b) for b in bench.encode_json(s)]
    as_protobuf = bench.encode_protobuf(s)
    assert len(as_json) == len(as_protobuf) == 6  # /load, /leader, /internal, /mujoco, 2 states
    names = ["swarm.Load", "swarm.Leader", "swarm.Internal", "swarm.MujocoState"] + ["swarm.RobotState"] * 2
    for name, old, new, lib in zip(names, as_json, as_protobuf, bench.encode_library(s)):
        want = proto.decode(name, new)
        for key, value in proto.from_json(name, old).items():
            assert (value == want[key]).all() if hasattr(value, "shape") else value == want[key], (name, key)
        assert proto.decode(name, lib).keys() == want.keys()


def test_the_table_has_each_variants_p50_and_p99_and_the_ratio(tmp_path, capsys):
    assert bench.main(["--robots", "1", "--samples", "60", "--json", str(tmp_path / "t.json")]) == 0
    (row,) = json.loads((tmp_path / "t.json").read_text())
    assert row["robots"] == 1 and row["samples"] == 60 and row["json_bytes"] > row["protobuf_bytes"]
    for v in bench.VARIANTS:
        assert 0 < row[v]["p50_us"] <= row[v]["p99_us"]
    assert row["ratio_p50"] == row["json"]["p50_us"] / row["protobuf"]["p50_us"]
    assert "json/protobuf" in capsys.readouterr().out
