"""What an agent believes about its share of the load, one strategy per estimation mode."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from agents.guiding_wrench import make_estimator
from agents.load_belief import (
    BeliefSample,
    ConfiguredShare,
    ExcitedEstimate,
    KnownShare,
    TeamShareEstimate,
    initial_belief,
    make_belief,
)
from agents.model import RobotModel
from launch.run.inprocess import run_inprocess
from launch.scenarios.scenario import load_scenario
from swarm.config_agent import LoadBelief, WrenchEstimatorConfig
from swarm.messages import SensorReading
from swarm.robot_description import NEUTRAL_Q

DT = 0.001
G = np.array([0.0, 0.0, -1.0])  # unit gravity, base frame


def reading(t: float, grasp: bool = True) -> SensorReading:
    return SensorReading(
        round(t / DT),
        t,
        grasp,
        0.0,
        np.array(NEUTRAL_Q, dtype=float),
        np.zeros(7),
        np.zeros(7),
        np.zeros(6),
        np.array([0.0, 0.0, -1.0]),
        np.zeros(6),
    )


class Beliefs:
    """The `believe(mass, com)` callback, recorded."""

    def __init__(self):
        self.calls: list[tuple[float, np.ndarray]] = []

    def __call__(self, mass: float, com: np.ndarray) -> None:
        self.calls.append((mass, np.array(com)))


def strategy(cfg: LoadBelief):
    model = RobotModel(*initial_belief(cfg))
    model.update(np.array(NEUTRAL_Q, dtype=float), np.zeros(7))
    beliefs = Beliefs()
    estimator = make_estimator(model, WrenchEstimatorConfig(), DT)
    return make_belief(cfg, model, beliefs, estimator, DT), model, beliefs


@pytest.mark.parametrize(
    "cfg,mass,com",
    [
        (LoadBelief(share_mass=2.0, share_com=(0.0, 0.0, 0.1)), 2.0, (0.0, 0.0, 0.1)),
        (LoadBelief(share_mass=2.0, mass_bias=-0.2), 1.6, (0.0, 0.0, 0.0)),
        (LoadBelief(share_mass=-1.0), 0.0, (0.0, 0.0, 0.0)),
        (LoadBelief(share_mass=2.0, share="known", share_com=(0.1, 0.0, 0.0)), 0.0, (0.1, 0.0, 0.0)),
        (LoadBelief(share_mass=2.0, estimation="excite"), 0.0, (0.0, 0.0, 0.0)),
        (LoadBelief(share_mass=2.0, estimation="share"), 0.0, (0.0, 0.0, 0.0)),
    ],
)
def test_initial_belief(cfg, mass, com):
    m, c = initial_belief(cfg)
    assert m == pytest.approx(mass)
    np.testing.assert_allclose(c, com)
    s, model, _ = strategy(cfg)
    assert s.initial_mass == pytest.approx(mass) and model.share_mass == pytest.approx(mass)


@pytest.mark.parametrize(
    "cfg,cls",
    [
        (LoadBelief(), ConfiguredShare),
        (LoadBelief(share="known"), KnownShare),
        (LoadBelief(estimation="excite"), ExcitedEstimate),
        (LoadBelief(estimation="share"), TeamShareEstimate),
    ],
)
def test_make_belief_by_mode(cfg, cls):
    assert type(strategy(cfg)[0]) is cls


def test_the_configured_share_is_never_revised():
    s, _, beliefs = strategy(LoadBelief(share_mass=2.0, mass_bias=0.2))
    assert not s.drives_arm and s.estimate() is None
    for k in range(100):
        r = reading(k * DT)
        assert s.before_wrench(k, r) is None
        assert s.after_wrench(k, r, np.zeros(6), r.gravity, True) is None
    assert beliefs.calls == [] and s.initial_mass == pytest.approx(2.4)


def test_a_known_share_closed_from_the_start_is_taken_at_once():
    s, _, beliefs = strategy(LoadBelief(share_mass=2.0, share="known"))
    s.before_wrench(0, reading(0.0))
    assert beliefs.calls[0][0] == pytest.approx(2.0)


def test_a_known_share_ramps_in_when_the_grasp_closes():
    cfg = LoadBelief(share_mass=2.0, share="known", share_com=(0.0, 0.05, 0.0))
    s, model, beliefs = strategy(cfg)

    def believe(mass, com):  # what the agent does with a belief: its model takes it
        beliefs(mass, com)
        model.set_share(mass, com)

    s.believe = believe
    for k in range(1000):  # open until 0.5 s
        s.before_wrench(k, reading(k * DT, grasp=k * DT >= 0.5))
    masses = [m for m, _ in beliefs.calls]
    assert masses and masses[0] == pytest.approx(0.0, abs=1e-9)  # from the closing, not before
    assert np.all(np.diff(masses) > 0) and masses[-1] == pytest.approx(2.0)
    assert len(masses) == pytest.approx(0.3 / (10 * DT) + 1, abs=1)  # every 10 ms over 0.3 s
    np.testing.assert_allclose(beliefs.calls[-1][1], [0.0, 0.05, 0.0])


def test_a_team_share_estimate_waits_for_the_grasp_and_the_tare():
    s, _, beliefs = strategy(LoadBelief(estimation="share"))
    down = np.array([0.0, 0.0, -9.81 * 2.0, 0.0, 0.0, 0.0])  # 2 kg its model misses
    assert s.after_wrench(0, reading(0.0, grasp=False), down, G, True) is None
    assert s.after_wrench(0, reading(0.0), down, G, False) is None
    assert s.share.mass == 0.0 and beliefs.calls == []
    samples = [s.after_wrench(k, reading(k * DT), down, G, True) for k in range(1, 101)]
    got = [x for x in samples if x is not None]
    assert len(got) == 10 and all(isinstance(x, BeliefSample) for x in got)  # every 10th tick
    assert s.share.mass > 0 and beliefs.calls[-1][0] == s.share.mass
    assert s.estimate()["mass"] == s.share.mass


def test_an_excited_estimate_drives_the_arm_then_adopts_its_estimate(caplog):
    """A short excitation, in-process: the agent drives the excitation, then adopts its estimate
    and the law takes over; telemetry logs the estimate and reports it."""
    scn = load_scenario("estimate", duration=0.8, sets=["agent.excite_s=0.4", "agent.excite_after_s=0.1"])
    with caplog.at_level(logging.INFO, logger="swarm.agent"):
        sim, agents, telemetry = run_inprocess(scn)
    (agent,) = agents
    belief = agent.belief
    assert isinstance(belief, ExcitedEstimate) and not belief.drives_arm
    assert belief.adopted is not None and belief.adopted.t == pytest.approx(0.5, abs=2 * DT)
    assert agent.started and agent.faults == 0  # the law took over
    assert agent.model.share_mass == pytest.approx(max(0.0, belief.inertial.mass))
    assert "agent 0: estimated load" in caplog.text
    stats = telemetry[0].stats()
    assert stats["estimate"]["mass"] == belief.inertial.mass
    log = telemetry[0].logs()["inertial"]
    assert len(log) > 0 and log[0, 0] >= 0.1 - 1e-9  # samples from the excitation's start
    assert sim.stats()["missed_commands"] == 0
