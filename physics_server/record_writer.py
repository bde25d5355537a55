"""The run's record, written while it runs: an MCAP file through foxglove-sdk (docs/record.md).

The layout (topics, fields, metadata) is swarm/record_format.py. Samples and events arrive from
the spine (`Simulation`'s sink); the server hands over the agents' own telemetry. Every
`FLUSH_EVERY_S` of sim time (or second of wall time, whichever comes first) the current chunk is
closed and flushed to the disk, so a `kill -9` of the server loses at most that much; memory
stays flat however long the run. `close` writes the summary section (a clean end).

Foxglove's 3D panel shows the world from three things written here: /tf (every body of the
MuJoCo world as a frame, relative to its parent), /scene (the load, the support and the bases as
primitives) and each robot's URDF (/robot/{i}/robot_description, links prefixed `r{i}/`).
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import logging
import platform
import re
import time
from pathlib import Path
from typing import Any

import foxglove
import mujoco
import numpy as np
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.mcap import MCAPWriteOptions
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from physics_server.arm_spec import world_urdf
from physics_server.world import World
from swarm import record_format as fmt
from swarm import record_proto as proto
from swarm.config import SwarmConfig
from swarm.errors import UsageError
from swarm.robot_description import panda_urdf_text

log = logging.getLogger("swarm.server")

# channel metadata key of a live-only copy of a channel (physics_server/foxglove_live.py): the
# record's file leaves such channels out
LIVE_COPY = "swarm.live_copy"

PACKAGES = ("force-swarm", "mujoco", "eclipse-zenoh", "numpy", "msgpack", "foxglove-sdk", "pin")


def versions() -> dict[str, str]:
    """Python's and each package's version (absent ones left out)."""
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def prefixed_urdf(i: int, text: str | None = None) -> str:
    """The Panda URDF for robot i: links and joints prefixed `r{i}/` (its frames in /tf), mesh
    paths as file:// URLs (they resolve on the machine that ran it)."""
    p = fmt.frame_prefix(i)
    text = panda_urdf_text() if text is None else text
    text = re.sub(r'(<(?:link|joint)\s+name=")', r"\1" + p, text)
    text = re.sub(r'(<(?:parent|child)\s+link=")', r"\1" + p, text)
    text = re.sub(r'(<mimic\s+joint=")', r"\1" + p, text)
    return re.sub(r'filename="/', 'filename="file:///', text)


def _mul_quat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (k, 4) wxyz quaternions, row by row."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=1,
    )


def _ns(t: float) -> int:
    """Sim time (s) as a log time (ns)."""
    return int(round(t * 1e9))


def _stamp(t: float) -> Timestamp:
    ns = _ns(t)
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


class FrameTree:
    """Every named body of a model as a frame relative to its parent (world: "world").

    `moving` bodies (a joint or mocap) are sent every sample; the rest once and with each flush."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)
        names = [model.body(b).name or f"body{b}" for b in range(model.nbody)]
        names[0] = "world"
        self.names = names
        self.parent = model.body_parentid.copy()
        moving = (model.body_jntnum > 0) | (model.body_mocapid >= 0)
        self.moving = np.flatnonzero(moving[1:]) + 1
        self.static = np.flatnonzero(~moving[1:]) + 1

    def update(self, qpos: np.ndarray, mocap_pos: np.ndarray, mocap_quat: np.ndarray) -> None:
        d = self.data
        d.qpos[:] = qpos
        d.mocap_pos[:] = mocap_pos
        d.mocap_quat[:] = mocap_quat
        mujoco.mj_kinematics(self.model, d)

    def relative(self, bodies: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each body's pose in its parent's frame (after `update`): positions (k, 3) m and
        quaternions (k, 4) wxyz."""
        d = self.data
        par = self.parent[bodies]
        R = d.xmat[par].reshape(-1, 3, 3)
        pos = np.einsum("kji,kj->ki", R, d.xpos[bodies] - d.xpos[par])  # Rᵀ (x_b − x_p)
        quat = _mul_quat(d.xquat[par] * [1.0, -1.0, -1.0, -1.0], d.xquat[bodies])  # q_p⁻¹ q_b
        return pos, quat

    def transforms(self, t: float, bodies: np.ndarray) -> list[FrameTransform]:
        """`relative` as Foxglove frame transforms stamped with sim time t."""
        ts = _stamp(t)
        pos, quat = self.relative(bodies)
        names, par = self.names, self.parent[bodies].tolist()
        return [
            FrameTransform(
                timestamp=ts,
                parent_frame_id=names[p],
                child_frame_id=names[b],
                translation=Vector3(x=v[0], y=v[1], z=v[2]),
                rotation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]),
            )
            for b, p, v, q in zip(bodies.tolist(), par, pos.tolist(), quat.tolist())
        ]


