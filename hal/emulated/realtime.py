"""A simulated world stepped on the wall clock, for emulators that real drivers talk to over sockets.

:class:`RealTimeWorld` owns a thread that calls :meth:`hal.sim.world.SimWorld.step`
(the world's controllers, that is the devices' per-step callbacks, then one
physics step of :data:`~hal.sim.world.TIME_STEP` seconds) so that simulated
time follows the wall clock, ``speed`` times as fast.

What it guarantees: *pacing*, not hard real time.  Step ``k`` of a run does not
start before ``t0 + k * TIME_STEP / speed`` on the monotonic clock; a step that
starts later than one step period after its deadline is counted *late*
(:class:`Overruns`); when the world falls behind by more than ``max_lag``
seconds (a slow render, a garbage collection, a loaded machine) the schedule is
re-anchored at the present instead of running a burst of steps to catch up,
and the wall time lost is counted (:attr:`Overruns.lost`).  Simulated time then
runs behind the wall clock by that much; it never runs ahead of it.  Python's
scheduler and the GIL add jitter of their own; nothing here is a real-time
kernel.

pybullet is not thread safe: every thread other than the stepping one that
touches the world's client (reads joint states, renders, moves a body) holds
:attr:`RealTimeWorld.lock` while it does; the stepping thread holds it during
each step.  It is re-entrant, so a caller that holds it may call into code that
takes it again; the stepping thread yields between steps, so a waiting thread gets it
even while the world is behind its schedule.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from hal.sim.world import TIME_STEP, SimWorld

#: How far (wall seconds) the world may fall behind its schedule before the schedule is re-anchored.
MAX_LAG = 0.05


@dataclass(frozen=True)
class Overruns:
    """How well the stepping thread kept to the wall clock.

    Attributes:
        steps: physics steps taken since :meth:`RealTimeWorld.start`.
        late: steps that started more than one step period (``TIME_STEP / speed`` wall seconds) after their deadline.
        max_lateness: the latest a step started after its deadline, wall seconds.
        reanchors: how many times the schedule was re-anchored because the world fell more than ``max_lag`` behind.
        lost: wall seconds given up by those re-anchorings (simulated time is behind the wall clock by this much, times ``speed``).
    """

    steps: int = 0
    late: int = 0
    max_lateness: float = 0.0
    reanchors: int = 0
    lost: float = 0.0

    def describe(self) -> str:
        """One line for a person."""
        share = 100.0 * self.late / self.steps if self.steps else 0.0
        return (f"{self.steps} steps, {self.late} late ({share:.1f}%), latest {1e3 * self.max_lateness:.1f} ms; "
                f"{self.reanchors} re-anchorings lost {1e3 * self.lost:.1f} ms")


class RealTimeWorld:
    """Steps a :class:`~hal.sim.world.SimWorld` in a thread, paced to the wall clock (see the module's description).

    Args:
        world: the world to step; from :meth:`start` on, only this thread steps it.
        speed: simulated seconds per wall second (1.0: real time; 0.5: half speed, for a loaded machine).
        max_lag: wall seconds the world may fall behind before its schedule is re-anchored.

    Raises:
        ValueError: ``speed`` or ``max_lag`` is not a positive number.
    """

    def __init__(self, world: SimWorld, speed: float = 1.0, max_lag: float = MAX_LAG):
        if not speed > 0.0 or speed != speed or speed == float("inf"):
            raise ValueError(f"speed must be a positive number of simulated seconds per wall second; got {speed}")
        if not max_lag > 0.0:
            raise ValueError(f"max_lag must be a positive number of seconds; got {max_lag}")
        self.world = world
        self.speed = float(speed)
        self.max_lag = float(max_lag)
        self.lock = threading.RLock()
        """Held during each step; any other thread touching the world's pybullet client holds it too."""
        self.error: BaseException | None = None
        """What ended the stepping thread, if a step raised (a controller's bug): the world stops there."""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._overruns = Overruns()
        self._stepped = threading.Condition(self.lock)

    # ------------------------------------------------------------ control
    def start(self) -> None:
        """Start stepping (from the world's present simulated time).

        Raises:
            RuntimeError: already running.
        """
        if self.running:
            raise RuntimeError("the real-time world is already running")
        self._stop.clear()
        self.error = None
        self._overruns = Overruns()
        self._thread = threading.Thread(target=self._run, name="realtime-world", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop stepping and join the thread (idempotent).

        Raises:
            RuntimeError: a step raised; the original error is its cause.
        """
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join()
        if self.error is not None:
            error, self.error = self.error, None
            raise RuntimeError(f"the real-time world stopped at t = {self.time:.3f} s: a step raised {error!r}") from error

    @property
    def running(self) -> bool:
        """The stepping thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> "RealTimeWorld":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Simulated seconds of the world (its clock: :attr:`hal.sim.world.SimWorld.time`)."""
        return self.world.time

    @property
    def overruns(self) -> Overruns:
        """The pacing statistics since :meth:`start`."""
        return self._overruns

    def wait_until(self, t: float, timeout: float | None = None) -> bool:
        """Block until the world's simulated time reaches ``t`` seconds; False if ``timeout`` wall seconds pass first
        or the world stops stepping."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._stepped:
            while self.world.time < t - 1e-9:
                if not self.running:
                    return False
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0.0:
                    return False
                self._stepped.wait(0.1 if remaining is None else min(remaining, 0.1))
        return True

    # ------------------------------------------------------------ the thread
    def _run(self) -> None:
        period = TIME_STEP / self.speed
        anchor, k = time.monotonic(), 0
        steps = late = reanchors = 0
        max_lateness = lost = 0.0
        try:
            while not self._stop.is_set():
                deadline = anchor + k * period
                now = time.monotonic()
                if now < deadline:
                    time.sleep(deadline - now)
                    now = time.monotonic()
                lateness = now - deadline
                if lateness > period:
                    late += 1
                    max_lateness = max(max_lateness, lateness)
                if lateness > self.max_lag:
                    reanchors += 1
                    lost += lateness
                    anchor, k = now, 0
                with self._stepped:
                    self.world.step()
                    self._stepped.notify_all()
                time.sleep(0)  # hand the lock over: a thread waiting for it gets it between two steps, even when behind
                k += 1
                steps += 1
                self._overruns = Overruns(steps, late, max_lateness, reanchors, lost)
        except BaseException as exc:  # a controller's error ends the thread; stop() reports it
            self.error = exc
            with self._stepped:
                self._stepped.notify_all()
