"""`python -m launch.bench.record_encode`: the record's encoding of one state-rate sample, JSON
(the record's encoding before issue 26) against protobuf (swarm/record_proto.py).

The samples are real: a team of N arms of `carry` stepped in-process (no agents: the values,
not the behaviour, matter here), one `Sample` kept per tick. Each sample is timed three ways,
in turn, with `time.perf_counter_ns`:
- `messages`: `record_format.sample_messages` alone (the internal wrenches split off, the
  dicts built): the part both encodings share;
- `json`: that, then every message as JSON, arrays as lists (`json.dumps(...).encode()`): what
  the writer did for every numeric topic before;
- `protobuf`: that, then every message as protobuf (`record_proto.encode`): what it does now;
- `library`: that, then every message through the protobuf library's own message classes (built
  from the same descriptors; arrays copied into repeated fields): the codec not written.

The foxglove-sdk calls and the frame transforms, the same for both, are not counted
(`swarm bench spine` times the whole `RecordWriter.sample`). One sample is written every 10 ticks
(100 Hz of a 1 kHz spine), so a sample's cost over 10 is its share of a tick. Run it on a quiet
machine; docs/performance.md has the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from launch.scenarios.scenario import load_scenario
from physics_server.simulation import Simulation
from swarm import record_format as fmt
from swarm import record_proto as proto

VARIANTS = ("messages", "json", "protobuf", "library")


def samples(robots: int, count: int, scenario: str = "carry", seed: int = 0) -> list[fmt.Sample]:
    """`count` samples of `scenario` with `robots` arms, one per tick from its start."""
    sim = Simulation(load_scenario(scenario, robots=robots).config, seed)
    out = []
    for _ in range(count):
        sim.step()
        out.append(sim.sample())
    return out


def _plain(msg: dict[str, Any]) -> dict[str, Any]:
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in msg.items()}


def encode_messages(s: fmt.Sample) -> list[bytes]:
    """Nothing encoded: the dicts alone (a list, to match the others' type)."""
    fmt.sample_messages(s)
    return []


def encode_json(s: fmt.Sample) -> list[bytes]:
    """Every message of `s` as the JSON of a record from before protobuf."""
    return [json.dumps(_plain(msg)).encode() for _, _, msg in fmt.sample_messages(s)]


def encode_protobuf(s: fmt.Sample) -> list[bytes]:
    """Every message of `s` as protobuf, as the record writer does."""
    return [proto.encode(schema, msg) for _, schema, msg in fmt.sample_messages(s)]


def encode_library(s: fmt.Sample) -> list[bytes]:
    """Every message of `s` through the protobuf library's message classes."""
    out = []
    for _, schema, msg in fmt.sample_messages(s):
        fields = {k: v.ravel() if isinstance(v, np.ndarray) else v for k, v in msg.items()}
        out.append(proto.message_class(schema)(**fields).SerializeToString())
    return out


ENCODERS: dict[str, Callable[[fmt.Sample], list[bytes]]] = {
    "messages": encode_messages,
    "json": encode_json,
    "protobuf": encode_protobuf,
    "library": encode_library,
}


def time_encoders(batch: list[fmt.Sample], warmup: int = 50) -> dict[str, np.ndarray]:
    """Each variant's time per sample (µs), the variants interleaved sample by sample (so that a
    slower stretch of a shared machine falls on all three alike)."""
    clock = time.perf_counter_ns
    for s in batch[:warmup]:
        for encode in ENCODERS.values():
            encode(s)
    out = {v: np.zeros(len(batch)) for v in VARIANTS}
    for k, s in enumerate(batch):
        for v in VARIANTS:
            encode = ENCODERS[v]
            t0 = clock()
            encode(s)
            out[v][k] = (clock() - t0) / 1e3
    return out


def bench(robots: int, count: int) -> dict[str, Any]:
    """The table of one team size: p50, p99 and mean per sample (µs) of each variant, the bytes
    of a sample in each encoding, and JSON's time over protobuf's."""
    batch = samples(robots, count)
    times = time_encoders(batch)
    row: dict[str, Any] = {"robots": robots, "samples": count}
    for v, t in times.items():
        row[v] = {
            "p50_us": float(np.median(t)),
            "p99_us": float(np.percentile(t, 99)),
            "mean_us": float(t.mean()),
        }
    for v in ("json", "protobuf", "library"):  # the encoding alone: less the same sample's dicts
        alone = times[v] - times["messages"]
        row[f"{v}_alone"] = {"p50_us": float(np.median(alone)), "p99_us": float(np.percentile(alone, 99))}
    row["json_bytes"] = sum(map(len, encode_json(batch[-1])))
    row["protobuf_bytes"] = sum(map(len, encode_protobuf(batch[-1])))
    row["ratio_p50"] = row["json"]["p50_us"] / row["protobuf"]["p50_us"]
    row["ratio_p99"] = row["json"]["p99_us"] / row["protobuf"]["p99_us"]
    row["ratio_alone_p50"] = row["json_alone"]["p50_us"] / row["protobuf_alone"]["p50_us"]
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m launch.bench.record_encode", description=__doc__.split("\n")[0]
    )
    p.add_argument("--robots", default="16", help="team sizes, comma-separated (default 16)")
    p.add_argument("--samples", type=int, default=2000, help="samples timed per size (default 2000)")
    p.add_argument("--json", type=Path, help="also write the table here")
    a = p.parse_args(argv)
    rows = []
    print("per 100 Hz sample (µs): p50 / p99; a tick's share is a tenth of it")
    print(
        f"{'N':>3} "
        + " ".join(f"{v:>14}" for v in VARIANTS)
        + f" {'json/protobuf p50':>18} {'p99':>5} {'bytes':>14}"
    )
    for n in [int(v) for v in a.robots.split(",")]:
        r = bench(n, a.samples)
        rows.append(r)
        cells = [f"{r[v]['p50_us']:>6.0f} / {r[v]['p99_us']:<5.0f}" for v in VARIANTS]
        size = f"{r['json_bytes']} → {r['protobuf_bytes']}"
        alone = [f"{r[v + '_alone']['p50_us']:.0f}" for v in ("json", "protobuf", "library")]
        ratios = f"{r['ratio_p50']:>17.1f}x {r['ratio_p99']:>4.1f}x"
        print(f"{n:>3} {' '.join(f'{c:>14}' for c in cells)} {ratios} {size:>14}")
        print(
            f"    the encoding alone (less the dicts), p50: json {alone[0]}, protobuf {alone[1]}, library "
            f"{alone[2]} µs; json/protobuf {r['ratio_alone_p50']:.1f}x"
        )
    if a.json is not None:
        a.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
