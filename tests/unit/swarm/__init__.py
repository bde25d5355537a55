"""Tests of the `swarm` package."""
