"""The context transition's weight (paper §5.1): fade out, hold, set the new context, fade in."""

from __future__ import annotations

import numpy as np
import pytest

from agents.context_blend import ContextBlend, Phase

DT = 0.001
T = 0.05  # the blend time: 10 ms fade out, 40 ms hold, then 10 ms fade in


def run(blend: ContextBlend, t_from: float, ticks: int) -> list[tuple[float, float, Phase, bool]]:
    """(t, weight, phase, set-now) for `ticks` 1 ms ticks from `t_from`."""
    out = []
    for k in range(ticks):
        t = t_from + k * DT
        now = blend.advance(t)
        out.append((t, blend.weight, blend.phase, now))
    return out


def test_steady_before_any_switch():
    b = ContextBlend(T, DT)
    assert ContextBlend.FADE == 0.2
    assert b.weight == 1.0 and not b.switching and b.phase is Phase.STEADY and b.t0 is None
    assert not any(now for *_, now in run(b, 0.0, 100))
    assert b.weight == 1.0 and b.phase is Phase.STEADY


def test_fade_out_is_linear_over_the_first_fifth():
    b = ContextBlend(T, DT)
    b.begin(1.0)
    assert b.switching and b.t0 == 1.0 and b.phase is Phase.FADE_OUT and b.weight == 1.0
    for u, w in ((0.0, 1.0), (0.05, 0.75), (0.1, 0.5), (0.15, 0.25)):
        assert not b.advance(1.0 + u * T)
        assert b.weight == pytest.approx(w, abs=1e-9), u
        assert b.phase is Phase.FADE_OUT
    assert not b.advance(1.0 + 0.2 * T)
    assert b.weight == 0.0 and b.phase is Phase.HOLD and b.switching


def test_hold_then_the_new_context_is_set_once_at_the_blend_time():
    b = ContextBlend(T, DT)
    b.begin(2.0)
    ticks = run(b, 2.0, 60)
    sets = [t for t, _, _, now in ticks if now]
    assert sets == [pytest.approx(2.0 + T, abs=1.5 * DT)]  # exactly once, when u reaches 1
    for t, w, phase, now in ticks:
        u = (t - 2.0) / T
        if 0.2 + 1e-9 < u < 1.0 - 1e-9:
            assert w == 0.0 and phase is Phase.HOLD and not now
    k = [now for *_, now in ticks].index(True)
    assert ticks[k][1] == 0.0 and ticks[k][2] is Phase.FADE_IN  # set with the law still off
    assert not b.switching and b.t0 is None


def test_fade_in_rises_by_dt_over_a_fifth_of_the_blend_time_per_tick():
    b = ContextBlend(T, DT)
    b.begin(0.0)
    assert b.advance(T)  # u = 1: the new context is set now
    assert b.phase is Phase.FADE_IN and b.weight == 0.0
    weights = [w for _, w, _, _ in run(b, T + DT, 15)]
    steps = np.diff([0.0] + weights)
    rate = DT / (ContextBlend.FADE * T)  # 0.1 per tick
    assert np.all(steps >= -1e-12) and np.all(steps <= rate + 1e-12)
    np.testing.assert_allclose(weights[:9], rate * np.arange(1, 10), atol=1e-9)
    assert weights[-1] == 1.0 and b.phase is Phase.STEADY  # capped at 1, steady again
    full = weights.index(1.0)
    assert full <= 10 and all(w == 1.0 for w in weights[full:])


def test_phases_in_order_through_a_whole_switch():
    b = ContextBlend(T, DT)
    phases = [p for _, _, p, _ in run(b, 0.0, 5)]
    b.begin(0.005)
    phases += [p for _, _, p, _ in run(b, 0.005, 80)]
    order = [p for k, p in enumerate(phases) if k == 0 or p is not phases[k - 1]]
    assert order == [Phase.STEADY, Phase.FADE_OUT, Phase.HOLD, Phase.FADE_IN, Phase.STEADY]


def test_a_longer_blend_time_stretches_every_phase():
    b = ContextBlend(0.5, DT)
    b.begin(0.0)
    ticks = run(b, 0.0, 700)
    hold = [t for t, _, p, _ in ticks if p is Phase.HOLD]
    fade_in = [t for t, _, p, _ in ticks if p is Phase.FADE_IN]
    assert hold[0] == pytest.approx(0.1, abs=1.5 * DT) and hold[-1] == pytest.approx(0.5, abs=1.5 * DT)
    assert len(fade_in) == pytest.approx(100, abs=2)  # 0.2 × 0.5 s at 1 ms


@pytest.mark.parametrize("blend_s,dt", [(0.0, DT), (-0.05, DT), (T, 0.0)])
def test_rejects_non_positive_times(blend_s, dt):
    with pytest.raises(ValueError):
        ContextBlend(blend_s, dt)
