"""Helpers leave and join at run time (issue 15), in whole in-process runs: a helper lets go, backs
off and joins again while the others hold the load, on a fixed or a mobile base, and the team's
share estimates follow each change from their own wrists. tests/unit/physics_server/
test_leave_join.py has the world's side (what may be released and grasped, and when)."""

from __future__ import annotations

import numpy as np
import pytest

from launch.run.inprocess import run_inprocess
from launch.scenarios.scenario import load_scenario
from swarm import record_format as fmt

LEAVE_JOIN = ["world.leave_robot=3", "world.leave_s=1.0", "world.join_s=2.0"]


def hand_to_grasp(sim, msgs, i: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, distance (m) from robot i's TCP to its grasp point on the load) at every sample."""
    import mujoco

    eq = sim.world.grasp_eqs[i]
    anchor = sim.world.model.eq_data[eq, 0:3]
    loads, states = msgs[fmt.LOAD], msgs[fmt.robot_state(i)]
    t = np.array([m["t"] for m in loads])
    out = []
    for load, st in zip(loads, states):
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, np.array(load["pose"][3:7]))
        grasp = np.array(load["pose"][:3]) + R.reshape(3, 3) @ anchor
        out.append(np.linalg.norm(np.array(st["hand_pose"][:3]) - grasp))
    return t, np.array(out)


@pytest.fixture(scope="module")
def left_and_joined():
    scn = load_scenario("hold", robots=4, sets=[*LEAVE_JOIN, "scenario.duration=4.0"])
    return run_inprocess(scn)


def test_a_helper_leaves_backs_off_and_joins_again_and_the_others_hold_the_load(left_and_joined):
    sim, agents, _ = left_and_joined
    msgs = sim.sink.messages
    ev = [
        (e["kind"], e["robot"], e["t"]) for e in msgs[fmt.EVENTS] if e["kind"] in ("release", "join", "grasp")
    ]
    assert [(k, r) for k, r, _ in ev] == [("release", 3), ("join", 3), ("grasp", 3)]
    t_leave, t_ask, t_grasp = (t for _, _, t in ev)
    assert t_leave == pytest.approx(1.0) and t_ask == pytest.approx(2.0, abs=2e-3)
    assert 2.5 < t_grasp < 3.8  # back off 5 cm, come back, tare 0.3 s, take hold
    # the phases it went through, from its own grasp and its view of its handle alone
    phases = [ph for _, ph in agents[3].membership.log]
    assert phases == ["away", "approach", "tare", "insert", "close", "holding"]
    t, dist = hand_to_grasp(sim, msgs, 3)
    away = (t > 1.6) & (t < 2.0)
    assert 0.04 < dist[away].min() and dist[away].max() < 0.07  # backed off 5 cm, clear of the load
    assert dist[-1] < 1e-3  # on its handle again
    # three hold the weight of four: the load sags a few mm, and comes back up at least halfway
    # when four hold it (the joiner takes hold where the sagged load is, then lifts its share)
    t = np.array([m["t"] for m in msgs[fmt.LOAD]])
    pos = np.array([m["pose"][:3] for m in msgs[fmt.LOAD]])
    before = pos[t <= 1.0][-1]
    drop = before[2] - pos[(t > 1.0) & (t < t_grasp), 2].min()
    assert 0.001 < drop < 0.01
    assert np.linalg.norm(pos[-1] - before) < 0.6 * drop
    st = sim.stats()
    assert st["releases"] == [0, 0, 0, 1] and st["grasps"] == [0, 0, 0, 1] and not st["stopped_robots"]
    assert st["grips_refused"] == [0, 0, 0, 0]
    assert [c for _, c in agents[3].grasp_changes] == [False, True]
    assert agents[3].model.share_mass == pytest.approx(agents[0].model.share_mass)
    assert all(not a.grasp_changes for a in agents[:3])  # nobody told the others
    # its own log says what it believed: nothing while away, its share again once back
    beliefs = [(m["t"], b[1]) for m in msgs[fmt.robot_agent(3)] for b in m.get("beliefs", [])]
    away_beliefs = [mass for t, mass in beliefs if 1.0 < t < t_grasp]
    assert away_beliefs and all(mass == 0.0 for mass in away_beliefs)
    assert beliefs[-1][1] == pytest.approx(agents[0].model.share_mass)