def scene(model: mujoco.MjModel, names: list[str]) -> SceneUpdate:
    """The world's primitive geoms (boxes, spheres, cylinders; the robots' meshes come from
    their URDFs), each locked to its body's frame."""
    entities = []
    for b in range(1, model.nbody):
        cubes, spheres, cylinders = [], [], []
        for g in range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b]):
            kind, size = model.geom_type[g], model.geom_size[g]
            x, y, z = (float(v) for v in model.geom_pos[g])
            qw, qx, qy, qz = (float(v) for v in model.geom_quat[g])
            pose = Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))
            r, gr, bl, a = (float(c) for c in model.geom_rgba[g])
            color = Color(r=r, g=gr, b=bl, a=a)
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                s = Vector3(x=2 * float(size[0]), y=2 * float(size[1]), z=2 * float(size[2]))
                cubes.append(CubePrimitive(pose=pose, size=s, color=color))
            elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                d = 2 * float(size[0])
                spheres.append(SpherePrimitive(pose=pose, size=Vector3(x=d, y=d, z=d), color=color))
            elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
                d, h = 2 * float(size[0]), 2 * float(size[1])
                cylinders.append(
                    CylinderPrimitive(
                        pose=pose, size=Vector3(x=d, y=d, z=h), bottom_scale=1, top_scale=1, color=color
                    )
                )
        if cubes or spheres or cylinders:
            entities.append(
                SceneEntity(
                    timestamp=_stamp(0.0),
                    frame_id=names[b],
                    id=names[b],
                    frame_locked=True,
                    cubes=cubes,
                    spheres=spheres,
                    cylinders=cylinders,
                )
            )
    return SceneUpdate(entities=entities)


