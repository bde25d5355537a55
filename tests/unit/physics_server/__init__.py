"""Tests of the `physics_server` package."""
