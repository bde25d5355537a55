"""Typed configuration: the agent's table, flat tables ↔ dataclasses, contexts and presets."""

from __future__ import annotations

import dataclasses
import logging

import pytest

from swarm import config_agent
from swarm.config import LoadConfig, SensorNoise, SwarmConfig, agent_config
from swarm.config_agent import (
    PAPER_GAINS,
    AgentConfig,
    BaselineGains,
    DecoupledGains,
    SwitchConfig,
    parse_context,
    with_preset,
)
from swarm.config_tables import ConfigError, defaults_table, to_table


def test_agent_config_defaults():
    assert agent_config({}) == AgentConfig()
    assert to_table(agent_config({})) == defaults_table(AgentConfig)
    assert to_table(agent_config({})) is not to_table(agent_config({}))  # a fresh table each time
    with pytest.raises(dataclasses.FrozenInstanceError):
        agent_config({}).controller = "free"  # type: ignore[misc]


def test_agent_config_coerces_values():
    a = agent_config({"k_pos": 1500, "share_com": [0, 0, 0.1], "share_mass": 2})
    assert a.baselines.k_pos == 1500.0 and type(a.baselines.k_pos) is float
    assert a.load.share_com == (0.0, 0.0, 0.1)
    assert to_table(a)["share_com"] == [0.0, 0.0, 0.1]
    assert a.load.share_mass == 2.0 and type(a.load.share_mass) is float
    assert a.baselines.d_pos == BaselineGains().d_pos
    assert to_table(a)["d_pos"] == defaults_table(AgentConfig)["d_pos"]


@pytest.mark.parametrize(
    "values,words",
    [
        ({"kp": 1.0}, ["unknown key agent.kp"]),
        ({"controller": "wobble"}, ["agent.controller", "hold"]),
        ({"k_pos": "stiff"}, ["agent.k_pos"]),
        ([1, 2], ["must be a table"]),
    ],
)
def test_agent_config_rejects(values, words):
    with pytest.raises(ConfigError) as info:
        agent_config(values)
    for w in words:
        assert w in str(info.value)


def test_agent_config_unknown_key_wording():
    with pytest.raises(ConfigError) as info:
        agent_config({"kp": 1.0})
    assert str(info.value) == "agent config: unknown key agent.kp"
    with pytest.raises(ConfigError) as info:
        agent_config({"controller": "wobble"})
    assert all(c in str(info.value) for c in ("decoupled", "free", "amplify", "hold"))


def test_agent_config_takes_agent_sets_only():
    a = agent_config({"controller": "hold"}, ["agent.k_pos=1200", "agent.contexts=110001,000110"])
    assert a.controller == "hold" and a.baselines.k_pos == 1200.0
    assert a.switch.contexts == ("110001", "000110")
    with pytest.raises(ConfigError) as info:
        agent_config({}, ["load.mass=3"])
    assert "agent.*" in str(info.value)
    with pytest.raises(ConfigError) as info:
        agent_config({}, ["agent.kp=3"])
    assert "agent.kp" in str(info.value)


def test_to_table_and_back():
    a = agent_config(
        {
            "controller": "amplify",
            "contexts": ["111001", "010110"],
            "gamma": 3.0,
            "share_com": [0.01, 0.02, 0.03],
            "estimation": "share",
            "mobile": True,
        }
    )
    table = to_table(a)
    assert table["contexts"] == ["111001", "010110"] and table["gamma"] == 3.0
    assert table["mobile"] is True and table["estimation"] == "share"
    assert agent_config(table) == a
    cfg = SwarmConfig(load=LoadConfig(mass=3.0, com=(0.1, 0.0, 0.0)))
    assert SwarmConfig.from_tables(cfg.to_tables()) == cfg


def test_defaults_table_is_flat_with_lists():
    t = defaults_table(AgentConfig)
    assert t["controller"] == "decoupled" and t["contexts"] == ["110001"]
    assert t["kv"] == [240.0, 120.0, 120.0, 120.0, 120.0, 120.0, 120.0]
    assert t["share_mass"] == -1.0 and t["switch_filter_hz"] == 1.5
    assert defaults_table(SensorNoise)["noise"] is True  # the field `enabled` keeps its key


def test_swarm_config_refuses_unknown_sections_and_bad_values():
    with pytest.raises(ConfigError) as info:
        SwarmConfig.from_tables({"bogus": {}}, "config.json")
    assert "unknown section [bogus]" in str(info.value)
    with pytest.raises(ConfigError) as info:
        SwarmConfig.from_tables({"robots": {"count": 17}})
    assert "robots: must be between 1 and 16, got 17" in str(info.value)


