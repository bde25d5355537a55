"""A bounded leader (issue 10): every way a push could get past `LeaderLimits` is refused when it
arrives or clamped when it is applied, and counted. Each test names the bypass it closes."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from launch.run.plan import script_messages
from launch.scenarios.scenario import load_scenario, scenario_names
from physics_server.leader import ERROR_LINES, LeaderWrench, TokenBucket, clamp_wrench
from physics_server.leader_limits import check_leader_limits
from physics_server.simulation import Simulation
from swarm import protocol, wire
from swarm.config import MAX_ROBOTS, LeaderLimits, SwarmConfig
from swarm.config_tables import ConfigError, from_table

DT = 0.001
NO_RATE = dict(max_rate_hz=1e9, rate_burst=1_000_000)  # rate limit out of the way


def sim_of(name: str = "hold", robots: int | None = 1, sets: tuple[str, ...] = ()) -> Simulation:
    return Simulation(load_scenario(name, robots=robots, sets=["sensors.noise=false", *sets]).config)


def push(**kw) -> bytes:
    return protocol.encode_leader(**kw)


def norms(w: np.ndarray) -> tuple[float, float]:
    return float(np.linalg.norm(w[:3])), float(np.linalg.norm(w[3:]))


def applied_over(sim: Simulation, seconds: float) -> np.ndarray:
    """|force| and |moment| of the applied wrench at every tick for `seconds` (leader only, no
    physics step: the load stays where it is)."""
    out = []
    for k in range(round(seconds / DT)):
        sim.leader.update(sim.time + k * DT)
        out.append(norms(sim.leader.applied))
    return np.array(out)


# --- the bypasses, refused on arrival ------------------------------------------------------------


def test_wobble_counts_toward_max_force():
    """Was: 0 N push + 5000 N wobble accepted and applied (limit 200 N)."""
    sim = sim_of()
    err = sim.leader_message(push(wobble=(5000.0, 0.0, 0.0)))
    assert err is not None and "wobble 5000.0 N" in err and "200.0 N" in err and "\n" not in err
    assert sim.leader_message(push(force=(150.0, 0, 0), wobble=(0.0, 30.0, 40.1))) is not None  # 200.1 N
    assert dict(sim.rejected) == {"range": 2} and sim.leader.pending == []
    # at the limit: accepted, and applied within it at every tick over two wobble periods
    assert sim.leader_message(push(force=(150.0, 0, 0), wobble=(50.0, 0, 0), wobble_period=0.2)) is None
    f = applied_over(sim, 0.4)[:, 0]
    assert f.max() <= 200.0 * (1 + 1e-9) and f.max() > 199.9
    assert sim.leader.clamps == 0


def test_wobble_bound_holds_at_any_phase():
    limits = LeaderLimits(max_force=10.0)
    ok = protocol.decode_leader(push(force=(3.0, 4.0, 0.0), wobble=(3.0, 0.0, 4.0)))
    check_leader_limits(ok, limits)  # 5 + 5 = 10 N
    with pytest.raises(wire.ProtocolError) as info:
        check_leader_limits(ok._replace(wobble=np.array([3.0, 0.0, 4.001])), limits)
    assert info.value.reason == "range" and "wobble" in str(info.value)


def test_the_lever_of_the_point_counts_toward_max_torque():
    """Was: 200 N at 9.9 m accepted (1155 N·m about the CoM against a limit of 50 N·m)."""
    sim = sim_of("fig5", robots=None)  # the beam: half-sizes 0.7 × 0.25 × 0.03 m, CoM at its centre
    assert sim.leader_message(push(force=(0, 200.0, 0), point=(9.9, 0, 0))) is not None  # not on the load
    err = sim.leader_message(push(force=(0, 200.0, 0), point=(0.7, 0, 0)))  # 140 N·m at the beam's end
    assert err is not None and "140.0 N·m" in err and "0.700 m × 200.0 N" in err and "50.0 N·m" in err
    # torque plus lever: 30 + 0.6 × 40 = 54 N·m refused, 30 + 0.5 × 40 = 50 accepted
    assert sim.leader_message(push(force=(0, 40.0, 0), torque=(30.0, 0, 0), point=(0.6, 0, 0))) is not None
    assert dict(sim.rejected) == {"range": 3} and sim.leader.pending == []
    assert sim.leader_message(push(force=(0, 0, 40.0), torque=(0, 30.0, 0), point=(-0.5, 0, 0))) is None
    m = applied_over(sim, 0.2)[:, 1]
    assert m.max() <= 50.0 * (1 + 1e-9) and m.max() > 49.9 and sim.leader.clamps == 0


def test_the_lever_is_taken_from_the_loads_com_and_wobble_counts_on_it():
    sim = sim_of(sets=("load.com=0.05,0,0",))
    lim = LeaderLimits(max_force=200.0, max_torque=5.0)
    # at the CoM no lever: 200 N accepted even though the point is 0.05 m off the box's centre
    assert sim.leader_message(push(force=(0, 200.0, 0), point=(0.05, 0, 0)), lim) is None
    # 0.05 m from the CoM: 0.05 × (60 + 40) = 5 N·m accepted, 0.05 × (60 + 41) refused
    assert sim.leader_message(push(force=(0, 60.0, 0), wobble=(40.0, 0, 0), point=(0.1, 0, 0)), lim) is None
    err = sim.leader_message(push(force=(0, 60.0, 0), wobble=(41.0, 0, 0), point=(0.1, 0, 0)), lim)
    assert err is not None and "0.050 m × 101.0 N" in err
    # without a world, the lever is measured from the load frame's origin
    check_leader_limits(protocol.decode_leader(push(force=(0, 50.0, 0), point=(0.1, 0, 0))), lim)


def test_a_point_outside_the_load_is_refused():
    sim = sim_of()  # one robot: a box of half-sizes 0.08, 0.08, 0.05 m
    np.testing.assert_allclose(sim.world.layout.load_half_size, [0.08, 0.08, 0.05])
    assert sim.leader_message(push(force=(1.0, 0, 0), point=(0.13, -0.13, 0.1))) is None  # box + 0.05 m
    for p in ((0.1301, 0, 0), (0, -0.131, 0), (0, 0, 0.1001), (2.0, 2.0, 2.0)):
        err = sim.leader_message(push(force=(1.0, 0, 0), point=p))
        assert err is not None and "outside the load" in err and "0.080, 0.080, 0.050" in err, p
    assert sim.leader_message(push(force=(1.0, 0, 0), point=(11.0, 0, 0))) is not None  # beyond 10 m
    assert dict(sim.rejected) == {"range": 5} and len(sim.leader.pending) == 1
    tight = LeaderLimits(point_margin_m=0.0)
    assert sim.leader_message(push(force=(1.0, 0, 0), point=(0.081, 0, 0)), tight) is not None
    assert sim.leader_message(push(force=(1.0, 0, 0), point=(0.08, 0, 0)), tight) is None


def test_a_far_future_start_is_refused():
    """Was: 10,000 pushes with start = 1e6 accepted and kept (24 MB, a 3.4 s stall)."""
    sim = sim_of()
    lim = LeaderLimits(**NO_RATE)
    errs = [sim.leader_message(push(force=(1.0, 0, 0), start=1e6), lim) for _ in range(10_000)]
    assert all(e is not None and "more than 60.0 s after" in e for e in errs)
    assert dict(sim.rejected) == {"range": 10_000} and sim.leader.pending == []
    assert sim.leader_message(push(force=(1.0, 0, 0), start=60.0), lim) is None  # now + 60 s
    assert sim.leader_message(push(force=(1.0, 0, 0), start=60.001), lim) is not None
    for _ in range(100):
        sim.step()
    assert sim.leader_message(push(force=(1.0, 0, 0), start=60.09), lim) is None  # relative to now (0.1 s)
    assert sim.leader_message(push(force=(1.0, 0, 0), start=60.11), lim) is not None
    m = protocol.decode_leader(push(start=5.0))
    check_leader_limits(m, LeaderLimits(max_lead_s=5.0))
    with pytest.raises(wire.ProtocolError):
        check_leader_limits(m, LeaderLimits(max_lead_s=4.9))
    check_leader_limits(m, LeaderLimits(max_lead_s=4.9), now=1.0)


def test_pending_pushes_are_bounded():
    sim = sim_of()
    lim = LeaderLimits(**NO_RATE)
    results = [sim.leader_message(push(force=(1.0, 0, 0), start=1.0 + k % 50), lim) for k in range(10_000)]
    assert all(r is None for r in results[:16])
    assert all(r is not None and "16 already scheduled" in r for r in results[16:])
    assert len(sim.leader.pending) == 16 and dict(sim.rejected) == {"pending": 10_000 - 16}
    # a release taking effect now always fits; a scheduled one does not
    assert sim.leader_message(push(kind="release", start=2.5), lim) is not None
    assert sim.leader_message(push(kind="release"), lim) is None
    assert len(sim.leader.pending) == 17
    sim.step()  # the release begins: room for one again
    assert len(sim.leader.pending) == 16
    assert sim.leader_message(push(force=(1.0, 0, 0), start=0.5), lim) is not None  # still full
    sim.leader.update(1.0)  # the first scheduled push begins
    assert sim.leader_message(push(force=(1.0, 0, 0), start=0.5), lim) is None
    assert LeaderLimits().max_pending == 16


def test_leader_messages_are_rate_limited_by_a_token_bucket():
    sim = sim_of()
    clock = [0.0]
    sim.leader.rate = TokenBucket(lambda: clock[0])
    lim = LeaderLimits(max_rate_hz=100.0, rate_burst=20)
    ok = [sim.leader_message(push(kind="release"), lim) is None for _ in range(150)]
    assert sum(ok) == 20 and ok[:20] == [True] * 20  # the burst, then nothing
    assert dict(sim.rejected) == {"rate": 130}
    # dropped undecoded: garbage above the rate counts as "rate", not "malformed"
    err = sim.leader_message(b"\xc1 not msgpack", lim)
    assert err is not None and "rate limit of 100/s" in err and sim.rejected["rate"] == 131
    clock[0] = 0.1  # 10 tokens
    assert sim.leader_message(b"\xc1", lim) is not None and sim.rejected["malformed"] == 1
    assert sum(sim.leader_message(push(kind="release"), lim) is None for _ in range(20)) == 9
    # sustained: one message per ms for 10 s is cut to 100 per s (plus the burst, spent above)
    accepted = 0
    for k in range(10_000):
        clock[0] = 0.1 + (k + 1) * 1e-3
        accepted += sim.leader_message(push(kind="release"), lim) is None
        if k % 10 == 0:
            sim.leader.pending.clear()
    assert accepted == pytest.approx(1000, abs=1)
    assert sum(sim.rejected.values()) == 131 + 1 + 11 + 10_000 - accepted


def test_the_rate_limit_runs_in_sim_time_by_default():
    sim = sim_of()
    lim = LeaderLimits(max_rate_hz=100.0, rate_burst=5)
    assert sum(sim.leader_message(push(kind="release"), lim) is None for _ in range(10)) == 5
    assert sim.leader_message(push(kind="release"), lim) is not None  # no sim time passed: no token
    for _ in range(11):  # 11 ms of sim time: 1.1 tokens
        sim.step()
    assert sim.leader_message(push(kind="release"), lim) is None
    assert sim.leader_message(push(kind="release"), lim) is not None
    assert sim.rejected["rate"] == 7


def test_token_bucket_refills_at_its_rate_and_not_when_the_clock_goes_back():
    t = [10.0]
    b = TokenBucket(lambda: t[0])
    assert [b.take(2.0, 3) for _ in range(4)] == [True, True, True, False]
    t[0] = 10.5  # one token
    assert [b.take(2.0, 3) for _ in range(2)] == [True, False]
    t[0] = 0.0  # a reset: nothing refills
    assert not b.take(2.0, 3)
    t[0] = 100.0  # a long pause refills only to the burst
    assert [b.take(2.0, 3) for _ in range(4)] == [True, True, True, False]


# --- the per-tick guard ----------------------------------------------------------------------------


def test_clamp_wrench_scales_the_whole_wrench_down():
    w = np.array([300.0, 400.0, 0.0, 0.0, 0.0, 10.0])  # 500 N, 10 N·m
    out, clamped = clamp_wrench(w, 200.0, 50.0)
    assert clamped
    np.testing.assert_allclose(out, w * 0.4)  # direction kept
    out, clamped = clamp_wrench(np.array([0.0, 0, 100.0, 60.0, 80.0, 0.0]), 200.0, 50.0)  # 100 N·m
    assert clamped and norms(out) == pytest.approx((50.0, 50.0))
    w = np.array([0.0, 200.0, 0, 0, 0, 50.0])  # at both limits: unchanged
    out, clamped = clamp_wrench(w, 200.0, 50.0)
    assert not clamped and out is w
    out, clamped = clamp_wrench(np.array([math.nan, 0, 0, 0, 0, 0]), 200.0, 50.0)
    assert clamped and not out.any()


def test_the_guard_clamps_an_unchecked_push_at_every_tick():
    """A push that never went through `check_leader_limits` is still held to the limits."""
    sim = sim_of()
    lw = LeaderWrench(sim.world, LeaderLimits(max_force=100.0, max_torque=5.0))
    msg = push(force=(0, 0, 90.0), wobble=(100.0, 0, 0), wobble_period=0.4, ramp=0.05)  # up to 134.5 N
    lw.submit(protocol.decode_leader(msg), now=0.0)
    f, m = [], []
    for k in range(400):
        lw.update(k * DT)
        np.testing.assert_array_equal(sim.world.data.xfrc_applied[sim.world.load_body], lw.applied)
        f.append(norms(lw.applied)[0])
        m.append(norms(lw.applied)[1])
    assert max(f) <= 100.0 * (1 + 1e-9) and max(f) > 99.9 and max(m) == 0.0
    assert lw.clamps > 100 and lw.peak[0] == pytest.approx(max(f))
    t = np.arange(400) * DT
    unclamped = np.minimum(1, t / 0.05) * np.hypot(90.0, 100.0 * np.sin(2 * np.pi * t / 0.4))
    assert lw.clamps == int((unclamped > 100 * (1 + 1e-9)).sum())


def test_the_guard_acts_when_the_lever_grows_after_the_check():
    """The lever of a point and the CoM, both fixed in the load frame, does not change as the
    load turns; it does if the load's CoM moves after the push was checked (here: 0.3 m)."""
    sim = sim_of(sets=("load.com=0.02,0,0",))
    F = 200.0
    assert sim.leader_message(push(force=(0, F, 0), point=(0.02, 0, 0), frame="load", ramp=0.01)) is None
    for _ in range(20):
        sim.step()
    assert norms(sim.leader.applied) == pytest.approx((F, 0.0), abs=1e-9) and sim.leader.clamps == 0
    w = sim.world
    w.model.body_ipos[w.load_body] = (0.32, 0.0, 0.0)  # the CoM shifts 0.3 m
    mujoco.mj_kinematics(w.model, w.data)
    before = sim.leader.clamps
    for _ in range(5):
        sim.step()
        f, m = norms(sim.leader.applied)
        assert m <= 50.0 * (1 + 1e-9) and f <= F
    f, m = norms(sim.leader.applied)
    assert m == pytest.approx(50.0) and f == pytest.approx(50.0 / 0.3, rel=1e-3)  # scaled by 50 / 60
    assert sim.leader.clamps - before == 5
    # and the same push is refused now, on arrival
    err = sim.leader_message(push(force=(0, F, 0), point=(0.02, 0, 0), frame="load"))
    assert err is not None and "0.300 m × 200.0 N" in err


