"""Scenario configuration: the hold scenario, --set parsing, and one-line errors."""

from __future__ import annotations

import pytest

from swarm.config import DEFAULTS, ConfigError, agent_config, load_mass, load_scenario


def config_error(*args, **kw) -> str:
    """The message of the ConfigError that load_scenario(*args, **kw) raises."""
    with pytest.raises(ConfigError) as info:
        load_scenario(*args, **kw)
    text = str(info.value)
    assert text and "\n" not in text
    return text


def with_set(assignment: str) -> dict:
    return load_scenario("hold", sets=[assignment])


def write_toml(tmp_path, text: str):
    path = tmp_path / "custom.toml"
    path.write_text(text)
    return str(path)


def test_hold_scenario():
    cfg = load_scenario("hold")
    assert cfg["scenario"]["name"] == "hold"
    assert cfg["scenario"]["duration"] == 3.0
    assert cfg["robots"]["count"] == 4
    assert cfg["leader"]["script"] == [{"t": 0.5, "force": [10.0, 5.0, 0.0], "duration": 0.5,
                                        "ramp": 0.05}]
    assert cfg["checks"]["drift_max_m"] == 0.005


def test_robots_and_duration_override():
    cfg = load_scenario("hold", robots=7, duration=1.25)
    assert cfg["robots"]["count"] == 7
    assert cfg["scenario"]["duration"] == 1.25


def test_loading_does_not_mutate_defaults():
    cfg = load_scenario("hold", sets=["load.com=0.1,0.2,0.3"])
    cfg["robots"]["grasp_q"][0] = 99.0
    assert DEFAULTS["load"]["com"] == [0.0, 0.0, 0.0]
    assert DEFAULTS["robots"]["grasp_q"][0] == 0.0
    assert DEFAULTS["leader"]["script"] == []


@pytest.mark.parametrize("assignment,section,key,expected", [
    ("load.mass=8", "load", "mass", 8.0),
    ("load.com=0.02,0,0.01", "load", "com", [0.02, 0.0, 0.01]),
    ("load.com= 0.02, 0 ,0.01 ", "load", "com", [0.02, 0.0, 0.01]),
    ("sensors.noise=false", "sensors", "noise", False),
    ("sensors.noise=on", "sensors", "noise", True),
    ("robots.count=2", "robots", "count", 2),
    ("server.mode=realtime", "server", "mode", "realtime"),
])
def test_set_parses_to_the_default_type(assignment, section, key, expected):
    value = with_set(assignment)[section][key]
    assert value == expected
    assert type(value) is type(expected)
    if isinstance(expected, list):
        assert all(type(v) is float for v in value)


def test_later_set_wins():
    cfg = load_scenario("hold", sets=["load.mass=8", "load.mass=3.5"])
    assert cfg["load"]["mass"] == 3.5


def test_robots_argument_overrides_set():
    assert load_scenario("hold", robots=3, sets=["robots.count=2"])["robots"]["count"] == 3


@pytest.mark.parametrize("assignment,words", [
    ("load.mas=1", ["unknown key", "load.mas"]),
    ("lod.mass=1", ["unknown key", "lod.mass"]),
    ("load.mass", ["KEY=VALUE", "load.mass"]),
    ("load.mass=abc", ["load.mass", "abc", "float"]),
    ("robots.count=2.5", ["robots.count", "int"]),
    ("sensors.noise=maybe", ["sensors.noise", "true or false"]),
    ("load.mass=nan", ["load.mass", "must be finite", "nan"]),
    ("load.mass=inf", ["load.mass", "must be finite", "inf"]),
    ("load.com=1,nan,0", ["load.com", "must be finite"]),
    ("load.com=1,2", ["load.com", "expected 3 numbers, got 2"]),
    ("leader.script=1", ["leader.script", "scenario"]),
    ("server.mode=fast", ["server.mode", "lockstep", "realtime"]),
    ("load.share_per_robot=-1", ["load.mass must be positive"]),
])
def test_bad_set_is_a_clear_config_error(assignment, words):
    text = config_error("hold", sets=[assignment])
    for w in words:
        assert w in text


