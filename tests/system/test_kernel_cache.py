"""The agent's compiled kernel on a cold cache (agents/law_kernel.py, issue 13): 16 agents
started at once compile it once, one of them under the lock, and every one comes up."""

from __future__ import annotations

import re
import time

from conftest import free_port, wait_for

from swarm import transport

N = 16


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
        assert any(cache.rglob("*.nbi")) and any(cache.glob("law_kernel.*.ready"))
        print(f"16 agents on a cold cache: all up in {took:.1f} s; the compile took "
              f"{max(float(m.group(3)) for m in found):.1f} s")  # fmt: skip
