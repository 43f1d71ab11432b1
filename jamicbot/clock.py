"""Clocks: the wall clock and a virtual clock, behind one interface.

Every time in jamicbot is a float in seconds on one clock. Devices, the twin and the loop
take a clock object instead of calling ``time`` themselves, so a bench drop runs the same
code path in real time or as fast as the CPU goes.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """A monotonic time source in seconds."""

    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...

    @property
    def virtual(self) -> bool: ...


class WallClock:
    """Real time: ``time.monotonic`` seconds.

    ``sleep_until`` sleeps to within ``spin`` seconds of the deadline, then spins: the wake-up
    is on time to a few microseconds and the core is warm when the frame's work starts.
    """

    virtual = False

    def __init__(self, spin: float = 0.001) -> None:
        self.spin = spin

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        dt = t - time.monotonic()
        if dt > self.spin:
            time.sleep(dt - self.spin)
        while time.monotonic() < t:
            pass

    def sleep(self, dt: float) -> None:
        self.sleep_until(self.now() + dt)


class VirtualClock:
    """Simulated time that advances only when told to (``advance`` or ``sleep_until``).

    ``sleep_until`` jumps straight to the requested time, so a loop paced by this clock runs
    as fast as the CPU allows while seeing the same timestamps as in real time.
    """

    virtual = True

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return self._t

    def advance(self, dt: float) -> float:
        if dt < 0:
            raise ValueError(f"cannot move a clock backwards (dt={dt})")
        with self._lock:
            self._t += dt
            return self._t

    def sleep_until(self, t: float) -> None:
        with self._lock:
            if t > self._t:
                self._t = float(t)

    def sleep(self, dt: float) -> None:
        self.sleep_until(self.now() + dt)
