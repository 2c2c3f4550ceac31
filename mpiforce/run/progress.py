"""What a run shows while it starts and samples: its stages, then one progress display over all ranks' chains.

Rank 0 shows the whole run: the percentage of all sweeps of all chains of
every sampled ensemble (burn-in included, since it costs the same), the
sweeps per second over all chains and the ETA from that measured rate
(tqdm's), how many chains are past burn-in, and for a target run its worst
``G_err`` against the target.  On a terminal the line is redrawn in place
(a tqdm bar); in a log (not a TTY, as under Slurm) a line is printed every
``MPIFORCE_PROGRESS_EVERY`` seconds (default 10; 0: no lines).

Other ranks tell rank 0 how far their chains are with non-blocking
point-to-point messages (a :class:`~mpiforce.agreement.Mailbox`) on a duplicate of the communicator: at a block's
end, at most every :data:`SEND_EVERY` seconds, a rank posts ``isend`` and
goes on; rank 0 polls with ``iprobe`` at its own block ends.  Nothing in
the chain loop waits for another rank, and block boundaries stay functions
of the sweep index alone, so results do not change.  At a round's end each
rank sends its exact counts as a final message, and rank 0 receives until
it has every rank's (messages from one sender arrive in order, so nothing
older is left behind).
"""

from __future__ import annotations

import math
import os
import sys
import time
from contextlib import contextmanager
from typing import Any

from ..agreement import Mailbox

SEND_EVERY = 0.5  # seconds between a rank's progress messages
POLL_EVERY = 0.1  # seconds between rank 0's polls for them
_TAG = 16
DEFAULT_EVERY = 10.0


def log_interval() -> float:
    """Seconds between progress lines in a log: ``MPIFORCE_PROGRESS_EVERY``, default 10 (0: none; not a number: 10)."""
    raw = os.environ.get("MPIFORCE_PROGRESS_EVERY", "")
    try:
        value = float(raw) if raw else DEFAULT_EVERY
    except ValueError:
        value = DEFAULT_EVERY
    return value if math.isfinite(value) and value >= 0 else DEFAULT_EVERY


def _terminal_size(stream) -> tuple[int, int]:
    """``(columns, lines)`` of the terminal, 100 x 24 where it says 0 or nothing (a pseudo-terminal without a size)."""
    try:
        size = os.get_terminal_size(stream.fileno())
        columns, lines = size.columns, size.lines
    except (AttributeError, OSError, ValueError):
        columns = lines = 0
    return columns or 100, lines or 24