# --- counters and the bounded log ------------------------------------------------------------------


def test_every_rejection_is_counted_by_reason_and_only_the_first_lines_kept():
    sim = sim_of()
    lim = LeaderLimits(max_pending=2, rate_burst=40)
    sent = [
        b"\xc1",  # malformed
        protocol.encode_command(0, np.zeros(7)),  # kind
        push(force=(1e4, 0, 0)),  # range: force
        push(wobble=(0, 0, 500.0)),  # range: wobble
        push(force=(100.0, 0, 0), torque=(0, 0, 45.0), point=(0.08, 0.08, 0.05)),  # range: 45 + 12.4 N·m
        push(force=(1.0, 0, 0), point=(1.0, 0, 0)),  # range: outside
        push(start=1e6),  # range: lead
        push(start=1.0),
        push(start=2.0),
        push(start=3.0),  # pending
    ]
    sent += [b"\xc1"] * 30 + [push()] * 10  # 30 more malformed, then 10 over the rate (40 in the burst)
    errs = [sim.leader_message(p, lim) for p in sent]
    accepted = [i for i, e in enumerate(errs) if e is None]
    assert accepted == [7, 8]
    assert dict(sim.rejected) == {"malformed": 31, "kind": 1, "range": 5, "pending": 1, "rate": 10}
    assert sim.leader.error_count == len(sent) - 2 == sum(sim.rejected.values())
    assert sim.leader.errors == [e for e in errs if e is not None][:ERROR_LINES]
    assert ERROR_LINES == 10 and all("\n" not in e for e in sim.leader.errors)


