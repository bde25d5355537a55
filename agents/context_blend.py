"""The transition between two contexts (paper §5.1): the old law fades out, the arm is held by
compensation and damping alone for the rest of the blend time (~50 ms), then the new context
takes its null origin at the current pose and its law fades in.

Phases over the blend time T after a switch at t₀, with u = (t − t₀) / T:
- `FADE_OUT` (u < FADE): the law's weight falls linearly from 1 to 0;
- `HOLD` (FADE ≤ u < 1): weight 0, compensation and task damping only;
- then the new context is set, and `FADE_IN`: the weight rises by dt / (FADE·T) per tick to 1.
"""

from __future__ import annotations

import enum


class Phase(enum.Enum):
    STEADY = "steady"
    FADE_OUT = "fade_out"
    HOLD = "hold"
    FADE_IN = "fade_in"


class ContextBlend:
    """The weight of the decoupled law through a context switch."""

    FADE = 0.2  # the fraction of the blend time spent fading out (and, after it, fading in)

    def __init__(self, blend_s: float, dt: float):
        """Args:
        blend_s: the transition's length T (s).
        dt: the control period (s).
        """
        if blend_s <= 0 or dt <= 0:
            raise ValueError(f"blend time and period must be positive, got {blend_s}, {dt}")
        self.blend_s, self.dt = blend_s, dt
        self.t0: float | None = None  # when the current transition began
        self.weight = 1.0  # of the law; the rest is compensation and damping

    @property
    def switching(self) -> bool:
        """Between a switch and the moment the new context is set."""
        return self.t0 is not None

    @property
    def phase(self) -> Phase:
        if self.t0 is not None:
            return Phase.FADE_OUT if self.weight > 0.0 else Phase.HOLD
        return Phase.FADE_IN if self.weight < 1.0 else Phase.STEADY

    def begin(self, t: float) -> None:
        """A switch fired at `t` (s)."""
        self.t0 = t

    def advance(self, t: float) -> bool:
        """Update the weight for time `t`; True when the new context is to be set now."""
        if self.t0 is not None:
            u = (t - self.t0) / self.blend_s
            if u < self.FADE:
                self.weight = 1.0 - u / self.FADE
            elif u < 1.0:
                self.weight = 0.0
            else:
                self.t0 = None
                self.weight = 0.0
                return True
        elif self.weight < 1.0:
            self.weight = min(1.0, self.weight + self.dt / (self.FADE * self.blend_s))
        return False
