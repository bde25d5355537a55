"""The command line's options: checked before anything starts (one line, exit 2), the version, the
scenario list, and its wording (launch/cli.py, launch/run/text.py)."""

from __future__ import annotations

import re

import pytest

from launch.cli import main
from launch.cli_parser import link_delay
from launch.run.launcher import Placement
from launch.run.text import counted, link_lines, metric_lines
from launch.scenarios.scenario import scenario_names


def run_main(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's own exits (--help, --version, a bad option)
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0"])
@pytest.mark.parametrize("command", ["run", "server"])
def test_a_bad_duration_is_one_line_and_exit_2_before_anything_starts(capsys, command, value):
    code, out, err = run_main(capsys, command, "hold", "--duration", value)
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        f"swarm: error: --duration must be a positive number of seconds, got {float(value)}"
    ]


@pytest.mark.parametrize("port", ["0", "65536", "99999", "-5"])
def test_a_port_out_of_range_is_one_line_and_exit_2(capsys, port):
    code, _, err = run_main(capsys, "launch", "--port", port)
    assert code == 2 and err.strip() == f"swarm: error: --port must be between 1 and 65535, got {port}"


@pytest.mark.parametrize(
    "text, value", [("1", (1.0, 0.0)), ("1.5", (1.5, 0.0)), ("1±0.5", (1.0, 0.5)), ("1+-0.5", (1.0, 0.5))]
)
def test_a_link_delay_is_d_or_d_plus_minus_j_ms(text, value):
    assert link_delay(text) == value


@pytest.mark.parametrize("value", ["slow", "1±2", "-1", "nan", "1±nan", "101", "1±", "±1"])
def test_a_bad_link_delay_is_one_line_and_exit_2_before_anything_starts(capsys, value):
    code, out, err = run_main(capsys, "run", "hold", "--link-delay", value)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith("swarm: error: argument --link-delay: ") and repr(value) in err


def test_a_link_delay_is_for_agents_on_loopback_only(capsys):
    code = main(["run", "hold", "--link-delay", "1"], where=Placement(host="10.0.0.1"))
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == (
        "swarm: error: --link-delay relays on loopback only: it cannot go with agents on other hosts"
    )


def test_version_and_the_scenario_list(capsys):
    code, out, _ = run_main(capsys, "--version")
    assert code == 0 and out.startswith("force-swarm ")
    code, out, _ = run_main(capsys, "run", "--help")
    assert code == 0 and "scenarios:" in out
    listed = [ln.split()[0] for ln in out.split("scenarios:")[1].strip().splitlines()]
    assert listed == scenario_names()
    assert re.search(r"\n  fig2 +Paper Fig\. 2 \(§6\.1\)", out)  # the first sentence, not cut at "Fig."


def test_a_release_has_no_push_limits(capsys):
    _, out, _ = run_main(capsys, "leader", "release", "--help")
    assert "--max-force" not in out and "--ramp" in out
    _, out, _ = run_main(capsys, "leader", "push", "--help")
    assert "--max-force" in out


def test_wording():
    assert (
        counted(1, "robot") == "1 robot"
        and counted(4, "robot") == "4 robots"
        and counted(0, "agent") == "0 agents"
    )
    metrics = {f"variant{i}/remaining_frac": 1e-3 * i for i in range(40)}
    lines = metric_lines(metrics, width=100)
    assert len(lines) > 1 and all(len(ln) <= 100 and ln.startswith("  ") for ln in lines)
    items = [item for ln in lines for item in ln.strip().split(", ")]
    assert items == [f"{k}={v:.4g}" for k, v in metrics.items()]
    assert metric_lines({}) == [] and metric_lines({"a": 1.0}) == ["  a=1"]


def test_a_runs_link_is_one_line_of_its_setting_and_measured_holds():
    held = {"delay_ms": 1.0, "jitter_ms": 0.5, "chunks": 3000}
    held |= {"hold_p50_ms": 1.2, "hold_p99_ms": 2.51, "hold_min_ms": 0.6, "hold_max_ms": 4.0}
    assert link_lines(None) == [] and link_lines({}) == []
    assert link_lines({"run": held}) == [
        "  link 1 ± 0.5 ms one way, 3000 chunks held p50 1.200, p99 2.510, min 0.600, max 4.000 ms"
    ]
    none = held | {"chunks": 0, "hold_p50_ms": None}
    assert link_lines({"a": none, "b": None}) == [
        "  link a: 1 ± 0.5 ms one way: no chunk passed",
        "  link b: the relay wrote no measurements",
    ]


def test_launch_defaults_to_a_team_that_follows_its_leader():
    from launch.cli_parser import parser
    from launch.scenarios.scenario import load_scenario

    assert parser().parse_args(["launch"]).scenario == "team"
    scn = load_scenario("team").without_script()
    assert scn.robots == 4 and scn.config.robot.mobile and scn.script == ()
    assert scn.config.agent.switch.context_vectors == ((1, 1, 0, 0, 0, 1),)  # x, y, yaw follow
