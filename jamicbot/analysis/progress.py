"""A text progress bar on stderr for long analysis work (no dependency).

    bar = Progress(total=120, label="video")
    for ...: bar.update()
    bar.close()

Drawn only when the stream is a terminal (or ``enabled=True``); redrawn at most every
``min_interval`` seconds, and once at the end.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, total: int, label: str = "", *, stream: TextIO | None = None, enabled: bool | None = None,
                 width: int = 30, min_interval: float = 0.1) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total = max(int(total), 1)
        self.label = label
        self.width = width
        self.min_interval = min_interval
        self.done = 0
        self._last = 0.0

    def update(self, n: int = 1, label: str | None = None) -> None:
        self.done = min(self.done + n, self.total)
        if label is not None:
            self.label = label
        now = time.monotonic()
        if self.enabled and (now - self._last >= self.min_interval or self.done == self.total):
            self._last = now
            self._draw()

    def _draw(self) -> None:
        frac = self.done / self.total
        full = int(round(frac * self.width))
        bar = "#" * full + "-" * (self.width - full)
        self.stream.write(f"\r[{bar}] {frac * 100:5.1f}% {self.label[:30]:<30}")
        self.stream.flush()

    def close(self) -> None:
        """Draw the finished bar and end its line."""
        self.done = self.total
        if self.enabled:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()
