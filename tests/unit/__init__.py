"""In-process tests, one file per module: no processes, no Zenoh sessions, no `swarm` CLI runs.

Test directories are packages (`unit.swarm`, `unit.agents`, ...), so same-named test files in
different directories do not clash under pytest's default import mode."""
