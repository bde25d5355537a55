"""Commands that arrive late: a scenario's checks when each command reaches the world one or more
ticks after the tick it answers (issue 12).

This is the question behind running the team across a real network, one computer per robot as
in the paper: does the controller still do its job when the loop carries a tick or two of
latency? The scenario runs in-process, deterministically, with `launch.run.inprocess.CommandDelay`
between each agent and the world: a fixed delay, or a uniform one per command that models
jitter (a stream keeps its order, so a command never overtakes an earlier one). A tick on which
no command has arrived keeps the robot's last torque, as a Panda does. Every variant of the
scenario runs; the scenario's own checks are evaluated as for `swarm run`.

    python -m launch.bench.latency [SCENARIO] [--delays 0,1,2,1-2,1-3] [--seed K] [--out DIR]

A delay `D` is D ticks (1 ms each); `A-B` is uniform from A to B ticks. The verdict is the
scenario's checks except `missed_commands`, which a late command fails by construction (it is
printed as `late`).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from launch.experiments import evaluate
from launch.experiments.checks import Check
from launch.run.inprocess import CommandDelay, play_inprocess
from launch.scenarios.scenario import Variant, load_scenario
from swarm.errors import UsageError, one_line_errors, setup_logging

# Checks on the transport, not on the control: a late command is, by construction, a tick without
# a new command (`missed_commands`). They are reported, but the verdict is the rest.
TRANSPORT_CHECKS = ("missed_commands",)


class LatencyResult(NamedTuple):
    """One delay's outcome: its label, the checks, whether every
    check but the transport's (`TRANSPORT_CHECKS`) passed, and the share of robot-ticks on which
    no new command had arrived."""

    delay: str
    checks: list[Check]
    passed: bool
    missed_fraction: float


def parse_delay(text: str) -> tuple[int, int]:
    """ "D" → (D, D); "A-B" → (A, B) ticks."""
    try:
        low, _, high = text.partition("-")
        out = (int(low), int(high or low))
    except ValueError:
        raise UsageError(f"a delay is D or A-B ticks, got {text!r}") from None
    if not 0 <= out[0] <= out[1] <= 1000:
        raise UsageError(f"a delay must be 0 <= A <= B <= 1000 ticks, got {text!r}")
    return out


def delay_label(delay: tuple[int, int]) -> str:
    """(D, D) → "D"; (A, B) → "A-B"."""
    return f"{delay[0]}" if delay[0] == delay[1] else f"{delay[0]}-{delay[1]}"


def run_with_delay(scenario: str, delay: tuple[int, int], out: Path, seed: int = 0) -> LatencyResult:
    """Every variant of `scenario` in-process with `delay` (ticks) on every command, into `out`."""
    scn = load_scenario(scenario)
    runs = []
    for v in scn.variants or (Variant(""),):
        folder = out / v.name if v.name else out
        run = play_inprocess(scn.variant(v), folder, seed, v.name, CommandDelay(*delay, seed=seed))
        run.report_only = v.report_only
        runs.append(run)
    _, checks = evaluate(scn.kind, runs)
    label = delay_label(delay)
    passed = all(c.passed for c in checks if c.name not in TRANSPORT_CHECKS)
    missed = sum(int(r.server["missed_commands"]) for r in runs)
    ticks = sum(int(r.server["ticks"]) * r.cfg.robots for r in runs)
    return LatencyResult(label, checks, passed, missed / max(ticks, 1))


def latency(
    scenario: str, delays: Sequence[tuple[int, int]], out: Path, seed: int = 0
) -> list[LatencyResult]:
    results = []
    for d in delays:
        label = delay_label(d)
        r = run_with_delay(scenario, d, out / f"delay-{label}", seed)
        results.append(r)
        failed = [c.name for c in r.checks if not c.passed and c.name not in TRANSPORT_CHECKS]
        print(
            f"{scenario}, commands {label} tick(s) late: {'PASS' if r.passed else 'FAIL'}; "
            f"{100 * r.missed_fraction:.2f} % of the ticks without a new command"
            + (f"; failed: {', '.join(failed)}" if failed else ""),
            flush=True,
        )
        for c in r.checks:
            mark = "PASS" if c.passed else "late" if c.name in TRANSPORT_CHECKS else "FAIL"
            print(f"    {mark} {c.name}: {c.describe()}")
    return results


def main(argv: list[str] | None = None) -> int:
    setup_logging(logging.WARNING)

    def call() -> int:
        p = argparse.ArgumentParser(prog="python -m launch.bench.latency", description=__doc__.split("\n")[0])
        p.add_argument("scenario", nargs="?", default="fig5")
        p.add_argument("--delays", default="0,1,2,1-2,1-3", help="ticks: D or A-B, comma-separated")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", type=Path, default=Path("runs") / "latency")
        args = p.parse_args(argv)
        delays = [parse_delay(t) for t in args.delays.split(",") if t]
        results = latency(args.scenario, delays, args.out, args.seed)
        return 0 if all(r.passed for r in results) else 1

    return one_line_errors("launch.bench.latency", call)


if __name__ == "__main__":
    sys.exit(main())