class RunProgress:
    """Stages and sampling progress of one run; create it on every rank (it duplicates ``comm``).

    Parameters
    ----------
    comm : communicator
    stream : file, optional
        Where rank 0 writes (default ``sys.stderr``); a TTY gets a redrawn bar, anything else lines.
    every : float, optional
        Seconds between lines in a log (default :func:`log_interval`).
    """

    def __init__(self, comm, stream=None, every: float | None = None):
        self.rank, self.size = comm.rank, comm.size
        self.pcomm: Any = comm.Dup() if comm.size > 1 else None
        self.stream = sys.stderr if stream is None else stream
        self.every = log_interval() if every is None else every
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar = None
        self.done: dict = {}  # rank 0: (ensemble, chain) -> sweeps done, over all ranks
        self.local: dict = {}  # this rank's chains
        self.mailbox = Mailbox(self.pcomm, _TAG) if self.pcomm is not None else None
        self.finished: set  # rank 0: the ranks whose final message came in
        self.finished, self.last_sent, self.last_poll = set(), 0.0, 0.0
        self.total = self.start_n = 0
        self.burn_in = 0
        self.target_text = ""
        self.started = self.last_line = 0.0
        self.last_n: int | None = None  # the count of the last line printed
        self.pending: list[str] = []  # a log's start-up stage lines, written once sampling starts
        self.live = False  # start() was called: stage lines are written as they end

    # -- start-up stages -------------------------------------------------
    @contextmanager
    def stage(self, text: str, now: bool = False):
        """``with progress.stage("compiling the kernels"):`` shows ``text ...`` and its time when done.

        On a terminal the line is shown at once and completed at the end.  In a
        log, where a line cannot be taken back, it is written when the stage
        is done, and the start-up stages only once sampling starts (:meth:`start`):
        a user error found before then (a checkpoint of another run, a
        scene with no ensemble) stays the one line the command line prints.
        A stage that fails shows nothing.  ``now``: a stage that can take
        minutes, after every user error is found, is written to a log at its
        start (with the stages before it), so that a log is never silent.
        """
        start = time.perf_counter()
        at_once = self.rank == 0 and (self.tty or now)
        if at_once:
            if not self.tty:
                self._flush_pending()
            self.stream.write(f"mpiforce: {text} ...")
            self.stream.flush()
        try:
            yield
        except BaseException:
            if at_once:
                self.stream.write("\r\033[K" if self.tty else " failed\n")
                self.stream.flush()
            raise
        if self.rank == 0:
            done = f" {time.perf_counter() - start:.1f} s\n"
            if at_once:
                self.stream.write(done)
                self.stream.flush()
            else:
                self.pending.append(f"mpiforce: {text} ...{done}")
                if self.live:
                    self._flush_pending()

    def _flush_pending(self) -> None:
        self.stream.write("".join(self.pending))
        self.stream.flush()
        self.pending = []

    def note(self, text: str) -> None:
        """A line from rank 0 that does not break the bar (a target round's verdict)."""
        if self.rank != 0:
            return
        if self.bar is not None:
            self.bar.write(f"mpiforce: {text}", file=self.stream)
        else:
            print(f"mpiforce: {text}", file=self.stream, flush=True)

    # -- sampling --------------------------------------------------------
    def start(self, ensembles, burn_in: int, end: int) -> None:
        """Begin the display (collective: every rank calls it, before sampling).

        Parameters
        ----------
        ensembles : list of RankChains
            The sampled ensembles.
        burn_in : int
        end : int
            Sweeps (burn-in included) every chain will have done at the end,
            or, for a target run, at most.
        """
        self.local = {(c.ensemble, c.index): c.done for ens in ensembles for c in ens.local}
        parts = self.pcomm.gather(self.local, root=0) if self.pcomm is not None else [self.local]
        self.burn_in = burn_in
        if self.rank != 0:
            return
        self.live = True
        self._flush_pending()
        for part in parts:
            self.done.update(part)
        n_chains = sum(ens.n_chains for ens in ensembles)
        self.total = n_chains * end
        if not self.total:
            return  # nothing is sampled (mu = 0): nothing to show
        self.start_n = self.count()
        self.started = self.last_line = time.perf_counter()
        if self.tty:
            from tqdm import tqdm
            columns, lines = _terminal_size(self.stream)
            self.columns = columns
            self.bar = tqdm(total=self.total, initial=self.start_n, file=self.stream, desc="mpiforce: sampling",
                            unit=" sweeps", unit_scale=True, ncols=columns, nrows=lines, mininterval=0.5,
                            smoothing=0.1)
            self._postfix()
        elif self.every > 0:
            self._line()

    def on_block(self, chain) -> None:
        """Called after every block of sweeps of a local chain (``RankChains.run``)."""
        self.local[(chain.ensemble, chain.index)] = chain.done
        now = time.perf_counter()
        if self.rank == 0:
            self.done[(chain.ensemble, chain.index)] = chain.done
            if now - self.last_poll >= POLL_EVERY:
                self.last_poll = now
                self._receive()
                self._draw(now)
        elif self.pcomm is not None and now - self.last_sent >= SEND_EVERY:
            self.last_sent = now
            self._send(final=False)

    def end_round(self) -> None:
        """After this rank's chains reached the round's end or stopped (every rank calls it)."""
        if self.pcomm is None:
            self._draw(time.perf_counter(), force=True)
            return
        if self.rank != 0:
            self._send(final=True)
            assert self.mailbox is not None  # set whenever pcomm is
            self.mailbox.settle()
            return
        while True:
            self._receive()
            self._draw(time.perf_counter())
            if len(self.finished) == self.size - 1:
                break
            time.sleep(POLL_EVERY / 2)
        self.finished = set()
        self._draw(time.perf_counter(), force=True)

    def target(self, worst_err: float, target: float, recorded: int, burn_in: int, next_end: int,
               last_end: int, n_chains: int, round_no: int = 0) -> None:
        """After a target run's round: show its round and precision, and aim the total at the sweeps it seems to need.

        ``G_err`` falls as ``1/sqrt(sweeps)``, so reaching ``target`` takes
        about ``recorded (worst_err / target)^2`` recorded sweeps a chain,
        at least the next round's and at most ``max_sweeps``.  The total only
        grows: an estimate below an earlier one leaves it as it was, so the
        percentage never goes back.
        """
        if self.rank != 0:
            return
        need = recorded * (worst_err / target) ** 2 if worst_err > target else recorded
        end = min(max(burn_in + math.ceil(need), next_end), last_end)
        relation = ">" if worst_err > target else "<="
        self.target_text = f"round {round_no}: G_err {worst_err:.3g} {relation} {target:g}"
        self.total = max(n_chains * end, self.count(), self.total)
        if self.bar is not None:
            self.bar.total = self.total
            self.bar.refresh()

    def finish_target(self, line: str) -> None:
        """A target run's end: the display completed and ``line``.

        The line is ``target reached ...`` or ``max_sweeps reached ...``.
        """
        if self.rank != 0:
            return
        self.total = max(self.count(), 1)
        if self.bar is not None:
            self.bar.total = self.total
            self._postfix()
            self.bar.update(self.total - self.bar.n)
            self.bar.refresh()
        elif self.every > 0 and self.started:
            self._line()
        self.note(line)

    def close(self) -> None:
        """End the display (every rank)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if self.pcomm is not None:
            self.pcomm.Free()
            self.pcomm = self.mailbox = None

    # -- internals -------------------------------------------------------
    def count(self) -> int:
        return sum(self.done.values())

    def _send(self, final: bool) -> None:
        assert self.mailbox is not None  # only called with more than one rank
        self.mailbox.post((final, dict(self.local)), dest=0)

    def _receive(self) -> None:
        """Rank 0: take every progress message that has arrived; note the ranks that sent their round's last."""
        if self.mailbox is None:
            return
        for source, (final, counts) in self.mailbox.take():
            self.done.update(counts)
            if final:
                self.finished.add(source)

    def _postfix(self) -> str:
        past = sum(1 for v in self.done.values() if v >= self.burn_in)
        text = f"past burn-in: {past}/{len(self.done)} chains" if past < len(self.done) else "recording"
        if self.target_text:
            text = self.target_text if past == len(self.done) else f"{text}; {self.target_text}"
        if self.bar is not None:
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.bar_format = bar_format(self.bar.format_dict, getattr(self, "columns", 100))
        return text

    def _draw(self, now: float, force: bool = False) -> None:
        if self.rank != 0 or not self.total:
            return
        n = self.count()
        if self.bar is not None:
            self._postfix()
            self.bar.update(n - self.bar.n)
            if force:
                self.bar.refresh()
        elif self.every > 0 and (now - self.last_line >= self.every or (force and n != self.last_n)):
            self.last_line = now
            self._line()

    def _line(self) -> None:
        from tqdm import tqdm
        n, elapsed = self.count(), time.perf_counter() - self.started
        self.last_n = n
        rate = (n - self.start_n) / elapsed if elapsed > 0 and n > self.start_n else None
        text = tqdm.format_meter(n, self.total, elapsed, prefix="mpiforce: sampling", unit=" sweeps",
                                 unit_scale=True, rate=rate, initial=self.start_n, postfix=self._postfix(),
                                 bar_format="{desc}: {percentage:3.0f}% {n_fmt}/{total_fmt} sweeps of all chains "
                                            "[{elapsed} elapsed, ETA {remaining}, {rate_fmt}{postfix}]")
        print(text, file=self.stream, flush=True)


# The terminal bar's layouts, richest first; the first that leaves MIN_BAR columns to the bar is drawn.
BAR_FORMATS = (
    "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, {rate_fmt}{postfix}]",
    "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [ETA {remaining}, {rate_fmt}{postfix}]",
    "{desc}: {percentage:3.0f}%|{bar}| ETA {remaining}{postfix}",
    "{percentage:3.0f}%|{bar}| ETA {remaining}{postfix}",
)
MIN_BAR = 10


def bar_format(fields: dict, columns: int) -> str:
    """The richest of :data:`BAR_FORMATS` whose text, drawn at ``columns``, keeps a bar of at least :data:`MIN_BAR`.

    ``fields``: tqdm's ``format_dict`` (the counts, times, postfix).  What
    the user most needs stays to the last: the percentage, the ETA and the
    postfix (a target run's round and ``G_err`` against the target).
    """
    from tqdm import tqdm
    for fmt in BAR_FORMATS:
        args = {**fields, "ncols": None, "bar_format": fmt.replace("{bar}", "")}
        if len(tqdm.format_meter(**args)) + MIN_BAR <= columns:
            return fmt
    return BAR_FORMATS[-1]
