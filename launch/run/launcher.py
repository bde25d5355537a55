"""Start a physics server and N agents as separate processes, play the leader, stop them all."""

from __future__ import annotations

import json
import logging
import math
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launch.run.plan import script_messages, write_agent_configs
from launch.run.processes import Child
from launch.run.worlds import write_world
from launch.scenarios.scenario import Scenario
from swarm import keys, transport
from swarm.acl import write_configs
from swarm.errors import LaunchError

log = logging.getLogger("swarm")


@dataclass(frozen=True)
class Placement:
    """Where a run's processes are: `host` is the server's address as clients connect to it
    (or the router's, with `router`); `listen_host` where it listens, default `host`;
    `agent_prefix` the command that starts each agent on another host, e.g.
    ("ip", "netns", "exec", "B") (launch/hosts.py); `router`: with access control, put a separate
    router process between everyone (the server then connects to it as a client) instead of the
    server's own session enforcing the rules (docs/access-control.md); `link_delay` (ms one way,
    ± ms): the agents reach the server through a relay process that holds each chunk that long
    (launch/bench/relay.py, on loopback only); everyone else connects directly."""

    host: str = "127.0.0.1"
    listen_host: str | None = None
    agent_prefix: tuple[str, ...] = ()
    router: bool = False
    link_delay: tuple[float, float] | None = None


def endpoint(host: str, port: int) -> str:
    return f"tcp/[{host}]:{port}" if ":" in host else f"tcp/{host}:{port}"


def _named(child: str) -> str:
    """A child's name as a user reads it: "the physics server", "agent 2"."""
    names = {"server": "the physics server", "router": "the Zenoh router", "relay": "the agents' relay"}
    return names.get(child, child.replace("agent", "agent ") if child.startswith("agent") else child)


