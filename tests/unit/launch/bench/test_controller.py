"""`swarm bench controller` (launch/bench/controller.py): the step and its floors are timed in one
run, interleaved, on the replay fixture's recorded messages (no scenario is run here;
tests/system/test_cli.py runs the command). Behaviour only, not the times."""

from __future__ import annotations

import json

import numpy as np
import pytest

from launch.bench import controller, floors
from launch.bench.replay_fixture import FIXTURE, read

TICKS = 230  # two whole blocks of steps and a part one


@pytest.fixture(scope="module")
def recorded():
    return read(FIXTURE)["fig2"]


@pytest.fixture(scope="module")
def fig2(recorded):
    return recorded.config, recorded.messages[:TICKS]


def test_the_states_are_the_messages_q_and_dq(fig2):
    from swarm import protocol

    _, messages = fig2
    s = controller.states(messages)
    assert s.shape == (TICKS, 2, 7)
    first = protocol.decode_sensors(messages[0])
    np.testing.assert_array_equal(s[0, 0], first.q)
    np.testing.assert_array_equal(s[0, 1], first.dq)


def test_the_step_and_each_floor_are_timed_once_per_message(fig2):
    config, messages = fig2
    times = controller.interleaved_times(config, messages, block=100)
    assert list(times) == ["step", *floors.FLOORS]
    for name, t in times.items():
        assert t.shape == (TICKS,), name
        assert np.isfinite(t).all() and (t > 0).all(), name


def test_the_floors_between_blocks_leave_the_agent_as_it_was(fig2, recorded):
    """The agent's state carries from block to block, and the floors (another model of the same
    arm) do not touch it: the next answer is a plain replay's."""
    from launch.bench.replay_fixture import answer
    from swarm import protocol

    config, messages = fig2
    replay = controller.StepReplay(config, messages)
    floor = floors.Floors(config.model, 0.0, np.zeros(3), controller.states(messages))
    out, scratch = np.zeros(TICKS), np.zeros(TICKS)
    for k0 in range(0, TICKS, 50):
        replay.run(k0, min(k0 + 50, TICKS), out)
        for name in floors.FLOORS:
            floor.runs[name](k0, min(k0 + 50, TICKS), scratch)
    nxt = recorded.messages[TICKS]
    tau = replay.agent.step(protocol.decode_sensors(nxt)).tau
    alone, _, _ = answer(config, [*messages, nxt])
    np.testing.assert_allclose(tau, alone[-1], rtol=0, atol=1e-12)


def test_the_bench_prints_and_writes_the_floors_and_ratio_of_its_own_run(fig2, tmp_path, monkeypatch):
    monkeypatch.setattr(controller, "record_messages", lambda name, seconds=None: fig2)
    lines: list[str] = []
    out = tmp_path / "bench.json"
    result = controller.bench_controller(["fig2"], json_path=out, log=lines.append, off_ticks=0)
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    assert set(result) == {"p50_us", "p99_us", "samples", "floors", "machine", "scenarios"}
    row = result["scenarios"]["fig2"]
    s = row["floors"]
    assert row["samples"] == TICKS and s["step"]["p50_us"] == row["p50_us"]  # the same step times
    assert s["main_floor"] == "computeAllTerms" and set(s["floor"]) == set(floors.FLOORS)
    assert s["ratio"]["p50"] == row["p50_us"] / s["floor"]["computeAllTerms"]["p50_us"]
    assert result["floors"]["ratio"] == s["ratio"]  # one scenario: its figures are the whole run's
    assert lines[0].startswith("machine: ") and lines[0] == floors.machine_line(result["machine"])
    assert any("step / computeAllTerms (the main floor)" in ln for ln in lines)
    assert any(ln.strip().startswith("floors, p50 / p99 µs: computeAllTerms") for ln in lines)
    assert lines[-1].startswith("controller step: p50") and "step / computeAllTerms ×" in lines[-1]
