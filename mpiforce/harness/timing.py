"""CPU time for benchmarks: how long a sweep takes, how many sweeps fit a budget.

All times are CPU seconds of this process (``time.process_time``), so that
a shared machine's load bends them less than wall time would.
"""

from __future__ import annotations

import time


def cpu_seconds() -> float:
    """CPU seconds used by this process so far."""
    return time.process_time()


def seconds_per_sweep(advance, floor: float = 0.2) -> float:
    """CPU seconds per sweep of ``advance(n)`` (which runs ``n`` sweeps).

    One untimed sweep first (compilation), then ``n = 1, 4, 16, ...`` until
    one call takes ``floor`` seconds.
    """
    advance(1)
    n = 1
    while True:
        t0 = time.process_time()
        advance(n)
        dt = time.process_time() - t0
        if dt > floor:
            return dt / n
        n *= 4


def chain_seconds_per_sweep(runner, probe_index: int = 10 ** 6) -> float:
    """CPU seconds per sweep of ``runner``'s chains, from a throwaway chain after compiling."""
    runner.warm_up()
    chain = runner.new_chain(probe_index)

    def advance(n):
        runner.advance(chain, until=chain.done + n)
    return seconds_per_sweep(advance)


def sweeps_for(seconds: float, per_sweep: float, minimum: int = 16) -> int:
    """Sweeps that fit ``seconds`` of CPU at ``per_sweep`` seconds each (at least ``minimum``)."""
    return max(minimum, int(seconds / per_sweep))
