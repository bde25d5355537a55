"""Compare two sets of runs metric by metric: the proof that a change left behaviour alone.

    python -m launch.bench.compare OLD_DIR NEW_DIR [--tol 1e-9] [--atol 0] [--ignore rtf ...] [--list]

Each DIR is one run folder (with summary.json) or a folder of run folders (each with its own
summary.json, matched by name). For every run it compares each metric, each check's value, limit
and verdict, the tick and command counters and every context switch (robot, time, from, to).
Wall-clock figures are left out: by default `rtf` and every `*_us` timing (`--ignore` takes
shell-style patterns). The relative difference of
two numbers a, b is |a − b| / max(|a|, |b|) (0 when both are 0). Two numbers differ when the
relative difference exceeds `--tol` and the absolute one exceeds `--atol` (0 by default: a strict
relative test; a small `--atol` forgives rounding in residuals near zero, whose relative
difference is large for a tiny absolute one). Prints one line per run and the largest difference
overall; exits 1 if any two numbers differ or anything is missing on one side. `--list` also
prints, under each run, every number that differs: its name, old and new value, and the relative
difference (issue 26's listing of what one tick of latency moved by more than 1 %: `--tol 0.01`).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import sys
from pathlib import Path
from typing import Any, NamedTuple

COUNTERS = ("robots", "ticks", "missed_commands", "late_commands", "clamped_commands", "passed")


class Difference(NamedTuple):
    """The largest relative difference found in one run, and where."""

    run: str
    value: float  # the largest relative difference
    where: str
    missing: tuple[str, ...]
    absolute: float = 0.0  # the absolute difference there
    beyond_atol: float = 0.0  # the largest relative difference among those beyond the atol


def differ(d: Difference, tol: float) -> bool:
    """Whether a run's numbers differ beyond the tolerances (or one side lacks some)."""
    return d.beyond_atol > tol or bool(d.missing)


def relative(a: float, b: float) -> float:
    if a == b:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / max(abs(a), abs(b))


