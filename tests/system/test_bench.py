"""`swarm bench transport` and `swarm bench scale`, each once for real and short: real hub, echo,
server and agent processes over real Zenoh sessions on loopback."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import alive, swarm

from launch.bench.transport_variants import VARIANTS


@pytest.mark.slow  # every transport variant, 16 s
def test_bench_transport_measures_every_variant(tmp_path):
    out = tmp_path / "transport.json"
    r = swarm("bench", "transport", "--robots", "1,2", "--ticks", "200", "--json", str(out), timeout=120)
    assert r.returncode == 0, r.stderr
    printed = {(ln.split()[0], ln.split()[1]) for ln in r.stdout.splitlines() if len(ln.split()) == 7}
    rows = json.loads(out.read_text())["rows"]
    assert [(row["variant"], row["robots"]) for row in rows] == [(v, n) for n in (1, 2) for v in VARIANTS]
    for row in rows:
        assert (row["variant"], str(row["robots"])) in printed
        assert row["rounds"] == 200 and 0 < row["p50_us"] <= row["p99_us"], row
    assert all(row["ratio_to_udp"] == 1.0 for row in rows if row["variant"] == "udp")
    assert "project/zenoh-acl" in r.stdout and "zenoh-acl/udp" in r.stdout
    figures = json.loads(out.read_text())["figures"]
    assert [f["robots"] for f in figures] == [1, 2] and all(f["zenoh_acl_over_udp"] > 0 for f in figures)
    assert not _bench_children()  # every hub, echo and router was stopped


def _bench_children() -> list[int]:
    """PIDs of live processes running a hub, an echo or a router of the transport bench."""
    out = []
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError):
            continue
        if b"launch.bench.transport_variants" in cmd and proc.name.isdigit() and alive(int(proc.name)):
            out.append(int(proc.name))
    return out


def test_bench_transport_refuses_a_bad_setting_in_one_line():
    r = swarm("bench", "transport", "--settings", "udp:lowlatency", timeout=60)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert r.stderr.startswith("swarm: error: --settings")


@pytest.mark.slow  # whole runs at two team sizes
def test_bench_scale_writes_its_csv_and_figure(tmp_path):
    from matplotlib.image import imread

    out = tmp_path / "scale"
    r = swarm(
        "bench", "scale", "hold", "--robots", "1,2", "--duration", "0.5", "--out", str(out), timeout=150
    )
    assert r.returncode == 0, r.stderr
    with open(out / "scale.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(row["robots"]) for row in rows] == [1, 2]
    for row in rows:
        assert float(row["rtf"]) > 0 and row["complete"] == "true"
        assert 0 < float(row["tick_p50_us"]) <= float(row["tick_p99_us"])
        assert float(row["physics_us"]) > 0 and float(row["agent_step_p50_us"]) > 0
        # every process's CPU over its loop (server.json, the agents' stats): both columns finite
        assert float(row["cpu_per_robot_tick_ms"]) > 0 and float(row["rtf_one_core_each"]) > 0
        assert "load_drift_m" in row
    assert imread(out / "scale.png").shape[1] == 1200
    for n in (1, 2):  # each size is a whole run of its own, and its processes are gone
        assert json.loads((out / f"n{n}" / "summary.json").read_text())["robots"] == n
        pids = json.loads((out / f"n{n}" / "pids.json").read_text()).values()
        assert not [p for p in pids if alive(p)]
    assert "transport" in r.stdout and "PASS" in r.stdout
