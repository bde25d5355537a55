"""`swarm bench scale`: a run folder's figures, the CSV, the figure and the table, from
synthetic run folders (tests/system/test_bench.py runs it for real)."""

from __future__ import annotations

import csv
import json
import math

import pytest

from launch.bench import scale as bs
from launch.bench.scale import ScaleRow


def _run_folder(
    path, n, *, wait=900.0, agents=(100.0, 120.0, 200.0), variant="", passed=True, server=True, cpu=None
):
    """A folder as `swarm run` leaves it: summary.json, server.json, the agents' stats. `cpu`:
    the processes' loop CPU, {"server": s, "agents": [(s, steps), ...], "router": s}."""
    first = path / variant if variant else path
    (first / "agents").mkdir(parents=True)
    summary = {
        "scenario": "hold",
        "robots": n,
        "complete": server,
        "passed": passed and server,
        "rtf": 1.5 / n,
        "missed_commands": 0,
        "metrics": {"load_drift_m": 1e-5 * n, "max_tilt_deg": 0.01, "rtf": 1.5 / n},
        "checks": [
            {"name": "load_drift_m", "value": 1e-5 * n, "limit": 0.005, "passed": passed},
            {"name": "missed_commands", "value": 0, "limit": 0, "passed": True},
        ],
        "runs": [{"name": variant}],
    }
    (path / "summary.json").write_text(json.dumps(summary))
    if server:
        timing = {"publish_p50_us": 60.0 * n, "wait_p50_us": wait, "step_p50_us": 70.0, "tick_p50_us": 1100.0}
        timing |= {"tick_p99_us": 2500.0, "tick_mean_us": 1200.0}
        counters = {"timing": timing, "rtf": 1.5 / n, "missed_commands": 0, "ticks": 2000, "sim_time_s": 2.0}
        if cpu is not None:
            counters["loop_cpu_s"] = cpu["server"]
        (first / "server.json").write_text(json.dumps(counters))
    for i, p50 in enumerate(agents):
        stats = {"id": i, "compute_p50_us": p50}
        if cpu is not None and i < len(cpu["agents"]):
            stats |= dict(zip(("loop_cpu_s", "loop_steps"), cpu["agents"][i]))
        (first / "agents" / f"agent{i}.stats.json").write_text(json.dumps(stats))
    if cpu is not None and "router" in cpu:
        (first / "router.json").write_text(json.dumps({"loop_cpu_s": cpu["router"]}))
    return path


def test_a_run_folder_gives_its_row(tmp_path):
    r = bs.read_run(_run_folder(tmp_path / "n3", 3))
    assert r.robots == 3 and r.rtf == pytest.approx(0.5)
    assert (r.tick_p50_us, r.tick_p99_us) == (1100.0, 2500.0)
    assert r.physics_us == 70.0 and r.server_overhead_us == 180.0
    assert r.agent_step_p50_us == 120.0  # the median of the team's p50s
    assert r.transport_us == 780.0  # wait − agent step
    assert r.parts() == (70.0, 180.0, 780.0, 120.0)
    assert r.passed and r.complete and r.failed_checks == () and r.missed_commands == 0
    assert r.metrics == {"load_drift_m": pytest.approx(3e-5), "max_tilt_deg": 0.01}  # rtf has its column
    assert r.limits == {"load_drift_m": 0.005, "missed_commands": 0.0}


def test_the_cpu_columns_from_each_processs_loop_cpu():
    # a server at 0.5 ms of CPU per tick, agents at 0.2 and 0.3 ms (over their own step counts)
    loops = [(1.0, 2000), (0.392, 1960), (0.588, 1960)]
    per_robot, rtf = bs.cpu_columns(2, 1e-3, loops)
    assert per_robot == pytest.approx((0.5 + 0.2 + 0.3) / 2)  # ms of CPU per robot per tick
    assert rtf == pytest.approx(1e-3 / 0.5e-3)  # the busiest process, the server, sets the tick
    # the same T ticks for every process: Σ CPU / (N · T)
    assert bs.cpu_columns(3, 1e-3, [(1.2, 1000)] * 4)[0] == pytest.approx(4 * 1.2 / (3 * 1000) * 1e3)
    busy_agent = [(0.5, 1000), (0.9, 1000)]  # an agent busier than the server
    assert bs.cpu_columns(1, 2e-3, busy_agent)[1] == pytest.approx(2e-3 / 0.9e-3)


