"""The switching state machine on synthetic wrench sequences (paper §4.4, §5.1)."""

from __future__ import annotations

import numpy as np

from agents.context_switch import ContextSwitch
from swarm.config_agent import SwitchConfig

DT = 0.001
D0, D1 = "111001", "010110"  # the key task (eq. 14): roll is null in d0, task in d1


def machine(contexts=(D0, D1), refractory=1.5, filter_hz=0.0):
    """The switch on raw wrenches (no low-pass, unless `filter_hz`)."""
    cfg = SwitchConfig(
        contexts=tuple(contexts),
        t_th=1.5,
        w_th_force=5.0,
        w_th_torque=0.5,
        refractory_s=refractory,
        switch_filter_hz=filter_hz,
    )
    return ContextSwitch(cfg, DT)


def feed(sw, roll, t0=0.0, noise=0.0, seed=0):
    """Feed a roll-torque sequence (one value per ms); returns the switches."""
    rng = np.random.default_rng(seed)
    out = []
    for k, r in enumerate(roll):
        w = np.zeros(6)
        w[3] = r + noise * rng.normal()
        ev = sw.update(t0 + k * DT, w, DT)
        if ev:
            out.append(ev)
    return out


def seconds(s, value):
    return [value] * round(s / DT)


def test_sustained_push_switches_once_after_t_th():
    sw = machine()
    events = feed(sw, seconds(0.5, 0.0) + seconds(3.0, 1.0))
    assert len(events) == 1
    e = events[0]
    assert (e.source, e.target, e.dimension) == (0, 1, "roll")
    assert 0.5 + 1.5 <= e.t <= 0.5 + 1.5 + 0.002
    assert sw.index == 1 and sw.log == events


def test_transients_never_switch():
    sw = machine()
    seq = []
    for _ in range(6):  # 1.4 s pushes above threshold, with gaps
        seq += seconds(1.4, 2.0) + seconds(0.3, 0.0)
    assert feed(sw, seq) == [] and sw.index == 0


def test_sub_threshold_never_switches():
    sw = machine()
    assert feed(sw, seconds(10.0, 0.45)) == []


def test_noisy_sustained_switches_and_noisy_weak_does_not():
    assert len(feed(machine(), seconds(3.0, 1.0), noise=0.1)) == 1
    assert feed(machine(), seconds(10.0, 0.3), noise=0.05) == []


def test_a_dip_below_threshold_restarts_the_timer():
    sw = machine()
    events = feed(sw, seconds(1.2, 1.0) + seconds(0.01, 0.2) + seconds(1.2, 1.0))
    assert events == []


def test_push_in_a_task_dimension_does_not_switch():
    sw = machine()
    for k in range(3000):  # x is a task dimension in d0
        w = np.array([20.0, 0, 0, 0, 0, 0])
        assert sw.update(k * DT, w, DT) is None


def test_cannot_immediately_retrigger():
    sw = machine(contexts=(D0, D1, D0), refractory=1.5)
    # in d1, x is null: a sustained x push would switch back to d2 (= d0, x task)
    first = feed(sw, seconds(1.6, 1.0))
    assert len(first) == 1
    t_switch = first[0].t
    events = []
    for k in range(3500):
        t = t_switch + (k + 1) * DT
        ev = sw.update(t, np.array([10.0, 0, 0, 0, 0, 0]), DT)
        if ev:
            events.append(ev)
    assert len(events) == 1
    assert events[0].t >= t_switch + 1.5 + 1.5 - 0.002  # refractory, then a full t_th


def test_next_context_that_follows_the_dimension():
    sw = machine(contexts=("110001", "000110", "001000"))
    w = np.zeros(6)
    w[2] = 8.0  # z: null in d0 and d1, task in d2
    events = [e for k in range(1600) if (e := sw.update(k * DT, w, DT))]
    assert [(e.source, e.target, e.dimension) for e in events] == [(0, 2, "z")]


def test_no_context_follows_the_dimension():
    sw = machine(contexts=("110001", "000110"))
    w = np.zeros(6)
    w[2] = 8.0  # z is null everywhere: keep rejecting
    assert [e for k in range(4000) if (e := sw.update(k * DT, w, DT))] == []


def test_contexts_come_from_the_config_as_arrays():
    sw = machine(contexts=("110001", "000110"))
    assert isinstance(sw.d, np.ndarray)
    np.testing.assert_array_equal(sw.d, [1, 1, 0, 0, 0, 1])
    np.testing.assert_array_equal(sw.contexts[1], [0, 0, 0, 1, 1, 0])
    np.testing.assert_array_equal(sw.w_th, [5.0] * 3 + [0.5] * 3)
    assert sw.lp is None and machine(filter_hz=1.5).lp is not None


def test_the_low_pass_delays_a_switch_but_still_switches():
    raw = feed(machine(), seconds(0.5, 0.0) + seconds(3.0, 1.0))
    filtered = feed(machine(filter_hz=1.5), seconds(0.5, 0.0) + seconds(3.0, 1.0))
    assert len(raw) == len(filtered) == 1
    assert filtered[0].t > raw[0].t
    assert filtered[0].as_dict() == {
        "t": filtered[0].t,
        "from": 0,
        "to": 1,
        "cause": "roll",
        "wrench": filtered[0].wrench,
    }
