"""More than one machine: where a run's processes are and how they reach the server (whose
session is the access-controlled router).

- `place`: a `swarm run` or `swarm launch` whose clients connect to a given address, with the
  server listening apart and the agents started by a prefix (a `launch.run.launcher.Placement`,
  handed to `launch.cli.main`).
- `prepare`: a run's files for starting it by hand on several hosts (README, "More than one
  machine").
- `TwoHosts` and `run_two_hosts`: two Linux network namespaces joined by a veth pair stand in
  for two hosts; the server and launcher run in a, the agents in b.

    python -m launch.hosts prepare --host ADDR [--port P] [--scenario S] [--robots N] --out DIR
    python -m launch.hosts [netns] [--scenario S] [--robots N] [--duration S] [--out DIR]
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from launch.run.launcher import Placement, endpoint
from launch.run.processes import Child
from launch.scenarios.scenario import Scenario, load_scenario
from swarm.config import DEFAULT_PORT
from swarm.config_tables import ConfigError
from swarm.errors import one_line_errors

SCENARIO = "hold"
# the modules the launcher starts its children with (`python -m MODULE`)
CHILD_MODULES = (b"launch.cli", b"agents", b"physics_server")


class HostsError(Exception):
    """Bad input (one line, exit 2)."""


class NetnsUnavailable(RuntimeError):
    """Network namespaces cannot be created here; the message says why."""


_HOSTNAME = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")


def check_host(host: str, listen: bool = False) -> str:
    """An IP address or host name; a connect address may not be unspecified (0.0.0.0, ::)."""
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        if not _HOSTNAME.match(host):
            raise HostsError(f"not an IP address or host name: {host!r}") from None
        return host
    if ip.is_unspecified and not listen:
        raise HostsError(
            f"--host is the address clients connect to, {host} is none (listen on it with --listen-host)"
        )
    return host


def check_port(port: int) -> int:
    if not 1 <= port <= 65535:
        raise HostsError(f"--port must be between 1 and 65535, got {port}")
    return port


# --- by hand on several hosts ----------------------------------------------------------------------
def prepare(scn: Scenario, out: Path, host: str, port: int, listen_host: str = "0.0.0.0") -> dict[str, Path]:
    """The files of a run started by hand: DIR/config.json (the server's, no leader script: the
    leader pushes by hand), DIR/agents/agent<i>.json and DIR/zenoh/*.json5 (clients connect to
    HOST:PORT, the server listens on LISTEN_HOST:PORT)."""
    from launch.run.plan import write_agent_configs
    from swarm.acl import write_configs

    cfg = scn.config
    out.mkdir(parents=True, exist_ok=True)
    paths = {"config": out / "config.json"}
    paths["config"].write_text(json.dumps(cfg.to_tables(), indent=2))
    paths |= write_configs(
        out / "zenoh", cfg.scenario.world, cfg.robots.count, endpoint(host, port), endpoint(listen_host, port)
    )
    paths |= {f"agent{i}": p for i, p in write_agent_configs(cfg, out / "agents").items()}
    return paths


# --- two namespaces as two hosts -------------------------------------------------------------------
def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, stdin=subprocess.DEVNULL)


class TwoHosts:
    """Network namespaces `a` and `b` (names unique to this process and call), each with lo up,
    joined by a veth pair in a private /30: a has `a_addr`, b has `b_addr`."""

    def __init__(self) -> None:
        tag = f"fs{os.getpid()}{secrets.token_hex(2)}"
        self.a, self.b = f"{tag}a", f"{tag}b"  # also the veth ends' names (at most 15 chars)
        block = os.getpid() % 16384
        base = f"10.213.{block // 64}."
        self.a_addr, self.b_addr = f"{base}{block % 64 * 4 + 1}", f"{base}{block % 64 * 4 + 2}"
        self.created: list[str] = []

    def __enter__(self) -> TwoHosts:
        self.create()
        return self

    def __exit__(self, *exc) -> None:
        self.delete()

    def create(self) -> None:
        """Raises NetnsUnavailable (with the reason) if this machine or user cannot."""
        if shutil.which("ip") is None:
            raise NetnsUnavailable("iproute2's `ip` is not installed")
        try:
            for ns in (self.a, self.b):
                self._must(NetnsUnavailable, "netns", "add", ns)
                self.created.append(ns)
            self._must(NetnsUnavailable, "link", "add", "name", self.a, "netns", self.a,
                       "type", "veth", "peer", "name", self.b, "netns", self.b)  # fmt: skip
            for ns, addr in ((self.a, self.a_addr), (self.b, self.b_addr)):
                self._must(RuntimeError, "-n", ns, "addr", "add", f"{addr}/30", "dev", ns)
                self._must(RuntimeError, "-n", ns, "link", "set", "lo", "up")
                self._must(RuntimeError, "-n", ns, "link", "set", ns, "up")
        except BaseException:
            self.delete()
            raise

    def impair(self, delay_ms: float, jitter_ms: float, loss_pct: float) -> None:
        """Network faults on the link, both ways (`tc netem` on each veth end): a delay of
        `delay_ms` ± `jitter_ms` and `loss_pct` % of packets lost. Raises NetnsUnavailable if
        `tc` is missing or refuses."""
        if shutil.which("tc") is None:
            raise NetnsUnavailable("iproute2's `tc` is not installed")
        for ns in (self.a, self.b):
            args = ["ip", "netns", "exec", ns, "tc", "qdisc", "add", "dev", ns, "root", "netem",
                    "delay", f"{delay_ms}ms", f"{jitter_ms}ms", "loss", f"{loss_pct}%"]  # fmt: skip
            r = subprocess.run(args, capture_output=True, text=True, timeout=30)
            if r.returncode != 0:
                raise NetnsUnavailable(f"`{' '.join(args)}` failed: {r.stderr.strip() or r.returncode}")

    def _must(self, error: type[Exception], *args: str) -> None:
        r = _ip(*args)
        if r.returncode != 0:
            raise error(f"`ip {' '.join(args)}` failed: {r.stderr.strip() or r.returncode}")

    def delete(self) -> None:
        """Delete both namespaces (and so the veth pair); safe to call twice."""
        while self.created:
            _ip("netns", "del", self.created.pop())

    def prefix(self, ns: str) -> tuple[str, ...]:
        """The command prefix that runs a command on host `ns` (`ip netns exec` execs in place)."""
        return ("ip", "netns", "exec", ns)

    def peers(self, ns: str, of: str) -> list[tuple[int, str]]:
        """(local port, peer address) of every established TCP connection in `ns` from `of`."""
        ss = [*self.prefix(ns), "ss", "-Htn", "state", "established", "dst", of]
        r = subprocess.run(ss, capture_output=True, text=True)
        out = []
        for line in r.stdout.splitlines():
            local, peer = line.split()[2:4]
            out.append((int(local.rsplit(":", 1)[1]), peer.rsplit(":", 1)[0].strip("[]")))
        return out

    def link_stats(self, ns: str) -> dict:
        """Bytes and packets through `ns`'s veth end: {"rx": {...}, "tx": {...}}."""
        r = _ip("-n", ns, "-j", "-s", "link", "show", "dev", ns)
        stats = json.loads(r.stdout)[0]["stats64"]
        return {d: {k: stats[d][k] for k in ("bytes", "packets")} for d in ("rx", "tx")}


@dataclass
class TwoHostRun:
    """What `run_two_hosts` saw: `swarm run`'s exit code and output, its summary (None if it
    wrote none), the server-side connections from host b while the agents answered, and b's
    veth counters after the run."""

    returncode: int
    lines: list[str]
    summary: dict | None
    peers: list[tuple[int, str]] = field(default_factory=list)
    b_link: dict = field(default_factory=dict)


def run_two_hosts(
    net: TwoHosts,
    out: Path,
    run_args: Sequence[str] = (),
    scenario: str = SCENARIO,
    robots: int = 4,
    timeout: float = 600.0,
    echo: Callable[[str], None] | None = None,
) -> TwoHostRun:
    """`swarm run SCENARIO --robots N --out OUT RUN_ARGS` on host a with its agents on host b:
    the server listens on 0.0.0.0, every client (agents, server, launcher) connects to a's veth
    address. Every process it started is stopped by PID before it returns."""
    out.mkdir(parents=True, exist_ok=True)
    args = ["place", "--host", net.a_addr, "--listen-host", "0.0.0.0", "--agents-netns", net.b,
            "--", "run", scenario, "--robots", str(robots), "--out", str(out), *run_args]  # fmt: skip
    host_a = Child("host-a", args, out / "host-a.log", prefix=net.prefix(net.a), module="launch.hosts")
    peers: list[tuple[int, str]] = []
    shown = 0
    try:
        deadline = time.monotonic() + timeout
        while host_a.alive() and time.monotonic() < deadline:
            if not peers and any("agents ready" in ln for ln in host_a.lines):
                peers = net.peers(net.a, net.b_addr)
            if echo is not None:
                for ln in host_a.lines[shown:]:
                    echo(ln)
                shown = len(host_a.lines)
            time.sleep(0.1)
        if host_a.alive():
            host_a.lines.append(f"launch.hosts: the run took longer than {timeout:g} s")
    finally:
        code = host_a.stop(timeout=30)
        _stop_leftovers(out / "pids.json")
    if echo is not None:
        for ln in host_a.lines[shown:]:
            echo(ln)
    summary = out / "summary.json"
    written = json.loads(summary.read_text()) if summary.is_file() else None
    return TwoHostRun(code if code is not None else -1, host_a.lines, written, peers, net.link_stats(net.b))


def _stop_leftovers(pids_file: Path) -> None:
    """SIGKILL any child of the run still alive (normally none: host a stops them), by the PIDs it
    recorded, checking each PID's command line first."""
    try:
        pids = json.loads(pids_file.read_text()).values()
    except (OSError, ValueError):
        return
    for pid in pids:
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmdline = f.read().split(b"\0")
            if any(m in cmdline for m in CHILD_MODULES):
                os.kill(pid, signal.SIGKILL)
        except (OSError, ProcessLookupError):
            pass


# --- command line ----------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    from launch.cli_parser import Parser  # one-line usage errors, exit 2

    p = Parser(prog="python -m launch.hosts", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    pr = sub.add_parser("prepare", help="write a run's files for starting it by hand on several hosts")
    pr.add_argument("--host", required=True, help="host A's address, as the other hosts reach it")
    pr.add_argument("--port", type=int, default=DEFAULT_PORT)
    pr.add_argument("--listen-host", default="0.0.0.0", help="the server's listen address (default 0.0.0.0)")
    ns = sub.add_parser("netns", help="run a scenario with host a and host b as network namespaces")
    ns.add_argument("--duration", type=float, help="sim seconds (default: the scenario's)")
    ns.add_argument("--no-acl", action="store_true", help="embedded peers instead of access control")
    ns.add_argument("--timeout", type=float, default=1800.0, help="wall seconds (default 1800)")
    for q in (pr, ns):
        q.add_argument("--scenario", default=SCENARIO, help=f"default {SCENARIO}")
        q.add_argument("--robots", type=int)
        q.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
        q.add_argument("--out", type=Path)
    ns.add_argument("--seed", type=int, default=0)
    pl = sub.add_parser("place", help="run a `swarm` command with its processes placed")
    pl.add_argument("--host", required=True)
    pl.add_argument("--listen-host")
    pl.add_argument("--agents-netns", help="start each agent with `ip netns exec NS`")
    pl.add_argument("swarm_args", nargs=argparse.REMAINDER, help="-- then the swarm command")
    return p


def _prepare(args: argparse.Namespace) -> int:
    host, port = check_host(args.host), check_port(args.port)
    scn = load_scenario(args.scenario, args.robots, None, args.sets)
    out = args.out or Path("runs") / f"{scn.name}-hosts"
    listen = check_host(args.listen_host, listen=True)
    prepare(scn, out, host, port, listen)
    print(
        f"launch.hosts: wrote {out} for {scn.robots} robots; clients connect to "
        f"{endpoint(host, port)}, the server listens on {endpoint(listen, port)}; robot i needs "
        f"agents/agent<i>.json and zenoh/robot<i>.json5"
    )
    return 0


def _netns(args: argparse.Namespace) -> int:
    run_args = [a for s in args.sets for a in ("--set", s)] + ["--seed", str(args.seed)]
    if args.duration is not None:
        run_args += ["--duration", repr(args.duration)]
    if args.no_acl:
        run_args.append("--no-acl")
    out = args.out or Path("runs") / f"{Path(args.scenario).stem}-netns"
    with TwoHosts() as net:
        print(
            f"launch.hosts: host a = netns {net.a} ({net.a_addr}: server, launcher), "
            f"host b = netns {net.b} ({net.b_addr}: agents)",
            flush=True,
        )
        r = run_two_hosts(
            net,
            out.resolve(),
            run_args,
            args.scenario,
            args.robots or 4,
            args.timeout,
            echo=lambda ln: print(ln, flush=True),
        )
    from_b = len([p for p in r.peers if p[1] == net.b_addr])
    print(
        f"launch.hosts: {from_b} connections from host b while the agents answered; b's veth sent "
        f"{r.b_link['tx']['bytes']} B in {r.b_link['tx']['packets']} packets, received "
        f"{r.b_link['rx']['bytes']} B in {r.b_link['rx']['packets']} packets"
    )
    if r.summary is not None:
        s = r.summary
        print(
            f"launch.hosts: passed={s['passed']} robots={s['robots']} ticks={s['ticks']} "
            f"missed={s['missed_commands']} rtf={s['rtf']:.3g}; summary in {out / 'summary.json'}"
        )
    return r.returncode


def _place(args: argparse.Namespace) -> int:
    from launch import cli

    rest = args.swarm_args[1:] if args.swarm_args[:1] == ["--"] else args.swarm_args
    listen = args.listen_host and check_host(args.listen_host, listen=True)
    agents = ("ip", "netns", "exec", args.agents_netns) if args.agents_netns else ()
    return cli.main(rest, where=Placement(check_host(args.host), listen, agents))


def main(argv: list[str] | None = None) -> int:
    from launch.cli import interruptible

    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in ("prepare", "netns", "place", "-h", "--help"):
        argv = ["netns", *argv]
    args = _parser().parse_args(argv)
    if args.command == "netns":
        interruptible()  # SIGTERM too unwinds, so the namespaces are deleted
    command = {"prepare": _prepare, "netns": _netns, "place": _place}[args.command]
    return one_line_errors("launch.hosts", lambda: command(args), (HostsError, NetnsUnavailable, ConfigError))


if __name__ == "__main__":
    sys.exit(main())
