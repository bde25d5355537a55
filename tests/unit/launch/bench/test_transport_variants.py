"""The transport bench's variants (launch/bench/transport_variants.py) without processes: the
hub's bookkeeping, its payloads, the sessions' configs (tests/system/test_bench.py runs them)."""

from __future__ import annotations

import numpy as np
import pytest

from launch.bench import transport_variants as tv
from swarm import protocol


def test_answers_count_each_robot_once_and_only_for_the_current_round():
    a = tv.Answers(3, tv._raw_seq)
    a.expect(7)
    a.take(0, tv._raw_tick(7))
    a.take(0, tv._raw_tick(7))  # a duplicate
    a.take(1, tv._raw_tick(6))  # a late answer to the last round
    assert a.count == 1 and not a.done.is_set()
    a.take(1, tv._raw_tick(7))
    a.take(2, tv._raw_tick(7))
    assert a.count == 3 and a.done.is_set()
    a.expect(8)
    assert a.count == 0 and not a.done.is_set() and a.got == [False] * 3


def test_payloads():
    tick = tv._raw_tick(123456)
    assert len(tick) == tv.TICK_BYTES and tv._raw_seq(tick) == 123456
    assert tv._raw_seq(tv._raw_tick(-1)) == -1

    class Args:
        variant, robots = "project", 2

    make, seq_of = tv._hub_messages(Args())
    msg = make(100_000, 1)  # a seq past 2^16, as in a run's 100th second: the documented 386 bytes
    s = protocol.decode_sensors(msg)
    assert s.seq == 100_000 and s.t == pytest.approx(100.0) and len(msg) == 386
    assert seq_of(protocol.encode_command(42, np.zeros(7))) == 42
    Args.variant = "zenoh-acl"
    make, seq_of = tv._hub_messages(Args())
    assert make(5, 0) == tv._raw_tick(5) and seq_of(tv._raw_tick(5)) == 5


def test_lowlatency_goes_with_qos_off_in_every_session_config(tmp_path):
    import json

    from swarm import acl

    paths = acl.write_configs(tmp_path, tv.WORLD, 2, "tcp/127.0.0.1:7000")
    args = tv._child_parser().parse_args(
        ["echo", "--variant", "zenoh-acl", "--endpoint", "tcp/127.0.0.1:7000", "--settings", "lowlatency"]
        + ["--zenoh-dir", str(paths["router"].parent)]
    )
    for role in ("hub", "robot1"):
        conf = tv._zenoh_config(args, role)
        assert json.loads(conf.get_json("transport/unicast/lowlatency")) is True
        assert json.loads(conf.get_json("transport/unicast/qos/enabled")) is False
    assert json.loads(tv._zenoh_config(args, "hub").get_json("mode")) == "router"
    assert json.loads(tv._zenoh_config(args, "robot1").get_json("transport/auth/usrpwd/user")) == "robot1"
    args.variant, args.settings = "zenoh-router", ()
    conf = tv._zenoh_config(args, "robot0")
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("transport/unicast/lowlatency")) is False


def test_udp_endpoint():
    assert tv._udp_address("tcp/127.0.0.1:5555") == ("127.0.0.1", 5555)
