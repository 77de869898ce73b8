"""A study's progress bar on stderr (tqdm): its simulations, rate and time left, chunks in the
postfix, counted from wherever the chunks are computed (this process, other processes' chunks
skipped, or an executor's workers)."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]

REDRAW = 1.0
"""Seconds between redraws of a bar waiting on an executor's chunks (its clock moves meanwhile)."""


class Progress:
    """The study's progress bar on stderr (tqdm): this process's simulations, rate and time
    left, chunks in the postfix (and, on an executor, the chunks out on its workers). Drawn when
    the first chunk this process computes starts, so a study refused at its start (or found
    complete on disk) prints nothing."""

    def __init__(self, total_sims: int, total_chunks: int, enabled: bool):
        self.total, self.total_chunks, self.enabled, self.bar = total_sims, total_chunks, enabled, None
        self.done, self.out, self.drawn = 0, None, 0.0

    def skip(self, sims: int) -> None:
        """Sims this process does not compute (on disk already, or another process's)."""
        self.total -= sims
        if self.bar is not None:
            self.bar.total = max(self.total, self.bar.n)
            self.bar.refresh()

    def computing(self, sims: int = 0) -> None:
        """A chunk starts here: the bar is drawn (at its first chunk), so its clock and rate count
        the chunk's time too (a study of one chunk would otherwise show its whole run as 0 s)."""
        if self.enabled and self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=max(self.total, sims),
                unit="sim",
                file=sys.stderr,
                dynamic_ncols=True,
                desc="study",
                smoothing=0.1,
            )

    def computed(self, sims: int, chunks_done: int) -> None:
        self.done = chunks_done
        if self.out:  # on an executor: it came back, so one fewer is out
            self.out -= 1
        if not self.enabled:
            return
        self.computing(sims)
        self.bar.update(sims)
        self._postfix()

    def waiting(self, out: int, chunks_done: int) -> None:
        """``out`` chunks are out on an executor's workers, ``chunks_done`` of the study are done:
        shown in the postfix, the bar redrawn when they change and at least every
        :data:`REDRAW` seconds, so its clock moves while no chunk comes back."""
        if not self.enabled:
            return
        self.computing()
        changed, self.out, self.done = (out, chunks_done) != (self.out, self.done), out, chunks_done
        if changed or time.monotonic() - self.drawn >= REDRAW:
            self._postfix()

    def _postfix(self) -> None:
        shown = {"chunks": f"{self.done}/{self.total_chunks}"}
        if self.out is not None:  # on an executor: the chunks its workers hold
            shown["running"] = self.out
        self.bar.set_postfix(shown)
        self.drawn = time.monotonic()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
