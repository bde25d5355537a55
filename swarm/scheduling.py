"""A process's scheduling: `SCHED_FIFO` on request (`server.rt_priority`, `agent.rt_priority`,
issue 26), for the server and the agents alike.

A real-time controller's loop wants a core when its deadline comes, not after whatever else the
kernel chose to run; the FCI asks for a PREEMPT_RT kernel for the same reason. On Linux a
process may ask for the FIFO class for its own thread (`sched_setscheduler(0, ...)` acts on the
calling thread) when it is root or has CAP_SYS_NICE, or an RLIMIT_RTPRIO allowance. The kernel's
real-time throttling (`/proc/sys/kernel/sched_rt_runtime_us`, 95 % by default) keeps a runaway
FIFO thread from locking out everything else.

Each process asks before it opens its Zenoh session, so the threads Zenoh starts then (the one
that receives the messages among them) inherit the class. On 2 cores a server of the normal class
is preempted in the middle of its publish and step by the agents its own puts wake, and an agent
answers late when the scheduler runs something else first. The server above the agents (10 and
5, say) is the order a robot's loop wants. Off by default, as the FCI's real-time kernel is the
user's choice; docs/latency.md has what it changes here.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger("swarm")


def set_fifo(priority: int) -> str | None:
    """Put the calling thread in `SCHED_FIFO` at `priority` (1–99); None if done, else why not
    (in one line; the thread then runs at its normal priority)."""
    if not hasattr(os, "sched_setscheduler"):
        return "this platform has no sched_setscheduler"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return "not permitted (needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO allowance)"
    except OSError as exc:
        return f"refused ({(exc.strerror or 'no reason given').lower()})"
    return None


def current_policy() -> tuple[str, int]:
    """The calling thread's scheduling class and priority, e.g. ("SCHED_FIFO", 50)."""
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}
    return names.get(policy, str(policy)), os.sched_getparam(0).sched_priority
