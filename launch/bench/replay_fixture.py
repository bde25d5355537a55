"""The agent's torques on recorded inputs, kept as a test fixture (issue 13).

Before the agent's numeric core is replaced by a compiled kernel, the current implementation's
answers are recorded on the inputs `swarm bench controller` replays: robot 0's sensor messages
from closed-loop runs of fig2, fig4 and fig5 (the first seconds of each, to keep the file small:
the tare, the grasps closing, the first pushes, fig4's context switch, fig5's mobile base and its
share estimate as the support is lowered). A fresh agent replaying those exact bytes must then
give the same torques and base setpoints to 1e-9 (`tests/unit/agents/test_replay_fixture.py`).

    python -m launch.bench.replay_fixture [--out tests/fixtures/agent_replay.npz]

Rewrite the fixture only on purpose: it is the reference the kernel is held to.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from agents.agent import Agent
from swarm import protocol
from swarm.config import agent_config
from swarm.config_agent import AgentConfig
from swarm.config_tables import to_table

FIXTURE = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "agent_replay.npz"
SPANS_S = {"fig2": 2.0, "fig4": 2.5, "fig5": 3.0}  # s of each run kept (from its start)


class Replay(NamedTuple):
    """One scenario's recorded inputs and the answers to them."""

    config: AgentConfig
    messages: list[bytes]  # robot 0's sensor messages, tick by tick
    tau: np.ndarray  # (ticks, 7) N·m: the limited torques
    base: np.ndarray  # (ticks, 3) base setpoints ([] rows of zeros for a fixed base)
    status: list[str]


def answer(config: AgentConfig, messages: Iterable[bytes]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """A fresh agent's torques, base setpoints and statuses for `messages`, in order."""
    agent = Agent(0, config)
    taus, bases, statuses = [], [], []
    for payload in messages:
        a = agent.step(protocol.decode_sensors(payload))
        taus.append(a.tau.copy())
        bases.append(np.zeros(3) if a.base is None else np.array(a.base, dtype=float))
        statuses.append(a.status)
    return np.array(taus), np.array(bases), statuses


def record(spans: dict[str, float] = SPANS_S) -> dict[str, Replay]:
    """Record every scenario's inputs (a closed-loop in-process run) and today's answers."""
    from launch.bench.controller import record_messages

    out = {}
    for name, seconds in spans.items():
        config, messages = record_messages(name)
        messages = messages[: round(seconds * 1000)]
        tau, base, status = answer(config, messages)
        out[name] = Replay(config, messages, tau, base, status)
    return out


def write(path: Path, replays: dict[str, Replay]) -> None:
    arrays: dict[str, np.ndarray] = {}
    for name, r in replays.items():
        lengths = np.array([len(m) for m in r.messages])
        arrays[f"{name}/config"] = np.array(json.dumps(to_table(r.config)))
        arrays[f"{name}/messages"] = np.frombuffer(b"".join(r.messages), dtype=np.uint8)
        arrays[f"{name}/offsets"] = np.concatenate([[0], np.cumsum(lengths)])
        arrays[f"{name}/tau"] = r.tau
        arrays[f"{name}/base"] = r.base
        arrays[f"{name}/status"] = np.array(r.status)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


def read(path: Path = FIXTURE) -> dict[str, Replay]:
    out = {}
    with np.load(path) as z:
        names = sorted({k.split("/")[0] for k in z.files})
        for name in names:
            blob = z[f"{name}/messages"].tobytes()
            offsets = z[f"{name}/offsets"]
            messages = [blob[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
            config = agent_config(json.loads(str(z[f"{name}/config"])))
            out[name] = Replay(
                config, messages, z[f"{name}/tau"], z[f"{name}/base"], z[f"{name}/status"].tolist()
            )
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m launch.bench.replay_fixture", description=__doc__.split("\n")[0]
    )
    p.add_argument("--out", type=Path, default=FIXTURE)
    args = p.parse_args(argv)
    replays = record()
    write(args.out, replays)
    for name, r in replays.items():
        print(f"{name}: {len(r.messages)} ticks, |tau| max {np.abs(r.tau).max():.3f} N·m")
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
