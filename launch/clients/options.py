"""The clients' shared command-line option: how long to wait for the server (`--wait`)."""

from __future__ import annotations

import argparse

from swarm.config import CLIENT_WAIT_S


def wait_arg(p: argparse.ArgumentParser) -> None:
    """`--wait S`: a client's bounded wait for its server (swarm/session_wait.py)."""
    p.add_argument(
        "--wait",
        type=float,
        default=CLIENT_WAIT_S,
        metavar="S",
        help=f"s to wait for the server, saying so, before giving up (default {CLIENT_WAIT_S:g})",
    )