def test_leader_limits_fields_are_validated_and_settable():
    d = LeaderLimits()
    assert (d.point_margin_m, d.max_pending, d.max_lead_s, d.max_rate_hz, d.rate_burst) == (
        0.05,
        16,
        60.0,
        100.0,
        20,
    )
    for bad in (
        dict(point_margin_m=-0.01),
        dict(max_pending=0),
        dict(max_lead_s=0.0),
        dict(max_rate_hz=-1.0),
        dict(rate_burst=0),
    ):
        with pytest.raises(ConfigError):
            LeaderLimits(**bad)
    lim = from_table(LeaderLimits, {"max_pending": "4", "max_rate_hz": 10}, "leader")
    assert lim.max_pending == 4 and isinstance(lim.max_pending, int) and lim.max_rate_hz == 10.0
    cfg = load_scenario("hold", robots=1, sets=["leader.max_lead_s=5", "leader.point_margin_m=0"]).config
    assert cfg.leader.max_lead_s == 5.0 and cfg.leader.point_margin_m == 0.0
    assert SwarmConfig.from_tables(cfg.to_tables()).leader == cfg.leader


# --- every scenario's script still passes, unchanged ---------------------------------------------


def scenario_runs():
    for name in scenario_names():
        scn = load_scenario(name)
        yield name, scn
        for v in scn.variants:
            yield f"{name}/{v.name}", scn.variant(v)
        if any(ev.get("per_robot", False) for ev in scn.script):  # a team-sized push at the most robots
            yield f"{name}@{MAX_ROBOTS}", load_scenario(name, robots=MAX_ROBOTS)


@pytest.mark.slow  # a world and a whole run's leader per scenario and variant: 27 of them, 18 s
@pytest.mark.parametrize("label,scn", [pytest.param(label, scn, id=label) for label, scn in scenario_runs()])
def test_every_scenario_script_passes_the_new_checks(label, scn):
    sim = Simulation(scn.config)
    msgs = script_messages(scn)
    assert len(msgs) <= scn.config.leader.rate_burst and len(msgs) <= scn.config.leader.max_pending
    assert [sim.leader_message(m) for m in msgs] == [None] * len(msgs), label
    assert not sim.rejected and len(sim.leader.pending) == len(msgs)
    # the guard never touches a scripted push over the whole run (leader only, the load at rest)
    ts = np.arange(round(scn.duration / DT)) * DT
    for t in ts:
        sim.leader.update(t)
    assert sim.leader.clamps == 0, label
    assert (
        sim.leader.peak[0] <= scn.config.leader.max_force
        and sim.leader.peak[1] <= scn.config.leader.max_torque
    )
