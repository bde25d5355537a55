"""The bump scenario in process: the decoupled team rides out a hit on a post."""

from __future__ import annotations

import numpy as np
import pytest

from launch.run.inprocess import run_inprocess
from launch.scenarios.scenario import load_scenario
from swarm import record_format as fmt


@pytest.fixture(scope="module")
def bumped():
    scn = load_scenario("bump_fixed")
    sim, agents, _ = run_inprocess(scn)
    tr = fmt.trajectory(sim.sink.messages, sim.n, 0.0, (0.0, 0.0, 0.0))
    return scn, sim, agents, tr


def test_the_load_hits_the_post_at_the_carry_speed_and_stays_there_once_let_go(bumped):
    scn, sim, _, tr = bumped
    t, f = tr["t"], np.linalg.norm(tr["contact_force"], axis=1)
    hit = np.flatnonzero(f > 1.0)
    assert len(hit)
    t_hit = t[hit[0]]
    assert 0.15 < np.linalg.norm(tr["load_twist"][hit[0] - 5, :2]) < 0.25
    # while pushed against it the post holds the leader's push (40 N), and nothing after
    pushing = (t > t_hit + 0.3) & (t < 2.3)
    assert np.median(f[pushing]) == pytest.approx(40.0, rel=0.15)
    assert f[t > 3.0].max() < 1.0
    # the peak of the impact is at the tick rate, and at least the sampled one
    assert sim.stats()["post_force_peak_n"] >= f.max() > 40.0
    after = t >= 2.3 + 0.5  # the release ramp has ended
    com = tr["load_com"][after]
    assert np.linalg.norm(com - com[0], axis=1).max() < 0.01


def test_a_bump_switches_nothing_stops_nobody_and_steps_no_torque_past_the_limit(bumped):
    _, sim, agents, tr = bumped
    assert all(not a.law.switches for a in agents)
    assert not sim.stats()["stopped_robots"]
    on = tr["t"] >= 0.5
    assert tr["cmd_step"][on].max() <= 1.0
    # the agents did not need their own limiter: the law followed the spike at its slew limit
    assert all(a.limiter.limit_clamps == 0 for a in agents)
    assert all(a.law.guide.clamps > 0 for a in agents)


@pytest.mark.slow  # a second bump run, without the slew limit
def test_without_the_slew_limit_the_law_would_step_its_torques_past_the_limit(bumped):
    """The same bump with the law following its wrench estimate at any rate: the agents' own
    limiters have to clamp the commands, beyond their first ticks' ramp from the brakes, which
    the slew-limited run has alone, and into the joints' torque limits."""
    _, _, slewed, _ = bumped
    scn = load_scenario("bump_fixed", sets=["agent.slew_force=1e9", "agent.slew_torque=1e9"])
    _, agents, _ = run_inprocess(scn)
    for a, b in zip(agents, slewed):
        assert a.limiter.rate_clamps > b.limiter.rate_clamps + 10
        assert a.limiter.limit_clamps > 0 == b.limiter.limit_clamps
