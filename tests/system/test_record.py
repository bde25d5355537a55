"""The run's record and folder over real processes: what survives a `kill -9` of the server, a
summary on every exit, and one run per folder."""

from __future__ import annotations

import json
import os
import signal
import time
from collections import Counter

import numpy as np
import pytest
from conftest import read_pids, swarm, wait_dead, wait_for
from mcap.reader import make_reader

from launch.run.record import read_record, trajectory
from swarm import keys, protocol, record_format, transport


class LatestState:
    """The newest world state a monitor session has seen (sim time, s)."""

    def __init__(self, session, world: str = keys.DEFAULT_WORLD):
        self.t = -1.0
        self.sub = session.declare_subscriber(keys.world_state(world), self)

    def __call__(self, sample) -> None:
        self.t = max(self.t, protocol.decode_world_state(sample.payload.to_bytes()).t)


def test_a_killed_server_leaves_a_record_readable_to_within_a_second_and_a_summary(tmp_path, started):
    out = tmp_path / "killed"
    p = started.swarm("run", "hold", "--robots", "2", "--duration", "60", "--out", str(out), out=out)
    pids = read_pids(out)
    transport.use_endpoint_runtime()
    monitor = transport.open_from_file(out / "zenoh" / "monitor.json5")
    try:
        state = LatestState(monitor)
        wait_for(lambda: state.t >= 4.0, 120, "4 s of sim time")
        t_kill = state.t  # the server is at least this far
        os.kill(pids["server"], signal.SIGKILL)
        assert p.wait(120) == 1, "".join(p.lines)
    finally:
        monitor.close()
    # the server never closed it: `swarm run` rewrote it whole, the cut-short original beside it
    original = out / "record.cut.mcap"
    kept, rec = read_record(original), read_record(out)
    assert not kept.complete and rec.complete and rec.counts == kept.counts
    with open(out / "record.mcap", "rb") as f:  # mcap's documented reader, as Foxglove reads it
        assert Counter(ch.topic for _, ch, _ in make_reader(f).iter_messages()) == kept.counts
    assert any("record.mcap was cut short" in ln or "recovered" in ln for ln in p.lines), "".join(p.lines)
    print(f"killed at t >= {t_kill:.3f} s; the record reaches {rec.last_time_s:.3f} s, "
          f"{sum(rec.counts.values())} messages recovered")  # fmt: skip
    assert rec.last_time_s >= t_kill - 1.0
    traj = trajectory(rec)
    assert len(traj["t"]) >= int((t_kill - 1.0) * 100)
    assert np.diff(traj["t"]).min() > 0 and all(np.isfinite(v).all() for v in traj.values())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"] is False and summary["complete"] is False
    f = summary["failure"]
    assert f["who"] == "server" and "was killed (signal 9, SIGKILL)" in f["what"]
    assert abs(f["sim_t"] - traj["t"][-1]) < 1e-6 and f["wall_s"] > 0
    assert summary["checks"] and all(c["incomplete"] and not c["passed"] for c in summary["checks"])
    assert any("FAILED server: the physics server was killed (signal 9, SIGKILL)" in ln for ln in p.lines)
    assert wait_dead(list(pids.values())) == []


