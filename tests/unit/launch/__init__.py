"""Tests of the `launch` package."""
