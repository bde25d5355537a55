"""Small pieces of the command line's wording."""

from __future__ import annotations


def counted(n: int, noun: str) -> str:
    """`1 robot`, `4 robots`: a count with its noun in the right number."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def metric_lines(metrics: dict[str, float], width: int = 100) -> list[str]:
    """`key=value` pairs, two spaces in, wrapped at `width` columns between pairs."""
    lines, line = [], ""
    for k, v in metrics.items():
        item = f"{k}={v:.4g}"
        if line and len(line) + 2 + len(item) > width - 2:
            lines.append("  " + line)
            line = item
        else:
            line = f"{line}, {item}" if line else item
    if line:
        lines.append("  " + line)
    return lines


def team_lines(team: list[dict]) -> list[str]:
    """A line per robot of a team of different arms (`experiments.team_report`): its arm, the
    load it carried and believed, its internal force and how far its first switch lay from the
    team's median (nothing for a team of one arm model)."""
    if len({r["model"] for r in team}) < 2:
        return []
    out = ["  robot  arm     carried  believed  internal force  first switch (from the median)"]
    for r in team:
        first, believed = r["first_switch_s"], r["believed_kg"]
        sw = "—" if first is None else f"{first:.3f} s ({r['switch_offset_s']:+.3f} s)"
        belief = "  given " if believed is None else f"{believed:5.2f} kg"
        out.append(
            f"  {r['robot']:>5}  {r['model']:<7} {r['carried_kg']:5.2f} kg  {belief}"
            f"  {r['internal_force_rms_n']:6.2f} N rms   {sw}"
        )
    return out


def link_lines(link: dict | None) -> list[str]:
    """A line per run that went through a delaying relay (`swarm run --link-delay`): its setting
    and the holds it measured (ms, both directions together); nothing without one."""
    out = []
    for name, held in (link or {}).items():
        where = "" if name == "run" else f"{name}: "
        if held is None:
            out.append(f"  link {where}the relay wrote no measurements")
            continue
        setting = f"{held['delay_ms']:g} ± {held['jitter_ms']:g} ms one way"
        if held["chunks"] == 0:
            out.append(f"  link {where}{setting}: no chunk passed")
            continue
        measured = ", ".join(f"{k} {held[f'hold_{k}_ms']:.3f}" for k in ("p50", "p99", "min", "max"))
        out.append(f"  link {where}{setting}, {held['chunks']} chunks held {measured} ms")
    return out