def test_the_cpu_columns_are_nan_without_every_processs_figures():
    for loops in ([], [(1.0, 2000), (math.nan, 1000)], [(1.0, 2000), (0.2, 0)]):
        assert all(math.isnan(v) for v in bs.cpu_columns(2, 1e-3, loops))


def test_a_run_folder_gives_its_cpu_columns(tmp_path):
    cpu = {"server": 1.0, "agents": [(0.392, 1960), (0.588, 1960)]}
    r = bs.read_run(_run_folder(tmp_path / "n2", 2, agents=(100.0, 120.0), cpu=cpu))
    assert r.cpu_per_robot_tick_ms == pytest.approx(0.5) and r.rtf_one_core_each == pytest.approx(2.0)
    routed = cpu | {"router": 1.6}  # a separate router: its CPU over the server's 2000 ticks
    r = bs.read_run(_run_folder(tmp_path / "r2", 2, agents=(100.0, 120.0), cpu=routed))
    assert r.cpu_per_robot_tick_ms == pytest.approx((0.5 + 0.2 + 0.3 + 0.8) / 2)
    assert r.rtf_one_core_each == pytest.approx(1 / 0.8)
    lost = {"server": 1.0, "agents": [(0.392, 1960)]}  # agent 1 wrote no loop figures
    r = bs.read_run(_run_folder(tmp_path / "l2", 2, agents=(100.0, 120.0), cpu=lost))
    assert math.isnan(r.cpu_per_robot_tick_ms) and bs._json_row(r)["rtf_one_core_each"] is None


def test_a_variant_run_a_failed_check_and_a_negative_transport(tmp_path):
    r = bs.read_run(_run_folder(tmp_path / "n2", 2, wait=50.0, variant="decoupled", passed=False))
    assert r.transport_us == 0.0 and r.agent_step_p50_us == 120.0  # read from the variant's folder
    assert not r.passed and r.failed_checks == ("load_drift_m",)


def test_a_run_without_server_counters_has_no_timing(tmp_path):
    r = bs.read_run(_run_folder(tmp_path / "n1", 1, server=False, agents=()))
    assert not r.complete and not r.passed
    assert all(math.isnan(v) for v in (r.tick_p50_us, r.physics_us, r.transport_us, r.agent_step_p50_us))
    assert math.isnan(r.cpu_per_robot_tick_ms) and math.isnan(r.rtf_one_core_each)
    assert bs._json_row(r)["tick_p50_us"] is None


def _rows(tmp_path) -> list[ScaleRow]:
    return [bs.read_run(_run_folder(tmp_path / f"n{n}", n, passed=n < 4)) for n in (1, 2, 4)]


def test_the_csv_has_a_row_per_team_size(tmp_path):
    rows = _rows(tmp_path)
    bs.write_csv(rows, tmp_path / "scale.csv")
    with open(tmp_path / "scale.csv") as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == [*bs.COLUMNS, "load_drift_m", "max_tilt_deg"]
    assert [int(t["robots"]) for t in table] == [1, 2, 4]
    assert [float(t["rtf"]) for t in table] == [1.5, 0.75, 0.375]
    assert [float(t["server_overhead_us"]) for t in table] == [60.0, 120.0, 240.0]
    assert float(table[1]["transport_us"]) == 780.0 and float(table[1]["physics_us"]) == 70.0
    assert [t["passed"] for t in table] == ["true", "true", "false"]
    assert table[2]["failed_checks"] == "load_drift_m" and table[0]["failed_checks"] == ""
    assert float(table[2]["load_drift_m"]) == pytest.approx(4e-5)


def test_the_figure_is_a_png_of_a_sane_size(tmp_path):
    from matplotlib.image import imread

    rows = _rows(tmp_path)
    bs.plot(rows, tmp_path / "scale.png", "hold")
    image = imread(tmp_path / "scale.png")
    height, width = image.shape[:2]
    assert width == 1200 and 600 <= height <= 1000  # 12 in at 100 dpi, one row of metrics
    assert image[..., :3].std() > 0.05  # something is drawn


def test_the_table(tmp_path):
    lines = bs.table(_rows(tmp_path))
    assert lines[0].split()[:3] == ["N", "rtf", "tick"]
    assert lines[1].split() == [
        *("1", "1.50", "1100", "2500", "70", "60", "780", "120"),
        *("nan", "nan"),  # no loop CPU in these folders
        *("0", "PASS"),
    ]
    assert lines[3].endswith("FAIL load_drift_m")
    assert lines[4].startswith("N=1: load_drift_m=1e-05")
    assert len(lines) == 7
