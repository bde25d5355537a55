"""Scenario loading: the hold scenario, --set parsing, variants, and one-line errors."""

from __future__ import annotations

import dataclasses

import pytest

from launch.scenarios.scenario import Checks, Scenario, Variant, load_scenario
from swarm.config import LoadConfig, SwarmConfig, TeamConfig
from swarm.config_agent import AgentConfig
from swarm.config_tables import ConfigError, defaults_table


def config_error(*args, **kw) -> str:
    """The message of the ConfigError that load_scenario(*args, **kw) raises."""
    with pytest.raises(ConfigError) as info:
        load_scenario(*args, **kw)
    text = str(info.value)
    assert text and "\n" not in text
    return text


def with_set(assignment: str) -> Scenario:
    return load_scenario("hold", sets=[assignment])


def write_toml(tmp_path, text: str):
    path = tmp_path / "custom.toml"
    path.write_text(text)
    return str(path)


def test_hold_scenario():
    scn = load_scenario("hold")
    assert isinstance(scn.config, SwarmConfig) and isinstance(scn.checks, Checks)
    assert scn.name == "hold" and scn.config.scenario.name == "hold"
    assert scn.kind == "hold"
    assert scn.duration == 3.0
    assert scn.robots == 4 and scn.config.robots.count == 4
    assert scn.script == ({"t": 0.5, "force": [10.0, 5.0, 0.0], "duration": 0.5, "ramp": 0.05},)
    assert scn.checks.drift_max_m == 0.005
    assert scn.variants == ()


def test_robots_and_duration_override():
    scn = load_scenario("hold", robots=7, duration=1.25)
    assert scn.config.robots.count == 7 and scn.robots == 7
    assert scn.duration == 1.25


