"""The `swarm` command line. Subcommands import their pieces lazily, so `swarm` itself stays a
shared package that neither side's processes pull the other side in through."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        print(f"swarm: error: {message}", file=sys.stderr)
        raise SystemExit(2)


class UsageError(Exception):
    """Bad input from the command line (exit 2)."""


def _scenario_args(p: argparse.ArgumentParser, default_scenario: str | None = None) -> None:
    if default_scenario is None:
        p.add_argument("scenario", help="a scenario name from launch/scenarios/ or a .toml path")
    else:
        p.add_argument("scenario", nargs="?", default=default_scenario)
    p.add_argument("--robots", type=int, help="number of robots (1 to 16)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a dotted key of the scenario, e.g. load.mass=8")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="swarm", description="force-swarm: cooperative manipulation without communication")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="run a scenario to completion and write DIR/summary.json")
    _scenario_args(r)
    r.add_argument("--duration", type=float, help="sim seconds (default: the scenario's)")
    r.add_argument("--out", type=Path, help="run folder (default: runs/SCENARIO)")
    r.add_argument("--no-acl", action="store_true",
                   help="embedded peers instead of the access-controlled router")

    la = sub.add_parser("launch", help="start a server and N agents and keep them running")
    _scenario_args(la, "hold")
    la.add_argument("--out", type=Path, help="run folder (default: runs/launch)")
    la.add_argument("--port", type=int, default=7447, help="server port on 127.0.0.1")
    la.add_argument("--no-acl", action="store_true",
                    help="embedded peers instead of the access-controlled router")

    ld = sub.add_parser("leader", help="push on (or release) the load of a running world")
    lsub = ld.add_subparsers(dest="action", required=True, parser_class=_Parser)
    push = lsub.add_parser("push")
    push.add_argument("--force", type=float, nargs=3, required=True, metavar=("FX", "FY", "FZ"))
    push.add_argument("--torque", type=float, nargs=3, default=[0, 0, 0], metavar=("TX", "TY", "TZ"))
    push.add_argument("--at", type=float, nargs=3, default=[0, 0, 0], metavar=("X", "Y", "Z"),
                      help="application point on the load, load frame (m)")
    push.add_argument("--frame", choices=("world", "load"), default="world")
    push.add_argument("--duration", type=float, default=math.inf, help="s (default: until release)")
    push.add_argument("--ramp", type=float, default=0.05, help="s (default: 0.05)")
    rel = lsub.add_parser("release")
    rel.add_argument("--ramp", type=float, default=0.05)
    for q in (push, rel):
        q.add_argument("--connect", default=None, help="server endpoint (default tcp/127.0.0.1:7447)")
        q.add_argument("--zenoh-config", type=Path,
                       help="the leader's client config of an access-controlled run (DIR/zenoh/leader.json5)")
        q.add_argument("--world", default="default")
        q.add_argument("--max-force", type=float, default=200.0, help="N (default 200)")
        q.add_argument("--max-torque", type=float, default=50.0, help="N·m (default 50)")
        q.add_argument("--max-duration", type=float, default=600.0, help="s (default 600)")

    s = sub.add_parser("server", help="run the physics server alone")
    _scenario_args(s, "hold")
    s.add_argument("--config", type=Path, help="a resolved config.json (instead of a scenario)")
    s.add_argument("--listen", default=None, help="endpoint (default tcp/127.0.0.1:7447)")
    s.add_argument("--out", type=Path)
    s.add_argument("--duration", type=float, help="sim seconds (default: run until stopped)")
    s.add_argument("--expect-script", type=int, default=0, help=argparse.SUPPRESS)
    s.add_argument("--zenoh-config", type=Path, help="a complete Zenoh config (e.g. a router client)")

    ro = sub.add_parser("router", help="run a Zenoh router (access control, auth) in this process")
    ro.add_argument("--config", type=Path, required=True, help="DIR/zenoh/router.json5")

    b = sub.add_parser("bench", help="time the agent's control step")
    bsub = b.add_subparsers(dest="what", required=True, parser_class=_Parser)
    bc = bsub.add_parser("controller", help="the full control step, in-process, p50 and p99")
    bc.add_argument("--json", type=Path, help="also write {p50_us, p99_us, samples} here")
    bc.add_argument("--scenario", action="append", help="scenario(s) to replay (default fig2, fig4, fig5)")
    bc.add_argument("--duration", type=float, help="sim seconds per scenario (default: the scenario's)")

    a = sub.add_parser("agent", help="run one robot's agent")
    a.add_argument("--id", type=int, required=True)
    a.add_argument("--config", type=Path, help="the agent's own JSON config, from the launcher")
    a.add_argument("--connect", default=None, help="server endpoint (default tcp/127.0.0.1:7447)")
    a.add_argument("--world", default=None)
    a.add_argument("--set", dest="sets", action="append", default=[], metavar="agent.KEY=VALUE")
    a.add_argument("--stats", type=Path, help="write the agent's timing and counters here on exit")
    a.add_argument("--zenoh-config", type=Path, help="the agent's own client config with credentials")
    return p


def _finite(name: str, values) -> None:
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"--{name} must be finite, got {' '.join(map(str, values))}")


def _existing(path: Path | None, what: str) -> None:
    if path is not None and not path.is_file():
        raise UsageError(f"{what} {path} not found")


def _writable(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the run folder {out}: {exc.strerror}") from None


def cmd_run(args) -> int:
    from launch.run import run_scenario
    from swarm.config import load_scenario
    cfg = load_scenario(args.scenario, args.robots, args.duration, args.sets)
    out = args.out or Path("runs") / cfg["scenario"]["name"]
    _writable(out)
    summary = run_scenario(cfg, out, args.seed, acl=not args.no_acl, where=args.where)
    for c in summary["checks"]:
        mark = "PASS" if c["passed"] else "FAIL"
        print(f"  {mark} {c['name']}: {c['value']:.6g} (limit {c['limit']:.6g})")
    m = summary["metrics"]
    print("  " + ", ".join(f"{k}={v:.4g}" for k, v in m.items()))
    verdict = "passed" if summary["passed"] else "FAILED"
    print(f"swarm: {summary['scenario']} with {summary['robots']} robots {verdict}; "
          f"summary in {out / 'summary.json'}")
    return 0 if summary["passed"] else 1


def cmd_launch(args) -> int:
    from launch.live import launch_live
    from swarm.config import load_scenario
    cfg = load_scenario(args.scenario, args.robots, None, args.sets)
    cfg["leader"]["script"] = []
    out = args.out or Path("runs") / "launch"
    _writable(out)
    return launch_live(cfg, out, args.seed, args.port, acl=not args.no_acl, where=args.where)


def cmd_leader(args) -> int:
    from swarm import keys, protocol, transport
    limits = {"max_force": args.max_force, "max_torque": args.max_torque,
              "max_duration": args.max_duration}
    if args.action == "push":
        for name in ("force", "torque", "at"):
            _finite(name, getattr(args, name))
        if math.isnan(args.duration) or args.duration <= 0:
            raise UsageError(f"--duration must be positive, got {args.duration}")
        if not math.isfinite(args.ramp) or args.ramp < 0:
            raise UsageError(f"--ramp must be a non-negative number, got {args.ramp}")
        f = math.sqrt(sum(v * v for v in args.force))
        t = math.sqrt(sum(v * v for v in args.torque))
        if f > limits["max_force"]:
            raise UsageError(f"force {f:.1f} N exceeds --max-force {limits['max_force']:g} N")
        if t > limits["max_torque"]:
            raise UsageError(f"torque {t:.1f} N·m exceeds --max-torque {limits['max_torque']:g} N·m")
        if args.duration != math.inf and args.duration > limits["max_duration"]:
            raise UsageError(f"duration {args.duration:g} s exceeds --max-duration {limits['max_duration']:g} s")
        msg = protocol.encode_leader("push", args.force, args.torque, args.at, args.frame,
                                     args.duration, args.ramp)
    else:
        if not math.isfinite(args.ramp) or args.ramp < 0:
            raise UsageError(f"--ramp must be a non-negative number, got {args.ramp}")
        msg = protocol.encode_leader("release", ramp=args.ramp)
    endpoint = args.connect or transport.DEFAULT_ENDPOINT
    try:
        if args.zenoh_config is not None:
            _existing(args.zenoh_config, "zenoh config")
            endpoint = str(args.zenoh_config)
            session = transport.open_from_file(args.zenoh_config)
        else:
            session = transport.open_session(connect=[endpoint], connect_timeout_s=2.0)
    except UsageError:
        raise
    except Exception:
        raise UsageError(f"no physics server reachable at {endpoint}") from None
    with session:
        pub = session.declare_publisher(keys.leader_wrench(args.world))
        import time
        deadline = time.monotonic() + 3.0
        while not pub.matching_status and time.monotonic() < deadline:
            time.sleep(0.02)
        if not pub.matching_status:
            raise UsageError(f"no physics server for world {args.world!r} at {endpoint}")
        pub.put(msg)
        time.sleep(0.05)  # let the put leave before the session closes
        pub.undeclare()
    print(f"swarm: leader {args.action} sent to {endpoint}")
    return 0


def cmd_server(args) -> int:
    import json

    from physics_server.server import main
    from swarm.config import load_scenario, validate
    from swarm.transport import DEFAULT_ENDPOINT
    if args.config:
        try:
            cfg = json.loads(args.config.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"cannot read config {args.config}: {exc}") from None
        validate(cfg)
    else:
        cfg = load_scenario(args.scenario, args.robots, None, args.sets)
    _existing(args.zenoh_config, "zenoh config")
    return main(cfg, args.seed, [args.listen or DEFAULT_ENDPOINT], args.out, args.duration,
                args.expect_script, args.zenoh_config)


def cmd_agent(args) -> int:
    import copy
    import json

    from agents.process import run
    from swarm.config import DEFAULTS, agent_config, set_key
    from swarm.transport import DEFAULT_ENDPOINT
    if args.config:
        try:
            c = json.loads(args.config.read_text())
            agent_cfg, world = c["agent"], c["world"]
        except FileNotFoundError:
            raise UsageError(f"agent config {args.config} not found") from None
        except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
            raise UsageError(f"bad agent config {args.config}: {exc}") from None
    else:
        agent_cfg, world = copy.deepcopy(DEFAULTS["agent"]), "default"
    cfg = {"agent": agent_config(agent_cfg)}
    for s in args.sets:
        if not s.startswith("agent."):
            raise UsageError(f"swarm agent only takes agent.* keys, got {s.split('=')[0]!r}")
        set_key(cfg, s)
    if not 0 <= args.id < 16:
        raise UsageError(f"--id must be between 0 and 15, got {args.id}")
    _existing(args.zenoh_config, "zenoh config")
    return run(args.id, cfg["agent"], args.world or world,
               [args.connect or DEFAULT_ENDPOINT], args.stats, zenoh_config=args.zenoh_config)


def cmd_router(args) -> int:
    from swarm.transport import run_router
    _existing(args.config, "router config")
    return run_router(args.config)


def cmd_bench(args) -> int:
    from launch.bench import SCENARIOS, bench_controller
    from swarm.config import scenario_path
    names = args.scenario or list(SCENARIOS)
    for n in names:
        scenario_path(n)  # unknown names fail before any work
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be positive, got {args.duration}")
    bench_controller(names, args.duration, args.json)
    return 0


COMMANDS = {"bench": cmd_bench, "router": cmd_router, "run": cmd_run, "launch": cmd_launch, "leader": cmd_leader, "server": cmd_server,
            "agent": cmd_agent}


def _interruptible() -> None:
    """Ctrl-C and SIGTERM stop a run cleanly (children stopped in order, files written), even
    when the shell started us with SIGINT ignored, as it does for background jobs."""
    import signal

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)


def main(argv: list[str] | None = None, where=None) -> int:
    """`where` (a launch.launcher.Placement) places a run's processes on other hosts
    (`python -m launch.hosts place`); by default everything is on loopback."""
    args = parser().parse_args(argv)
    args.where = where
    if args.command in ("run", "launch"):
        _interruptible()
    from swarm.config import ConfigError
    from swarm.robot_description import DescriptionNotFound
    return one_line_errors("swarm", lambda: COMMANDS[args.command](args),
                           (UsageError, ConfigError, DescriptionNotFound))


def one_line_errors(prog: str, call, usage: tuple[type[Exception], ...]) -> int:
    """`call()`'s exit code, with every error as one line on stderr: `usage` errors exit 2,
    Ctrl-C 130, anything else (a launch failure, a crash) 1; SWARM_DEBUG=1 re-raises those."""
    try:
        return call()
    except usage as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        import os
        if os.environ.get("SWARM_DEBUG"):
            raise
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1

if __name__ == "__main__":
    sys.exit(main())