@pytest.mark.slow  # a whole run for the record's rates; tests/unit has the writer's
def test_a_clean_record_has_every_channel_at_its_rate(tmp_path):
    out = tmp_path / "clean"
    r = swarm("run", "hold", "--robots", "2", "--duration", "2", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    rec = read_record(out)
    assert rec.complete
    samples = 2 * 100 + 1  # the state rate, 100 Hz, from t = 0 to 2 s inclusive
    for topic in (record_format.LOAD, record_format.LEADER, record_format.INTERNAL, record_format.MUJOCO):
        assert rec.counts[topic] == samples, topic
    for i in range(2):
        assert rec.counts[record_format.robot_state(i)] == samples
        assert rec.counts[record_format.robot_description(i)] == 1
        # the agent's own telemetry, at 100 Hz of its ticks (the first at its tick 0)
        assert abs(rec.counts[record_format.robot_agent(i)] - 200) <= 2
    assert rec.counts[record_format.TF] >= samples
    assert rec.schemas[record_format.TF] == "foxglove.FrameTransforms"
    assert rec.counts[record_format.SCENE] == 1 and rec.schemas[record_format.SCENE] == "foxglove.SceneUpdate"
    assert set(rec.metadata) >= {"run", "config", "versions", "world", "end"}
    assert rec.metadata["run"]["scenario"] == "hold" and rec.metadata["run"]["robots"] == "2"
    assert rec.json_metadata("end")["ticks"] == 2000
    assert "mujoco" in rec.metadata["versions"] and "foxglove-sdk" in rec.metadata["versions"]
    events = rec.messages[record_format.EVENTS]
    assert [e["kind"] for e in events] == ["leader", "end"]  # hold's one scripted push, then the end
    # the exported npz is the same ground truth
    e = swarm("export", str(out), "--npz")
    assert e.returncode == 0, e.stderr
    with np.load(out / "trajectory.npz") as f:
        traj = trajectory(rec)
        assert set(f.files) == set(traj) and all(np.array_equal(f[k], traj[k]) for k in f.files)


def test_a_second_run_into_a_folder_in_use_fails_at_once_naming_the_holder(tmp_path, started):
    out = tmp_path / "busy"
    first = started.swarm("run", "hold", "--robots", "1", "--duration", "30", "--out", str(out), out=out)
    read_pids(out)
    t0 = time.monotonic()
    second = swarm("run", "hold", "--robots", "1", "--out", str(out))
    assert second.returncode == 2
    assert time.monotonic() - t0 < 20
    line = second.stderr.strip()
    assert line == (
        f"swarm: error: run folder {out} is in use by pid {first.pid}; wait for it, or choose another --out"
    )
    assert first.poll() is None  # the first run goes on untouched
    launch = swarm("launch", "--robots", "1", "--out", str(out))
    assert launch.returncode == 2 and f"in use by pid {first.pid}" in launch.stderr
    first.send_signal(signal.SIGINT)
    assert first.wait(60) == 1  # interrupted: a summary, exit 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failure"]["who"] == "user" and summary["complete"] is False
    assert read_record(out).complete  # a SIGINT lets the server close its record


@pytest.mark.slow  # a run cut by its timeout, 12 s
def test_a_run_past_its_timeout_stops_with_a_summary(tmp_path):
    out = tmp_path / "slow"
    r = swarm("run", "hold", "--robots", "1", "--duration", "60", "--timeout", "8", "--out", str(out))
    assert r.returncode == 1, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    f = summary["failure"]
    assert f["who"] == "launcher" and "timeout of 8 s" in f["what"]
    assert 0 < f["sim_t"] < 60 and summary["complete"] is False
    assert read_record(out).complete  # the launcher stopped the server cleanly


@pytest.mark.slow  # two launches side by side
def test_two_worlds_in_two_folders_share_no_port_and_no_file(tmp_path, started):
    outs = [tmp_path / "a", tmp_path / "b"]
    procs = [started.swarm("launch", "--robots", "1", "--out", str(o), out=o) for o in outs]
    lines = [
        wait_for(lambda p=p: next((ln for ln in p.lines if " running on " in ln), None), 120, "a world")
        for p in procs
    ]
    ports = [ln.split("running on ")[1].split(" ")[0] for ln in lines]
    assert ports[0] != ports[1], lines
    configs = [json.loads((o / "zenoh" / "leader.json5").read_text()) for o in outs]
    assert configs[0]["connect"]["endpoints"] != configs[1]["connect"]["endpoints"]
    time.sleep(3)  # both worlds run side by side
    for p in procs:
        p.send_signal(signal.SIGINT)
    assert [p.wait(60) for p in procs] == [0, 0]
    for o in outs:
        rec = read_record(o)
        assert rec.complete and rec.counts[record_format.LOAD] > 10