class RecordWriter:
    """Writes one run's record to `path` (it must not exist)."""

    def __init__(
        self,
        path: Path,
        cfg: SwarmConfig,
        world: World,
        seed: int,
        flush_every_s: float = fmt.FLUSH_EVERY_S,
        flush_wall_s: float = 1.0,
    ):
        """Args:
        path: the record file; its folder is created.
        cfg: the run's resolved configuration (written as metadata).
        world: the world being recorded (its model names the frames).
        seed: the run's seed (metadata).
        flush_every_s: close a chunk at least every this many s of sim time...
        flush_wall_s: ...and of wall time.
        """
        if path.exists():
            raise UsageError(f"a record already exists at {path}; remove it or choose another --out")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"cannot create {path.parent}: {exc.strerror}") from None
        self.path = path
        self.ctx = foxglove.Context()
        options = MCAPWriteOptions(compression_threads=0, profile=fmt.PROFILE, chunk_size=None)
        self.writer = foxglove.open_mcap(
            path,
            context=self.ctx,
            writer_options=options,
            channel_filter=lambda ch: LIVE_COPY not in ch.metadata,  # asked once per channel
        )
        self.n = world.layout.n
        self.flush_every_s, self.flush_wall_s = flush_every_s, flush_wall_s
        self._channels: dict[str, foxglove.Channel] = {}
        self.tree = FrameTree(world.model)
        self.tf = FrameTransformsChannel(fmt.TF, context=self.ctx)
        self.closed = False
        self.samples = 0
        self.t = 0.0  # sim time of the latest sample (s)
        self._last_flush_t = 0.0
        self._last_flush_wall = time.monotonic()
        model = world.model
        self.writer.write_metadata(
            "run",
            {
                "scenario": cfg.scenario.name,
                "world": cfg.scenario.world,
                "robots": str(self.n),
                "mode": cfg.server.mode,
                "seed": str(seed),
                "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            },
        )
        self.writer.write_metadata("config", {"json": json.dumps(cfg.to_tables())})
        self.writer.write_metadata("versions", versions())
        self.writer.write_metadata(
            "world",
            {
                "timestep": repr(float(model.opt.timestep)),
                "hand_mass": json.dumps([float(v) for v in world.hand_mass]),
                "models": json.dumps(list(world.models)),
                "load_half_size": json.dumps([float(v) for v in world.layout.load_half_size]),
                "nq": str(model.nq),
                "nmocap": str(model.nmocap),
                "robots": str(self.n),
            },
        )
        scene_channel = SceneUpdateChannel(fmt.SCENE, context=self.ctx)
        scene_msg = scene(model, self.tree.names)
        scene_channel.log(scene_msg, log_time=0)
        # what is logged once, at t=0, as (channel, encoded message): a live view sends it again
        self.static: list[tuple[Any, bytes]] = [(scene_channel, scene_msg.encode())]
        for i in range(self.n):
            topic, description = (
                fmt.robot_description(i),
                {"data": prefixed_urdf(i, world_urdf(world.models[i]))},
            )
            self._log(topic, "swarm.RobotDescription", description, 0.0)
            self.static.append((self._channels[topic], json.dumps(description).encode()))

    def _channel(self, topic: str, schema: str) -> foxglove.Channel:
        """The topic's channel, made on its first message: protobuf for the state-rate schemas
        (swarm/record_proto.py), JSON for the rest (events, robot descriptions)."""
        ch = self._channels.get(topic)
        if ch is None:
            if schema in proto.MESSAGES:
                s, encoding = (
                    foxglove.Schema(name=schema, encoding="protobuf", data=proto.schema_data()),
                    "protobuf",
                )
            else:
                data = json.dumps(fmt.SCHEMAS[schema]).encode()
                s, encoding = foxglove.Schema(name=schema, encoding="jsonschema", data=data), "json"
            ch = self._channels[topic] = foxglove.Channel(
                topic, message_encoding=encoding, schema=s, context=self.ctx
            )
        return ch

    def _log(self, topic: str, schema: str, msg: dict[str, Any], t: float) -> None:
        data = proto.encode(schema, msg) if schema in proto.MESSAGES else json.dumps(msg).encode()
        self._channel(topic, schema).log(data, log_time=_ns(t))

    # --- what the run produces -------------------------------------------------------------------
    def sample(self, s: fmt.Sample) -> None:
        """One state-rate sample: every numeric topic and the moving frames."""
        if self.closed:
            return
        self.t = s.t
        for topic, schema, msg in fmt.sample_messages(s):
            self._log(topic, schema, msg, s.t)
        tree = self.tree
        tree.update(s.qpos, s.mocap_pos, s.mocap_quat)
        bodies = tree.moving if self.samples else np.arange(1, tree.model.nbody)  # the first: all
        self.tf.log(FrameTransforms(transforms=tree.transforms(s.t, bodies)), log_time=_ns(s.t))
        self.samples += 1
        self._maybe_flush(s.t)

    def event(self, e: fmt.Event) -> None:
        if not self.closed:
            self._log(fmt.EVENTS, "swarm.Event", fmt.event_message(e), e.t)

    def agent_log(self, i: int, t: float, msg: dict[str, Any]) -> None:
        """Robot i's agent's own telemetry (its wrench estimate, its load belief)."""
        if not self.closed:
            self._log(fmt.robot_agent(i), "swarm.AgentLog", {"t": t} | msg, t)

    def _maybe_flush(self, t: float) -> None:
        now = time.monotonic()
        if t - self._last_flush_t >= self.flush_every_s or now - self._last_flush_wall >= self.flush_wall_s:
            self._flush(t, now)

    def _flush(self, t: float, now: float) -> None:
        tree = self.tree  # the fixed frames again, so that a viewer seeking anywhere has them
        self.tf.log(FrameTransforms(transforms=tree.transforms(t, tree.static)), log_time=_ns(t))
        self.writer.flush()
        self._last_flush_t, self._last_flush_wall = t, now

    def discard(self) -> None:
        """Close and remove the file, quietly: for a run that ends before it starts."""
        if not self.closed:
            self.writer.close()
            self.closed = True
        self.path.unlink(missing_ok=True)

    def close(self, end: dict[str, Any] | None = None, t: float | None = None) -> None:
        """Write the end (the server's counters as metadata `end`), the summary section, and close."""
        if self.closed:
            return
        if end is not None:
            if t is not None:
                self.event(fmt.Event(t, fmt.END, -1, "the run ended", {"failure": end.get("failure")}))
            self.writer.write_metadata("end", {"json": json.dumps(end, default=float)})
        self.writer.close()
        self.closed = True
        size = self.path.stat().st_size / 1e6
        log.info(f"swarm-server: record {self.path} ({size:.1f} MB, {self.samples} samples)")
