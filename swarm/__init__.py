"""force-swarm: what the physics server and the agents share (protocol, transport, config)."""

__version__ = "0.1.0"
