"""`swarm bench spine`: each phase of the server's tick is timed and the floor is raw mj_step."""

from __future__ import annotations

import json

from launch.bench.spine import PHASES, bench_spine, spine_cost


def test_every_phase_costs_something_and_the_total_is_their_sum():
    c = spine_cost("carry", 2, 0.05)
    assert c.robots == 2 and c.ticks == 50
    assert all(c.mean[p] > 0 for p in PHASES)
    assert abs(c.total_mean - sum(c.mean.values())) < 1e-6
    assert 0 < c.mj_step_mean < c.total_mean  # the server does more than step the physics
    assert c.total_p99 >= c.total_p50


def test_the_table_goes_to_json(tmp_path):
    lines = []
    rows = bench_spine((1, 2), "hold", 0.02, tmp_path / "spine.json", log=lines.append)
    data = json.loads((tmp_path / "spine.json").read_text())
    assert [r["robots"] for r in data["rows"]] == [1, 2] == [r["robots"] for r in rows]
    assert all(r["target_us"] == r["mj_step_mean_us"] + 10 * r["robots"] for r in rows)
    assert len(lines) == 4 and lines[2].split()[0] == "1" and lines[3].split()[0] == "2"
