"""`swarm bench spine`: the physics server's CPU per tick, phase by phase, against its floor.

The spine runs in-process with the scenario's real agents (so the world, the commands and the
contacts are those of a real run), and each of the server's phases is timed on its own:
- `sensors`: every robot's sensor reading and message (`Simulation.sensor_messages`, one pass);
- `commands`: decoding and checking every robot's command (`Simulation.command`);
- `step`: `Simulation.step`: the watchdog, the team's commands limited and applied at once, the
  bases, the leader, `mj_step`;
- `record`: the record's share, amortised per tick: the snapshot on the tick
  (`Simulation.sample`) and its encoding into a real record file (`RecordWriter.sample`).

The agents' own steps are not counted (`swarm bench controller` times those). The floor is raw
`mj_step` on the same model and state, timed in the same run. Wall-clock `perf_counter` over a
single thread: run it on a quiet machine.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np

from agents.agent import Agent
from launch.run.plan import agent_configs, agent_courses, script_messages
from launch.scenarios.scenario import load_scenario
from physics_server.record_writer import RecordWriter
from physics_server.simulation import Simulation
from swarm import protocol
from swarm import record_format as fmt

PHASES = ("sensors", "commands", "step", "record")
PER_ROBOT_TARGET_US = 10.0  # issue 12: the server's CPU per tick ≤ raw mj_step + N × 10 µs


class SpineCost(NamedTuple):
    """Per-tick costs of one team size (µs): p50 and mean of each phase, the total, the floor."""

    robots: int
    ticks: int
    p50: dict[str, float]
    mean: dict[str, float]
    total_p50: float
    total_mean: float
    total_p99: float
    mj_step_p50: float
    mj_step_mean: float

    def row(self) -> dict[str, Any]:
        target = self.mj_step_mean + PER_ROBOT_TARGET_US * self.robots
        return {
            "robots": self.robots,
            "ticks": self.ticks,
            **{f"{p}_mean_us": self.mean[p] for p in PHASES},
            **{f"{p}_p50_us": self.p50[p] for p in PHASES},
            "server_mean_us": self.total_mean,
            "server_p50_us": self.total_p50,
            "server_p99_us": self.total_p99,
            "mj_step_mean_us": self.mj_step_mean,
            "mj_step_p50_us": self.mj_step_p50,
            "ratio_to_mj_step": self.total_mean / self.mj_step_mean,
            "target_us": target,
        }


def spine_cost(scenario: str, robots: int, seconds: float, seed: int = 0) -> SpineCost:
    """Time the server's phases over `seconds` of sim time of `scenario` with `robots` robots."""
    scn = load_scenario(scenario, robots=robots, duration=seconds)
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation(scn.config, seed)
        writer = RecordWriter(Path(tmp) / fmt.RECORD_FILE, scn.config, sim.world, seed)
        pending: list[fmt.Sample] = []
        sample_ns = [0]
        take_sample = sim.sample

        def timed_sample(pose: np.ndarray | None = None) -> fmt.Sample:
            t0 = time.perf_counter_ns()
            s = take_sample(pose)
            sample_ns[0] += time.perf_counter_ns() - t0
            return s

        sim.sample = timed_sample  # type: ignore[method-assign]

        class Collect:
            def sample(self, s: fmt.Sample) -> None:
                pending.append(s)

            def event(self, e: fmt.Event) -> None:
                writer.event(e)

        sim.attach(Collect())
        courses = agent_courses(scn.config, sim.world)
        agents = [Agent(i, a, courses.get(i)) for i, a in agent_configs(scn.config, sim.world)]
        for msg in script_messages(scn):
            sim.leader_message(msg)
        ticks = round(seconds / sim.world.model.opt.timestep)
        cost = np.zeros((ticks, len(PHASES)))
        clock = time.perf_counter_ns
        for k in range(ticks):
            t0 = clock()
            payloads = sim.sensor_messages()
            t1 = clock()
            replies = []
            for i, agent in enumerate(agents):  # not timed: the agents' own work
                s = protocol.decode_sensors(payloads[i], agent.joints)
                a = agent.step(s)
                replies.append(protocol.encode_command(s.seq, a.tau, a.status, a.base, a.grip))
            t2 = clock()
            for i, r in enumerate(replies):
                sim.command(i, r)
            t3 = clock()
            sample_ns[0] = 0
            sim.step()
            t4 = clock()
            for snap in pending:
                writer.sample(snap)
            pending.clear()
            t5 = clock()
            cost[k] = (t1 - t0, t3 - t2, t4 - t3 - sample_ns[0], sample_ns[0] + t5 - t4)
        writer.close()
        floor = _mj_step_floor(sim.world.model, sim.world.data)
    cost /= 1e3
    total = cost.sum(axis=1)
    return SpineCost(
        robots=robots,
        ticks=ticks,
        p50={p: float(np.median(cost[:, j])) for j, p in enumerate(PHASES)},
        mean={p: float(cost[:, j].mean()) for j, p in enumerate(PHASES)},
        total_p50=float(np.median(total)),
        total_mean=float(total.mean()),
        total_p99=float(np.percentile(total, 99)),
        mj_step_p50=float(np.median(floor)),
        mj_step_mean=float(floor.mean()),
    )


def _mj_step_floor(model: mujoco.MjModel, data: mujoco.MjData, steps: int = 1000) -> np.ndarray:
    """Raw `mj_step` times (µs) from a copy of the run's last state, its controls held."""
    d = mujoco.MjData(model)
    mujoco.mj_copyData(d, model, data)
    out = np.zeros(steps)
    clock = time.perf_counter_ns
    for k in range(steps):
        t0 = clock()
        mujoco.mj_step(model, d)
        out[k] = (clock() - t0) / 1e3
    return out


def bench_spine(
    robots: Sequence[int] = (1, 4, 8, 16),
    scenario: str = "carry",
    seconds: float = 1.0,
    json_path: Path | None = None,
    log: Callable[[str], None] = print,
) -> list[dict[str, Any]]:
    """The table for each team size; also written to `json_path`."""
    rows = []
    log(
        f"spine of {scenario!r}, {seconds:g} s of sim time per team size; per tick, mean (µs); the "
        "floor is raw mj_step on the same model"
    )
    head = (
        f"{'N':>3} {'sensors':>8} {'commands':>9} {'step':>7} {'record':>7} {'server':>8} "
        f"{'p99':>7} {'mj_step':>8} {'ratio':>6} {'target':>7}"
    )
    log(head)
    for n in robots:
        r = spine_cost(scenario, n, seconds).row()
        rows.append(r)
        log(
            f"{n:>3} {r['sensors_mean_us']:>8.0f} {r['commands_mean_us']:>9.0f} {r['step_mean_us']:>7.0f} "
            f"{r['record_mean_us']:>7.0f} {r['server_mean_us']:>8.0f} {r['server_p99_us']:>7.0f} "
            f"{r['mj_step_mean_us']:>8.0f} {r['ratio_to_mj_step']:>5.1f}x {r['target_us']:>7.0f}"
        )
    if json_path is not None:
        json_path.write_text(json.dumps({"scenario": scenario, "seconds": seconds, "rows": rows}, indent=2))
    return rows
