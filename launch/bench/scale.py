"""`swarm bench scale SCENARIO`: where a tick's time goes as the team grows, over the real
distributed path.

At each team size N the scenario runs exactly as `swarm run SCENARIO --robots N` runs it
(`launch.run.runner.run_scenario`: a server and N agent processes over Zenoh, with access control
unless `--no-acl`), each run in its own folder `DIR/n<N>`. Afterwards each run's files are read:
- `server.json`: the real-time factor, the missed commands and the server's per-tick timing
  (`timing`: p50 of the publish, wait and step phases and of the whole tick, µs);
- `agents/agent<i>.stats.json`: each agent's own control step (`compute_p50_us`);
- `summary.json`: the scenario's own metrics and checks;
- each process's CPU time (user + sys, every thread) over the stepping loop only, not its
  start-up: the server's `loop_cpu_s` over its `ticks` (server.json), each agent's `loop_cpu_s`
  over its `loop_steps` (its stats; marked every 10th step from its 11th), a separate router's
  `loop_cpu_s` from the world's start to the server's end over the server's `ticks`
  (`router.json`, with `--router`).

A tick p50 is split into four parts (µs, p50s of the phases, so they add up to about the tick p50):
- physics: the server's step phase (`mj_step` with everything around it, the record included);
- server overhead: the publish phase (every robot's sensor reading, encoding and put);
- transport: the wait phase minus the agent step, floored at 0: the messages' way out and back
  and the scheduling of N + 1 processes on the machine's cores;
- agent: the agents' step p50 (the median over the team of each agent's p50).

Two columns say what the run costs in CPU rather than in wall time (`cpu_columns`). With c_p the
CPU seconds process p spent per tick of its loop (its loop CPU over its ticks), dt the physics
step (s) and N the robots, over the P = N + 1 processes (N + 2 with a router):
- `cpu_per_robot_tick_ms` = 1000 · Σ_p c_p / N: the whole machine's CPU per robot per tick (ms);
  with every process over the same T ticks, Σ_p loop CPU_p / (N · T).
- `rtf_one_core_each` = dt / max_p c_p: the RTF the run predicts with one core per process (the
  paper's setting, one computer per robot). Each process then does its own work per tick on a
  core of its own, and the tick can go no faster than the busiest process. It is an upper
  bound: it leaves out the wire's latency and the lockstep's turn-taking (the agents wait for the
  server's sensors, the server for the last command; with those, the tick is nearer the server's
  c_p plus the slowest agent's), and it assumes each core as fast as this machine's.

Outputs: `DIR/scale.csv` (one row per N), `DIR/scale.png` (the split of a tick per N as
stacked bars; the real-time factor against N, measured and predicted with one core per process,
with the RTF = 1 line; a row of the scenario's metrics against N, each with its check's limit
where it has one), the table printed, and `--json FILE`.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

log = logging.getLogger("swarm.bench")

DEFAULT_SIZES = (1, 2, 4, 8, 16)
DEFAULT_DURATION_S = 3.0  # s of sim time per team size
PARTS = ("physics", "server overhead", "transport", "agent")
PART_COLOURS = ("#4c72b0", "#dd8452", "#c44e52", "#55a868")
METRICS_PER_ROW = 4  # panels per row of the figure's metrics


class ScaleRow(NamedTuple):
    """One team size: its speed, the split of its tick (µs, p50s) and the scenario's verdict."""

    robots: int
    rtf: float
    tick_p50_us: float
    tick_p99_us: float
    physics_us: float  # the server's step phase
    server_overhead_us: float  # the server's publish phase
    transport_us: float  # the wait phase minus the agent step, ≥ 0
    agent_step_p50_us: float  # median over the agents of each one's step p50
    cpu_per_robot_tick_ms: float  # every process's loop CPU per robot per tick (`cpu_columns`)
    rtf_one_core_each: float  # the RTF predicted with one core per process (`cpu_columns`)
    missed_commands: int
    complete: bool
    passed: bool
    failed_checks: tuple[str, ...]
    metrics: dict[str, float]  # the scenario's own, without rtf
    limits: dict[str, float]  # each check's limit, by the check's name

    def parts(self) -> tuple[float, float, float, float]:
        """The tick's split, in the order of PARTS (µs)."""
        return (self.physics_us, self.server_overhead_us, self.transport_us, self.agent_step_p50_us)

    def as_dict(self) -> dict[str, Any]:
        d = self._asdict()
        d["failed_checks"] = list(self.failed_checks)
        return d