def test_sensor_noise_off():
    noise = SwarmConfig.from_tables({"sensors": {"noise": False}}).sensors
    assert noise == SensorNoise(enabled=False) and not noise.enabled
    assert to_table(noise)["noise"] is False


# --- contexts -------------------------------------------------------------------------------------


def test_parse_context_gives_six_floats():
    assert parse_context("110001") == (1.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    assert all(type(v) is float for v in parse_context("000110"))
    assert SwitchConfig(contexts=("111001", "010110")).context_vectors == (
        (1.0, 1.0, 1.0, 0.0, 0.0, 1.0),
        (0.0, 1.0, 0.0, 1.0, 1.0, 0.0),
    )


@pytest.mark.parametrize("bad", ["11000", "11000x", "1100012"])
def test_parse_context_rejects_bad_strings(bad):
    with pytest.raises(ConfigError):
        parse_context(bad)
    with pytest.raises(ConfigError):
        SwitchConfig(contexts=(bad,))
    with pytest.raises(ConfigError) as info:
        agent_config({"contexts": [bad]})
    assert "agent.contexts" in str(info.value)


def test_switch_needs_a_context():
    with pytest.raises(ConfigError):
        SwitchConfig(contexts=())


# --- gains ----------------------------------------------------------------------------------------


def test_gamma_warning(caplog, monkeypatch):
    # the warning may be given once per process and value: start this test with none given yet
    monkeypatch.setattr(config_agent, "_WARNED_GAMMAS", set(), raising=False)
    with caplog.at_level(logging.WARNING, logger="swarm.config"):
        DecoupledGains(gamma=2.0)
    assert "gamma = 2.0 <= 2" in caplog.text
    assert [r.name for r in caplog.records] == ["swarm.config"]
    assert caplog.records[0].levelno == logging.WARNING
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="swarm.config"):
        DecoupledGains(gamma=2.5)
    assert caplog.text == ""


def test_paper_preset_replaces_the_papers_fields_only():
    a = agent_config({"preset": "paper", "kn_pos": 1234.0, "dx_pos": 77.0})
    g = a.law_gains
    assert g.dx_pos == PAPER_GAINS.dx_pos == 5.0 and g.ke_pos == 0.2 and g.gamma == 2.5
    assert g.null_stiffness == "joint" and g.kv == (240.0,) + (120.0,) * 6
    assert g.kn_pos == 1234.0  # not one of the paper's fields: the agent's own value stays
    assert a.gains.dx_pos == 77.0  # the configured gains are unchanged; the preset is applied
    assert agent_config({"dx_pos": 77.0}).law_gains.dx_pos == 77.0
    assert with_preset(DecoupledGains(), "default") == DecoupledGains()
    with pytest.raises(ConfigError):
        with_preset(DecoupledGains(), "fast")


# --- each robot's arm (issue 16) --------------------------------------------------------------


def test_robot_model_sets_every_robot_and_robots_models_sets_them_one_by_one():
    assert SwarmConfig().models == ("panda",) * 4
    one = SwarmConfig.from_tables({"robot": {"model": "ur5"}, "robots": {"count": 3}})
    assert one.models == ("ur5",) * 3
    mixed = SwarmConfig.from_tables({"robots": {"count": 4, "models": "panda,xarm7,ur5,kinova"}})
    assert mixed.models == ("panda", "xarm7", "ur5", "kinova")
    # a list shorter than the team goes round it; robots.models wins over robot.model
    cycled = SwarmConfig.from_tables(
        {"robot": {"model": "ur5"}, "robots": {"count": 5, "models": "panda,kinova"}}
    )
    assert cycled.models == ("panda", "kinova", "panda", "kinova", "panda")


@pytest.mark.parametrize(
    "tables,key",
    [
        ({"robot": {"model": "ur10"}}, "robot.model"),
        ({"robots": {"models": "panda,franka"}}, "robots.models"),
        ({"agent": {"model": "z1"}}, "agent.model"),
    ],
)
def test_an_unknown_robot_model_is_refused_in_one_line_naming_the_known_ones(tables, key):
    with pytest.raises(ConfigError) as err:
        SwarmConfig.from_tables(tables)
    message = str(err.value)
    assert "\n" not in message and key in message
    assert "known: kinova, panda, ur5, xarm7" in message


def test_the_model_names_here_are_the_arms_described():
    from swarm import arms

    assert tuple(arms.arm_names()) == config_agent.ROBOT_MODELS