def ignored(name: str, patterns: set[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def flatten(summary: dict[str, Any], ignore: set[str]) -> dict[str, float]:
    """The comparable numbers of one summary, by name."""
    out: dict[str, float] = {}
    for k, v in summary.get("metrics", {}).items():
        if not ignored(k, ignore):
            out[f"metric {k}"] = float(v)
    for c in summary.get("checks", []):
        if ignored(c["name"], ignore):
            continue
        out[f"check {c['name']} value"] = float(c["value"])
        out[f"check {c['name']} limit"] = float(c["limit"])
        out[f"check {c['name']} passed"] = float(bool(c["passed"]))
    for k in COUNTERS:
        if k in summary:
            out[k] = float(summary[k])
    for run, switches in (summary.get("switches") or {}).items():
        for j, s in enumerate(sorted(switches, key=lambda s: (s["robot"], s["t"]))):
            for k in ("robot", "t", "from", "to"):
                out[f"switch {run}[{j}] {k}"] = float(s[k])
    return out


def compare_summaries(
    name: str, old: dict[str, Any], new: dict[str, Any], ignore: set[str], atol: float = 0.0
) -> Difference:
    a, b = flatten(old, ignore), flatten(new, ignore)
    missing = tuple(sorted(set(a) ^ set(b)))
    worst, where, absolute, beyond = 0.0, "", 0.0, 0.0
    for k in sorted(set(a) & set(b)):
        d = relative(a[k], b[k])
        gap = abs(a[k] - b[k]) if math.isfinite(d) else math.inf
        if d > worst:
            worst, where, absolute = d, k, gap
        if gap > atol:
            beyond = max(beyond, d)
    return Difference(name, worst, where, missing, absolute, beyond)


class Moved(NamedTuple):
    """One number that differs between two runs."""

    name: str
    old: float
    new: float
    relative: float


def moved(
    old: dict[str, Any], new: dict[str, Any], ignore: set[str], tol: float, atol: float = 0.0
) -> list[Moved]:
    """Every number of two summaries that differs beyond `tol` (relative) and `atol`, largest
    relative difference first."""
    a, b = flatten(old, ignore), flatten(new, ignore)
    out = []
    for k in sorted(set(a) & set(b)):
        d = relative(a[k], b[k])
        gap = abs(a[k] - b[k]) if math.isfinite(d) else math.inf
        if d > tol and gap > atol:
            out.append(Moved(k, a[k], b[k], d))
    return sorted(out, key=lambda m: -m.relative)


def runs_in(folder: Path) -> dict[str, Path]:
    """Run name → summary.json in `folder` (itself a run, or a folder of runs)."""
    if (folder / "summary.json").is_file():
        return {folder.name: folder / "summary.json"}
    return {p.parent.name: p for p in sorted(folder.glob("*/summary.json"))}


def compare(old_dir: Path, new_dir: Path, ignore: set[str], atol: float = 0.0) -> list[Difference]:
    old, new = runs_in(old_dir), runs_in(new_dir)
    if (
        len(old) == len(new) == 1
        and (old_dir / "summary.json").is_file()
        and (new_dir / "summary.json").is_file()
    ):  # two runs: compare them whatever their names
        new = {next(iter(old)): next(iter(new.values()))}
    if not old:
        raise FileNotFoundError(f"no summary.json in {old_dir} or its subfolders")
    out = []
    for name in sorted(set(old) | set(new)):
        if name not in old or name not in new:
            only = (f"run only in {'old' if name in old else 'new'}",)
            out.append(Difference(name, math.inf, "", only, math.inf, math.inf))
            continue
        before, after = (json.loads(runs[name].read_text()) for runs in (old, new))
        out.append(compare_summaries(name, before, after, ignore, atol))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m launch.bench.compare", description=__doc__.split("\n")[0])
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    p.add_argument("--tol", type=float, default=1e-9, help="largest relative difference allowed")
    p.add_argument(
        "--atol", type=float, default=0.0, help="absolute differences up to this are the same (default 0)"
    )
    p.add_argument(
        "--ignore",
        nargs="*",
        default=["rtf", "*_us"],
        help="metrics and checks to leave out (patterns; default: rtf *_us)",
    )
    p.add_argument("--list", action="store_true", help="print every number that differs, per run")
    args = p.parse_args(argv)
    try:
        diffs = compare(args.old, args.new, set(args.ignore), args.atol)
    except (OSError, ValueError, KeyError) as exc:
        print(f"compare: error: {exc}", file=sys.stderr)
        return 2
    ok = True
    for d in diffs:
        bad = differ(d, args.tol)
        ok &= not bad
        where = f" at {d.where} (absolute {d.absolute:.3g})" if d.where else ""
        extra = f"; only on one side: {', '.join(d.missing)}" if d.missing else ""
        print(f"{'DIFF' if bad else 'same'} {d.run}: largest relative difference {d.value:.3g}{where}{extra}")
        if args.list and bad:
            old, new = runs_in(args.old), runs_in(args.new)
            if d.run in old and (d.run in new or len(new) == 1):
                after = new.get(d.run) or next(iter(new.values()))
                before, later = json.loads(old[d.run].read_text()), json.loads(after.read_text())
                for m in moved(before, later, set(args.ignore), args.tol, args.atol):
                    print(f"    {m.name}: {m.old:.6g} -> {m.new:.6g} ({m.relative:.1%})")
    worst = max(diffs, key=lambda d: d.value)
    print(
        f"compare: {len(diffs)} runs, largest relative difference {worst.value:.3g}"
        f"{' in ' + worst.run if worst.value > 0 else ''} (tolerance {args.tol:g}"
        f"{f', absolute {args.atol:g}' if args.atol else ''}): "
        f"{'same' if ok else 'DIFFERENT'}"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