COLUMNS = ScaleRow._fields[:-2]  # the CSV's own columns; the metrics follow them (`write_csv`)


def cpu_columns(robots: int, dt_s: float, loops: Sequence[tuple[float, int]]) -> tuple[float, float]:
    """`cpu_per_robot_tick_ms` and `rtf_one_core_each` (the module's doc) of a run.

    Args:
        robots: N, the team's size.
        dt_s: s of sim time per tick.
        loops: each process's (CPU s over its loop, ticks the loop spanned): the server, every
            agent, the router if any.

    Returns:
        (ms of CPU per robot per tick, the RTF with one core per process); NaN for both where a
        process's figures are missing or no tick was timed.
    """
    if not loops or any(not (math.isfinite(cpu) and ticks > 0) for cpu, ticks in loops):
        return math.nan, math.nan
    per_tick = [cpu / ticks for cpu, ticks in loops]  # s of CPU per tick, each process
    busiest = max(per_tick)
    return 1e3 * sum(per_tick) / robots, (dt_s / busiest if busiest > 0 else math.inf)


def _process_loops(first: Path, server: dict[str, Any], robots: int) -> list[tuple[float, int]]:
    """Each process's (loop CPU s, loop ticks) from the run's files; [] where the server's or an
    agent's is missing (an in-process run, a lost agent, an older run)."""
    ticks = int(server.get("ticks") or 0)
    if server.get("loop_cpu_s") is None or ticks <= 0:
        return []
    loops = [(float(server["loop_cpu_s"]), ticks)]
    for i in range(robots):
        path = first / "agents" / f"agent{i}.stats.json"
        stats = json.loads(path.read_text()) if path.is_file() else {}
        if stats.get("loop_cpu_s") is None or not stats.get("loop_steps"):
            return []
        loops.append((float(stats["loop_cpu_s"]), int(stats["loop_steps"])))
    router = first / "router.json"
    if router.is_file():
        loops.append((float(json.loads(router.read_text())["loop_cpu_s"]), ticks))
    return loops


def read_run(folder: Path) -> ScaleRow:
    """The row of the run in `folder` (a `swarm run` folder), from its summary.json, its
    server.json and its agents' stats files; a scenario with variants is read from its first.
    Figures a run cut short did not write are NaN."""
    summary = json.loads((folder / "summary.json").read_text())
    runs = summary.get("runs") or [{"name": ""}]
    first = folder / runs[0]["name"] if runs[0].get("name") else folder
    server_json = first / "server.json"
    server = json.loads(server_json.read_text()) if server_json.is_file() else {}
    timing = server.get("timing") or {}
    nan = math.nan
    steps = []
    for path in sorted((first / "agents").glob("agent*.stats.json")):
        value = json.loads(path.read_text()).get("compute_p50_us")
        if value is not None:
            steps.append(float(value))
    agent = float(np.median(steps)) if steps else nan
    wait = timing.get("wait_p50_us", nan)
    transport = max(0.0, wait - agent) if math.isfinite(wait) and math.isfinite(agent) else nan
    robots = int(summary["robots"])
    ticks = int(server.get("ticks") or 0)
    dt = float(server["sim_time_s"]) / ticks if ticks > 0 and server.get("sim_time_s") else nan
    cpu_per_robot_tick, rtf_one_core = cpu_columns(robots, dt, _process_loops(first, server, robots))
    checks = summary.get("checks", [])
    metrics = {k: float(v) for k, v in summary.get("metrics", {}).items() if k != "rtf" and v is not None}
    return ScaleRow(
        robots=robots,
        rtf=float(summary.get("rtf") or server.get("rtf") or 0.0),
        tick_p50_us=float(timing.get("tick_p50_us", nan)),
        tick_p99_us=float(timing.get("tick_p99_us", nan)),
        physics_us=float(timing.get("step_p50_us", nan)),
        server_overhead_us=float(timing.get("publish_p50_us", nan)),
        transport_us=float(transport),
        agent_step_p50_us=agent,
        cpu_per_robot_tick_ms=cpu_per_robot_tick,
        rtf_one_core_each=rtf_one_core,
        missed_commands=int(summary.get("missed_commands", server.get("missed_commands", 0))),
        complete=bool(summary.get("complete")),
        passed=bool(summary.get("passed")),
        failed_checks=tuple(c["name"] for c in checks if not c["passed"]),
        metrics=metrics,
        limits={c["name"]: float(c["limit"]) for c in checks},
    )


