"""launch/viz/view.py without a window: the mirror's checks on the world states it is given, the
pose and colours it sets, the overlay's text, the command's one-line errors. The drag: test_drag.py."""

from __future__ import annotations

import argparse
import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from launch.viz import view
from physics_server.build import build_world
from swarm import protocol
from swarm.errors import UsageError


@pytest.fixture(scope="module")
def world():
    w = build_world(load_scenario("team").config)
    mujoco.mj_kinematics(w.model, w.data)
    return w


def state(nq: int, nmocap: int, n: int = 2, **kw) -> bytes:
    fields = dict(
        qpos=np.zeros(nq),
        mocap_pos=np.zeros((nmocap, 3)),
        mocap_quat=np.tile([1.0, 0, 0, 0], (nmocap, 1)),
        contexts=[0] * n,
    )
    fields.update(kw)
    return protocol.encode_world_state(
        7, 0.5, [0, 0, 1, 1, 0, 0, 0], np.zeros(6), np.zeros(6), np.zeros((n, 7)), n, **fields
    )


def sample(payload: bytes):
    return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: payload))


def test_the_mirror_keeps_states_of_its_world_and_counts_the_rest():
    mirror = view.Mirror(nq=10, nmocap=1)
    mirror(sample(state(10, 1)))
    s, age = mirror.latest()
    assert s is not None and s.qpos.shape == (10,) and age < 1.0
    mirror(sample(state(12, 1)))  # another world's
    mirror(sample(b"\x00junk"))
    assert (mirror.received, mirror.rejected) == (1, 2)
    assert "another world" in (mirror.why or "")
    assert mirror.latest()[0] is s  # the last good one stays on screen


def test_posing_the_world_from_a_state_colours_the_hands(world):
    from launch.viz.scene import CONTEXT_RGBA, STOPPED_RGBA, hand_geoms

    m = world.model
    hands = hand_geoms(m, world.layout.n)
    qpos = world.data.qpos.copy()
    qpos[world.load_qpos] += 0.25
    msg = state(m.nq, m.nmocap, n=world.layout.n, qpos=qpos, contexts=[1, 0, 0, 0], stopped=[2])
    view.pose(world, protocol.decode_world_state(msg), hands)
    assert world.data.xpos[world.load_body][0] == pytest.approx(qpos[world.load_qpos])
    np.testing.assert_allclose(m.geom_rgba[hands[0]], np.tile(CONTEXT_RGBA[1], (len(hands[0]), 1)), atol=1e-6)
    np.testing.assert_allclose(m.geom_rgba[hands[2]], np.tile(STOPPED_RGBA, (len(hands[2]), 1)), atol=1e-6)


def test_the_overlay_says_what_the_world_and_the_mouse_do():
    s = protocol.decode_world_state(state(3, 0, n=4, contexts=[0, 1, -1, 0], stopped=[3]))
    names, values = view.status_text(s, 4, 0.87, "pushing 12.0 N")
    rows = dict(zip(names.splitlines(), values.splitlines()))
    assert rows["real-time factor"] == "0.87" and rows["robots answering"] == "4/4"
    assert rows["contexts"] == "0 1 ? 0" and rows["STOPPED"] == "3" and rows["mouse"] == "pushing 12.0 N"
    assert all(ord(c) < 128 for c in names + values)  # MuJoCo's overlay font is ASCII
    assert view.status_text(None, 4, 0.0, "")[1].startswith("waiting")


def args(**kw) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    view.add_arguments(p)
    ns = p.parse_args([])
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


@pytest.mark.parametrize(
    "bad",
    [
        dict(fps=0.0),
        dict(fps=math.nan),
        dict(stiffness=-1.0),
        dict(torsion=math.inf),
        dict(drag_for=math.nan),
    ],
)
def test_bad_options_are_one_line(bad):
    with pytest.raises(UsageError) as e:
        view.main(args(**bad))
    assert len(str(e.value).splitlines()) == 1


def test_no_display_is_one_line(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(UsageError, match="needs a display"):
        view.main(args())


def test_a_missing_credential_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    with pytest.raises(UsageError, match="not found"):
        view.main(args(zenoh_config=tmp_path / "monitor.json5"))
