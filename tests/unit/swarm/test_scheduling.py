"""`server.rt_priority`: the loop thread in SCHED_FIFO (physics_server/scheduling.py)."""

from __future__ import annotations

import os
import threading

import pytest

from swarm.config import ServerConfig
from swarm.errors import ConfigError
from swarm.scheduling import current_policy, set_fifo


def in_a_thread(priority: int) -> tuple[str | None, tuple[str, int], tuple[str, int]]:
    """Ask for FIFO in a thread of its own (the test's thread keeps its class)."""
    out: list = []

    def run() -> None:
        out.append(set_fifo(priority))
        out.append(current_policy())

    t = threading.Thread(target=run)
    t.start()
    t.join()
    return out[0], out[1], current_policy()


def test_the_thread_that_asks_is_in_sched_fifo_and_no_other():
    error, thread, caller = in_a_thread(7)
    if os.geteuid() == 0:
        assert error is None and thread == ("SCHED_FIFO", 7)
    else:  # the one line the server logs, and the thread keeps the normal class
        assert error is not None and "not permitted" in error and thread[0] == "SCHED_OTHER"
    assert caller == ("SCHED_OTHER", 0)


def test_a_priority_beyond_the_range_is_refused_in_config_and_by_the_kernel():
    with pytest.raises(ConfigError, match="server.rt_priority must be 0 to 99"):
        ServerConfig(rt_priority=100)
    error, thread, _ = in_a_thread(150)
    assert error is not None and thread[0] == "SCHED_OTHER"


def test_an_agents_priority_is_bounded_as_the_servers():
    from swarm.config_agent import AgentConfig

    with pytest.raises(ConfigError, match="agent.rt_priority must be 0 to 99"):
        AgentConfig(rt_priority=-1)
    assert AgentConfig(rt_priority=5).rt_priority == 5 and AgentConfig().rt_priority == 0