def metric_names(rows: Sequence[ScaleRow]) -> list[str]:
    """Every metric of the rows, in the order they first appear."""
    return list(dict.fromkeys(k for r in rows for k in r.metrics))


def write_csv(rows: Sequence[ScaleRow], path: Path) -> None:
    """One line per team size: COLUMNS, then the scenario's metrics (empty where a run has
    none); failed checks are joined by ';'."""
    names = metric_names(rows)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*COLUMNS, *names])
        for r in rows:
            d = r.as_dict()
            d["failed_checks"] = ";".join(r.failed_checks)
            w.writerow(
                [_cell(d[c]) for c in COLUMNS]
                + [_cell(r.metrics[m]) if m in r.metrics else "" for m in names]
            )


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def plot(rows: Sequence[ScaleRow], path: Path, scenario: str) -> None:
    """DIR/scale.png: the tick's split per N (stacked bars, the tick p50 as a dot), the
    real-time factor against N (measured, and `rtf_one_core_each`) with the RTF = 1 line, and the
    scenario's metrics against N (green where the run passed, red where it failed; dashed: a
    check's limit)."""
    from launch.experiments.plotting import pyplot

    plt = pyplot()
    names = metric_names(rows)
    metric_rows = math.ceil(len(names) / METRICS_PER_ROW)
    fig = plt.figure(figsize=(12, 4.2 + 3.0 * metric_rows))
    grid = fig.add_gridspec(1 + metric_rows, METRICS_PER_ROW, hspace=0.55, wspace=0.4)
    sizes = [r.robots for r in rows]
    x = np.arange(len(rows))
    bars = fig.add_subplot(grid[0, : METRICS_PER_ROW // 2])
    bottom = np.zeros(len(rows))
    for j, (part, colour) in enumerate(zip(PARTS, PART_COLOURS)):
        height = np.nan_to_num([r.parts()[j] for r in rows]) / 1e3
        bars.bar(x, height, 0.6, bottom=bottom, color=colour, label=part)
        bottom += height
    bars.plot(x, [r.tick_p50_us / 1e3 for r in rows], "ko", ms=4, label="tick p50")
    bars.set_xticks(x, [str(n) for n in sizes])
    bars.set_xlabel("robots")
    bars.set_ylabel("time per tick (ms, p50)")
    bars.set_title("where a tick goes")
    bars.legend(fontsize=8, loc="upper left")
    rtf = fig.add_subplot(grid[0, METRICS_PER_ROW // 2 :])
    rtf.plot(sizes, [r.rtf for r in rows], "o-", color="#333333", label="measured")
    rtf.plot(sizes, [r.rtf_one_core_each for r in rows], "s--", color="#55a868", label="one core per process")
    rtf.axhline(1.0, color="#888888", ls="--", lw=1, label="real time")
    rtf.set_xscale("log", base=2)
    rtf.set_xticks(sizes, [str(n) for n in sizes])
    rtf.minorticks_off()
    rtf.set_xlabel("robots")
    rtf.set_ylabel("real-time factor")
    rtf.set_ylim(bottom=0)
    rtf.set_title("speed")
    rtf.legend(fontsize=8)
    colours = ["#2ca02c" if r.passed else "#d62728" for r in rows]
    for k, name in enumerate(names):
        ax = fig.add_subplot(grid[1 + k // METRICS_PER_ROW, k % METRICS_PER_ROW])
        have = [(r.robots, r.metrics[name], c) for r, c in zip(rows, colours) if name in r.metrics]
        ax.plot([h[0] for h in have], [h[1] for h in have], "-", color="#999999", lw=1)
        ax.scatter([h[0] for h in have], [h[1] for h in have], c=[h[2] for h in have], zorder=3, s=20)
        limit = next((r.limits[name] for r in rows if name in r.limits), None)
        if limit is not None:
            ax.axhline(limit, color="#d62728", ls="--", lw=1)
        ax.set_xscale("log", base=2)
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("robots", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"{scenario}: scaling over the distributed path")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def table(rows: Sequence[ScaleRow]) -> list[str]:
    """The printed table (µs; the CPU per robot per tick in ms), then one line of the scenario's
    metrics per team size."""
    lines = [
        f"{'N':>3} {'rtf':>5} {'tick p50':>9} {'p99':>7} {'physics':>8} {'server':>7} "
        f"{'transport':>10} {'agent':>6} {'cpu/robot·tick':>14} {'rtf 1 core each':>15} {'missed':>7}  result"
    ]
    for r in rows:
        verdict = (
            "PASS" if r.passed else ("FAIL " + ",".join(r.failed_checks) if r.complete else "INCOMPLETE")
        )
        lines.append(
            f"{r.robots:>3} {r.rtf:>5.2f} {r.tick_p50_us:>9.0f} {r.tick_p99_us:>7.0f} {r.physics_us:>8.0f} "
            f"{r.server_overhead_us:>7.0f} {r.transport_us:>10.0f} {r.agent_step_p50_us:>6.0f} "
            f"{r.cpu_per_robot_tick_ms:>14.3f} {r.rtf_one_core_each:>15.2f} {r.missed_commands:>7}  {verdict}"
        )
    for r in rows:
        lines.append(f"N={r.robots}: " + ", ".join(f"{k}={v:.4g}" for k, v in r.metrics.items()))
    return lines


def bench_scale(
    scenario: str,
    sizes: Sequence[int] = DEFAULT_SIZES,
    duration: float = DEFAULT_DURATION_S,
    out: Path | None = None,
    acl: bool = True,
    json_path: Path | None = None,
    seed: int = 0,
    sets: Sequence[str] = (),
    where: Any = None,
    log: Callable[[str], None] = print,
) -> list[ScaleRow]:
    """Run `scenario` for `duration` s of sim time at each team size in `sizes`, each into
    `out/n<N>` (default `runs/scale-SCENARIO`), then write `out/scale.csv`, `out/scale.png`,
    print the table through `log` and write it to `json_path`. Every size's configuration is
    resolved before the first run, so a size the scenario refuses fails at once."""
    from launch.run.run_folder import RunFolder, clear_outputs
    from launch.run.runner import run_scenario
    from launch.scenarios.scenario import load_scenario

    scenarios = {n: load_scenario(scenario, n, duration, list(sets)) for n in sizes}
    router = bool(getattr(where, "router", False))
    name = next(iter(scenarios.values())).name
    out = Path(out) if out is not None else Path("runs") / f"scale-{name}"
    rows: list[ScaleRow] = []
    with RunFolder(out):
        for n, scn in scenarios.items():
            folder = out / f"n{n}"
            with RunFolder(folder):
                clear_outputs(folder, scn.name, tuple(v.name for v in scn.variants))
                summary = run_scenario(scn, folder, seed, acl=acl, where=where)
            rows.append(read_run(folder))
            r = rows[-1]
            logging.getLogger("swarm.bench").info(
                f"bench scale: {name} with {n} robots: rtf {r.rtf:.2f}, tick p50 {r.tick_p50_us:.0f} µs, "
                f"{'passed' if r.passed else 'FAILED'}"
            )
            failure = summary.get("failure")
            if failure is not None and failure.get("who") == "user":
                break  # interrupted: the sizes not yet run are not started
        write_csv(rows, out / "scale.csv")
        plot(rows, out / "scale.png", name)
    log(
        f"scale of {name!r}, {duration:g} s of sim time per team size, "
        f"{'embedded peers' if not acl else 'access control' + (' in a router process' if router else '')}; "
        f"per tick, p50 (µs); every process's CPU "
        f"over the loop per robot per tick (ms), and the RTF it predicts with one core per process"
    )
    for line in table(rows):
        log(line)
    log(f"csv {out / 'scale.csv'}, figure {out / 'scale.png'}")
    if json_path is not None:
        json_path.write_text(
            json.dumps(
                {"scenario": name, "duration_s": duration, "acl": acl, "rows": [_json_row(r) for r in rows]},
                indent=2,
            )
        )
    return rows


def _json_row(r: ScaleRow) -> dict[str, Any]:
    """A row for JSON: a figure the run did not produce (NaN) is null."""

    def finite(v: Any) -> Any:
        return None if isinstance(v, float) and not math.isfinite(v) else v

    d = {k: finite(v) for k, v in r.as_dict().items()}
    d["metrics"] = {k: finite(v) for k, v in r.metrics.items()}
    return d
