"""The agent's compiled kernels on a cold cache (agents/kernel_cache.py, issue 13): 16 agents
started at once compile them once, one of them under the lock, and every one comes up."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import free_port, wait_for

from swarm import transport

N = 16


@pytest.mark.slow  # 16 agents on a cold cache; the quick start's first run compiles too
def test_16_agents_on_a_cold_cache_compile_once_and_all_come_up(started, tmp_path):
    cache = tmp_path / "numba-cache"  # cold: nothing compiled there yet
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with transport.open_session(listen=[endpoint]):  # a peer for the agents to connect to
        t0 = time.monotonic()
        agents = [
            started.swarm("agent", "--id", str(i), "--connect", endpoint, env={"NUMBA_CACHE_DIR": str(cache)})
            for i in range(N)
        ]
        up = re.compile(r"swarm-agent (\d+): up, .*\(kernel: (filled the cache|loaded) in ([\d.]+) s\)")

        def ups():
            return [m for p in agents for ln in p.lines if (m := up.search(ln))]

        wait_for(lambda: len(ups()) == N or any(p.poll() is not None for p in agents), 240, "16 agents up")
        took = time.monotonic() - t0
        for p in agents:
            assert p.poll() is None, "".join(p.lines)
            assert not any("Traceback" in ln or "error" in ln.lower() for ln in p.lines), "".join(p.lines)
        found = ups()
        assert sorted(int(m.group(1)) for m in found) == list(range(N))
        assert [m.group(2) for m in found].count("filled the cache") == 1  # one compiled, 15 loaded
        assert any(cache.rglob("*.nbi")) and any(cache.glob("kernels.*.ready"))
        print(f"16 agents on a cold cache: all up in {took:.1f} s; the compile took "
              f"{max(float(m.group(3)) for m in found):.1f} s")  # fmt: skip


def test_without_the_jit_the_kernels_give_the_same_answers():
    """NUMBA_DISABLE_JIT=1 (plain Python, for debugging) replays fig4's first 0.5 s of the
    replay fixture to the same torques (1e-9), and leaves no ready marker behind."""
    code = (
        "import numpy as np; from launch.bench.replay_fixture import read, answer; r = read()['fig4']; "
        "tau, _, _ = answer(r.config, r.messages[:500]); print(float(np.abs(tau - r.tau[:500]).max()))"
    )
    root = Path(__file__).resolve().parents[2]
    markers = set((root / "agents" / "__pycache__").glob("kernels.*.ready"))
    env = os.environ | {"NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.strip()) <= 1e-9
    assert set((root / "agents" / "__pycache__").glob("kernels.*.ready")) <= markers


def _run(env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "launch.cli", "run", *args],
        cwd=Path(__file__).resolve().parents[2], env=env, capture_output=True, text=True, timeout=300,
        stdin=subprocess.DEVNULL,
    )  # fmt: skip


@pytest.mark.slow  # a compile from cold, 25 s; the quick start's first run shows it
def test_the_launcher_compiles_on_a_first_run_and_the_agents_only_load(tmp_path):
    """`swarm run` on a cold cache compiles the kernels in one process of its own before it
    spawns the agents (says so, and how long it took); every agent then loads them."""
    cache, out = tmp_path / "numba-cache", tmp_path / "run"
    env = os.environ | {"NUMBA_CACHE_DIR": str(cache)}
    r = _run(env, "hold", "--robots", "2", "--duration", "0.3", "--out", str(out))
    text = r.stdout + r.stderr
    assert r.returncode == 0, text
    assert "compiling the agents' kernels, once on this machine" in text
    assert re.search(r"agents' kernels compiled in [\d.]+ s", text)
    ups = [(out / "logs" / f"agent{i}.log").read_text() for i in range(2)]
    assert all(re.search(r"up, .*\(kernel: loaded in [\d.]+ s\)", u) for u in ups), ups
    assert any(cache.glob("kernels.*.ready"))
    # warm now: a second run neither compiles nor says so
    r = _run(env, "hold", "--robots", "1", "--duration", "0.2", "--out", str(tmp_path / "again"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "compiling" not in r.stdout + r.stderr
