"""`swarm config SCENARIO` (launch/scenarios/config_listing.py): every --set key, its value, default and
meaning."""

from __future__ import annotations

from launch.scenarios.config_listing import lines, listing
from launch.scenarios.scenario import TABLES, load_scenario
from swarm.config_tables import keys_of


def test_every_key_is_listed_and_each_one_is_a_key_that_set_takes():
    scn = load_scenario("fig5")
    rows = listing(scn)
    assert [r.key for r in rows] == [f"{s}.{k}" for s, cls in TABLES.items() for k in keys_of(cls)]
    scalars = [r for r in rows if isinstance(r.value, (int, float, str, bool)) and r.key != "scenario.name"]
    for r in scalars[::8]:  # a spread across every section (each round trip loads the scenario)
        value = str(r.value).lower() if isinstance(r.value, bool) else str(r.value)
        again = load_scenario("fig5", sets=[f"{r.key}={value}"])
        assert {x.key: x.value for x in listing(again)}[r.key] == r.value, r.key


def test_values_defaults_and_meanings():
    scn = load_scenario("fig5", sets=["load.mass=9", "agent.sensor_timeout_s=3"])
    rows = {r.key: r for r in listing(scn)}
    assert rows["load.mass"].value == 9.0 and rows["load.mass"].default == 0.0
    assert rows["agent.sensor_timeout_s"].value == 3.0 and rows["agent.sensor_timeout_s"].doc.startswith("s:")
    assert rows["robot.mobile"].value is True and rows["robot.mobile"].default is False
    text = "\n".join(lines(scn))
    assert "load.mass = 9" in text and "* (default 0)" in text
    line = next(ln for ln in lines(scn) if ln.startswith("sensors.noise "))
    assert "*" not in line and "# noise and bias on or off" in line  # at its default: no mark
    assert sum(bool(r.doc) for r in rows.values()) >= 0.9 * len(rows)  # nearly every key says what it is
