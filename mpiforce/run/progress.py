"""What a long run prints while it samples."""

from __future__ import annotations

import time


class ProgressLine:
    """Prints one progress line to ``stream`` at most every ``every`` seconds."""

    def __init__(self, label: str, n_chains: int, total: int, stream, every: float = 10.0):
        self.label, self.n_chains, self.total, self.stream, self.every = label, n_chains, total, stream, every
        self.start = self.last = time.monotonic()

    def __call__(self, chain):
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            print(f"mpiforce: {self.label} chain {chain.index + 1}/{self.n_chains}: "
                  f"sweep {chain.done}/{self.total} ({now - self.start:.0f} s)", file=self.stream, flush=True)
