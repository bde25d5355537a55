"""Tests that start real processes: the `swarm` CLI, the launcher, routers, servers and agents."""