class Swarm:
    """The set of processes of one run. Use as a context manager: everything stops on exit."""

    def __init__(
        self,
        scn: Scenario,
        out: Path,
        seed: int = 0,
        duration: float | None = None,
        port: int | None = None,
        acl: bool = True,
        where: Placement | None = None,
        foxglove: int | None = None,
    ):
        """With `acl` (the default) every process connects as a client to the server's own
        session, which is a Zenoh router with access control and per-run credentials
        (swarm/acl.py); without, they are embedded peers. `where` (default: everything on
        loopback) says which address clients connect to, where the server listens, how agents
        start on another host, and whether a separate router process sits in between. With
        `foxglove` (a port; 0: a free one) the server also serves the record's channels live
        over Foxglove's WebSocket protocol, on the address it listens on; `foxglove_url` is then
        where to connect."""
        self.scenario, self.cfg = scn, scn.config
        self.out, self.seed, self.duration, self.acl = Path(out), seed, duration, acl
        self.where = where or Placement()
        self.port = port = port or transport.free_port()
        self.endpoint = endpoint(self.where.host, port)
        self.listen = endpoint(self.where.listen_host or self.where.host, port)
        self.world = self.cfg.scenario.world
        self.n = self.cfg.robots.count
        self.router: Child | None = None
        self.relay: Child | None = None  # the agents' link, with `where.link_delay`
        self.server: Child | None = None
        self.leader_session: Any = None  # the session the leader script is put with
        self.running = False  # the world runs: every agent answered
        self.exited: dict[str, int] = {}  # agents that exited while it ran, and their codes
        self.kernels: Child | None = None  # the first run's compile of the agents' kernels
        self.agents: list[Child] = []
        self.session: Any = None  # the launcher's own Zenoh session, once started
        self.foxglove = foxglove
        self.foxglove_url: str | None = None  # ws://HOST:PORT, once the server serves it
        self._router_cpu0: float | None = None  # s: the router's CPU time when the world started

    # --- lifecycle ---------------------------------------------------------------------------------
    def __enter__(self) -> Swarm:
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _foxglove_url(self, lines: list[str]) -> str:
        """Where a client connects to the server's Foxglove WebSocket: the address clients
        connect to, and the port the server's own line says it bound."""
        said = "swarm-server: foxglove live on ws://"
        line = next((ln for ln in lines if said in ln), None)  # it comes before "listening"
        if line is None:
            raise LaunchError("the physics server did not say where it serves Foxglove", "server")
        port = int(line.rsplit(":", 1)[1])
        host = self.where.host
        return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"

    def children(self) -> list[Child]:
        return [c for c in (self.kernels, self.relay, self.router, self.server) if c] + self.agents

    def start(self, ready_timeout: float = 120.0) -> None:
        out = self.out
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(self.cfg.to_tables(), indent=2))
        script = script_messages(self.scenario)
        zenoh = None
        agents_endpoint = self._start_relay(out) if self.where.link_delay else self.endpoint
        if self.acl:
            zenoh = write_configs(
                out / "zenoh", self.world, self.n, self.endpoint, self.listen, agents_endpoint
            )
        if zenoh and self.where.router:
            self.router = Child(
                "router",
                ["router", "--config", str(zenoh["router"])],
                out / "logs" / "router.log",
                env=transport.router_env(),
            )
            if not self.router.wait_line("swarm-router: up", 60):
                raise LaunchError(f"the Zenoh router did not start: {self.router.reason()}", "router")
        kernels = self._compile_kernels(out)
        args = ["--config", str(out / "config.json"), "--seed", str(self.seed), "--out", str(out)]
        args += ["--expect-script", str(len(script))]
        if zenoh:  # the server's session is the router, or a client of the separate one
            args += ["--zenoh-config", str(zenoh["server" if self.where.router else "router"])]
        else:
            args += ["--listen", self.listen]
        if self.duration is not None:
            args += ["--duration", repr(self.duration)]
        if self.foxglove is not None:
            host = self.where.listen_host or self.where.host
            args += ["--foxglove", f"[{host}]:{self.foxglove}" if ":" in host else f"{host}:{self.foxglove}"]
        self.server = Child("server", args, out / "logs" / "server.log", module="physics_server")
        if not self.server.wait_line("swarm-server: listening", 60):
            raise LaunchError(f"the physics server did not start: {self.server.reason()}", "server")
        if self.foxglove is not None:
            self.foxglove_url = self._foxglove_url(self.server.lines)
        if kernels is not None:
            self._wait_compiled(kernels)
        for i, path in write_agent_configs(self.cfg, out / "agents").items():
            link = ["--zenoh-config", str(zenoh[f"robot{i}"])] if zenoh else ["--connect", agents_endpoint]
            stats = out / "agents" / f"agent{i}.stats.json"
            agent_args = ["--id", str(i), "--config", str(path), *link, "--stats", str(stats)]
            log_path = out / "logs" / f"agent{i}.log"
            self.agents.append(
                Child(f"agent{i}", agent_args, log_path, prefix=self.where.agent_prefix, module="agents")
            )
        (out / "pids.json").write_text(json.dumps({c.name: c.pid for c in self.children()}))
        write_world(out, self.world, self.endpoint, zenoh is not None)  # what `swarm leader` finds
        # least privilege (swarm/acl.py): the monitor session only reads (launch/run/live.py subscribes
        # to the world state on it); the scripted pushes go out with the leader's own credential.
        # Without access control one embedded session does both.
        self.leader_session = None
        if zenoh:
            self.session = transport.open_from_file(zenoh["monitor"])
            self.leader_session = transport.open_from_file(zenoh["leader"])
        else:
            self.session = self.leader_session = transport.open_session(connect=[self.endpoint])
        self.leader = self.leader_session.declare_publisher(keys.leader_wrench(self.world))
        self._wait(lambda: transport.matched(self.leader), 30, "the server's leader subscription")
        for msg in script:
            self.leader.put(msg)
        if not self._wait(
            lambda: self.server.wait_line("swarm-server: ready", 0.2), ready_timeout, "all agents to answer"
        ):
            raise LaunchError("timed out waiting for the agents to answer")
        self.running = True
        self._router_cpu0 = self.router.cpu_s() if self.router is not None else None

    def _start_relay(self, out: Path) -> str:
        """The relay between the agents and the server (`where.link_delay`), its measured holds
        written to DIR/relay.json when it stops; the endpoint the agents connect to."""
        assert self.where.link_delay is not None
        delay, jitter = (repr(v) for v in self.where.link_delay)
        host = self.where.host
        to = f"[{host}]:{self.port}" if ":" in host else f"{host}:{self.port}"
        args = ["--to", to, "--delay-ms", delay, "--jitter-ms", jitter, "--seed", str(self.seed)]
        args += ["--stats", str(out / "relay.json")]
        log_path = out / "logs" / "relay.log"
        self.relay = Child("relay", args, log_path, module="launch.bench.relay")
        said = "relay: listening on 127.0.0.1:"
        if not self.relay.wait_line(said, 30):
            raise LaunchError(f"the agents' relay did not start: {self.relay.reason()}", "relay")
        line = next(ln for ln in self.relay.lines if said in ln)
        return endpoint("127.0.0.1", int(line.split(said, 1)[1].split(" ", 1)[0]))

    def _compile_kernels(self, out: Path) -> Child | None:
        """On this machine's first run (or after the kernels changed), compile the agents' kernels
        in one process of their own, beside the server's start-up, so that the N agents then
        only load them (agents/kernel_cache.py). None when they are compiled already."""
        from agents.kernel_cache import is_ready  # stdlib only: no numba in the launcher

        if is_ready():
            return None
        log.info("swarm: compiling the agents' kernels, once on this machine (several seconds)")
        log_path, prefix = out / "logs" / "kernels.log", self.where.agent_prefix
        self.kernels = Child("kernels", [], log_path, prefix=prefix, module="agents.kernel_cache")
        return self.kernels

    def _wait_compiled(self, kernels: Child, timeout: float = 600.0) -> None:
        """Wait for the compile; the agents compile under their lock themselves if it failed."""
        t0 = time.monotonic()
        try:
            kernels.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            pass
        code = kernels.stop()
        self.kernels = None
        if code == 0:
            log.info("swarm: agents' kernels compiled in %.1f s", time.monotonic() - t0)
        else:
            why = kernels.last_lines()
            log.warning("swarm: compiling the agents' kernels failed (%s); each agent will try", why)

    def _wait(self, cond, timeout: float, what: str) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.check()
            if cond():
                return True
            time.sleep(0.02)
        raise LaunchError(f"timed out after {timeout:.0f} s waiting for {what}")

    def check(self) -> None:
        """Raise LaunchError if the router or the server has exited (the server may exit 0 at
        the end of a run), or an agent before the world runs. Once it runs, an agent's exit does
        not end the world: the server's watchdog stops that robot, and it is logged here once."""
        for c in self.children():
            code = c.proc.poll()
            if code is None or (c is self.server and code == 0) or c is self.kernels:
                continue
            if self.running and c in self.agents:
                if c.name not in self.exited:
                    self.exited[c.name] = code
                    log.warning(
                        f"swarm: {c.name} (pid {c.pid}) {c.ended()} ({c.reason()}); "
                        "the server's watchdog stops its robot"
                    )
                continue
            raise LaunchError(f"{_named(c.name)} (pid {c.pid}) {c.ended()}: {c.reason()}", c.name)

    def wait_server(self, timeout: float = math.inf, on_wait: Callable[[], None] | None = None) -> int:
        """Block until the server finishes its run, watching for crashed agents meanwhile;
        `on_wait()` is called every 50 ms (e.g. a progress line). LaunchError after `timeout` s."""
        deadline = time.monotonic() + timeout
        assert self.server is not None, "start() first"
        while self.server.alive():
            self.check()
            if time.monotonic() > deadline:
                raise LaunchError(f"the run took longer than its timeout of {timeout:g} s of wall time")
            if on_wait is not None:
                on_wait()
            time.sleep(0.05)
        code = self.server.proc.wait()
        self.server.wait_line("swarm-server: stopped", 2)
        self._write_router_cpu()
        if code != 0 and not (self.out / "server.json").is_file():  # it wrote nothing: a crash
            raise LaunchError(f"the physics server {self.server.ended()}: {self.server.reason()}", "server")
        return code

    def _write_router_cpu(self) -> None:
        """DIR/router.json: the separate router's CPU time (s, `loop_cpu_s`) from the world's
        start (the server's "ready") to the server's end, as the server's own `loop_cpu_s`
        spans its stepping loop. Nothing without a router, or where /proc is unreadable."""
        cpu = self.router.cpu_s() if self.router is not None else None
        if cpu is not None and self._router_cpu0 is not None:
            (self.out / "router.json").write_text(json.dumps({"loop_cpu_s": cpu - self._router_cpu0}))

    def stop(self) -> None:
        """Stop the server, then the agents, then the relay and the router, by PID; close the
        launcher's own sessions. The server goes first, so that its watchdog does not see agents
        leave before it has written its files."""
        leader_session = self.leader_session
        for session in (self.session, leader_session if leader_session is not self.session else None):
            if session is not None:
                try:
                    session.close()
                except Exception:
                    pass
        self.session = self.leader_session = None
        if self.kernels is not None:  # stopped while the first run's compile went on
            self.kernels.stop()
            self.kernels = None
        if self.server is not None:
            self.server.stop(timeout=30)
        for c in self.agents:
            c.stop()
        if self.relay is not None:  # it writes its measured holds as it stops
            self.relay.stop()
        if self.router is not None:
            self.router.stop()
