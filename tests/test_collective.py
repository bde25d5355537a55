"""Issue 5: mobile bases, layouts, heading-frame contexts, and the fig5 scenario over processes."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from agents.selection import follows_yaw, heading_R_base, horizontal_projector, selection
from agents.context_switch import parse_context
from conftest import swarm
from launch.inprocess import run_inprocess
from physics_server.simulation import Simulation
from swarm import protocol
from swarm.config import load_scenario


# --- the task subspace in the robot's own frame ------------------------------------------------

def test_quarter_turn_headings_give_the_papers_binary_contexts():
    # a robot facing the beam (heading ±90°) sees fig5's heading-frame d1 = 011100 as 101010
    for heading in (math.pi / 2, -math.pi / 2):
        S = selection(parse_context("011100"), heading)
        own = (np.abs(S).sum(axis=0) > 0.5).astype(int)
        assert "".join(map(str, own)) == "101010"
        assert set(np.unique(S)) <= {-1.0, 0.0, 1.0}
    assert np.array_equal(selection(parse_context("110001"), 0.0), np.eye(6)[[0, 1, 5]])


def test_other_headings_give_a_rotated_orthonormal_subspace():
    S = selection(parse_context("100000"), math.radians(30))
    assert S.shape == (1, 6)
    np.testing.assert_allclose(S[0, :2], [math.cos(math.radians(30)), -math.sin(math.radians(30))])
    S = selection(parse_context("011100"), math.radians(45))
    np.testing.assert_allclose(S.dot(S.T), np.eye(3), atol=1e-12)
    # the heading-frame wrench it selects is the same whatever the heading
    w_base = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(S.dot(w_base), (heading_R_base(math.radians(45)).dot(w_base))[[1, 2, 3]])
    P = horizontal_projector(S)
    np.testing.assert_allclose(P.dot(P), P, atol=1e-12)  # a projector onto heading y only
    assert np.linalg.matrix_rank(P) == 1 and not follows_yaw(S)
    assert follows_yaw(selection(parse_context("110001"), 1.0))


# --- layouts and the mobile world ----------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 16])
def test_rows_layout_puts_robots_facing_each_other_along_a_beam(n):
    cfg = load_scenario("carry", robots=n, sets=["robot.mobile=false"])
    sim = Simulation(cfg)
    bases = sim.world.base_poses()
    assert len(bases) == n
    if n > 1:
        assert {round(b[2], 6) for b in bases} <= {round(math.pi / 2, 6), round(-math.pi / 2, 6)}
        half = sim.world.layout.load_half_size
        assert half[0] >= 0.35 * ((n + 1) // 2) - 1e-9 and abs(half[1] - 0.25) < 1e-9
        xs = sorted(b[0] for b in bases if b[1] < 0)
        assert np.all(np.diff(xs) >= 0.7 - 1e-9)  # bases 0.7 m apart
    # every hand starts welded where it grasps: TCP on the load's edge
    hands = sim.world.hand_poses()[:, :3]
    assert np.all(np.abs(hands[:, 2] - sim.world.layout.load_center[2]) < 1e-6)


def test_odometry_and_heading_follow_the_base():
    # grasps open, arms held up by their own gravity torque: the bases move freely
    cfg = load_scenario("carry", robots=2, sets=["sensors.noise=false", "world.grasp_close_s=100"])
    sim = Simulation(cfg)
    w = sim.world
    cmd = np.array([[0.2, 0.1, 0.3], [0.0, 0.0, 0.0]])
    dofs = np.concatenate([r.dof for r in w.robots])
    for _ in range(500):
        w.data.ctrl[w.act_ids] = w.data.qfrc_bias[dofs]
        w.drive_bases(cmd)
        mujoco.mj_step(w.model, w.data)
    s = protocol.decode_sensors(sim.sensor_message(0))
    np.testing.assert_allclose(s["base"][3:], cmd[0], atol=0.01)  # servoed velocity, own frame
    start, now = sim.sensors.start[0], w.base_poses()[0]
    assert abs(s["heading"] - now[2]) < 1e-9 and abs(s["base"][2] - (now[2] - start[2])) < 1e-9
    c, sn = math.cos(start[2]), math.sin(start[2])
    d = now[:2] - start[:2]
    np.testing.assert_allclose(s["base"][:2], [c * d[0] + sn * d[1], -sn * d[0] + c * d[1]], atol=1e-9)


def test_base_commands_are_limited_and_bad_ones_rejected():
    cfg = load_scenario("carry", robots=2)
    sim = Simulation(cfg)
    assert sim.command(0, protocol.encode_command(0, np.zeros(7), base=[5.0, 0.0, -9.0]))
    np.testing.assert_allclose(sim.base_cmd[0], [0.5, 0.0, -0.8])
    assert sim.stats()["base_clamps"] == 1
    bad = protocol.encode_command(0, np.zeros(7), base=[float("nan"), 0, 0])
    assert not sim.command(1, bad) and sim.stats()["rejected_messages"] == {"nonfinite": 1}


def test_a_mobile_team_carries_the_load_further_than_an_arm_reaches():
    cfg = load_scenario("carry", robots=2, duration=4.5)
    sim, agents = run_inprocess(cfg)
    w = sim.world
    travel = w.load_com()[0]
    base_travel = w.base_poses()[:, 0] - sim.sensors.start[:, 0]
    assert travel > 0.3  # along the leader's force
    np.testing.assert_allclose(base_travel, travel, atol=0.12)  # the bases came along
    assert abs(w.load_com()[2] - w.layout.load_center[2]) < 0.01
    assert all(a.faults == 0 for a in agents) and sim.stats()["missed_commands"] == 0


# --- fig5 over real processes, through the access-controlled router -----------------------------

def test_fig5_carries_then_every_robot_switches_alone_and_turns_the_load(tmp_path):
    out = tmp_path / "fig5"
    r = swarm("run", "fig5", "--out", str(out), timeout=600)
    s = json.loads((out / "summary.json").read_text())
    failed = [c for c in s["checks"] if not c["passed"]]
    assert r.returncode == 0 and not failed, (failed, r.stderr[-2000:])
    m = s["metrics"]
    assert m["stage1_travel_m"] >= 0.5 and m["stage1_offaxis_m"] <= 0.03
    assert m["stage2_rotation_deg"] >= 20 and m["stage2_drift_m"] <= 0.03
    assert m["robots_switched"] == 4 and m["switch_spread_s"] < 0.5
    assert m["internal_force_rms_n"] <= 20 and m["internal_moment_rms_nm"] > 0
    assert s["access_control"]
    for a in s["runs"][0]["agents"]:
        assert abs(a["estimate"]["mass"] - 2.0) < 0.1  # each agent's own share estimate
    assert (out / "fig5.png").stat().st_size > 20_000


def test_the_switch_watches_heading_axes_on_a_fixed_base_facing_sideways():
    """A robot facing +y (heading 90°) with d0 = 110001, d1 = 011100 in heading axes: a held
    torque about heading x (base −y) switches it to d1, which follows heading roll; a torque
    about base x (heading pitch, followed by no context) does not."""
    from agents.controller import DecoupledController
    from agents.model import RobotModel
    from swarm.config import DEFAULTS
    from swarm.robot_description import NEUTRAL_Q
    cfg = dict(DEFAULTS["agent"], contexts=["110001", "011100"], share_mass=0.0)
    model = RobotModel()
    q = np.array(NEUTRAL_Q, dtype=float)
    model.update(q, np.zeros(7))

    def hold(wrench):
        law = DecoupledController(cfg, 0.001)
        obs = {"t": 0.0, "q": q, "dq": np.zeros(7), "ddq": np.zeros(7), "wrench": wrench,
               "heading": math.pi / 2}
        law.start(model, obs)
        for k in range(2500):
            obs["t"] = k * 0.001
            law.torque(model, obs)
        return law.switches

    heading_roll = np.array([0, 0, 0, 0.0, -1.0, 0])  # base −y is heading +x at 90°
    base_roll = np.array([0, 0, 0, 1.0, 0.0, 0])      # base x is heading +y: pitch, still null
    (sw,) = hold(heading_roll)
    assert sw.dimension == "roll" and (sw.source, sw.target) == (0, 1)
    assert hold(base_roll) == []


def test_fig5_on_a_ring_of_three_uses_rotated_task_rows_and_passes():
    """Headings 180°, 300°, 60°: d1 = 011100 (heading y, z, roll) is no set of base axes, so each
    agent follows a rotated subspace; the team still switches alone and turns the load."""
    from launch.experiments import Run, evaluate
    cfg = load_scenario("fig5", robots=3, sets=["robots.layout=ring"])
    sim, agents = run_inprocess(cfg)
    S = agents[1].law.S
    assert S.shape == (3, 6) and 0.4 < abs(S[0, 0]) < 0.9 and 0.4 < abs(S[0, 1]) < 0.9
    run = Run("", cfg, sim.recorder.arrays(), sim.stats() | {"wall_time_s": 1.0, "sim_time_s": sim.time},
              [a.stats() | {"logs": a.logs()} for a in agents])
    metrics, checks = evaluate("fig5", [run])
    assert all(passed for *_, passed in checks), checks
    assert metrics["robots_switched"] == 3 and metrics["stage2_rotation_deg"] >= 20
