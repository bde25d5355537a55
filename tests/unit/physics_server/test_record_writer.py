"""The run's record as the server writes it (in-process: the same writer, no processes)."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from launch.run.inprocess import run_inprocess, trajectory
from launch.run.record import read_record
from launch.run.record import trajectory as record_trajectory
from launch.scenarios.scenario import load_scenario
from physics_server.record_writer import FrameTree, RecordWriter, prefixed_urdf
from physics_server.simulation import Simulation
from swarm import record_format as fmt
from swarm.errors import UsageError


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 0.6 s in-process hold of 2 robots with its record written, and the same run in memory."""
    scn = load_scenario("hold", robots=2, duration=0.6)
    path = tmp_path_factory.mktemp("rec") / fmt.RECORD_FILE
    run_inprocess(scn, 0, record=path)
    memory, _, _ = run_inprocess(scn, 0)
    return scn, path, memory


def test_the_record_holds_the_same_ground_truth_as_the_run_in_memory(recorded):
    scn, path, memory = recorded
    rec = read_record(path)
    assert rec.complete
    a, b = record_trajectory(rec), trajectory(memory)
    assert set(a) == set(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k  # JSON keeps every double exactly
    assert len(a["t"]) == 61 and a["t"][-1] == pytest.approx(0.6)
    assert a["q"].shape == (61, 2, 7) and a["internal_force"].shape == (61, 2, 3)
    # the internal wrenches of a held load cancel: their forces sum to zero
    assert np.abs(a["internal_force"].sum(axis=1)).max() < 1e-6


def test_metadata_and_channels(recorded):
    scn, path, _ = recorded
    rec = read_record(path)
    assert rec.metadata["run"]["scenario"] == "hold" and rec.metadata["run"]["seed"] == "0"
    assert rec.json_metadata("config") == scn.config.to_tables()
    world = rec.metadata["world"]
    assert int(world["robots"]) == 2 and float(world["timestep"]) == 0.001
    assert rec.counts[fmt.SCENE] == 1 and rec.counts[fmt.robot_description(1)] == 1
    assert rec.schemas[fmt.robot_state(0)] == "swarm.RobotState"
    assert rec.json_metadata("end")["ticks"] == 600
    agent = rec.messages[fmt.robot_agent(0)]
    assert len(agent) == 60 and all(len(m["wrench"]) == 6 for m in agent)


def _write(path, seconds: float, flush_every_s: float):
    """A hold of one robot with no agents (zero torques), stepped for `seconds`."""
    scn = load_scenario("hold", robots=1, duration=seconds)
    sim = Simulation(scn.config, 0)
    w = RecordWriter(path, scn.config, sim.world, 0, flush_every_s=flush_every_s)
    sim.attach(w)
    return sim, w


def test_a_record_cut_short_reads_up_to_its_last_flushed_chunk(tmp_path):
    path = tmp_path / "whole.mcap"
    sim, w = _write(path, 1.0, 0.1)
    for _ in range(1000):
        sim.step()
    w.close()
    data = path.read_bytes()
    full = record_trajectory(read_record(path))
    assert len(full["t"]) == 101
    for keep in (0.5, 0.8):
        cut = tmp_path / f"cut{keep}.mcap"
        cut.write_bytes(data[: int(len(data) * keep)])
        rec = read_record(cut)
        assert not rec.complete
        part = record_trajectory(rec)
        k = len(part["t"])
        assert 0 < k < len(full["t"])
        assert all(np.array_equal(part[key], full[key][:k]) for key in part)


def test_a_garbage_file_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "record.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(UsageError, match="not a readable MCAP record"):
        read_record(bad)
    with pytest.raises(UsageError, match="no record at"):
        read_record(tmp_path / "missing")


def test_the_writer_never_overwrites_a_record(recorded):
    scn, path, _ = recorded
    sim = Simulation(scn.config, 0)
    with pytest.raises(UsageError, match="a record already exists"):
        RecordWriter(path, scn.config, sim.world, 0)


def test_chunks_reach_the_disk_while_the_run_goes_on(tmp_path):
    path = tmp_path / "live.mcap"
    sim, w = _write(path, 1.0, 0.1)
    sizes = []
    for _ in range(5):
        for _ in range(100):
            sim.step()
        sizes.append(path.stat().st_size)
        rec = read_record(path)  # readable while open
        assert not rec.complete and rec.last_time_s >= sim.time - 0.1 - 1e-9
    assert sizes == sorted(sizes) and sizes[-1] > sizes[0]
    w.close()
    assert read_record(path).complete


def test_frames_compose_back_to_the_world_poses():
    scn = load_scenario("fig5", robots=2)  # mobile bases: joints above the arms
    sim = Simulation(scn.config, 0)
    for _ in range(50):
        sim.step()
    m, d = sim.world.model, sim.world.data
    mujoco.mj_kinematics(m, d)  # the poses of the current qpos (a step leaves those of the last)
    tree = FrameTree(m)
    tree.update(d.qpos, d.mocap_pos, d.mocap_quat)
    bodies = np.arange(1, m.nbody)
    pos, quat = tree.relative(bodies)
    world_pos, world_quat = np.zeros((m.nbody, 3)), np.tile([1.0, 0, 0, 0], (m.nbody, 1))
    for k, b in enumerate(bodies):  # parents come before children in MuJoCo's body order
        p = m.body_parentid[b]
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, world_quat[p])
        world_pos[b] = world_pos[p] + R.reshape(3, 3) @ pos[k]
        mujoco.mju_mulQuat(world_quat[b], world_quat[p], quat[k])
    assert np.abs(world_pos[1:] - d.xpos[1:]).max() < 1e-12
    assert np.abs(np.abs((world_quat[1:] * d.xquat[1:]).sum(axis=1)) - 1).max() < 1e-12
    assert set(tree.moving) >= {m.body("load").id, m.body("r0/base").id, m.body("r1/panda_link3").id}
    assert m.body("r0/panda_hand").id in set(tree.static)


def test_each_robots_urdf_names_its_own_frames():
    text = prefixed_urdf(3)
    links = re.findall(r'<link\s+name="([^"]+)"', text)
    assert links and all(n.startswith("r3/") for n in links)
    assert "r3/panda_link0" in links and "r3/panda_hand" in links
    for kind in ("parent", "child"):
        assert all(n.startswith("r3/") for n in re.findall(rf'<{kind}\s+link="([^"]+)"', text))
    meshes = re.findall(r'filename="([^"]+)"', text)
    assert meshes and all(u.startswith("file:///") for u in meshes)