def test_loading_does_not_mutate_defaults():
    scn = load_scenario("hold", sets=["load.com=0.1,0.2,0.3"])
    assert scn.config.load.com == (0.1, 0.2, 0.3)
    tables = scn.tables()
    tables["robots"]["grasp_q"][0] = 99.0
    tables["load"]["com"][0] = 99.0
    assert scn.tables()["robots"]["grasp_q"][0] == 0.0  # tables() hands out copies
    assert scn.config.robots.grasp_q[0] == 0.0
    assert defaults_table(LoadConfig)["com"] == [0.0, 0.0, 0.0]
    assert defaults_table(TeamConfig)["grasp_q"][0] == 0.0
    assert LoadConfig().com == (0.0, 0.0, 0.0) and TeamConfig().grasp_q[0] == 0.0
    assert load_scenario("hold").config.load.com == (0.0, 0.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        scn.config.load.mass = 3.0  # type: ignore[misc]


def test_a_scenario_without_a_script_has_none(tmp_path):
    scn = load_scenario(write_toml(tmp_path, "[load]\nmass = 3.0\n"))
    assert scn.script == ()
    assert load_scenario("hold").without_script().script == ()
    assert load_scenario("hold").script != ()  # without_script left the file's scenario alone


@pytest.mark.parametrize(
    "assignment,section,key,expected",
    [
        ("load.mass=8", "load", "mass", 8.0),
        ("load.com=0.02,0,0.01", "load", "com", [0.02, 0.0, 0.01]),
        ("load.com= 0.02, 0 ,0.01 ", "load", "com", [0.02, 0.0, 0.01]),
        ("sensors.noise=false", "sensors", "noise", False),
        ("sensors.noise=on", "sensors", "noise", True),
        ("robots.count=2", "robots", "count", 2),
        ("server.mode=realtime", "server", "mode", "realtime"),
    ],
)
def test_set_parses_to_the_default_type(assignment, section, key, expected):
    value = with_set(assignment).tables()[section][key]
    assert value == expected
    assert type(value) is type(expected)
    if isinstance(expected, list):
        assert all(type(v) is float for v in value)


@pytest.mark.parametrize(
    "assignment,path,expected",
    [
        ("load.mass=8", ("load", "mass"), 8.0),
        ("load.com=0.02,0,0.01", ("load", "com"), (0.02, 0.0, 0.01)),
        ("sensors.noise=false", ("sensors", "enabled"), False),
        ("sensors.noise=on", ("sensors", "enabled"), True),
        ("robots.count=2", ("robots", "count"), 2),
        ("server.mode=realtime", ("server", "mode"), "realtime"),
        ("agent.k_pos=1500", ("agent", "baselines", "k_pos"), 1500.0),
        ("agent.contexts=110001,000110", ("agent", "switch", "contexts"), ("110001", "000110")),
    ],
)
def test_set_reaches_the_typed_config(assignment, path, expected):
    value = with_set(assignment).config
    for name in path:
        value = getattr(value, name)
    assert value == expected and type(value) is type(expected)


def test_later_set_wins():
    scn = load_scenario("hold", sets=["load.mass=8", "load.mass=3.5"])
    assert scn.config.load.mass == 3.5


def test_robots_argument_overrides_set():
    assert load_scenario("hold", robots=3, sets=["robots.count=2"]).config.robots.count == 3


@pytest.mark.parametrize(
    "assignment,words",
    [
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
    ],
)
def test_bad_set_is_a_clear_config_error(assignment, words):
    text = config_error("hold", sets=[assignment])
    for w in words:
        assert w in text


def test_exact_wording_of_set_errors():
    assert "unknown key 'load.mas'" in config_error("hold", sets=["load.mas=1"])
    assert "load.mass: must be finite, got 'nan'" in config_error("hold", sets=["load.mass=nan"])
    assert (
        config_error("hold", sets=["leader.script=1"])
        == "leader.script cannot be set from the command line; edit the scenario"
    )


@pytest.mark.parametrize("robots", [0, 17, -1])
def test_robots_out_of_range(robots):
    assert f"between 1 and 16, got {robots}" in config_error("hold", robots=robots)


def test_robots_out_of_range_by_set():
    assert "got 17" in config_error("hold", sets=["robots.count=17"])
    assert "robots: must be between 1 and 16, got 17" in config_error("hold", robots=17)


@pytest.mark.parametrize("robots", [1, 16])
def test_robots_range_ends_are_accepted(robots):
    assert load_scenario("hold", robots=robots).config.robots.count == robots


def test_unknown_scenario_lists_known():
    text = config_error("no_such_scenario")
    assert "no_such_scenario" in text
    assert "known:" in text and "hold" in text.split("known:")[1]


def test_scenario_file_by_path(tmp_path):
    scn = load_scenario(write_toml(tmp_path, "[load]\nmass = 3.0\ncom = [0.01, 0, 0]\n"))
    assert scn.name == "custom"
    assert scn.config.load.mass == 3.0 and scn.config.load.com == (0.01, 0.0, 0.0)
    assert scn.tables()["load"]["com"] == [0.01, 0.0, 0.0]
    assert scn.config.robots.count == 4 and scn.script == ()


@pytest.mark.parametrize(
    "text,words",
    [
        ("[load]\nmas = 3.0\n", ["custom.toml", "unknown key load.mas"]),
        ("[bogus]\nx = 1\n", ["custom.toml", "unknown section [bogus]"]),
        ("load = 3\n", ["custom.toml", "[load] must be a table"]),
        ('[load]\nmass = "heavy"\n', ["load.mass", "heavy"]),
        ("[load\nmass = 1\n", ["custom.toml", "is not valid TOML"]),
        ("[[leader.script]]\nforce = [1.0, 0, 0]\n", ["leader.script[0]"]),
        ("[[leader.script]]\nt = 1.0\npush = 3\n", ["leader.script[0]"]),
    ],
)
def test_bad_scenario_file(tmp_path, text, words):
    message = config_error(write_toml(tmp_path, text))
    for w in words:
        assert w in message


@pytest.mark.parametrize(
    "count,mass,expected", [(4, 0.0, 8.0), (1, 0.0, 2.0), (16, 0.0, 32.0), (4, 5.5, 5.5)]
)
def test_load_mass(count, mass, expected):
    scn = load_scenario("hold", robots=count, sets=[f"load.mass={mass}"])
    assert scn.config.load_mass == pytest.approx(expected)


def test_load_mass_uses_share_per_robot():
    scn = load_scenario("hold", robots=3, sets=["load.share_per_robot=1.5"])
    assert scn.config.load_mass == pytest.approx(4.5)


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


def test_unknown_scenario_kind_is_refused(tmp_path):
    assert "scenario.kind" in config_error(write_toml(tmp_path, '[scenario]\nkind = "nope"\n'))


# --- variants and overrides on a loaded scenario ----------------------------------------------


def test_variants_carry_their_own_overrides():
    scn = load_scenario("fig3")
    assert [v.name for v in scn.variants] == ["decoupled", "free"]
    free = scn.variant(scn.variants[1])
    assert free.config.agent.controller == "free" and free.config.agent.baselines.free_damping == 0.5
    assert free.variants == () and free.script == scn.script
    assert scn.config.agent.controller == "decoupled"  # the scenario itself is unchanged
    mismatch = load_scenario("mismatch")
    assert [v.report_only for v in mismatch.variants] == [False, False, True, True]
    assert mismatch.variants[2] == Variant(
        "minus20_noke", ("agent.mass_bias=-0.2", "agent.ke_pos=0", "agent.ke_rot=0"), True
    )
    noke = mismatch.variant(mismatch.variants[2])
    assert noke.config.agent.gains.ke_pos == 0.0 and noke.config.agent.load.mass_bias == -0.2


def test_with_sets_returns_a_new_scenario():
    scn = load_scenario("hold", robots=2)
    other = scn.with_sets(["load.mass=5", "agent.controller=free"])
    assert other.config.load.mass == 5.0 and other.config.agent.controller == "free"
    assert other.robots == 2 and other.script == scn.script and other.name == "hold"
    assert scn.config.load.mass == 0.0 and scn.config.agent.controller == "hold"
    with pytest.raises(ConfigError) as info:
        scn.with_sets(["leader.script=1"])
    assert "leader.script" in str(info.value)


def test_a_bad_variant_fails_when_the_scenario_loads(tmp_path):
    text = '[[variants]]\nname = "bad"\nset = ["load.mas=1"]\n'
    assert "load.mas" in config_error(write_toml(tmp_path, text))
    assert "variants[0]" in config_error(write_toml(tmp_path, "[[variants]]\nset = []\n"))


def test_tables_is_flat_per_section_with_lists():
    t = load_scenario("hold").tables()
    assert set(t) == {
        "scenario",
        "robots",
        "robot",
        "load",
        "world",
        "sensors",
        "server",
        "leader",
        "agent",
        "team",
        "course",
        "checks",
    }
    assert t["checks"]["drift_max_m"] == 0.005
    assert t["agent"]["controller"] == "hold" and t["agent"]["contexts"] == ["110001"]
    assert t["sensors"]["noise"] is True and "enabled" not in t["sensors"]
    assert set(t["agent"]) == set(defaults_table(AgentConfig))