@pytest.mark.slow  # a mobile team's 6 s
def test_a_helper_on_a_mobile_base_drives_back_to_a_moving_load():
    """The team carries the beam on; the helper that left is asked back a second later, 0.2 m
    behind, and its base drives it in to its handle, which it follows as the load moves."""
    sets = ["world.leave_robot=3", "world.leave_s=3.0", "world.join_s=4.0"]
    sim, agents, _ = run_inprocess(load_scenario("team", sets=sets))
    msgs = sim.sink.messages
    kinds = [(e["kind"], e["robot"]) for e in msgs[fmt.EVENTS] if e["kind"] in ("release", "join", "grasp")]
    assert kinds == [("release", 3), ("join", 3), ("grasp", 3)]
    phases = [ph for _, ph in agents[3].membership.log]
    assert phases == ["away", "approach", "tare", "insert", "close", "holding"]
    t, dist = hand_to_grasp(sim, msgs, 3)
    assert dist[(t > 4.0) & (t < 4.1)].max() > 0.15  # the load had gone on without it
    assert dist[-1] < 1e-3
    # it tared and took hold while the load was still carried (its hand follows the handle's
    # own motion), not once the leader had stopped pushing
    t_grasp = next(e["t"] for e in msgs[fmt.EVENTS] if e["kind"] == "grasp" and e["t"] > 4.0)
    speed = np.linalg.norm([m["twist"][:2] for m in msgs[fmt.LOAD] if m["t"] >= t_grasp][0])
    assert t_grasp < 8.5 and speed > 0.05
    assert not sim.stats()["stopped_robots"]
    assert agents[3].model.share_mass == pytest.approx(agents[0].model.share_mass)


@pytest.mark.slow  # two share runs of four robots
def test_the_others_learn_a_lost_helpers_weight_from_their_own_wrists():
    """`share`: four on bases take over an 8 kg beam from their wrists; robot 3 lets go at 6 s.
    Nobody tells the others: each sees its own residual along gravity persist with the load
    still, and takes it over (agents/share_estimator.py, docs/share-adaptation.md). By 9.5 s each
    remaining share is within 5 % of what its grasp now carries (the world's own grasp wrench)."""
    sets = ["scenario.duration=9.5", "world.leave_robot=3", "world.leave_s=6.0"]
    sim, agents, _ = run_inprocess(load_scenario("share", sets=sets))
    carried = np.abs(sim.sample().grasp_wrenches[:3, 2]) / 9.81  # kg each grasp holds up now
    assert carried.sum() == pytest.approx(8.0, rel=0.02)
    learned = np.array([a.belief.share.mass for a in agents[:3]])
    np.testing.assert_allclose(learned, carried, rtol=0.05)
    assert np.abs(learned - 2.0).max() > 0.5  # they did change: from 2 kg each, unevenly
    assert agents[3].model.share_mass == 0.0  # the one that left carries nothing
    # the same run with the shares frozen (the estimator's old rule: no residual beyond its band
    # is ever load): they stay at the four-robot share, a third of a kilogram or more off
    frozen, fagents, _ = run_inprocess(load_scenario("share", sets=[*sets, "agent.relearn_s=1e9"]))
    stale = np.array([a.belief.share.mass for a in fagents[:3]])
    np.testing.assert_allclose(stale, 2.0, atol=0.05)
    fcarried = np.abs(frozen.sample().grasp_wrenches[:3, 2]) / 9.81
    assert (np.abs(stale - fcarried) / fcarried).max() > 0.3


@pytest.mark.slow  # a share run of four robots
def test_a_helper_that_joins_again_takes_up_a_share_and_the_team_settles():
    """`share`, robot 3 leaves at 6 s and is asked back at 8 s. It takes hold where its hand is,
    takes up the share it carried when it let go, and the others' shares shrink: by the end every
    estimate is within 5 % of what its grasp carries, and none has run away (the team's split
    has a direction the load does not fix, along which a standing residual would drift it)."""
    sets = ["scenario.duration=14", "world.leave_robot=3", "world.leave_s=6.0", "world.join_s=8.0"]
    sim, agents, _ = run_inprocess(load_scenario("share", sets=sets))
    msgs = sim.sink.messages
    t_grasp = next(e["t"] for e in msgs[fmt.EVENTS] if e["kind"] == "grasp" and e["t"] > 8.0)
    assert t_grasp < 10.5
    carried = np.abs(sim.sample().grasp_wrenches[:, 2]) / 9.81
    learned = np.array([a.belief.share.mass for a in agents])
    assert carried.sum() == pytest.approx(8.0, rel=0.02)
    np.testing.assert_allclose(learned, carried, rtol=0.05)
    assert learned[3] > 0.5 and learned.min() > 0.5 and learned.max() < 3.5
    # the three that carried it alone gave some of it back
    alone = [
        [b[1] for m in msgs[fmt.robot_agent(i)] for b in m.get("beliefs", []) if b[0] < t_grasp][-1]
        for i in range(3)
    ]
    assert learned[:3].sum() < sum(alone) - 0.5
