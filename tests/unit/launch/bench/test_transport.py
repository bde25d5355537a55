"""`swarm bench transport`: its options, statistics, table and the hub's bookkeeping, without
processes (tests/system/test_bench.py runs it)."""

from __future__ import annotations

import numpy as np
import pytest

from launch.bench import transport as bt
from launch.bench.transport import RoundTrips, Variant, parse_variants
from swarm.errors import UsageError


def test_round_trip_statistics():
    r = RoundTrips.of("udp", 4, np.arange(1.0, 101.0))
    assert (r.variant, r.robots, r.rounds) == ("udp", 4, 100)
    assert r.p50_us == pytest.approx(50.5)
    assert r.p99_us == pytest.approx(99.01)
    assert r.mean_us == pytest.approx(50.5) and r.max_us == 100.0
    with pytest.raises(ValueError):
        RoundTrips.of("udp", 1, np.array([]))


def test_variants_and_settings():
    assert parse_variants("udp,project") == [Variant("udp"), Variant("project")]
    rows = parse_variants("udp", "lowlatency, zenoh-peer:fifo+no-express,lowlatency")
    assert rows == [
        Variant("udp"),
        Variant("zenoh-acl", ("lowlatency",)),
        Variant("zenoh-peer", ("fifo", "no-express")),
    ]
    assert [v.label for v in rows] == ["udp", "zenoh-acl+lowlatency", "zenoh-peer+fifo+no-express"]
    assert parse_variants("", "default-runtime") == [Variant("zenoh-acl", ("default-runtime",))]


@pytest.mark.parametrize(
    "variants,settings,needle",
    [
        ("udp,tcp", "", "unknown variant 'tcp'"),
        ("udp", "udp:lowlatency", "Zenoh variant"),
        ("udp", "turbo", "unknown setting 'turbo'"),
        ("udp", "fifo+ring", "fifo and ring"),
        ("", "", "at least one"),
    ],
)
def test_bad_variants_are_refused_in_one_line(variants, settings, needle):
    with pytest.raises(UsageError, match=needle):
        parse_variants(variants, settings)


def _rows() -> list[RoundTrips]:
    def row(variant, n, p50):
        return RoundTrips(variant, n, 100, p50, 2 * p50, 1.1 * p50, 3 * p50)

    return [
        row("udp", 1, 10.0),
        row("zenoh-acl", 1, 120.0),
        row("project", 1, 150.0),
        row("udp", 4, 40.0),
        row("zenoh-acl", 4, 300.0),
        row("zenoh-acl+lowlatency", 4, 200.0),
    ]


def test_ratios_and_figures_per_team_size():
    rows = bt.with_ratios(_rows())
    assert [r["ratio_to_udp"] for r in rows] == pytest.approx([1.0, 12.0, 15.0, 1.0, 7.5, 5.0])
    assert rows[1]["p99_us"] == 240.0 and rows[1]["robots"] == 1
    assert bt.with_ratios([RoundTrips("zenoh-peer", 2, 1, 5.0, 5.0, 5.0, 5.0)])[0]["ratio_to_udp"] is None
    f = bt.figures(_rows())
    assert f[0] == {"robots": 1, "project_over_zenoh_acl": pytest.approx(1.25), "zenoh_acl_over_udp": 12.0}
    assert f[1] == {"robots": 4, "project_over_zenoh_acl": None, "zenoh_acl_over_udp": 7.5}


def test_the_table_has_a_row_per_variant_and_size_then_the_figures():
    lines = bt.table(_rows())
    assert lines[0].split() == ["variant", "N", "rounds", "p50", "p99", "mean", "/udp"]
    assert lines[2].split() == ["zenoh-acl", "1", "100", "120", "240", "132", "12.00x"]
    assert lines[6].split()[:2] == ["zenoh-acl+lowlatency", "4"] and lines[6].endswith("5.00x")
    assert lines[7] == "N=1: project/zenoh-acl 1.25x, zenoh-acl/udp 12.00x"
    assert lines[8] == "N=4: zenoh-acl/udp 7.50x"
    assert bt.line(RoundTrips("zenoh-peer", 2, 1, 5.0, 5.0, 5.0, 5.0), 10, None).endswith("-")


def test_the_router_config_and_lowlatency():
    plain = bt._router_config("tcp/127.0.0.1:7000", ())
    assert plain["mode"] == "router" and plain["listen"]["endpoints"] == ["tcp/127.0.0.1:7000"]
    assert "transport" not in plain and plain["scouting"]["gossip"]["enabled"] is False
    low = bt._router_config("tcp/127.0.0.1:7000", ("lowlatency",))
    assert low["transport"] == {"unicast": {"lowlatency": True, "qos": {"enabled": False}}}