@pytest.mark.parametrize("robots", [0, 17, -1])
def test_robots_out_of_range(robots):
    assert f"between 1 and 16, got {robots}" in config_error("hold", robots=robots)


def test_robots_out_of_range_by_set():
    assert "got 17" in config_error("hold", sets=["robots.count=17"])


@pytest.mark.parametrize("robots", [1, 16])
def test_robots_range_ends_are_accepted(robots):
    assert load_scenario("hold", robots=robots)["robots"]["count"] == robots


def test_unknown_scenario_lists_known():
    text = config_error("no_such_scenario")
    assert "no_such_scenario" in text
    assert "known:" in text and "hold" in text.split("known:")[1]


def test_scenario_file_by_path(tmp_path):
    cfg = load_scenario(write_toml(tmp_path, '[load]\nmass = 3.0\ncom = [0.01, 0, 0]\n'))
    assert cfg["scenario"]["name"] == "custom"
    assert cfg["load"]["mass"] == 3.0 and cfg["load"]["com"] == [0.01, 0.0, 0.0]
    assert cfg["robots"]["count"] == 4 and cfg["leader"]["script"] == []


@pytest.mark.parametrize("text,words", [
    ("[load]\nmas = 3.0\n", ["custom.toml", "unknown key load.mas"]),
    ("[bogus]\nx = 1\n", ["custom.toml", "unknown section [bogus]"]),
    ("load = 3\n", ["custom.toml", "[load] must be a table"]),
    ("[load]\nmass = \"heavy\"\n", ["load.mass", "heavy"]),
    ("[load\nmass = 1\n", ["custom.toml", "invalid TOML"]),
    ("[[leader.script]]\nforce = [1.0, 0, 0]\n", ["leader.script[0]"]),
    ("[[leader.script]]\nt = 1.0\npush = 3\n", ["leader.script[0]"]),
])
def test_bad_scenario_file(tmp_path, text, words):
    message = config_error(write_toml(tmp_path, text))
    for w in words:
        assert w in message


@pytest.mark.parametrize("count,mass,expected", [(4, 0.0, 8.0), (1, 0.0, 2.0), (16, 0.0, 32.0),
                                                 (4, 5.5, 5.5)])
def test_load_mass(count, mass, expected):
    cfg = load_scenario("hold", robots=count, sets=[f"load.mass={mass}"])
    assert load_mass(cfg) == pytest.approx(expected)


def test_load_mass_uses_share_per_robot():
    cfg = load_scenario("hold", robots=3, sets=["load.share_per_robot=1.5"])
    assert load_mass(cfg) == pytest.approx(4.5)


def test_agent_config_defaults():
    assert agent_config({}) == DEFAULTS["agent"]
    assert agent_config({}) is not DEFAULTS["agent"]


def test_agent_config_coerces_values():
    a = agent_config({"k_pos": 1500, "share_com": [0, 0, 0.1], "share_mass": 2})
    assert a["k_pos"] == 1500.0 and type(a["k_pos"]) is float
    assert a["share_com"] == [0.0, 0.0, 0.1]
    assert a["share_mass"] == 2.0
    assert a["d_pos"] == DEFAULTS["agent"]["d_pos"]


@pytest.mark.parametrize("values,words", [
    ({"kp": 1.0}, ["unknown key agent.kp"]),
    ({"controller": "wobble"}, ["agent.controller", "hold"]),
    ({"k_pos": "stiff"}, ["agent.k_pos"]),
    ([1, 2], ["must be a table"]),
])
def test_agent_config_rejects(values, words):
    with pytest.raises(ConfigError) as info:
        agent_config(values)
    for w in words:
        assert w in str(info.value)
def test_bool_is_not_an_int(tmp_path):
    """config.py _coerce: `count = true` in a scenario file is accepted as 1 robot."""
    p = tmp_path / "b.toml"
    p.write_text("[robots]\ncount = true\n")
    with pytest.raises(ConfigError):
        load_scenario(str(p))


def test_negative_load_mass_is_rejected():
    """config.py load_mass/validate: load.mass=-1 silently becomes share_per_robot × count."""
    with pytest.raises(ConfigError):
        load_scenario("hold", sets=["load.mass=-1"])
