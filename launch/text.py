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
