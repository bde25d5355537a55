"""The agent's answers on recorded inputs stay what they were when they were recorded
(launch/bench/replay_fixture.py): the reference a compiled numeric core is held to, to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from launch.bench.replay_fixture import FIXTURE, SPANS_S, answer, read

REPLAYS = read(FIXTURE)


def test_the_fixture_holds_what_it_says():
    assert set(REPLAYS) == set(SPANS_S)
    for name, r in REPLAYS.items():
        ticks = round(SPANS_S[name] * 1000)
        assert len(r.messages) == ticks and r.tau.shape == (ticks, 7) and r.base.shape == (ticks, 3)
        assert r.status == ["ok"] * ticks
    assert np.abs(REPLAYS["fig5"].base).max() > 0.0  # a mobile base, driven
    assert not REPLAYS["fig2"].base.any() and not REPLAYS["fig4"].base.any()
    assert REPLAYS["fig5"].config.mobile and REPLAYS["fig5"].config.load.estimation == "share"


@pytest.mark.parametrize("name", sorted(SPANS_S))
def test_todays_agent_gives_the_recorded_answers(name):
    r = REPLAYS[name]
    tau, base, status = answer(r.config, r.messages)
    assert status == r.status
    np.testing.assert_allclose(tau, r.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(base, r.base, rtol=0, atol=1e-9)
