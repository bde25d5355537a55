"""The record's layout: agents' reports into messages and back into their logs and switch lists."""

from __future__ import annotations

import numpy as np

from swarm import messages, telemetry_codec
from swarm import record_format as fmt


def test_an_agents_report_becomes_its_log_and_its_switch_events():
    sink = fmt.MemorySink()
    beliefs = np.array([[0.10, 2.0, 0.0, 0.0, 0.05], [0.11, 2.01, 0.0, 0.0, 0.05]])
    switch = messages.Switch(0.105, 0, 1, "tx", -3.25)
    for seq, t, b, sw in ((0, 0.0, np.zeros((0, 5)), ()), (10, 0.01, beliefs, (switch,))):
        report = telemetry_codec.decode_telemetry(
            telemetry_codec.encode_telemetry(seq, t, np.full(6, t), b, sw)
        )
        msg, events = fmt.agent_report(2, report)
        sink.agent_log(2, t, msg)
        for e in events:
            sink.event(e)
    logs = fmt.agent_logs(sink.messages[fmt.robot_agent(2)])
    assert logs["wrench"].shape == (2, 7) and np.array_equal(logs["wrench"][1], np.r_[0.01, np.full(6, 0.01)])
    assert np.array_equal(logs["inertial"], beliefs)
    events = sink.messages[fmt.EVENTS]
    assert events[0]["kind"] == "switch" and events[0]["robot"] == 2 and events[0]["t"] == 0.105
    assert fmt.switches(events, 2) == [{"t": 0.105, "from": 0, "to": 1, "cause": "tx", "wrench": -3.25}]
    assert fmt.switches(events, 1) == []


def test_an_empty_log_keeps_its_shapes():
    logs = fmt.agent_logs([])
    assert logs["wrench"].shape == (0, 7) and logs["inertial"].shape == (0, 5)
