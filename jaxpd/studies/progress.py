"""A study's progress bar on stderr (tqdm): its simulations, rate and time left, chunks in the
postfix, counted from wherever the chunks are computed (this process, other processes' chunks
skipped, or an executor's workers)."""

from __future__ import annotations

import sys

__all__ = ["Progress"]


class Progress:
    """The study's progress bar on stderr (tqdm): this process's simulations, rate and time
    left, chunks in the postfix. Drawn when the first chunk this process computes starts, so a
    study refused at its start (or found complete on disk) prints nothing."""

    def __init__(self, total_sims: int, total_chunks: int, enabled: bool):
        self.total, self.total_chunks, self.enabled, self.bar = total_sims, total_chunks, enabled, None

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
        if not self.enabled:
            return
        self.computing(sims)
        self.bar.update(sims)
        self.bar.set_postfix(chunks=f"{chunks_done}/{self.total_chunks}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
