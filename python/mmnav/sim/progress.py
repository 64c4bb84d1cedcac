"""A tiny text progress bar for long runs (stderr; silent when not a TTY unless forced)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """``bar(fraction, label)`` redraws ``[#####.....]  50%  label  12.3 s``.

    Drawn in place on a terminal; elsewhere (CI logs) one line per 10% step.
    """

    def __init__(self, width: int = 30, stream: TextIO | None = None, enabled: bool = True) -> None:
        self.width = width
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last_decile = -1
        self._last_len = 0

    def __call__(self, fraction: float, label: str = "") -> None:
        if not self.enabled:
            return
        f = min(max(float(fraction), 0.0), 1.0)
        n = int(round(f * self.width))
        line = f"[{'#' * n}{'.' * (self.width - n)}] {100 * f:3.0f}%  {label:<10s} {time.perf_counter() - self.t0:6.1f} s"
        if self.tty:
            self.stream.write("\r" + line + " " * max(0, self._last_len - len(line)))
            self._last_len = len(line)
            if f >= 1.0:
                self.stream.write("\n")
        else:
            decile = int(f * 10)
            if decile == self._last_decile:
                return
            self._last_decile = decile
            self.stream.write(line + "\n")
        self.stream.flush()

    def stage(self, stage: str, fraction: float) -> None:
        """Adapter for ``harness.run(progress=...)``: (stage, fraction)."""
        self(fraction, stage)
