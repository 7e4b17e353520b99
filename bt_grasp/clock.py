"""Clocks: the time source of a run (the runner ticks against one, the devices may read one).

The executive never reads the wall clock for behaviour: timeouts, tick
periods and the times in the tick text all come from a :class:`Clock`.  In
simulation that is simulated time (the cell advances physics up to the next
tick), so a run is deterministic; on hardware it is the monotonic wall clock.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Time source of a run, in seconds since the run's start."""

    def now(self) -> float:
        """Current time in seconds."""
        ...

    def advance_to(self, t: float) -> None:
        """Return once the time is at least ``t`` seconds (step the world, or sleep)."""
        ...


class SimulatedClock:
    """A clock that jumps to the requested time at once.

    A simulated cell wraps or replaces this with a clock that steps its physics
    while advancing; on its own it gives a run with no world, as the scripted
    example trees use.
    """

    def __init__(self, start: float = 0.0):
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def advance_to(self, t: float) -> None:
        if t > self._t:
            self._t = float(t)


class WallClock:
    """Monotonic wall-clock time since construction; ``advance_to`` sleeps."""

    #: Time passes whether or not the run waits (the runner hands computation to worker threads).
    realtime = True

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def advance_to(self, t: float) -> None:
        delay = t - self.now()
        if delay > 0:
            time.sleep(delay)


class PacedClock:
    """A simulated clock held to the wall clock: ``advance_to(t)`` steps the inner clock to ``t``, then sleeps
    until ``t`` seconds of wall time have passed since construction.

    A simulated cell run this way behaves as a real one does in time: the tree
    ticks at its rate while its computations run on worker threads, and the
    world moves on meanwhile (``bt-grasp run --realtime``, the tick-duration
    benchmark).  Not deterministic.
    """

    realtime = True

    def __init__(self, inner: Clock):
        self.inner = inner
        self._t0_wall = time.monotonic()
        self._t0 = inner.now()

    def now(self) -> float:
        return self.inner.now()

    def advance_to(self, t: float) -> None:
        self.inner.advance_to(t)
        delay = (t - self._t0) - (time.monotonic() - self._t0_wall)
        if delay > 0:
            time.sleep(delay)
