"""The node's run-time bookkeeping as plain classes (no rclpy): tested without DDS.

:class:`LatenessStats` keeps realtime mode's step lateness in a fixed histogram, so that a
run of any length needs the same memory (a list of every step's lateness grows by ~100 MB
an hour at 1 kHz).
"""

from __future__ import annotations

import math

import numpy as np


class LatenessStats:
    """Bounded summary of how late (s) each realtime step started after its deadline.

    A fixed histogram: ``n_bins`` bins of ``bin_width`` s from 0 (default 0.01 ms bins to
    100 ms), a bin for early steps (lateness < 0, possible after the final spin) and an
    overflow bin; plus the count, the maximum and the last value (the drift of absolute
    deadlines). :meth:`percentile` is exact to one bin width below the overflow edge and
    returns the maximum seen when the percentile falls in the overflow bin.
    """

    def __init__(self, bin_width: float = 1e-5, n_bins: int = 10_000):
        if not (bin_width > 0.0 and n_bins >= 1):
            raise ValueError(f'bin_width must be > 0 s and n_bins >= 1, got {bin_width!r}, '
                             f'{n_bins!r}')
        self.bin_width = float(bin_width)
        self.n_bins = int(n_bins)
        self._counts = np.zeros(self.n_bins + 2, dtype=np.int64)  # [early, bins..., over]
        self.count = 0
        self.last = math.nan
        self.max = -math.inf

    @property
    def limit(self) -> float:
        """Upper edge of the last regular bin (s); later values go to the overflow bin."""
        return self.bin_width * self.n_bins

    def add(self, lateness: float) -> None:
        """Count one step's lateness (s)."""
        if lateness < 0.0:
            i = 0
        elif lateness >= self.limit:
            i = self.n_bins + 1
        else:
            i = 1 + int(lateness / self.bin_width)
        self._counts[i] += 1
        self.count += 1
        self.last = lateness
        if lateness > self.max:
            self.max = lateness

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0..100) of the lateness (s): the upper edge of the bin
        holding it (0 for early steps, the maximum seen for the overflow bin); NaN if
        empty."""
        if not 0.0 <= q <= 100.0:
            raise ValueError(f'q must be in [0, 100], got {q!r}')
        if self.count == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))  # the rank-th smallest value
        i = int(np.searchsorted(np.cumsum(self._counts), rank))
        if i == 0:
            return 0.0
        if i == self.n_bins + 1:
            return self.max
        return min(i * self.bin_width, self.max)
